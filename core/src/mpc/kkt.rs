//! The KKT residuals of an answer `(U, λ)` of the constrained QP: stationarity, primal
//! feasibility and complementarity, each relative (diagnostics and the accuracy checks of the
//! QP laws).

use super::ConstrainedQp;
use super::LawError;
use serde::{Deserialize, Serialize};

/// Relative KKT residuals of an answer `(U, λ)` of the QP (λ = signed multipliers of the input
/// rows: `λ_i > 0` on the upper bound, `< 0` on the lower).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct KktResiduals {
    /// `‖H U + q + Tᵀ λ‖∞ / max(1, ‖H U‖∞, ‖q‖∞, ‖Tᵀ λ‖∞)`.
    pub stationarity: f64,
    /// Largest bound violation of `u = T U + S u_prev`, over `max(1, max |bound|)`.
    pub primal: f64,
    /// `max_i |λ_i| · slack_i` on the side `λ_i` acts on, over `max(1, ‖λ‖∞) · max(1, ub − lb)`.
    pub complementarity: f64,
}

impl KktResiduals {
    /// The largest of the three.
    pub fn max(&self) -> f64 {
        self.stationarity.max(self.primal).max(self.complementarity)
    }
}

/// `max_i |v_i|` (0 for an empty `v`).
fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |a, x| a.max(x.abs()))
}

impl ConstrainedQp {
    /// Relative KKT residuals of `(decision, λ)` for the linear term `q` and `u_prev`
    /// (diagnostics; allocates).
    pub fn kkt_residuals(
        &self,
        decision: &[f64],
        q: &[f64],
        u_prev: &[f64],
        lambda: &[f64],
    ) -> Result<KktResiduals, LawError> {
        let n = self.ndecision();
        for (what, v) in [("decision", decision), ("q", q), ("multipliers", lambda)] {
            if v.len() != n {
                return Err(LawError::Length {
                    what,
                    expected: n,
                    got: v.len(),
                });
            }
        }
        let h = self.hessian();
        let hu = h * nalgebra::DVector::from_column_slice(decision);
        let mut tl = vec![0.0; n];
        self.transpose_constraints_into(lambda, &mut tl);
        let mut grad = vec![0.0; n];
        for i in 0..n {
            grad[i] = hu[i] + q[i] + tl[i];
        }
        let scale = 1f64.max(hu.amax()).max(inf_norm(q)).max(inf_norm(&tl));
        let stationarity = inf_norm(&grad) / scale;
        let mut w = vec![0.0; n];
        self.inputs_into(decision, u_prev, &mut w)?;
        let (lower_rep, upper_rep) = self.horizon_bounds();
        let bscale = lower_rep
            .iter()
            .chain(upper_rep)
            .fold(1f64, |a, b| a.max(b.abs()));
        let range = lower_rep
            .iter()
            .zip(upper_rep)
            .fold(1f64, |a, (l, h)| a.max(h - l));
        let lscale = 1f64.max(inf_norm(lambda));
        let mut primal = 0f64;
        let mut comp = 0f64;
        for i in 0..n {
            let (l, h) = (lower_rep[i], upper_rep[i]);
            primal = primal.max(w[i] - h).max(l - w[i]);
            let slack = if lambda[i] >= 0.0 { h - w[i] } else { w[i] - l };
            comp = comp.max((lambda[i].abs() * slack).abs());
        }
        Ok(KktResiduals {
            stationarity,
            primal: primal.max(0.0) / bscale,
            complementarity: comp / (lscale * range),
        })
    }
}
