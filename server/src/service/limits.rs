//! Size limits of requests (configurable; the defaults are documented in the README).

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
    /// Largest study report (its JSON), bytes; checked on an estimate before the study runs and
    /// on the JSON after. The server's encoding limit is raised to fit it.
    pub max_report_bytes: usize,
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
            max_report_bytes: 48 << 20,
        }
    }
}
