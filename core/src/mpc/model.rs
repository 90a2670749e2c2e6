//! The discrete augmented prediction model of eq. 6/8.

use super::check::{check_finite, check_shape};
use super::MpcError;
use crate::lti::Mat;
use serde::{Deserialize, Serialize};

/// Tolerance (relative to the largest entry of `A`/`B`) below which the off-structure blocks
/// of an augmented model given as a whole are accepted as zero.
const STRUCTURE_TOL: f64 = 1e-12;

/// The augmented prediction model of eq. 6/8: `x = [x_n; x_d]`,
/// `x(k+1) = [[A_nk, X_k], [0, A_dk]] x(k) + [B_nk; 0] u(k)`, measured `C_meas x_n`, controlled
/// `z = C_control x_n + C_dz x_d` (`C_dz`, the direct output disturbance on z, is zero unless set,
/// docs/method.md §4), optionally with the regulator's steady-state target (§4.1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PredictionModel {
    a_nk: Mat,
    b_nk: Mat,
    x_k: Mat,
    a_dk: Mat,
    c_meas: Mat,
    c_control: Mat,
    /// `C_dz` (p×n_d); `None` = zero.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    c_dz: Option<Mat>,
    /// Whether the regulator form steers to the steady-state target of the disturbance estimate.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    steady_state_target: bool,
}

impl PredictionModel {
    /// Build the augmented model of eq. 6/8 from its blocks `A_nk` (n_n×n_n), `B_nk` (n_n×m),
    /// `X_k` (n_n×n_d), `A_dk` (n_d×n_d), `C_meas` (l×n_n), `C_control` (p×n_n).
    pub fn new(
        a_nk: Mat,
        b_nk: Mat,
        x_k: Mat,
        a_dk: Mat,
        c_meas: Mat,
        c_control: Mat,
    ) -> Result<Self, MpcError> {
        let nn = a_nk.nrows();
        let m = b_nk.ncols();
        let nd = a_dk.nrows();
        if nn == 0 {
            return Err(MpcError::Empty("nominal state"));
        }
        if m == 0 {
            return Err(MpcError::Empty("input"));
        }
        check_shape("A_nk", &a_nk, nn, nn)?;
        check_shape("B_nk", &b_nk, nn, m)?;
        check_shape("A_dk", &a_dk, nd, nd)?;
        check_shape("X_k", &x_k, nn, nd)?;
        check_shape("C_meas", &c_meas, c_meas.nrows(), nn)?;
        check_shape("C_control", &c_control, c_control.nrows(), nn)?;
        for (what, m) in [
            ("A_nk", &a_nk),
            ("B_nk", &b_nk),
            ("X_k", &x_k),
            ("A_dk", &a_dk),
            ("C_meas", &c_meas),
            ("C_control", &c_control),
        ] {
            check_finite(what, m)?;
        }
        Ok(Self {
            a_nk,
            b_nk,
            x_k,
            a_dk,
            c_meas,
            c_control,
            c_dz: None,
            steady_state_target: false,
        })
    }

    /// The same model with the direct disturbance on the controlled outputs `C_dz` (p×n_d):
    /// `z = C_control x_n + C_dz x_d` in every prediction (docs/method.md §4). An all-zero `C_dz`
    /// is stored as none, so the condensed problems are those of the model without it.
    pub fn with_output_disturbance(mut self, c_dz: Mat) -> Result<Self, MpcError> {
        check_shape("C_dz", &c_dz, self.n_controlled(), self.n_disturbance())?;
        check_finite("C_dz", &c_dz)?;
        self.c_dz = if c_dz.iter().all(|v| *v == 0.0) {
            None
        } else {
            Some(c_dz)
        };
        Ok(self)
    }

    /// The same model with the direct disturbance `C_dk` (l×n_d) on the *measured* outputs mapped
    /// to the controlled ones: `C_dz = T C_dk` with `T = C_control C_meas⁺`, which requires every
    /// controlled output to be a combination of the measured ones (`C_control = T C_meas` to a
    /// relative 1e-9); otherwise, for a non-zero `C_dk`, an error (docs/method.md §4).
    pub fn with_measured_disturbance(self, c_dk: &Mat) -> Result<Self, MpcError> {
        check_shape("C_dk", c_dk, self.n_measured(), self.n_disturbance())?;
        check_finite("C_dk", c_dk)?;
        if c_dk.iter().all(|v| *v == 0.0) {
            return Ok(self);
        }
        let t = super::combination::output_combination(&self.c_meas, &self.c_control)?;
        let c_dz = t * c_dk;
        self.with_output_disturbance(c_dz)
    }

    /// The same model with the regulator's steady-state target switched on or off (§4.1).
    pub fn with_steady_state_target(mut self, on: bool) -> Self {
        self.steady_state_target = on;
        self
    }

    /// `C_dz` (p×n_d), the direct disturbance on the controlled outputs; `None` when zero.
    pub fn c_dz(&self) -> Option<&Mat> {
        self.c_dz.as_ref()
    }

    /// Whether the regulator form steers to the steady-state target (§4.1).
    pub fn steady_state_target(&self) -> bool {
        self.steady_state_target
    }

    /// The controlled-output map on the augmented state, `[C_control, C_dz]` (p×(n_n + n_d)).
    pub fn controlled_augmented(&self) -> Mat {
        let (nn, nd, p) = (self.n_nominal(), self.n_disturbance(), self.n_controlled());
        let mut c = Mat::zeros(p, nn + nd);
        c.view_mut((0, 0), (p, nn)).copy_from(&self.c_control);
        if let Some(cd) = &self.c_dz {
            c.view_mut((0, nn), (p, nd)).copy_from(cd);
        }
        c
    }

    /// The nominal model without disturbance states (`n_d = 0`).
    pub fn nominal(a_nk: Mat, b_nk: Mat, c_meas: Mat, c_control: Mat) -> Result<Self, MpcError> {
        let nn = a_nk.nrows();
        Self::new(
            a_nk,
            b_nk,
            Mat::zeros(nn, 0),
            Mat::zeros(0, 0),
            c_meas,
            c_control,
        )
    }

    /// Split a whole augmented `(A, B)` (eq. 8) after its first `n_n` states; refuses a non-zero
    /// lower-left block of `A` or lower block of `B` (beyond 1e-12 relative).
    pub fn from_augmented(
        a: &Mat,
        b: &Mat,
        n_n: usize,
        c_meas: Mat,
        c_control: Mat,
    ) -> Result<Self, MpcError> {
        let n = a.nrows();
        check_shape("A", a, n, n)?;
        check_shape("B", b, n, b.ncols())?;
        check_finite("A", a)?;
        check_finite("B", b)?;
        if n_n == 0 || n_n > n {
            return Err(MpcError::Shape {
                what: "A (nominal block size n_n)".into(),
                expected_rows: n_n,
                expected_cols: n_n,
                rows: n,
                cols: n,
            });
        }
        let nd = n - n_n;
        let scale = a.amax().max(b.amax()).max(f64::MIN_POSITIVE);
        let lower_a = a.view((n_n, 0), (nd, n_n)).amax();
        if lower_a > STRUCTURE_TOL * scale {
            return Err(MpcError::NotBlockTriangular {
                what: "the lower-left block of A".into(),
                max_abs: lower_a,
            });
        }
        let lower_b = b.view((n_n, 0), (nd, b.ncols())).amax();
        if lower_b > STRUCTURE_TOL * scale {
            return Err(MpcError::NotBlockTriangular {
                what: "the disturbance rows of B".into(),
                max_abs: lower_b,
            });
        }
        Self::new(
            a.view((0, 0), (n_n, n_n)).into_owned(),
            b.view((0, 0), (n_n, b.ncols())).into_owned(),
            a.view((0, n_n), (n_n, nd)).into_owned(),
            a.view((n_n, n_n), (nd, nd)).into_owned(),
            c_meas,
            c_control,
        )
    }

    /// The same model with another input matrix `B_nk` (the scheduled `B(u)` of Sec. 4.2).
    pub fn with_input_matrix(&self, b_nk: Mat) -> Result<Self, MpcError> {
        check_shape("B_nk", &b_nk, self.n_nominal(), self.ninputs())?;
        check_finite("B_nk", &b_nk)?;
        Ok(Self {
            b_nk,
            ..self.clone()
        })
    }

    /// Nominal state matrix `A_nk`.
    pub fn a_nk(&self) -> &Mat {
        &self.a_nk
    }

    /// Nominal input matrix `B_nk`.
    pub fn b_nk(&self) -> &Mat {
        &self.b_nk
    }

    /// Disturbance-to-state coupling `X_k`.
    pub fn x_k(&self) -> &Mat {
        &self.x_k
    }

    /// Disturbance state matrix `A_dk`.
    pub fn a_dk(&self) -> &Mat {
        &self.a_dk
    }

    /// Measured-output map `C_meas` (acts on `x_n`).
    pub fn c_meas(&self) -> &Mat {
        &self.c_meas
    }

    /// Controlled-output map `C_control` (acts on `x_n`).
    pub fn c_control(&self) -> &Mat {
        &self.c_control
    }

    /// Number of nominal states n_n.
    pub fn n_nominal(&self) -> usize {
        self.a_nk.nrows()
    }

    /// Number of disturbance states n_d.
    pub fn n_disturbance(&self) -> usize {
        self.a_dk.nrows()
    }

    /// Number of augmented states n_n + n_d.
    pub fn nstates(&self) -> usize {
        self.n_nominal() + self.n_disturbance()
    }

    /// Number of inputs m.
    pub fn ninputs(&self) -> usize {
        self.b_nk.ncols()
    }

    /// Number of measured outputs l.
    pub fn n_measured(&self) -> usize {
        self.c_meas.nrows()
    }

    /// Number of controlled outputs p.
    pub fn n_controlled(&self) -> usize {
        self.c_control.nrows()
    }

    /// The augmented state matrix `[[A_nk, X_k], [0, A_dk]]` (eq. 8).
    pub fn augmented_a(&self) -> Mat {
        let (nn, nd) = (self.n_nominal(), self.n_disturbance());
        let mut a = Mat::zeros(nn + nd, nn + nd);
        a.view_mut((0, 0), (nn, nn)).copy_from(&self.a_nk);
        a.view_mut((0, nn), (nn, nd)).copy_from(&self.x_k);
        a.view_mut((nn, nn), (nd, nd)).copy_from(&self.a_dk);
        a
    }

    /// The augmented input matrix `[B_nk; 0]` (eq. 8).
    pub fn augmented_b(&self) -> Mat {
        let (nn, nd, m) = (self.n_nominal(), self.n_disturbance(), self.ninputs());
        let mut b = Mat::zeros(nn + nd, m);
        b.view_mut((0, 0), (nn, m)).copy_from(&self.b_nk);
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn from_augmented_splits_and_checks_structure() {
        let a = Mat::from_row_slice(3, 3, &[0.9, 0.1, 0.5, 0.0, 0.8, 0.2, 0.0, 0.0, 1.0]);
        let b = Mat::from_row_slice(3, 1, &[0.0, 1.0, 0.0]);
        let c = Mat::from_row_slice(1, 2, &[1.0, 0.0]);
        let m = PredictionModel::from_augmented(&a, &b, 2, c.clone(), c.clone()).unwrap();
        assert_eq!(m.n_nominal(), 2);
        assert_eq!(m.n_disturbance(), 1);
        assert_eq!(m.augmented_a(), a);
        assert_eq!(m.augmented_b(), b);
        let mut bad = a.clone();
        bad[(2, 0)] = 0.1;
        assert!(matches!(
            PredictionModel::from_augmented(&bad, &b, 2, c.clone(), c.clone()),
            Err(MpcError::NotBlockTriangular { .. })
        ));
        let mut badb = b.clone();
        badb[(2, 0)] = 1.0;
        assert!(matches!(
            PredictionModel::from_augmented(&a, &badb, 2, c.clone(), c.clone()),
            Err(MpcError::NotBlockTriangular { .. })
        ));
        let mut nan = a.clone();
        nan[(0, 0)] = f64::NAN;
        assert!(matches!(
            PredictionModel::from_augmented(&nan, &b, 2, c.clone(), c),
            Err(MpcError::NonFinite { .. })
        ));
    }

    #[test]
    fn new_checks_shapes() {
        let r = PredictionModel::new(
            Mat::identity(2, 2),
            Mat::zeros(2, 1),
            Mat::zeros(2, 1),
            Mat::identity(2, 2),
            Mat::zeros(1, 2),
            Mat::zeros(1, 2),
        );
        assert!(matches!(r, Err(MpcError::Shape { .. })));
        let r = PredictionModel::nominal(
            Mat::identity(2, 2),
            Mat::zeros(2, 0),
            Mat::zeros(1, 2),
            Mat::zeros(1, 2),
        );
        assert_eq!(r, Err(MpcError::Empty("input")));
    }
}
