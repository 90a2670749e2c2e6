//! The `ltr` study: the loop singular values and the recovery error over ρ (docs/method.md §6,
//! paper Sec. 3.3).

use serde::{Deserialize, Serialize};

use crate::tuning::{self, Formulation, LoopSweep, Plant, RecoveryMetrics, TuningSpec};

use super::{invalid, report, Progress, StudyError};

/// Parameters of the `ltr` study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LtrParams {
    /// The input weights ρ (≥ 0).
    pub rhos: Vec<f64>,
    /// The MPC form (`None` = the spec's).
    pub formulation: Option<Formulation>,
}

/// One ρ of the `ltr` study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LtrPoint {
    /// ρ.
    pub rho: f64,
    /// `e_LTR = max_ω σ̄(T_AFL − T_DFL)`.
    pub ltr_error: f64,
    /// `max_ω σ̄(L_AFL − L_DFL)/σ̄(L_DFL)`.
    pub loop_error: f64,
    /// `ltr_error` with the other estimate (filtered ↔ predicted), when computable.
    pub ltr_error_other_estimate: Option<f64>,
    /// The sweep: ω and the singular values of L_DFL, L_AFL, T_DFL, T_AFL, S_AFL.
    pub sweep: LoopSweep,
    /// Structural bound, controlled-output block error and the loop at the plant input, each with
    /// its ω (docs/method.md §6).
    #[serde(default)]
    pub recovery: Option<RecoveryMetrics>,
    /// Tuning warnings.
    pub warnings: Vec<String>,
}

/// The `ltr` report.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LtrReport {
    /// The MPC form used.
    pub formulation: Formulation,
    /// Per ρ, in request order.
    pub points: Vec<LtrPoint>,
}

/// The `ltr` study: for each ρ, tune and collect the loop singular values of the desired and actual
/// loops (`diagnostics.sweep`) and the recovery error.
pub fn ltr(
    plant: &Plant,
    spec: &TuningSpec,
    params: &LtrParams,
    progress: Progress<'_>,
) -> Result<LtrReport, StudyError> {
    if params.rhos.is_empty() {
        return Err(invalid("rhos", "name at least one ρ"));
    }
    for (i, &r) in params.rhos.iter().enumerate() {
        if !(r.is_finite() && r >= 0.0) {
            return Err(invalid(
                format!("rhos[{i}]"),
                format!("ρ must be finite and >= 0, got {r}"),
            ));
        }
    }
    let formulation = params.formulation.unwrap_or(spec.formulation);
    let mut points = Vec::with_capacity(params.rhos.len());
    for (i, &rho) in params.rhos.iter().enumerate() {
        report(
            progress,
            i as f64 / params.rhos.len() as f64,
            &format!("ltr: ρ = {rho:e}"),
        )?;
        let mut s = spec.clone();
        s.rho = rho;
        s.formulation = formulation;
        let ctrl = tuning::tune(plant, &s).map_err(|source| StudyError::Tuning {
            design: format!("ρ = {rho:e}"),
            source,
        })?;
        let sweep = ctrl
            .diagnostics
            .sweep
            .clone()
            .ok_or_else(|| StudyError::Numerical("the tuning returned no loop sweep".into()))?;
        points.push(LtrPoint {
            rho,
            ltr_error: sweep.ltr_error,
            loop_error: sweep.loop_error,
            ltr_error_other_estimate: ctrl.diagnostics.ltr_error_other_estimate,
            sweep,
            recovery: ctrl.diagnostics.recovery.clone(),
            warnings: ctrl.diagnostics.warnings.clone(),
        });
    }
    report(progress, 1.0, "ltr: done")?;
    Ok(LtrReport {
        formulation,
        points,
    })
}
