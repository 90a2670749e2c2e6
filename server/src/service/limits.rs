//! Size and work limits of requests (configurable; defaults in `docs/operations.md`). They bound
//! the time and memory one request can cost: `Tune` at the largest accepted size finishes in a few
//! seconds, and every open session is charged its estimated memory against a budget.

/// Limits applied before any numerics.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// Plant states n (and states of a custom weight).
    pub max_states: usize,
    /// Inputs m.
    pub max_inputs: usize,
    /// Measured or controlled outputs l, p.
    pub max_outputs: usize,
    /// Horizon N.
    pub max_horizon: usize,
    /// Rows or columns of any matrix.
    pub max_dimension: usize,
    /// Breakpoints of an input-gain table.
    pub max_table_points: usize,
    /// Largest accepted message, bytes.
    pub max_message_bytes: usize,
    /// Samples of one simulated study run (duration / Ts + 1).
    pub max_study_samples: usize,
    /// Solvers (runs) of one tracking study.
    pub max_study_solvers: usize,
    /// Observer designs of one prediction study.
    pub max_study_designs: usize,
    /// Prediction horizons of one prediction study.
    pub max_study_horizons: usize,
    /// Example traces per design of one prediction study.
    pub max_study_traces: usize,
    /// Values of ρ of one ltr study.
    pub max_study_rhos: usize,
    /// Noise seeds of one prediction or tracking study (each reruns the whole study).
    pub max_study_seeds: usize,
    /// Largest study report (its JSON), bytes; checked on an estimate before the study runs and
    /// on the JSON after. The server's encoding limit is raised to fit it.
    pub max_report_bytes: usize,
    /// Decision variables N·m of the condensed MPC (the Hessian is (N·m)², its factorisation
    /// (N·m)³): bounds the time and memory of `Tune`.
    pub max_decision_variables: usize,
    /// Decision variables N·m of a controller run by a QP solver (each step is an interior-point
    /// or ADMM solve of that size): bounds the time of a constrained step.
    pub max_qp_decision_variables: usize,
    /// Estimated memory of all open sessions together, bytes (see [`session_bytes`]).
    pub max_session_bytes: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Self {
            max_states: 64,
            max_inputs: 16,
            max_outputs: 32,
            max_horizon: 400,
            max_dimension: 256,
            max_table_points: 64,
            max_message_bytes: 4 << 20,
            max_study_samples: 100_000,
            max_study_solvers: 8,
            max_study_designs: 16,
            max_study_horizons: 16,
            max_study_traces: 16,
            max_study_rhos: 64,
            max_study_seeds: 32,
            max_report_bytes: 48 << 20,
            max_decision_variables: 1024,
            max_qp_decision_variables: 256,
            max_session_bytes: 4 << 30,
        }
    }
}

/// Estimated memory of one session, bytes: its own copy of the condensed problem — the Hessian and
/// its factor (2·(N·m)²), the reference map ((N·p)·(N·m)) and the free response ((N·p)·n) — times 3
/// for a QP solver's workspace. Measured against the resident size of sessions on plants of 16 to 64
/// states: within 10 % for the unconstrained law.
pub fn session_bytes(
    states: usize,
    inputs: usize,
    outputs: usize,
    horizon: usize,
    qp: bool,
) -> u64 {
    let (nx, nm, np) = (
        states as u64,
        (horizon as u64).saturating_mul(inputs as u64),
        (horizon as u64).saturating_mul(outputs as u64),
    );
    let values = nm
        .saturating_mul(nm)
        .saturating_mul(2)
        .saturating_add(np.saturating_mul(nm))
        .saturating_add(np.saturating_mul(nx));
    values
        .saturating_mul(8)
        .saturating_mul(if qp { 3 } else { 1 })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn session_estimate_grows_with_the_problem_and_never_overflows() {
        // the quadrotor: n = 6 (+ disturbance states), m = 2, p = 2, N = 50
        let quad = session_bytes(10, 2, 2, 50, false);
        assert!(quad > 100_000 && quad < 1_000_000, "{quad}");
        assert_eq!(session_bytes(10, 2, 2, 50, true), 3 * quad);
        assert!(session_bytes(64, 16, 32, 64, false) > 30 << 20);
        assert_eq!(
            session_bytes(usize::MAX, usize::MAX, usize::MAX, usize::MAX, true),
            u64::MAX
        );
    }
}
