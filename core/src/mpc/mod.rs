//! Model predictive control: condensed prediction matrices and unconstrained first-move gains.
//!
//! The prediction model is the discrete augmented model of the method (eq. 6/8): state
//! `x = [x_n; x_d]`, `A = [[A_nk, X_k], [0, A_dk]]`, `B = [B_nk; 0]`, so the disturbance states
//! evolve autonomously and act on the nominal states through `X_k`.
//!
//! Two problem forms, both condensed to `½ Uᵀ H U + qᵀ U (+ const)` with `H` built once:
//! - [`RegulatorQp`] (eq. 5/6): decision `U = [u(0); …; u(N−1)]`, `q = F_x x`;
//! - [`TrackingQp`] (eq. 14–16): decision `ΔU = [Δu(0); …; Δu(N−1)]`,
//!   `q = F_x x + F_u u_prev + F_r r`, with `u(i) = u_prev + Σ_{j≤i} Δu(j)`.
//!
//! `H` and `F` are assembled by block recursions on the Markov parameters (`O(N² m² p + N n_n² n)`
//! flops), never from dense Kronecker products. `H` is factored once ([`HessianFactor`]): Cholesky
//! when it is numerically positive definite, otherwise a rank-revealing symmetric eigen-decomposition
//! giving the minimum-norm minimiser (flagged by [`SolveMethod::MinimumNorm`]). The first-move
//! gains [`FirstMoveGains`] are the first `m` rows of `−H⁻¹F`, obtained by solving with the factor,
//! and are applied per step without allocation.
//!
//! On top of the condensed problem: the constrained QP of a step ([`ConstrainedQp`], `qp.rs`)
//! with its input bounds (`bounds.rs`), the solver-neutral sparse storage (`csc.rs`), the KKT
//! check (`kkt.rs`) and the active-set polish (`polish.rs`); the per-step laws (`law/`: the
//! unconstrained law and the Clarabel and OSQP laws).

mod active_set;
mod bounds;
mod check;
mod combination;
mod condense;
mod csc;
mod error;
mod factor;
mod gains;
mod input_map;
mod kernels;
mod kkt;
mod law;
mod limits;
mod model;
mod polish;
mod qp;
mod qr;
mod regulator;
mod rows;
mod schedule;
pub(crate) mod split;
mod split_qp;
mod target;
mod tracking;

pub use active_set::RowPolisher;
pub use bounds::{InputBounds, ACTIVE_TOL};
pub(crate) use combination::output_combination;
pub use csc::Csc;
pub use error::{LawError, MpcError};
pub use factor::{HessianFactor, SolveMethod};
pub use gains::{FirstMoveGains, MoveKind};
pub use input_map::{InputMap, InputMapKind};
pub use kkt::KktResiduals;
pub use law::{
    ClarabelLaw, ClarabelSettings, DaqpLaw, DaqpSettings, LastSolve, Law, LawOutput, StepInfo,
    StepStatus, UnconstrainedLaw,
};
#[cfg(feature = "osqp")]
pub use law::{OsqpLaw, OsqpSettings};
pub use limits::{Limits, LimitsOverride, OutputBounds, RateBounds, Side};
pub use model::PredictionModel;
pub use polish::BoxPolisher;
pub use qp::{Condensed, ConstrainedQp, QpForm, QpVariables};
pub use regulator::{RegulatorQp, RegulatorWeights};
pub use rows::GeneralForm;
pub use schedule::GainSchedule;
pub use split::InputBlock;
pub use target::SteadyTarget;
pub use tracking::{expand_reference, expand_reference_into, TrackingQp, TrackingWeights};
