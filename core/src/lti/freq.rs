//! Frequency response: `G(s) = C (sI − A)⁻¹ B + D` at points, on frequency grids (continuous
//! `s = jω`, discrete `z = e^{jωTs}`) by one Hessenberg reduction, and singular values.

use nalgebra::linalg::{Hessenberg, SVD};
use nalgebra::DMatrix;
use num_complex::Complex64;

use super::linalg::balance_system;
use super::ss::{check_system, Domain, LtiError, Mat, StateSpace};

/// Dense complex matrix (frequency-response values).
pub type CMat = DMatrix<Complex64>;

/// `G(s) = C (sI − A)⁻¹ B + D` at one complex point `s` (the Laplace variable of a continuous
/// system, `z` of a discrete one). Error if `sI − A` is (numerically) singular, i.e. `s` is a pole.
pub fn evalfr(sys: &StateSpace, s: Complex64) -> Result<CMat, LtiError> {
    check_system(None, sys)?;
    if !(s.re.is_finite() && s.im.is_finite()) {
        return Err(LtiError::NonFinite {
            what: "evaluation point s".into(),
        });
    }
    let hf = HessForm::new(sys)?;
    hf.eval(s, || format!("s = {} {:+}j", s.re, s.im))
}

/// Frequency response at the angular frequencies `omega` (rad/s): `G(jω)` in continuous time,
/// `G(e^{jωTs})` in discrete time. `A` is balanced and reduced to upper Hessenberg form once
/// (`A = Q H Qᵀ`, `B̃ = QᵀB`, `C̃ = CQ`); each frequency then costs one complex Hessenberg solve
/// `(σI − H) X = B̃` in O(n²·m) (Laub 1981). Error if a frequency hits a pole or is not finite.
pub fn freqresp(sys: &StateSpace, omega: &[f64]) -> Result<Vec<CMat>, LtiError> {
    check_system(None, sys)?;
    if let Some(w) = omega.iter().find(|w| !w.is_finite()) {
        return Err(LtiError::NonFinite {
            what: format!("frequency {w}"),
        });
    }
    let hf = HessForm::new(sys)?;
    omega
        .iter()
        .map(|&w| {
            let s = point_of(sys.domain, w);
            hf.eval(s, || match sys.domain {
                Domain::Continuous => format!("ω = {w} rad/s (s = {}j)", w),
                Domain::Discrete { ts } => format!(
                    "ω = {w} rad/s (z = e^(jωTs) = {} {:+}j, Ts = {ts})",
                    s.re, s.im
                ),
            })
        })
        .collect()
}

/// Singular values (descending) of the frequency response at each frequency of `omega`.
pub fn sigma(sys: &StateSpace, omega: &[f64]) -> Result<Vec<Vec<f64>>, LtiError> {
    freqresp(sys, omega)?
        .into_iter()
        .map(|g| singular_values(&g))
        .collect()
}

/// `n` points `10^e` with `e` evenly spaced from `lo_exp` to `hi_exp` inclusive (numpy.logspace).
pub fn logspace(lo_exp: f64, hi_exp: f64, n: usize) -> Vec<f64> {
    match n {
        0 => Vec::new(),
        1 => vec![10f64.powf(lo_exp)],
        _ => {
            let step = (hi_exp - lo_exp) / (n - 1) as f64;
            (0..n)
                .map(|i| {
                    if i == n - 1 {
                        10f64.powf(hi_exp)
                    } else {
                        10f64.powf(lo_exp + step * i as f64)
                    }
                })
                .collect()
        }
    }
}

/// The evaluation point of frequency `w`: `jω` or `e^{jωTs}`.
pub(crate) fn point_of(domain: Domain, w: f64) -> Complex64 {
    match domain {
        Domain::Continuous => Complex64::new(0.0, w),
        Domain::Discrete { ts } => Complex64::from_polar(1.0, w * ts),
    }
}

/// Singular values of a complex matrix, descending; an error if the SVD does not converge.
pub(crate) fn singular_values(g: &CMat) -> Result<Vec<f64>, LtiError> {
    if g.nrows() == 0 || g.ncols() == 0 {
        return Ok(Vec::new());
    }
    if !g.iter().all(|v| v.re.is_finite() && v.im.is_finite()) {
        return Err(LtiError::Numerical(
            "frequency response is not finite".into(),
        ));
    }
    let svd = SVD::try_new(g.clone(), false, false, f64::EPSILON, 1000)
        .ok_or_else(|| LtiError::Numerical("SVD did not converge".into()))?;
    let mut sv: Vec<f64> = svd.singular_values.iter().copied().collect();
    sv.sort_by(|a, b| b.total_cmp(a));
    Ok(sv)
}

/// Largest singular value σ̄ of a complex matrix (0 for an empty one).
pub(crate) fn sigma_max(g: &CMat) -> Result<f64, LtiError> {
    Ok(singular_values(g)?.first().copied().unwrap_or(0.0))
}

/// A system prepared for many evaluations: balanced, `H = QᵀAQ` upper Hessenberg, `B̃ = QᵀB`,
/// `C̃ = CQ`.
pub(crate) struct HessForm {
    h: Mat,
    bt: Mat,
    ct: Mat,
    d: Mat,
    h_norm: f64,
}

impl HessForm {
    /// Balance and reduce `A` to Hessenberg form once.
    pub(crate) fn new(sys: &StateSpace) -> Result<Self, LtiError> {
        Self::from_parts(&sys.a, &sys.b, &sys.c, &sys.d)
    }

    /// As [`HessForm::new`] from the four matrices.
    pub(crate) fn from_parts(a: &Mat, b: &Mat, c: &Mat, d: &Mat) -> Result<Self, LtiError> {
        let (ab, bb, cb) = balance_system(a, b, c);
        let n = ab.nrows();
        let (h, bt, ct) = if n == 0 {
            (ab, bb, cb)
        } else {
            let hess = Hessenberg::new(ab);
            let (q, mut h) = hess.unpack();
            // Exact zeros below the subdiagonal.
            for j in 0..n {
                for i in (j + 2)..n {
                    h[(i, j)] = 0.0;
                }
            }
            let bt = q.transpose() * bb;
            let ct = cb * q;
            (h, bt, ct)
        };
        let h_norm = h.iter().fold(0.0_f64, |s, v| s.max(v.abs()));
        Ok(Self {
            h,
            bt,
            ct,
            d: d.clone(),
            h_norm,
        })
    }

    /// `G(s)` by Gaussian elimination with partial (adjacent-row) pivoting on the Hessenberg
    /// matrix `sI − H`, O(n²) + back substitution O(n²m). `what` names the point in an error.
    pub(crate) fn eval(&self, s: Complex64, what: impl Fn() -> String) -> Result<CMat, LtiError> {
        let n = self.h.nrows();
        let m = self.bt.ncols();
        let p = self.ct.nrows();
        let mut g = CMat::from_fn(p, m, |i, j| Complex64::new(self.d[(i, j)], 0.0));
        if n == 0 {
            return Ok(g);
        }
        // Work copies: M = sI − H (row-major access fine for small n), X = B̃.
        let mut mat = CMat::from_fn(n, n, |i, j| {
            let v = Complex64::new(-self.h[(i, j)], 0.0);
            if i == j {
                v + s
            } else {
                v
            }
        });
        let mut x = CMat::from_fn(n, m, |i, j| Complex64::new(self.bt[(i, j)], 0.0));
        let tiny = f64::EPSILON * (n as f64) * (self.h_norm + s.norm()).max(f64::MIN_POSITIVE);
        for k in 0..n {
            if k + 1 < n && mat[(k + 1, k)].norm() > mat[(k, k)].norm() {
                mat.swap_rows(k, k + 1);
                x.swap_rows(k, k + 1);
            }
            let piv = mat[(k, k)];
            let pn = piv.norm();
            if pn.is_nan() || pn <= tiny {
                return Err(LtiError::AtPole { point: what() });
            }
            if k + 1 < n {
                let l = mat[(k + 1, k)] / piv;
                if l != Complex64::new(0.0, 0.0) {
                    mat[(k + 1, k)] = Complex64::new(0.0, 0.0);
                    for j in (k + 1)..n {
                        let v = mat[(k, j)];
                        mat[(k + 1, j)] -= l * v;
                    }
                    for j in 0..m {
                        let v = x[(k, j)];
                        x[(k + 1, j)] -= l * v;
                    }
                }
            }
        }
        // Back substitution U X = Y.
        for j in 0..m {
            for i in (0..n).rev() {
                let mut acc = x[(i, j)];
                for k in (i + 1)..n {
                    acc -= mat[(i, k)] * x[(k, j)];
                }
                x[(i, j)] = acc / mat[(i, i)];
            }
        }
        for i in 0..p {
            for j in 0..m {
                let mut acc = Complex64::new(0.0, 0.0);
                for k in 0..n {
                    acc += x[(k, j)] * self.ct[(i, k)];
                }
                g[(i, j)] += acc;
            }
        }
        if !g.iter().all(|v| v.re.is_finite() && v.im.is_finite()) {
            return Err(LtiError::AtPole { point: what() });
        }
        Ok(g)
    }

    /// σ̄(G(s)).
    pub(crate) fn sigma_max_at(&self, s: Complex64) -> Result<f64, LtiError> {
        sigma_max(&self.eval(s, || format!("s = {} {:+}j", s.re, s.im))?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn logspace_matches_numpy_convention() {
        let w = logspace(-1.0, 2.0, 4);
        assert_eq!(w, vec![0.1, 1.0, 10.0, 100.0]);
        assert!(logspace(0.0, 1.0, 0).is_empty());
        assert_eq!(logspace(2.0, 3.0, 1), vec![100.0]);
    }

    #[test]
    fn first_order_lag() {
        // G(s) = 2/(s + 3)
        let sys = StateSpace::strictly_proper(
            Mat::from_element(1, 1, -3.0),
            Mat::from_element(1, 1, 2.0),
            Mat::from_element(1, 1, 1.0),
        )
        .unwrap();
        let g = freqresp(&sys, &[0.0, 3.0]).unwrap();
        assert!((g[0][(0, 0)] - Complex64::new(2.0 / 3.0, 0.0)).norm() < 1e-15);
        let want = Complex64::new(2.0, 0.0) / Complex64::new(3.0, 3.0);
        assert!((g[1][(0, 0)] - want).norm() < 1e-15);
        assert!(matches!(
            evalfr(&sys, Complex64::new(-3.0, 0.0)),
            Err(LtiError::AtPole { .. })
        ));
        assert!(matches!(
            freqresp(&sys, &[f64::NAN]),
            Err(LtiError::NonFinite { .. })
        ));
    }

    #[test]
    fn integrator_at_dc_is_a_pole() {
        let sys = StateSpace::strictly_proper(
            Mat::zeros(1, 1),
            Mat::from_element(1, 1, 1.0),
            Mat::from_element(1, 1, 1.0),
        )
        .unwrap();
        assert!(matches!(
            freqresp(&sys, &[1.0, 0.0]),
            Err(LtiError::AtPole { .. })
        ));
        let sv = sigma(&sys, &[2.0]).unwrap();
        assert!((sv[0][0] - 0.5).abs() < 1e-15);
    }
}
