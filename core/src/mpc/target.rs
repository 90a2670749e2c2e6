//! Where the disturbance estimate leads the controlled outputs (docs/method.md §4): the regulator's
//! steady-state target `(x_s, u_s)` of a disturbance estimate.

use serde::{Deserialize, Serialize};

use super::combination::lstsq;
use super::{MpcError, PredictionModel};
use crate::lti::Mat;

/// The steady-state target of a disturbance estimate (docs/method.md §4.1): `x_s = T_x x_d`,
/// `u_s = T_u x_d`, the minimum-norm solution of `x_s = A_nk x_s + B_nk u_s + X_k x_d`,
/// `C_control x_s + C_dz x_d = 0`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SteadyTarget {
    /// `T_x` (n_n×n_d).
    pub t_x: Mat,
    /// `T_u` (m×n_d).
    pub t_u: Mat,
    /// Relative residual of the target equations (0 when every disturbance can be cancelled on z;
    /// above zero with more controlled outputs than inputs, or a plant zero at z = 1).
    pub residual: f64,
}

impl SteadyTarget {
    /// Solve `[[I − A_nk, −B_nk], [C_control, 0]] [T_x; T_u] = [X_k; −C_dz]` in the least-squares,
    /// minimum-norm sense (docs/method.md §4.1).
    pub fn of(model: &PredictionModel) -> Result<Self, MpcError> {
        let (nn, nd, m, p) = (
            model.n_nominal(),
            model.n_disturbance(),
            model.ninputs(),
            model.n_controlled(),
        );
        let mut lhs = Mat::zeros(nn + p, nn + m);
        lhs.view_mut((0, 0), (nn, nn))
            .copy_from(&(Mat::identity(nn, nn) - model.a_nk()));
        lhs.view_mut((0, nn), (nn, m)).copy_from(&(-model.b_nk()));
        lhs.view_mut((nn, 0), (p, nn)).copy_from(model.c_control());
        let mut rhs = Mat::zeros(nn + p, nd);
        rhs.view_mut((0, 0), (nn, nd)).copy_from(model.x_k());
        if let Some(cd) = model.c_dz() {
            rhs.view_mut((nn, 0), (p, nd)).copy_from(&(-cd));
        }
        let (t, residual) = lstsq(&lhs, &rhs, "steady-state target")?;
        Ok(Self {
            t_x: t.rows(0, nn).into_owned(),
            t_u: t.rows(nn, m).into_owned(),
            residual: if rhs.amax() == 0.0 { 0.0 } else { residual },
        })
    }

    /// The target of the model whose input matrix is `B_nk·diag(d)`: the same `x_s`, `u_s → D⁻¹ u_s`
    /// (an exact steady state of the scaled model; `d_i > 0`).
    pub fn scaled(&self, d: &[f64]) -> Self {
        let mut t_u = self.t_u.clone();
        for (i, mut row) in t_u.row_iter_mut().enumerate() {
            row /= d[i];
        }
        Self {
            t_u,
            ..self.clone()
        }
    }
}
