//! Linear time-invariant systems: state space, connections, minimal realisation,
//! discretisation, frequency response and the H∞ norm.

mod analysis;
mod c2d;
mod connect;
mod d2c;
mod freq;
mod hinf;
mod linalg;
mod logm;
mod minreal;
mod ss;
mod tf;
mod zeros;

pub use analysis::{
    eigenvalues, is_detectable, is_stabilizable, is_stable, poles, try_eigenvalues,
    undetectable_modes, unstabilizable_modes,
};
pub(crate) use analysis::{pbh_modes, real_schur};
pub use c2d::{c2d, expm, integral_expm, zoh, C2dMethod};
pub use connect::{append, feedback, hstack, negate, parallel, series, vstack};
pub use d2c::{d2c_zoh, D2C_RESIDUAL_TOL};
pub(crate) use freq::singular_values as complex_singular_values;
pub use freq::{evalfr, freqresp, logspace, sigma, CMat};
pub use hinf::{hinfnorm, linfnorm, NormResult, BOUNDARY_TOL};
pub(crate) use linalg::svd;
pub(crate) use linalg::{balance_scaling, inverse_with_cond, norm1};
pub use logm::{logm, principal_log_obstacle, LOG_EIG_TOL};
pub use minreal::{
    controllable_staircase, kalman_decomposition, minreal, KalmanDecomposition, Staircase,
};
pub use ss::{Domain, LtiError, Mat, StateSpace};
pub use tf::{Poly, Rational, TransferMatrix};
pub use zeros::zeros;
