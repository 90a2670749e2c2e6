//! Interconnections of state-space systems: series, parallel, feedback, block-diagonal append,
//! stacking and negation (python-control's conventions).
//!
//! Every function checks that its operands are well formed (shapes, finite entries), live in the
//! same time domain and have compatible input/output dimensions, and returns an [`LtiError`]
//! otherwise. The state of a connection is the concatenation `[x₁; x₂]` of the operands' states.

use super::linalg::full_svd;
use super::ss::{check_system, LtiError, Mat, StateSpace};

/// Check both operands of a binary connection and their common domain.
fn check_pair(what: &str, g1: &StateSpace, g2: &StateSpace) -> Result<(), LtiError> {
    check_system(Some(&format!("{what}: first system")), g1)?;
    check_system(Some(&format!("{what}: second system")), g2)?;
    g1.same_domain(g2)
}

fn incompatible(what: &str, reason: String) -> LtiError {
    LtiError::Invalid {
        what: what.to_string(),
        reason,
    }
}

/// Block-diagonal matrix `diag(x, y)`.
fn blkdiag(x: &Mat, y: &Mat) -> Mat {
    let mut out = Mat::zeros(x.nrows() + y.nrows(), x.ncols() + y.ncols());
    out.view_mut((0, 0), x.shape()).copy_from(x);
    out.view_mut(x.shape(), y.shape()).copy_from(y);
    out
}

/// Vertical stack `[x; y]` (equal column counts).
fn vcat(x: &Mat, y: &Mat) -> Mat {
    let mut out = Mat::zeros(x.nrows() + y.nrows(), x.ncols());
    out.view_mut((0, 0), x.shape()).copy_from(x);
    out.view_mut((x.nrows(), 0), y.shape()).copy_from(y);
    out
}

/// Horizontal stack `[x, y]` (equal row counts).
fn hcat(x: &Mat, y: &Mat) -> Mat {
    let mut out = Mat::zeros(x.nrows(), x.ncols() + y.ncols());
    out.view_mut((0, 0), x.shape()).copy_from(x);
    out.view_mut((0, x.ncols()), y.shape()).copy_from(y);
    out
}

/// Series connection `u → g1 → g2 → y`, i.e. `G = G₂ G₁` (python-control `series(g1, g2)`):
/// `A = [[A₁, 0], [B₂C₁, A₂]]`, `B = [B₁; B₂D₁]`, `C = [D₂C₁, C₂]`, `D = D₂D₁`.
pub fn series(g1: &StateSpace, g2: &StateSpace) -> Result<StateSpace, LtiError> {
    check_pair("series", g1, g2)?;
    if g1.noutputs() != g2.ninputs() {
        return Err(incompatible(
            "series",
            format!(
                "the first system has {} outputs but the second has {} inputs",
                g1.noutputs(),
                g2.ninputs()
            ),
        ));
    }
    let (n1, n2) = (g1.nstates(), g2.nstates());
    let mut a = blkdiag(&g1.a, &g2.a);
    a.view_mut((n1, 0), (n2, n1)).copy_from(&(&g2.b * &g1.c));
    let b = vcat(&g1.b, &(&g2.b * &g1.d));
    let c = hcat(&(&g2.d * &g1.c), &g2.c);
    let d = &g2.d * &g1.d;
    StateSpace::new(a, b, c, d, g1.domain)
}

/// Parallel connection `G = G₁ + G₂` (same input and output dimensions).
pub fn parallel(g1: &StateSpace, g2: &StateSpace) -> Result<StateSpace, LtiError> {
    check_pair("parallel", g1, g2)?;
    if g1.ninputs() != g2.ninputs() || g1.noutputs() != g2.noutputs() {
        return Err(incompatible(
            "parallel",
            format!(
                "the systems must have the same shape (outputs x inputs), got {}x{} and {}x{}",
                g1.noutputs(),
                g1.ninputs(),
                g2.noutputs(),
                g2.ninputs()
            ),
        ));
    }
    let a = blkdiag(&g1.a, &g2.a);
    let b = vcat(&g1.b, &g2.b);
    let c = hcat(&g1.c, &g2.c);
    let d = &g1.d + &g2.d;
    StateSpace::new(a, b, c, d, g1.domain)
}

/// Feedback loop `y = G (r + sign·K y)` (python-control `feedback(g, k, sign)`; `sign = −1` is
/// negative feedback). With `E = (I − sign·D_g D_k)⁻¹` the closed loop from `r` to `y` is
/// `y = E (C_g x_g + sign·D_g C_k x_k + D_g r)`. An ill-posed algebraic loop (`I − sign·D_g D_k`
/// singular or numerically so) is an error.
pub fn feedback(g: &StateSpace, k: &StateSpace, sign: f64) -> Result<StateSpace, LtiError> {
    check_pair("feedback", g, k)?;
    if !sign.is_finite() {
        return Err(incompatible(
            "feedback",
            format!("sign must be finite, got {sign}"),
        ));
    }
    if k.ninputs() != g.noutputs() || k.noutputs() != g.ninputs() {
        return Err(incompatible(
            "feedback",
            format!(
                "the feedback system must be {}x{} (inputs = plant outputs, outputs = plant \
                 inputs), got {}x{}",
                g.ninputs(),
                g.noutputs(),
                k.noutputs(),
                k.ninputs()
            ),
        ));
    }
    let p = g.noutputs();
    let (ng, nk) = (g.nstates(), k.nstates());
    let f = Mat::identity(p, p) - (&g.d * &k.d) * sign;
    let e = well_posed_inverse(&f)?;
    // Output: y = Cy x + Dy r.
    let cy = hcat(&(&e * &g.c), &((&e * &g.d * &k.c) * sign));
    let dy = &e * &g.d;
    // Plant input: e_u = r + sign (C_k x_k + D_k y) = Ce x + De r.
    let mut ce = (&k.d * &cy) * sign;
    {
        let mut right = ce.view_mut((0, ng), (g.ninputs(), nk));
        right += &k.c * sign;
    }
    let de = Mat::identity(g.ninputs(), g.ninputs()) + (&k.d * &dy) * sign;
    let mut a = blkdiag(&g.a, &k.a);
    {
        let mut top = a.view_mut((0, 0), (ng, ng + nk));
        top += &g.b * &ce;
    }
    {
        let mut bottom = a.view_mut((ng, 0), (nk, ng + nk));
        bottom += &k.b * &cy;
    }
    let b = vcat(&(&g.b * &de), &(&k.b * &dy));
    StateSpace::new(a, b, cy, dy, g.domain)
}

/// Inverse of the loop matrix `I − sign·D_g D_k`, refused when it is singular to working
/// precision (condition number above `1/(p·ε)`).
fn well_posed_inverse(f: &Mat) -> Result<Mat, LtiError> {
    let p = f.nrows();
    if p == 0 {
        return Ok(f.clone());
    }
    let svd = full_svd(f)?;
    let smax = svd.s.first().copied().unwrap_or(0.0);
    let smin = svd.s.last().copied().unwrap_or(0.0);
    if smin.is_nan() || smin <= smax * (p as f64) * f64::EPSILON {
        return Err(LtiError::Invalid {
            what: "feedback".into(),
            reason: format!(
                "the algebraic loop is ill-posed: I - sign*Dg*Dk is singular \
                 (smallest singular value {smin:.3e}, largest {smax:.3e})"
            ),
        });
    }
    f.clone()
        .lu()
        .try_inverse()
        .ok_or_else(|| LtiError::Numerical("feedback: I - sign*Dg*Dk could not be inverted".into()))
}

/// Block-diagonal append: inputs `[u₁; u₂]`, outputs `[y₁; y₂]`, `G = diag(G₁, G₂)`.
pub fn append(g1: &StateSpace, g2: &StateSpace) -> Result<StateSpace, LtiError> {
    check_pair("append", g1, g2)?;
    StateSpace::new(
        blkdiag(&g1.a, &g2.a),
        blkdiag(&g1.b, &g2.b),
        blkdiag(&g1.c, &g2.c),
        blkdiag(&g1.d, &g2.d),
        g1.domain,
    )
}

/// Same input, outputs stacked: `G = [G₁; G₂]`.
pub fn vstack(g1: &StateSpace, g2: &StateSpace) -> Result<StateSpace, LtiError> {
    check_pair("vstack", g1, g2)?;
    if g1.ninputs() != g2.ninputs() {
        return Err(incompatible(
            "vstack",
            format!(
                "the systems must have the same number of inputs, got {} and {}",
                g1.ninputs(),
                g2.ninputs()
            ),
        ));
    }
    StateSpace::new(
        blkdiag(&g1.a, &g2.a),
        vcat(&g1.b, &g2.b),
        blkdiag(&g1.c, &g2.c),
        vcat(&g1.d, &g2.d),
        g1.domain,
    )
}

/// Inputs stacked, outputs summed: `G = [G₁, G₂]`.
pub fn hstack(g1: &StateSpace, g2: &StateSpace) -> Result<StateSpace, LtiError> {
    check_pair("hstack", g1, g2)?;
    if g1.noutputs() != g2.noutputs() {
        return Err(incompatible(
            "hstack",
            format!(
                "the systems must have the same number of outputs, got {} and {}",
                g1.noutputs(),
                g2.noutputs()
            ),
        ));
    }
    StateSpace::new(
        blkdiag(&g1.a, &g2.a),
        blkdiag(&g1.b, &g2.b),
        hcat(&g1.c, &g2.c),
        hcat(&g1.d, &g2.d),
        g1.domain,
    )
}

/// Negation `−G` (`C → −C`, `D → −D`).
pub fn negate(g: &StateSpace) -> Result<StateSpace, LtiError> {
    check_system(Some("negate"), g)?;
    StateSpace::new(g.a.clone(), g.b.clone(), -&g.c, -&g.d, g.domain)
}

impl StateSpace {
    /// `u → self → other → y` (see [`series`]).
    pub fn series(&self, other: &StateSpace) -> Result<StateSpace, LtiError> {
        series(self, other)
    }

    /// `self + other` (see [`parallel`]).
    pub fn parallel(&self, other: &StateSpace) -> Result<StateSpace, LtiError> {
        parallel(self, other)
    }

    /// Closed loop `y = self (r + sign·k y)` (see [`feedback`]).
    pub fn feedback(&self, k: &StateSpace, sign: f64) -> Result<StateSpace, LtiError> {
        feedback(self, k, sign)
    }

    /// `diag(self, other)` (see [`append`]).
    pub fn append(&self, other: &StateSpace) -> Result<StateSpace, LtiError> {
        append(self, other)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lti::Domain;

    fn first_order(pole: f64, gain: f64) -> StateSpace {
        StateSpace::ss(
            Mat::from_element(1, 1, -pole),
            Mat::from_element(1, 1, 1.0),
            Mat::from_element(1, 1, gain),
            Mat::zeros(1, 1),
        )
        .unwrap()
    }

    #[test]
    fn static_feedback_of_gains() {
        // y = 2 (r - 3 y)  =>  y = 2/7 r
        let g = StateSpace::gain(Mat::from_element(1, 1, 2.0), Domain::Continuous).unwrap();
        let k = StateSpace::gain(Mat::from_element(1, 1, 3.0), Domain::Continuous).unwrap();
        let cl = feedback(&g, &k, -1.0).unwrap();
        assert!((cl.d[(0, 0)] - 2.0 / 7.0).abs() < 1e-15);
        // y = 0.5 (r + 2 y) is ill-posed: 1 - 0.5*2 = 0
        let g = StateSpace::gain(Mat::from_element(1, 1, 0.5), Domain::Continuous).unwrap();
        let k = StateSpace::gain(Mat::from_element(1, 1, 2.0), Domain::Continuous).unwrap();
        assert!(matches!(
            feedback(&g, &k, 1.0),
            Err(LtiError::Invalid { .. })
        ));
    }

    #[test]
    fn mismatches_are_errors() {
        let g = first_order(1.0, 1.0);
        let gd = StateSpace::dss(g.a.clone(), g.b.clone(), g.c.clone(), g.d.clone(), 0.1).unwrap();
        assert!(matches!(series(&g, &gd), Err(LtiError::DomainMismatch(..))));
        let two = append(&g, &g).unwrap();
        assert!(matches!(series(&two, &g), Err(LtiError::Invalid { .. })));
        assert!(matches!(parallel(&two, &g), Err(LtiError::Invalid { .. })));
        assert!(matches!(
            feedback(&two, &g, -1.0),
            Err(LtiError::Invalid { .. })
        ));
        let mut bad = g.clone();
        bad.a[(0, 0)] = f64::NAN;
        assert!(matches!(series(&bad, &g), Err(LtiError::NonFinite { .. })));
        let mut bad = g.clone();
        bad.b = Mat::zeros(2, 1);
        assert!(matches!(parallel(&g, &bad), Err(LtiError::Shape { .. })));
    }
}
