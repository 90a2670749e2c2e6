//! The discrete observer of a tuned controller run step by step (docs/method.md §4–§5, eq. 8), in
//! the spirit of ModelPredictiveControl.jl's `preparestate!`/`updatestate!`.
//!
//! The state is `x̂(k|k−1)` with the last input `u(k−1)`. Per sample: [`Estimator::correct`] with
//! the measurement, `e = y − C x̂(k|k−1)`, `x̂(k|k) = x̂(k|k−1) + M e` (the estimate the MPC sees is
//! the filtered or the predicted one per [`EstimateForm`]); then [`Estimator::predict`] with the
//! input, `x̂(k+1|k) = A x̂(k|k−1) + B u(k) + L e` (with the scheduled gain `B(u(k−1))` of §4.4
//! when a schedule is given). No allocation per step.

use std::sync::Arc;

use crate::lti::Mat;
use crate::mpc::{GainSchedule, LawError};
use crate::tuning::{DiscreteObserver, EstimateForm};

/// Why an estimator step was refused; the estimate is unchanged.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EstimatorError {
    /// A vector of the wrong length.
    #[error("{what}: expected {expected} values, got {got}")]
    Length {
        /// Which vector.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Received length.
        got: usize,
    },
    /// The gain schedule refused `u(k−1)`.
    #[error("{0}")]
    Schedule(LawError),
    /// `x̂(k+1|k)` is not finite.
    #[error("the state estimate overflowed; nothing changed")]
    Overflow,
}

/// Order of the floating-point sums of the updates (the same formulas; the rounding differs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Summation {
    /// Accumulate every column of `M`, `B` and `L` into the running sum (the session).
    Running,
    /// Form each product `M e`, `B u`, `L e` on its own, then add it (the prediction study).
    ByTerm,
}

/// The fixed part of an observer, shared by the clones of an [`Estimator`].
#[derive(Debug, Clone)]
struct Model {
    a: Mat,
    b: Mat,
    c: Mat,
    l: Mat,
    m: Mat,
    form: EstimateForm,
    summation: Summation,
    schedule: Option<GainSchedule>,
}

/// One discrete observer: its matrices (shared by clones), `x̂(k|k−1)`, `u(k−1)` and the work
/// What [`Estimator::snapshot`] keeps: the state a resumed estimator needs to continue
/// bit-for-bit (the work buffers are rebuilt by the next step).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EstimatorState {
    /// `x̂(k|k−1)`.
    pub xi: Vec<f64>,
    /// `u(k−1)`.
    pub u_prev: Vec<f64>,
    /// `x̂`, `u(k−1)` and `e` at the start of the last prediction (absent before the first).
    pub xi_before: Option<Vec<f64>>,
    /// See `xi_before`.
    pub u_before: Option<Vec<f64>>,
    /// See `xi_before`.
    pub e_before: Option<Vec<f64>>,
}

/// buffers.
#[derive(Debug, Clone)]
pub struct Estimator {
    model: Arc<Model>,
    /// `x̂(k|k−1)`.
    xi: Vec<f64>,
    /// `u(k−1)`.
    u_prev: Vec<f64>,
    /// Innovation `e(k)` of the last correction.
    e: Vec<f64>,
    /// The estimate the MPC uses (`x̂(k|k)` or `x̂(k|k−1)`).
    x_hat: Vec<f64>,
    x_next: Vec<f64>,
    work: Work,
    /// `x̂(k|k−1)`, `u(k−1)` and `e(k)` before the last [`Estimator::predict`] (to replay it
    /// with another input), valid when `replayable`.
    xi_before: Vec<f64>,
    u_before: Vec<f64>,
    e_before: Vec<f64>,
    replayable: bool,
}

/// Dense `out = m · x` (column-major nalgebra storage), no allocation.
pub(crate) fn matvec(m: &Mat, x: &[f64], out: &mut [f64]) {
    out.iter_mut().for_each(|v| *v = 0.0);
    matvec_acc(m, x, out);
}

/// Dense `out += m · x`, column by column (a zero entry of `x` adds nothing).
fn matvec_acc(m: &Mat, x: &[f64], out: &mut [f64]) {
    let rows = m.nrows();
    let data = m.as_slice();
    for (j, &xj) in x.iter().enumerate() {
        if xj == 0.0 {
            continue;
        }
        let col = &data[j * rows..(j + 1) * rows];
        for (o, &a) in out.iter_mut().zip(col) {
            *o += a * xj;
        }
    }
}

/// `acc += v`.
pub(crate) fn add_into(acc: &mut [f64], v: &[f64]) {
    for (a, b) in acc.iter_mut().zip(v) {
        *a += b;
    }
}

fn check_len(what: &'static str, v: &[f64], expected: usize) -> Result<(), EstimatorError> {
    if v.len() == expected {
        Ok(())
    } else {
        Err(EstimatorError::Length {
            what,
            expected,
            got: v.len(),
        })
    }
}

impl Estimator {
    /// The augmented observer `(A, B, C, L, M)` of `observer` (eq. 8), nominal `B`, running sums,
    /// starting from `x̂ = 0`, `u(k−1) = 0`.
    pub fn new(observer: &DiscreteObserver, form: EstimateForm) -> Self {
        let (a, b, c, l) = (
            observer.a_aug(),
            observer.b_aug(),
            observer.c_aug(),
            observer.l_aug(),
        );
        let (nx, ny, nu) = (a.nrows(), c.nrows(), b.ncols());
        Self {
            model: Arc::new(Model {
                a,
                b,
                c,
                l,
                m: observer.filter_gain.clone(),
                form,
                summation: Summation::Running,
                schedule: None,
            }),
            xi: vec![0.0; nx],
            u_prev: vec![0.0; nu],
            e: vec![0.0; ny],
            x_hat: vec![0.0; nx],
            x_next: vec![0.0; nx],
            work: Work {
                term: vec![0.0; nx],
                u_scaled: vec![0.0; nu],
                factors: vec![1.0; nu],
            },
            xi_before: vec![0.0; nx],
            u_before: vec![0.0; nu],
            e_before: vec![0.0; ny],
            replayable: false,
        }
    }

    /// Predict with the scheduled input gain `B(u(k−1)) = B diag(factors(u(k−1)))` (§4.4).
    pub fn with_schedule(mut self, schedule: Option<GainSchedule>) -> Self {
        Arc::make_mut(&mut self.model).schedule = schedule;
        self
    }

    /// Use `summation` for the sums of the updates.
    pub fn with_summation(mut self, summation: Summation) -> Self {
        Arc::make_mut(&mut self.model).summation = summation;
        self
    }

    /// Set `x̂(k|k−1)` and `u(k−1)` (resuming a loop); lengths n + d and m.
    pub fn set_state(&mut self, x: &[f64], u_prev: &[f64]) -> Result<(), EstimatorError> {
        check_len("state", x, self.xi.len())?;
        check_len("previous input", u_prev, self.u_prev.len())?;
        self.xi.copy_from_slice(x);
        self.u_prev.copy_from_slice(u_prev);
        self.replayable = false;
        Ok(())
    }

    /// The state that decides every later step: `x̂(k|k−1)`, `u(k−1)` and the start of the last
    /// prediction (which an applied input replays); restored by [`Estimator::restore`].
    pub fn snapshot(&self) -> EstimatorState {
        EstimatorState {
            xi: self.xi.clone(),
            u_prev: self.u_prev.clone(),
            xi_before: self.replayable.then(|| self.xi_before.clone()),
            u_before: self.replayable.then(|| self.u_before.clone()),
            e_before: self.replayable.then(|| self.e_before.clone()),
        }
    }

    /// Continue from a [`Estimator::snapshot`] of an estimator of the same model: the next steps
    /// are bit-for-bit those the snapshotted one would have taken. Lengths are checked; on an error
    /// nothing changes.
    pub fn restore(&mut self, s: &EstimatorState) -> Result<(), EstimatorError> {
        check_len("state", &s.xi, self.xi.len())?;
        check_len("previous input", &s.u_prev, self.u_prev.len())?;
        let before = match (&s.xi_before, &s.u_before, &s.e_before) {
            (Some(x), Some(u), Some(e)) => {
                check_len("state before", x, self.xi.len())?;
                check_len("input before", u, self.u_prev.len())?;
                check_len("innovation before", e, self.e.len())?;
                Some((x, u, e))
            }
            _ => None,
        };
        self.xi.copy_from_slice(&s.xi);
        self.u_prev.copy_from_slice(&s.u_prev);
        self.replayable = before.is_some();
        if let Some((x, u, e)) = before {
            self.xi_before.copy_from_slice(x);
            self.u_before.copy_from_slice(u);
            self.e_before.copy_from_slice(e);
        }
        Ok(())
    }

    /// The input of the last [`Estimator::predict`] was not the one applied (an actuator
    /// saturated, a clipped baseline): redo that prediction with `u_applied`, so that
    /// `x̂(k|k−1)` and `u(k−1)` are exactly what a predict with `u_applied` would have given.
    /// Without a prediction since [`Estimator::set_state`] only `u(k−1)` is replaced. Repeating
    /// it is harmless; on an error nothing changes.
    pub fn replace_last_input(&mut self, u_applied: &[f64]) -> Result<(), EstimatorError> {
        check_len("applied input", u_applied, self.u_prev.len())?;
        if self.replayable {
            let from = Start {
                xi: &self.xi_before,
                u_prev: &self.u_before,
                e: &self.e_before,
            };
            propagate(
                &self.model,
                from,
                u_applied,
                &mut self.work,
                &mut self.x_next,
            )?;
            std::mem::swap(&mut self.xi, &mut self.x_next);
        }
        self.u_prev.copy_from_slice(u_applied);
        Ok(())
    }

    /// Augmented state dimension n + d.
    pub fn nstates(&self) -> usize {
        self.xi.len()
    }
    /// Measured outputs l.
    pub fn noutputs(&self) -> usize {
        self.e.len()
    }
    /// Inputs m.
    pub fn ninputs(&self) -> usize {
        self.u_prev.len()
    }

    /// `x̂(k|k−1)` (after [`Estimator::predict`]: `x̂(k+1|k)`).
    pub fn predicted(&self) -> &[f64] {
        &self.xi
    }
    /// `u(k−1)`: the last input given to [`Estimator::predict`] (or set).
    pub fn previous_input(&self) -> &[f64] {
        &self.u_prev
    }
    /// The estimate the MPC uses, from the last [`Estimator::correct`] (zeros before the first).
    pub fn estimate(&self) -> &[f64] {
        &self.x_hat
    }
    /// The innovation `e(k)` of the last [`Estimator::correct`].
    pub fn innovation(&self) -> &[f64] {
        &self.e
    }

    /// Correct with the measurement `y(k)`: `e = y − C x̂(k|k−1)`, `x̂(k|k) = x̂(k|k−1) + M e`;
    /// returns the estimate the MPC uses (`x̂(k|k)` filtered, `x̂(k|k−1)` predicted).
    pub fn correct(&mut self, y: &[f64]) -> Result<&[f64], EstimatorError> {
        check_len("y", y, self.e.len())?;
        let md = &*self.model;
        matvec(&md.c, &self.xi, &mut self.e);
        for (e, &yv) in self.e.iter_mut().zip(y) {
            *e = yv - *e;
        }
        self.x_hat.copy_from_slice(&self.xi);
        if md.form == EstimateForm::Filtered {
            match md.summation {
                Summation::Running => matvec_acc(&md.m, &self.e, &mut self.x_hat),
                Summation::ByTerm => {
                    matvec(&md.m, &self.e, &mut self.work.term);
                    add_into(&mut self.x_hat, &self.work.term);
                }
            }
        }
        Ok(&self.x_hat)
    }

    /// Predict with the input `u(k)` and the last innovation (eq. 8):
    /// `x̂(k+1|k) = A x̂(k|k−1) + B(u(k−1)) u(k) + L e`; then `u(k−1) ← u(k)`. On an error nothing
    /// changes.
    pub fn predict(&mut self, u: &[f64]) -> Result<(), EstimatorError> {
        check_len("u", u, self.u_prev.len())?;
        let from = Start {
            xi: &self.xi,
            u_prev: &self.u_prev,
            e: &self.e,
        };
        propagate(&self.model, from, u, &mut self.work, &mut self.x_next)?;
        // the start of this prediction becomes the `before` state by swaps (no copies of ξ, u)
        std::mem::swap(&mut self.xi_before, &mut self.xi);
        std::mem::swap(&mut self.xi, &mut self.x_next);
        std::mem::swap(&mut self.u_before, &mut self.u_prev);
        self.u_prev.copy_from_slice(u);
        self.e_before.copy_from_slice(&self.e);
        self.replayable = true;
        Ok(())
    }
}

/// Where a prediction starts: `x̂(k|k−1)`, `u(k−1)` (for the schedule) and `e(k)`.
struct Start<'a> {
    xi: &'a [f64],
    u_prev: &'a [f64],
    e: &'a [f64],
}

/// Work buffers of a prediction.
#[derive(Debug, Clone)]
struct Work {
    term: Vec<f64>,
    u_scaled: Vec<f64>,
    factors: Vec<f64>,
}

/// `out = A x̂ + B(u(k−1)) u + L e` (eq. 8) from `from`, in the model's summation order; an
/// error if the schedule refuses `u(k−1)` or the result is not finite.
fn propagate(
    md: &Model,
    from: Start<'_>,
    u: &[f64],
    w: &mut Work,
    out: &mut [f64],
) -> Result<(), EstimatorError> {
    match &md.schedule {
        Some(s) => s
            .factors(from.u_prev, &mut w.factors)
            .map_err(EstimatorError::Schedule)?,
        None => w.factors.iter_mut().for_each(|f| *f = 1.0),
    }
    for ((us, &ui), &f) in w.u_scaled.iter_mut().zip(u).zip(&w.factors) {
        *us = ui * f;
    }
    matvec(&md.a, from.xi, out);
    match md.summation {
        Summation::Running => {
            matvec_acc(&md.b, &w.u_scaled, out);
            matvec_acc(&md.l, from.e, out);
        }
        Summation::ByTerm => {
            matvec(&md.b, &w.u_scaled, &mut w.term);
            add_into(out, &w.term);
            matvec(&md.l, from.e, &mut w.term);
            add_into(out, &w.term);
        }
    }
    if out.iter().any(|v| !v.is_finite()) {
        return Err(EstimatorError::Overflow);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// n = 2, d = 1, l = 2, m = 1, with made-up gains.
    fn observer() -> DiscreteObserver {
        let m = |r, c, v: &[f64]| Mat::from_row_slice(r, c, v);
        DiscreteObserver {
            ts: 0.1,
            a_nk: m(2, 2, &[1.0, 0.1, 0.0, 0.9]),
            b_nk: m(2, 1, &[0.005, 0.1]),
            c_meas: m(2, 2, &[1.0, 0.0, 0.0, 1.0]),
            c_dk: m(2, 1, &[0.0, 0.0]),
            a_dk: m(1, 1, &[1.0]),
            x_k: m(2, 1, &[0.0, 0.1]),
            l_nk: m(2, 2, &[0.5, 0.01, 0.02, 0.4]),
            l_dk: m(1, 2, &[0.03, 0.2]),
            filter_gain: m(3, 2, &[0.4, 0.0, 0.01, 0.3, 0.02, 0.1]),
        }
    }

    #[test]
    fn correct_and_predict_follow_eq_8() {
        let obs = observer();
        for summation in [Summation::Running, Summation::ByTerm] {
            let mut est = Estimator::new(&obs, EstimateForm::Filtered).with_summation(summation);
            est.set_state(&[0.1, -0.2, 0.3], &[0.0]).unwrap();
            let xi = nalgebra::DVector::from_column_slice(&[0.1, -0.2, 0.3]);
            let y = nalgebra::DVector::from_column_slice(&[0.5, 0.25]);
            let e = &y - obs.c_aug() * &xi;
            let filtered = &xi + &obs.filter_gain * &e;
            let got = est.correct(y.as_slice()).unwrap().to_vec();
            for (g, w) in got.iter().zip(filtered.iter()) {
                assert!((g - w).abs() <= 1e-15, "{got:?} vs {filtered}");
            }
            est.predict(&[0.7]).unwrap();
            let next = obs.a_aug() * &xi + obs.b_aug() * 0.7 + obs.l_aug() * &e;
            for (g, w) in est.predicted().iter().zip(next.iter()) {
                assert!((g - w).abs() <= 1e-15);
            }
            assert_eq!(est.previous_input(), &[0.7]);
        }
        let mut pred = Estimator::new(&obs, EstimateForm::Predicted);
        pred.set_state(&[0.1, -0.2, 0.3], &[0.0]).unwrap();
        assert_eq!(pred.correct(&[0.5, 0.25]).unwrap(), &[0.1, -0.2, 0.3]);
    }

    #[test]
    fn errors_change_nothing() {
        let mut est = Estimator::new(&observer(), EstimateForm::Filtered);
        assert!(matches!(
            est.correct(&[1.0]),
            Err(EstimatorError::Length { what: "y", .. })
        ));
        est.correct(&[1.0, 0.0]).unwrap();
        assert_eq!(est.predict(&[f64::INFINITY]), Err(EstimatorError::Overflow));
        assert_eq!(est.predicted(), &[0.0, 0.0, 0.0]);
        assert_eq!(est.previous_input(), &[0.0]);
        assert!(est.set_state(&[0.0; 2], &[0.0]).is_err());
    }
}
