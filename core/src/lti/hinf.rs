//! L∞ and H∞ norms by the Hamiltonian level-set ("two-step") algorithm of Boyd & Balakrishnan
//! (1990) and Bruinsma & Steinbuch (1990); discrete systems through the exact bilinear map.

use nalgebra::linalg::{Cholesky, Hessenberg};
use num_complex::Complex64;
use serde::{Deserialize, Serialize};

use super::freq::{sigma_max, HessForm};
use super::linalg::{balance_system, lu_checked, lu_solve, norm1};
use super::ss::{check_system, Domain, LtiError, Mat, StateSpace};

/// A pole `λ` of a continuous system counts as on the imaginary axis when
/// `|Re λ| ≤ BOUNDARY_TOL·max(1, |λ|)`; a pole `z` of a discrete one as on the unit circle when
/// `||z| − 1| ≤ BOUNDARY_TOL`. (python-control's `norm(sys, 'inf')` uses `isclose(Re λ, 0)`,
/// i.e. 1e-8 absolute; slycot's ab13dd the much tighter `1000·eps + eps·max|λ|`.)
pub const BOUNDARY_TOL: f64 = 1e-8;

/// An eigenvalue `λ` of the Hamiltonian `H(γ)` is taken as imaginary when
/// `|Re λ| ≤ IMAG_TOL·‖H‖_F`. Generous on purpose: a spurious candidate only costs one extra
/// frequency evaluation, a missed one could stop the iteration early.
const IMAG_TOL: f64 = 1e-7;

/// Maximum number of level-set iterations (the method converges quadratically; 3–8 is typical).
const MAX_ITER: usize = 100;

/// The peak gain of a frequency response and where it occurs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NormResult {
    /// The norm: `sup_ω σ̄(G(jω))` (or `sup_θ σ̄(G(e^{jθ}))`); `+∞` from [`hinfnorm`] of an
    /// unstable system.
    pub norm: f64,
    /// Frequency in rad/s where the peak is attained (`+∞` for a continuous peak at ω → ∞; at
    /// most the Nyquist frequency π/Ts in discrete time). For an infinite H∞ norm: the
    /// frequency of the most unstable pole (`|Im λ|`, or `|arg z|/Ts`).
    pub peak_frequency: f64,
}

/// L∞ norm `sup_ω σ̄(G(jω))` (discrete: `sup_θ σ̄(G(e^{jθ}))`) to the relative accuracy `rtol`,
/// like python-control 0.10.2 `linfnorm` (slycot ab13dd): finite for unstable systems too.
///
/// Algorithm: balancing, a lower bound `γ_L` from `σ̄(D)` (ω = ∞), ω = 0, the pole frequencies
/// `|λ|·√max(¼, 1 − 2ζ²)` and a log grid; then Bruinsma–Steinbuch iterations: the imaginary
/// eigenvalues `jωᵢ` of the Hamiltonian `H(γ)` at `γ = (1 + rtol)γ_L` are the frequencies where a
/// singular value equals `γ`; σ̄ is evaluated at the midpoints of adjacent `ωᵢ` and `γ_L` raised
/// until `H(γ)` has none (then `γ_L ≤ ‖G‖∞ < (1 + rtol)γ_L`). Discrete systems are mapped exactly
/// by `z = (1 + s)/(1 − s)` (or `z = −(1 + s)/(1 − s)` when a pole is near `z = −1`), which
/// preserves the norm.
///
/// Errors: `rtol` outside `[1e-14, 1)`, NaN/Inf in the system, or a pole on the imaginary axis /
/// unit circle ([`LtiError::InfiniteNorm`], see [`BOUNDARY_TOL`]).
pub fn linfnorm(sys: &StateSpace, rtol: f64) -> Result<NormResult, LtiError> {
    check_rtol(rtol)?;
    check_system(None, sys)?;
    let nodyn = sys.nstates() == 0
        || sys.b.iter().all(|v| *v == 0.0)
        || sys.c.iter().all(|v| *v == 0.0)
        || sys.ninputs() == 0
        || sys.noutputs() == 0;
    if nodyn {
        return Ok(NormResult {
            norm: sigma_max(&to_complex(&sys.d))?,
            peak_frequency: 0.0,
        });
    }
    let (a, b, c) = balance_system(&sys.a, &sys.b, &sys.c);
    let poles = eigenvalues(&a)?;
    if let Some(p) = boundary_pole(sys.domain, &poles) {
        return Err(infinite_norm_error(sys.domain, p));
    }
    match sys.domain {
        Domain::Continuous => {
            let on_axis =
                |w: f64| pole_hit_error(format!("s = j{w} (ω = {w} rad/s)"), "imaginary axis");
            let (norm, w) = linf_continuous(&a, &b, &c, &sys.d, &poles, rtol, &on_axis)?;
            Ok(NormResult {
                norm,
                peak_frequency: w,
            })
        }
        Domain::Discrete { ts } => {
            let flip = {
                let near_m1 = poles
                    .iter()
                    .map(|z| (z + 1.0).norm())
                    .fold(f64::INFINITY, f64::min);
                let near_p1 = poles
                    .iter()
                    .map(|z| (z - 1.0).norm())
                    .fold(f64::INFINITY, f64::min);
                near_m1 < 1e-3 && near_p1 > near_m1
            };
            let (ac, bc, cc, dc, poles_c) =
                bilinear_to_continuous(&a, &b, &c, &sys.d, &poles, flip)?;
            // s = jω_c ↔ z = ±e^{jθ}, θ = 2 atan ω_c.
            let theta_of = |wc: f64| {
                let theta = 2.0 * wc.atan();
                if flip {
                    std::f64::consts::PI - theta
                } else {
                    theta
                }
            };
            let on_axis = |wc: f64| {
                let th = theta_of(wc);
                pole_hit_error(
                    format!("z = e^(j{th}) (ω = {} rad/s)", th / ts),
                    "unit circle",
                )
            };
            let (norm, wc) = linf_continuous(&ac, &bc, &cc, &dc, &poles_c, rtol, &on_axis)?;
            let theta = theta_of(wc);
            Ok(NormResult {
                norm,
                peak_frequency: theta / ts,
            })
        }
    }
}

/// H∞ norm: the [`linfnorm`] of a stable system, `+∞` when the realisation is not
/// asymptotically stable (a pole with `Re λ ≥ −tol`, or `|z| ≥ 1 − tol`, tol = [`BOUNDARY_TOL`]
/// as for the boundary test), with `peak_frequency` the frequency of the most unstable pole.
/// python-control 0.10.2 has no `hinfnorm`; its `linfnorm` documents that "for unstable systems,
/// the H-infinity norm is infinite", which this follows (MATLAB's `hinfnorm` alike). The poles are
/// those of the given realisation (unstable uncontrollable/unobservable modes count).
pub fn hinfnorm(sys: &StateSpace, rtol: f64) -> Result<NormResult, LtiError> {
    check_rtol(rtol)?;
    check_system(None, sys)?;
    if sys.nstates() > 0 {
        let (a, _, _) = balance_system(&sys.a, &sys.b, &sys.c);
        let poles = eigenvalues(&a)?;
        let worst = match sys.domain {
            Domain::Continuous => poles
                .iter()
                .copied()
                .filter(|l| l.re >= -BOUNDARY_TOL * l.norm().max(1.0))
                .max_by(|x, y| x.re.total_cmp(&y.re)),
            Domain::Discrete { .. } => poles
                .iter()
                .copied()
                .filter(|z| z.norm() >= 1.0 - BOUNDARY_TOL)
                .max_by(|x, y| x.norm().total_cmp(&y.norm())),
        };
        if let Some(p) = worst {
            let w = match sys.domain {
                Domain::Continuous => p.im.abs(),
                Domain::Discrete { ts } => p.arg().abs() / ts,
            };
            return Ok(NormResult {
                norm: f64::INFINITY,
                peak_frequency: w,
            });
        }
    }
    linfnorm(sys, rtol)
}

fn check_rtol(rtol: f64) -> Result<(), LtiError> {
    if rtol.is_finite() && (1e-14..1.0).contains(&rtol) {
        Ok(())
    } else {
        Err(LtiError::Invalid {
            what: "rtol".into(),
            reason: format!("relative tolerance must be in [1e-14, 1), got {rtol}"),
        })
    }
}

fn to_complex(m: &Mat) -> super::freq::CMat {
    m.map(|v| Complex64::new(v, 0.0))
}

/// Eigenvalues of a real square matrix: Hessenberg reduction (nalgebra) and the implicit
/// double-shift (Francis) QR iteration on the Hessenberg matrix without accumulating the
/// transformations (Wilkinson & Reinsch 1971, EISPACK `hqr`; deflation test of LAPACK `dlahqr`).
pub(crate) fn eigenvalues(a: &Mat) -> Result<Vec<Complex64>, LtiError> {
    let n = a.nrows();
    if n == 0 {
        return Ok(Vec::new());
    }
    if !a.iter().all(|v| v.is_finite()) {
        return Err(LtiError::NonFinite {
            what: "matrix of an eigenvalue problem".into(),
        });
    }
    let mut h = Hessenberg::new(a.clone()).unpack_h();
    let ev = hessenberg_qr(&mut h).ok_or_else(|| {
        LtiError::Numerical(format!(
            "eigenvalues of a {n}×{n} matrix: the QR iteration did not converge"
        ))
    })?;
    if ev.iter().all(|l| l.re.is_finite() && l.im.is_finite()) {
        Ok(ev)
    } else {
        Err(LtiError::Numerical("eigenvalues are not finite".into()))
    }
}

/// Eigenvalues of the upper Hessenberg matrix `h` (destroyed) by the Francis double-shift QR
/// iteration with exceptional shifts after 10 and 20 stagnating steps; `None` if an eigenvalue
/// takes more than 60 iterations.
fn hessenberg_qr(h: &mut Mat) -> Option<Vec<Complex64>> {
    let n = h.nrows();
    let mut ev = vec![Complex64::new(0.0, 0.0); n];
    // Norm of the Hessenberg part, a scale for zero diagonal blocks.
    let mut anorm = 0.0;
    for i in 0..n {
        for j in i.saturating_sub(1)..n {
            anorm += h[(i, j)].abs();
        }
    }
    if anorm == 0.0 {
        return Some(ev);
    }
    let eps = f64::EPSILON;
    let mut shift_acc = 0.0; // accumulated exceptional shifts
    let mut hi = n as isize - 1; // active block is lo..=hi
    while hi >= 0 {
        let nn = hi as usize;
        let mut its = 0;
        loop {
            // Find the start lo of the unreduced block ending at nn.
            let mut lo = nn;
            while lo > 0 {
                let mut s = h[(lo - 1, lo - 1)].abs() + h[(lo, lo)].abs();
                if s == 0.0 {
                    s = anorm;
                }
                if h[(lo, lo - 1)].abs() <= eps * s {
                    h[(lo, lo - 1)] = 0.0;
                    break;
                }
                lo -= 1;
            }
            let x = h[(nn, nn)];
            if lo == nn {
                ev[nn] = Complex64::new(x + shift_acc, 0.0);
                hi -= 1;
                break;
            }
            let y = h[(nn - 1, nn - 1)];
            let w = h[(nn, nn - 1)] * h[(nn - 1, nn)];
            if lo + 1 == nn {
                // A 2×2 block: its two eigenvalues.
                let p = 0.5 * (y - x);
                let q = p * p + w;
                let z = q.abs().sqrt();
                let xs = x + shift_acc;
                if q >= 0.0 {
                    let z = p + z.copysign(p);
                    let r1 = xs + z;
                    let r2 = if z != 0.0 { xs - w / z } else { r1 };
                    ev[nn - 1] = Complex64::new(r1, 0.0);
                    ev[nn] = Complex64::new(r2, 0.0);
                } else {
                    ev[nn - 1] = Complex64::new(xs + p, z);
                    ev[nn] = Complex64::new(xs + p, -z);
                }
                hi -= 2;
                break;
            }
            if its == 60 {
                return None;
            }
            let (mut x, mut y, mut w) = (x, y, w);
            if its == 10 || its == 20 {
                // Exceptional shift.
                shift_acc += x;
                for i in 0..=nn {
                    h[(i, i)] -= x;
                }
                let s = h[(nn, nn - 1)].abs() + h[(nn - 1, nn - 2)].abs();
                x = 0.75 * s;
                y = x;
                w = -0.4375 * s * s;
            }
            its += 1;
            // Look for two consecutive small subdiagonal elements; the first column of the
            // double-shift polynomial (p, q, r) starts the bulge at row m.
            let mut m = nn - 2;
            let (mut p, mut q, mut r);
            loop {
                let z = h[(m, m)];
                let rr = x - z;
                let ss = y - z;
                p = (rr * ss - w) / h[(m + 1, m)] + h[(m, m + 1)];
                q = h[(m + 1, m + 1)] - z - rr - ss;
                r = h[(m + 2, m + 1)];
                let s = p.abs() + q.abs() + r.abs();
                if s == 0.0 || !s.is_finite() {
                    return None;
                }
                p /= s;
                q /= s;
                r /= s;
                if m == lo {
                    break;
                }
                let u = h[(m, m - 1)].abs() * (q.abs() + r.abs());
                let v = p.abs() * (h[(m - 1, m - 1)].abs() + z.abs() + h[(m + 1, m + 1)].abs());
                if u <= eps * v {
                    break;
                }
                m -= 1;
            }
            for i in (m + 2)..=nn {
                h[(i, i - 2)] = 0.0;
                if i != m + 2 {
                    h[(i, i - 3)] = 0.0;
                }
            }
            // Double QR step on rows lo..=nn, columns m..=nn (eigenvalues only: the
            // transformations are not applied outside the active block).
            let mut k = m;
            while k < nn {
                let last = k + 1 == nn;
                let mut scale = 1.0;
                if k != m {
                    p = h[(k, k - 1)];
                    q = h[(k + 1, k - 1)];
                    r = if last { 0.0 } else { h[(k + 2, k - 1)] };
                    scale = p.abs() + q.abs() + r.abs();
                    if scale != 0.0 {
                        p /= scale;
                        q /= scale;
                        r /= scale;
                    }
                }
                let s = (p * p + q * q + r * r).sqrt().copysign(p);
                if s != 0.0 && scale != 0.0 {
                    if k == m {
                        if lo != m {
                            h[(k, k - 1)] = -h[(k, k - 1)];
                        }
                    } else {
                        h[(k, k - 1)] = -s * scale;
                    }
                    p += s;
                    let xx = p / s;
                    let yy = q / s;
                    let zz = r / s;
                    let qq = q / p;
                    let rr = r / p;
                    for j in k..=nn {
                        let mut t = h[(k, j)] + qq * h[(k + 1, j)];
                        if !last {
                            t += rr * h[(k + 2, j)];
                            h[(k + 2, j)] -= t * zz;
                        }
                        h[(k + 1, j)] -= t * yy;
                        h[(k, j)] -= t * xx;
                    }
                    let imax = nn.min(k + 3);
                    for i in lo..=imax {
                        let mut t = xx * h[(i, k)] + yy * h[(i, k + 1)];
                        if !last {
                            t += zz * h[(i, k + 2)];
                            h[(i, k + 2)] -= t * rr;
                        }
                        h[(i, k + 1)] -= t * qq;
                        h[(i, k)] -= t;
                    }
                }
                k += 1;
            }
        }
    }
    Some(ev)
}

/// The first pole on the stability boundary of `domain`, if any.
fn boundary_pole(domain: Domain, poles: &[Complex64]) -> Option<Complex64> {
    poles.iter().copied().find(|p| match domain {
        Domain::Continuous => p.re.abs() <= BOUNDARY_TOL * p.norm().max(1.0),
        Domain::Discrete { .. } => (p.norm() - 1.0).abs() <= BOUNDARY_TOL,
    })
}

/// The norm is infinite because the frequency response is unbounded at `point` (a pole that the
/// eigenvalue test placed just off the boundary, e.g. a perturbed multiple eigenvalue).
fn pole_hit_error(point: String, boundary: &str) -> LtiError {
    LtiError::InfiniteNorm {
        norm: "L∞".into(),
        pole: format!("at {point}, where the frequency response is numerically singular,"),
        boundary: boundary.into(),
    }
}

fn infinite_norm_error(domain: Domain, p: Complex64) -> LtiError {
    LtiError::InfiniteNorm {
        norm: "L∞".into(),
        pole: format!("{:.6e} {:+.6e}j", p.re, p.im),
        boundary: match domain {
            Domain::Continuous => "imaginary axis".into(),
            Domain::Discrete { .. } => "unit circle".into(),
        },
    }
}

/// Continuous system with the same frequency response on the imaginary axis as the discrete one on
/// the unit circle: `z = σ(1 + s)/(1 − s)`, σ = −1 if `flip`. With `Ã = σA`, `C̃ = σC`,
/// `M = I + Ã`: `A_c = M⁻¹(Ã − I)`, `B_c = √2 M⁻¹B`, `C_c = √2 C̃M⁻¹`, `D_c = D − C̃M⁻¹B`.
type Continuous = (Mat, Mat, Mat, Mat, Vec<Complex64>);

fn bilinear_to_continuous(
    a: &Mat,
    b: &Mat,
    c: &Mat,
    d: &Mat,
    poles: &[Complex64],
    flip: bool,
) -> Result<Continuous, LtiError> {
    let n = a.nrows();
    let sg = if flip { -1.0 } else { 1.0 };
    let at = a * sg;
    let ct = c * sg;
    let ident = Mat::identity(n, n);
    let m = &ident + &at;
    let msg = "bilinear map of the discrete system: I ± A is singular (pole at z = ∓1)";
    let lu = lu_checked(&m, msg)?;
    let ac = lu_solve(&lu, &(&at - &ident))?;
    let minv_b = lu_solve(&lu, b)?;
    let lut = lu_checked(&m.transpose(), msg)?;
    let ct_minv = lu_solve(&lut, &ct.transpose())?.transpose();
    // κ₁(M) = ‖M‖₁‖M⁻¹‖₁ with M⁻¹ = (I − A_c)/2.
    let kappa = norm1(&m) * norm1(&(&ident - &ac)) * 0.5;
    if !kappa.is_finite() || kappa > 1e12 {
        return Err(LtiError::Numerical(format!(
            "bilinear map of the discrete system: I ± A is too ill-conditioned (κ ≈ {kappa:.3e})"
        )));
    }
    let r2 = std::f64::consts::SQRT_2;
    let bc = &minv_b * r2;
    let cc = &ct_minv * r2;
    let dc = d - &ct * &minv_b;
    let poles_c = poles
        .iter()
        .map(|z| {
            let zz = z * sg;
            (zz - 1.0) / (zz + 1.0)
        })
        .collect();
    Ok((ac, bc, cc, dc, poles_c))
}

/// The Hamiltonian of level γ in symmetric scaling, with `R = γ²I − DᵀD`, `F = A + B R⁻¹DᵀC`:
/// `H = [[F, γ B R⁻¹ Bᵀ], [−Cᵀ(I + D R⁻¹ Dᵀ)C/γ, −Fᵀ]]` (similar to the form of Boyd,
/// Balakrishnan & Kabamba 1989). `jω` is an eigenvalue iff γ is a singular value of `G(jω)`.
fn hamiltonian(a: &Mat, b: &Mat, c: &Mat, d: &Mat, gamma: f64) -> Result<Mat, LtiError> {
    let n = a.nrows();
    let m = b.ncols();
    let r = Mat::identity(m, m) * (gamma * gamma) - d.transpose() * d;
    let chol = Cholesky::new(r).ok_or_else(|| {
        LtiError::Numerical(format!(
            "Hamiltonian at level γ = {gamma:.6e}: γ²I − DᵀD is not positive definite"
        ))
    })?;
    let dtc = d.transpose() * c;
    let x = chol.solve(&dtc); // R⁻¹DᵀC
    let y = chol.solve(&b.transpose()); // R⁻¹Bᵀ
    let f = a + b * &x;
    let h12 = (b * &y) * gamma;
    let h21 = (c.transpose() * c + dtc.transpose() * &x) * (-1.0 / gamma);
    let mut h = Mat::zeros(2 * n, 2 * n);
    h.view_mut((0, 0), (n, n)).copy_from(&f);
    h.view_mut((0, n), (n, n)).copy_from(&h12);
    h.view_mut((n, 0), (n, n)).copy_from(&h21);
    h.view_mut((n, n), (n, n)).copy_from(&(-f.transpose()));
    Ok(h)
}

/// The continuous-time two-step iteration on a balanced system whose poles are known and off the
/// imaginary axis. Returns `(norm, ω_peak)` (ω_peak = ∞ for a peak at infinity).
fn linf_continuous(
    a: &Mat,
    b: &Mat,
    c: &Mat,
    d: &Mat,
    poles: &[Complex64],
    rtol: f64,
    on_axis: &dyn Fn(f64) -> LtiError,
) -> Result<(f64, f64), LtiError> {
    // G is unchanged by B → βB, C → C/β; choose β to give BBᵀ and CᵀC the same size in H.
    let (nb, nc) = (b.norm(), c.norm());
    let beta = if nb > 0.0 && nc > 0.0 {
        (nc / nb).sqrt()
    } else {
        1.0
    };
    let b = b * beta;
    let c = c / beta;
    let hf = HessForm::from_parts(a, &b, &c, d)?;
    // σ̄(G(jω)); a (numerical) pole hit on the axis means the norm is infinite.
    let sv = |w: f64| match hf.sigma_max_at(Complex64::new(0.0, w)) {
        Err(LtiError::AtPole { .. }) => Err(on_axis(w)),
        r => r,
    };
    let mut gl = sigma_max(&to_complex(d))?;
    let mut wpk = f64::INFINITY;
    let consider = |w: f64, gl: &mut f64, wpk: &mut f64| -> Result<(), LtiError> {
        let g = sv(w)?;
        if g > *gl {
            *gl = g;
            *wpk = w;
        }
        Ok(())
    };
    consider(0.0, &mut gl, &mut wpk)?;
    let mut wmin = f64::INFINITY;
    let mut wmax = 0.0_f64;
    for p in poles.iter().filter(|p| p.im >= 0.0) {
        let r = p.norm();
        if r == 0.0 {
            continue;
        }
        let zeta = p.re.abs() / r;
        let w = r * (1.0 - 2.0 * zeta * zeta).max(0.25).sqrt();
        consider(w, &mut gl, &mut wpk)?;
        wmin = wmin.min(r);
        wmax = wmax.max(r);
    }
    if wmax > 0.0 {
        let lo = wmin.log10() - 1.0;
        let hi = wmax.log10() + 1.0;
        for w in super::freq::logspace(lo, hi, 13) {
            consider(w, &mut gl, &mut wpk)?;
        }
    }
    if gl == 0.0 {
        return Ok((0.0, 0.0));
    }
    for _ in 0..MAX_ITER {
        let gamma = gl * (1.0 + rtol);
        let h = hamiltonian(a, &b, &c, d, gamma)?;
        let tol = IMAG_TOL * h.norm();
        let mut ws: Vec<f64> = eigenvalues(&h)?
            .into_iter()
            .filter(|l| l.re.abs() <= tol)
            .map(|l| l.im.abs())
            .collect();
        if ws.is_empty() {
            return Ok((gl, wpk));
        }
        ws.sort_by(|x, y| x.total_cmp(y));
        ws.dedup_by(|x, y| (*x - *y).abs() <= 1e-14 * x.abs().max(y.abs()));
        let mut best = f64::NEG_INFINITY;
        let mut wbest = 0.0;
        for pair in ws.windows(2) {
            let mid = 0.5 * (pair[0] + pair[1]);
            let g = sv(mid)?;
            if g > best {
                best = g;
                wbest = mid;
            }
        }
        if best > gamma {
            gl = best;
            wpk = wbest;
        } else {
            if best > gl {
                gl = best;
                wpk = wbest;
            }
            return Ok((gl, wpk));
        }
    }
    Err(LtiError::Numerical(format!(
        "L∞ norm: the level-set iteration did not converge in {MAX_ITER} steps (γ ≈ {gl:.6e})"
    )))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msd(zeta: f64, w: f64) -> StateSpace {
        // G(s) = w²/(s² + 2ζws + w²)
        StateSpace::strictly_proper(
            Mat::from_row_slice(2, 2, &[0.0, 1.0, -w * w, -2.0 * zeta * w]),
            Mat::from_row_slice(2, 1, &[0.0, w * w]),
            Mat::from_row_slice(1, 2, &[1.0, 0.0]),
        )
        .unwrap()
    }

    #[test]
    fn second_order_peak_is_textbook() {
        // Resonant peak 1/(2ζ√(1−ζ²)) at ω_r = ω√(1 − 2ζ²) (standard second-order resonance, e.g. Ogata, Modern Control Engineering, 5th ed., Ch. 7).
        for &(z, w) in &[(0.05, 2.0), (0.3, 0.5), (0.01, 10.0)] {
            let r = linfnorm(&msd(z, w), 1e-10).unwrap();
            let peak = 1.0 / (2.0 * z * (1.0 - z * z).sqrt());
            assert!((r.norm - peak).abs() <= 1e-9 * peak, "{r:?} vs {peak}");
            let wr = w * (1.0 - 2.0 * z * z).sqrt();
            assert!((r.peak_frequency - wr).abs() <= 1e-4 * wr, "{r:?} vs {wr}");
        }
        // ζ ≥ 1/√2: no resonance, peak 1 at ω = 0.
        let r = linfnorm(&msd(0.9, 1.0), 1e-10).unwrap();
        assert!((r.norm - 1.0).abs() < 1e-12 && r.peak_frequency == 0.0);
    }

    #[test]
    fn feedthrough_peak_at_infinity() {
        // G(s) = 2 − 1/(s + 1): |G(jω)| rises from 1 to 2 as ω → ∞.
        let sys = StateSpace::ss(
            Mat::from_element(1, 1, -1.0),
            Mat::from_element(1, 1, 1.0),
            Mat::from_element(1, 1, -1.0),
            Mat::from_element(1, 1, 2.0),
        )
        .unwrap();
        let r = linfnorm(&sys, 1e-10).unwrap();
        assert!((r.norm - 2.0).abs() < 1e-12);
        assert!(r.peak_frequency.is_infinite());
    }

    #[test]
    fn boundary_and_unstable() {
        let integ = StateSpace::strictly_proper(
            Mat::zeros(1, 1),
            Mat::from_element(1, 1, 1.0),
            Mat::from_element(1, 1, 1.0),
        )
        .unwrap();
        assert!(matches!(
            linfnorm(&integ, 1e-8),
            Err(LtiError::InfiniteNorm { .. })
        ));
        assert!(hinfnorm(&integ, 1e-8).unwrap().norm.is_infinite());
        // 1/(s − 1): L∞ = 1 (at ω = 0), H∞ = ∞.
        let unst = StateSpace::strictly_proper(
            Mat::from_element(1, 1, 1.0),
            Mat::from_element(1, 1, 1.0),
            Mat::from_element(1, 1, 1.0),
        )
        .unwrap();
        assert!((linfnorm(&unst, 1e-8).unwrap().norm - 1.0).abs() < 1e-12);
        assert!(hinfnorm(&unst, 1e-8).unwrap().norm.is_infinite());
        assert!(matches!(
            linfnorm(&unst, 0.0),
            Err(LtiError::Invalid { .. })
        ));
        assert!(matches!(
            linfnorm(&unst, f64::NAN),
            Err(LtiError::Invalid { .. })
        ));
    }

    #[test]
    fn eigenvalues_match_nalgebra_schur_and_roots_of_unity() {
        let mut state = 12345u64;
        let mut next = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((state >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let close = |ours: &[Complex64], theirs: &[Complex64], tol: f64| {
            assert_eq!(ours.len(), theirs.len());
            for l in ours {
                let dmin = theirs
                    .iter()
                    .map(|t| (t - l).norm())
                    .fold(f64::INFINITY, f64::min);
                assert!(dmin < tol * (1.0 + l.norm()), "{l}: {dmin}");
            }
        };
        for n in [1usize, 2, 3, 5, 8, 13, 30, 60] {
            for _ in 0..4 {
                let a = Mat::from_fn(n, n, |_, _| next());
                let ours = eigenvalues(&a).unwrap();
                let theirs: Vec<Complex64> =
                    nalgebra::linalg::Schur::try_new(a.clone(), f64::EPSILON, 100_000)
                        .unwrap()
                        .complex_eigenvalues()
                        .iter()
                        .copied()
                        .collect();
                close(&ours, &theirs, 1e-9);
                let tr: f64 = (0..n).map(|i| a[(i, i)]).sum();
                let sum: Complex64 = ours.iter().sum();
                assert!((sum.re - tr).abs() < 1e-10 * (1.0 + tr.abs()) && sum.im.abs() < 1e-10);
            }
            // Cyclic permutation (a hard case for unshifted QR): the n-th roots of unity.
            let mut p = Mat::zeros(n, n);
            for i in 1..n {
                p[(i, i - 1)] = 1.0;
            }
            p[(0, n - 1)] = 1.0;
            let roots: Vec<Complex64> = (0..n)
                .map(|k| {
                    Complex64::from_polar(1.0, 2.0 * std::f64::consts::PI * k as f64 / n as f64)
                })
                .collect();
            close(&eigenvalues(&p).unwrap(), &roots, 1e-10);
        }
        // The zero matrix.
        let z = eigenvalues(&Mat::zeros(4, 4)).unwrap();
        assert!(z.iter().all(|l| l.norm() == 0.0));
    }

    #[test]
    fn discrete_first_order() {
        // G(z) = 1/(z − a): peak 1/(1 − a) at θ = 0 for 0 < a < 1, 1/(1 + a) at θ = π for a < 0.
        for &a in &[0.5, -0.7, 0.999, -0.9999] {
            let sys = StateSpace::dss(
                Mat::from_element(1, 1, a),
                Mat::from_element(1, 1, 1.0),
                Mat::from_element(1, 1, 1.0),
                Mat::zeros(1, 1),
                0.1,
            )
            .unwrap();
            let r = linfnorm(&sys, 1e-10).unwrap();
            let want = 1.0 / (1.0 - a.abs());
            assert!((r.norm - want).abs() <= 1e-9 * want, "{a}: {r:?}");
            let wp = if a > 0.0 {
                0.0
            } else {
                std::f64::consts::PI / 0.1
            };
            assert!((r.peak_frequency - wp).abs() < 1e-6, "{a}: {r:?}");
        }
    }
}
