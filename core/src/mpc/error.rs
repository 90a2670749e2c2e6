//! Errors of the MPC layer: the prediction data ([`MpcError`]) and the per-step laws, the
//! constrained QP and the gain schedule ([`LawError`]).

/// Errors raised while building or applying the MPC prediction data.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MpcError {
    /// A matrix has the wrong shape.
    #[error("{what}: expected {expected_rows}x{expected_cols}, got {rows}x{cols}")]
    Shape {
        /// Which matrix (e.g. "B_nk").
        what: String,
        /// Expected rows.
        expected_rows: usize,
        /// Expected columns.
        expected_cols: usize,
        /// Actual rows.
        rows: usize,
        /// Actual columns.
        cols: usize,
    },
    /// A vector passed to a per-step routine has the wrong length.
    #[error("{what}: expected {expected} entries, got {got}")]
    Length {
        /// Which vector (e.g. "x").
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// NaN or ±Inf in a model or weight matrix.
    #[error("{what}: contains NaN or Inf")]
    NonFinite {
        /// Which input.
        what: String,
    },
    /// NaN or ±Inf in a per-step vector (state estimate, previous input, reference).
    #[error("{what}: contains NaN or Inf")]
    NonFiniteInput {
        /// Which vector.
        what: &'static str,
    },
    /// The prediction horizon must be at least one step.
    #[error("prediction horizon N must be at least 1, got {0}")]
    Horizon(usize),
    /// The model has no nominal states or no inputs.
    #[error("the prediction model needs at least one {0}")]
    Empty(&'static str),
    /// A weight matrix is not symmetric.
    #[error("{what}: weight must be symmetric (relative asymmetry {asymmetry:e})")]
    NotSymmetric {
        /// Which weight.
        what: String,
        /// max |W − Wᵀ| / max(1, max |W|).
        asymmetry: f64,
    },
    /// A weight matrix has a negative eigenvalue, which would make the cost non-convex.
    #[error(
        "{what}: weight must be positive semidefinite (smallest eigenvalue {min_eigenvalue:e})"
    )]
    NotPositiveSemidefinite {
        /// Which weight.
        what: String,
        /// Its smallest eigenvalue.
        min_eigenvalue: f64,
    },
    /// The augmented model does not have the block-triangular structure of eq. 6/8.
    #[error(
        "augmented model: {what} must be zero for autonomous disturbance states (eq. 6), \
         largest entry {max_abs:e}"
    )]
    NotBlockTriangular {
        /// Which block.
        what: String,
        /// Its largest absolute entry.
        max_abs: f64,
    },
    /// Numerical trouble: the result would not be trustworthy.
    #[error("numerical failure: {0}")]
    Numerical(String),
    /// A direct output disturbance that the controlled outputs cannot be given (docs/method.md §4).
    #[error("output disturbance: {0}")]
    OutputDisturbance(String),
    /// The caller's deadline passed while the problem was being condensed.
    #[error("condensing {0}")]
    Expired(#[from] crate::deadline::Expired),
}

/// Errors of the per-step laws, the constrained QP data and the gain schedule.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LawError {
    /// A per-step override of the limits does not fit the controller (field path, reason).
    #[error("{field}: {reason}")]
    Override {
        /// The field, e.g. `bounds.rate`.
        field: &'static str,
        /// Why.
        reason: String,
    },
    /// An error of the condensed prediction data.
    #[error(transparent)]
    Mpc(#[from] MpcError),
    /// A vector has the wrong length.
    #[error("{what}: expected {expected} entries, got {got}")]
    Length {
        /// Which vector.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Actual length.
        got: usize,
    },
    /// NaN or ±Inf in a per-step vector.
    #[error("{what}: contains NaN or Inf")]
    NonFiniteInput {
        /// Which vector.
        what: &'static str,
    },
    /// The reference has neither the preview length `N·p` nor the held length `p`.
    #[error(
        "reference: expected {preview} values (an N·p preview, row i = r(k+i)) or {held} \
         (held over the horizon), got {got}"
    )]
    Reference {
        /// `N·p`.
        preview: usize,
        /// `p`.
        held: usize,
        /// Actual length.
        got: usize,
    },
    /// Invalid input bounds.
    #[error("input bounds: {0}")]
    Bounds(String),
    /// Invalid gain schedule.
    #[error("gain schedule: {0}")]
    Schedule(String),
    /// Invalid solver settings.
    #[error("solver settings: {0}")]
    Settings(String),
    /// The QP solver could not be set up or updated.
    #[error("QP solver {solver}: {message}")]
    Solver {
        /// Which solver.
        solver: &'static str,
        /// What went wrong.
        message: String,
    },
}
