//! A safe owner of one DAQP workspace (the vendored C solver, `third_party/daqp`, through the glue
//! in `core/csrc/daqp_glue.c`): the problem `min ½ xᵀHx + fᵀx` s.t. `lo ≤ x_i ≤ hi` for the first
//! `ms` rows (simple bounds) and `lo ≤ A x ≤ hi` for the rest, its data kept here at fixed
//! addresses while the workspace refers to them.

use crate::lti::Mat;
use std::os::raw::{c_double, c_int};
use std::ptr::NonNull;

/// DAQP's `DAQPProblem` (types.h), field for field.
#[repr(C)]
struct DaqpProblem {
    n: c_int,
    m: c_int,
    ms: c_int,
    h: *mut c_double,
    f: *mut c_double,
    a: *mut c_double,
    bupper: *mut c_double,
    blower: *mut c_double,
    sense: *mut c_int,
    break_points: *mut c_int,
    nh: c_int,
    problem_type: c_int,
}

/// The glue's workspace (opaque here).
#[repr(C)]
struct RawWorkspace {
    _private: [u8; 0],
}

unsafe extern "C" {
    fn ltrmpc_daqp_new() -> *mut RawWorkspace;
    fn ltrmpc_daqp_set(w: *mut RawWorkspace, primal_tol: c_double, dual_tol: c_double, iter: c_int);
    fn ltrmpc_daqp_setup(w: *mut RawWorkspace, qp: *mut DaqpProblem) -> c_int;
    fn ltrmpc_daqp_update(w: *mut RawWorkspace, qp: *mut DaqpProblem, mask: c_int) -> c_int;
    fn ltrmpc_daqp_solve(
        w: *mut RawWorkspace,
        x: *mut c_double,
        lam: *mut c_double,
        iterations: *mut c_int,
    ) -> c_int;
    fn ltrmpc_daqp_sense(w: *const RawWorkspace) -> *const c_int;
    fn ltrmpc_daqp_free(w: *mut RawWorkspace);
}

/// `DAQP_UPDATE_Rinv`: refactorise H.
const UPDATE_RINV: c_int = 1;
/// `DAQP_UPDATE_M`: re-form the general rows' `M = A R⁻¹`.
const UPDATE_M: c_int = 2;
/// `DAQP_UPDATE_v`: the linear term.
const UPDATE_V: c_int = 4;
/// `DAQP_UPDATE_d`: the limits.
const UPDATE_D: c_int = 8;
/// `DAQP_UPDATE_sense`: the constraint states (the working set to start from).
const UPDATE_SENSE: c_int = 16;
/// `DAQP_ACTIVE`.
pub(crate) const ACTIVE: c_int = 1;
/// `DAQP_LOWER`.
pub(crate) const LOWER: c_int = 2;
/// `DAQP_INF`: DAQP's infinite limit.
const DAQP_INF: f64 = 1e30;

/// DAQP's exit flags that carry a solution (`DAQP_EXIT_OPTIMAL`, `SOFT_OPTIMAL`).
pub(crate) const EXIT_OPTIMAL: c_int = 1;
/// `DAQP_EXIT_SOFT_OPTIMAL`.
pub(crate) const EXIT_SOFT_OPTIMAL: c_int = 2;
/// `DAQP_EXIT_OPTIMAL_INEXACT`: optimal, but a hard limit is violated above `primal_tol`.
pub(crate) const EXIT_OPTIMAL_INEXACT: c_int = 4;

/// DAQP's name of an exit flag (constants.h).
pub(crate) fn exit_name(flag: c_int) -> &'static str {
    match flag {
        5 => "Feasible",
        4 => "OptimalInexact",
        3 => "ConstrainedPoint",
        2 => "SoftOptimal",
        1 => "Optimal",
        -1 => "Infeasible",
        -2 => "Cycle",
        -3 => "Unbounded",
        -4 => "IterLimit",
        -5 => "Nonconvex",
        -6 => "OverdeterminedInitial",
        -7 => "TimeLimit",
        -8 => "Unsupported",
        _ => "Unknown",
    }
}

/// One DAQP workspace with its problem data.
pub(crate) struct Daqp {
    raw: NonNull<RawWorkspace>,
    /// Boxed so its address is fixed: the workspace keeps a pointer to it.
    problem: Box<DaqpProblem>,
    h: Vec<f64>,
    f: Vec<f64>,
    a: Vec<f64>,
    bu: Vec<f64>,
    bl: Vec<f64>,
    sense: Vec<c_int>,
    pending: c_int,
    n: usize,
    m: usize,
    ms: usize,
}

// SAFETY: the workspace and the data it points to are owned by this value alone and reached only
// through `&mut self`; DAQP keeps no global or thread-local state.
unsafe impl Send for Daqp {}

impl std::fmt::Debug for Daqp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Daqp")
            .field("n", &self.n)
            .field("m", &self.m)
            .field("ms", &self.ms)
            .finish()
    }
}

impl Drop for Daqp {
    fn drop(&mut self) {
        // SAFETY: `raw` came from `ltrmpc_daqp_new` and is freed once, here.
        unsafe { ltrmpc_daqp_free(self.raw.as_ptr()) }
    }
}

/// A limit DAQP can take (±∞ as ±`DAQP_INF`).
fn clamp_inf(v: f64) -> f64 {
    v.clamp(-DAQP_INF, DAQP_INF)
}

impl Daqp {
    /// Set up DAQP for the Hessian `h` (n×n, positive definite), `ms` simple bounds on the first
    /// `ms` variables and the general rows `a` (rows × n); the limits start at ±∞ and the linear
    /// term at 0. `Err` carries DAQP's exit flag of a failed setup.
    pub fn new(
        h: &Mat,
        ms: usize,
        a: &Mat,
        primal_tol: f64,
        dual_tol: f64,
        iter_limit: u32,
    ) -> Result<Self, String> {
        let n = h.nrows();
        if h.ncols() != n || ms > n || (a.nrows() > 0 && a.ncols() != n) {
            return Err(format!(
                "inconsistent sizes: H {}×{}, {ms} simple bounds, A {}×{}",
                h.nrows(),
                h.ncols(),
                a.nrows(),
                a.ncols()
            ));
        }
        let m = ms + a.nrows();
        let to_int = |v: usize| c_int::try_from(v).map_err(|_| format!("{v} is too large"));
        let raw = NonNull::new(unsafe { ltrmpc_daqp_new() })
            .ok_or_else(|| "out of memory".to_string())?;
        let mut me = Self {
            raw,
            problem: Box::new(DaqpProblem {
                n: to_int(n)?,
                m: to_int(m)?,
                ms: to_int(ms)?,
                h: std::ptr::null_mut(),
                f: std::ptr::null_mut(),
                a: std::ptr::null_mut(),
                bupper: std::ptr::null_mut(),
                blower: std::ptr::null_mut(),
                sense: std::ptr::null_mut(),
                break_points: std::ptr::null_mut(),
                nh: 0,
                problem_type: 0,
            }),
            h: h.as_slice().to_vec(),
            f: vec![0.0; n],
            a: vec![0.0; a.nrows() * n],
            bu: vec![DAQP_INF; m],
            bl: vec![-DAQP_INF; m],
            sense: vec![0; m],
            pending: 0,
            n,
            m,
            ms,
        };
        me.copy_rows(a);
        let p = &mut *me.problem;
        p.h = me.h.as_mut_ptr();
        p.f = me.f.as_mut_ptr();
        p.a = me.a.as_mut_ptr();
        p.bupper = me.bu.as_mut_ptr();
        p.blower = me.bl.as_mut_ptr();
        p.sense = me.sense.as_mut_ptr();
        let iter = c_int::try_from(iter_limit).unwrap_or(c_int::MAX);
        // SAFETY: `raw` is a live workspace; the problem and its arrays live as long as `me` and
        // are never reallocated (their lengths are fixed here).
        let flag = unsafe {
            ltrmpc_daqp_set(me.raw.as_ptr(), primal_tol, dual_tol, iter);
            ltrmpc_daqp_setup(me.raw.as_ptr(), &mut *me.problem)
        };
        if flag < 0 {
            return Err(format!("setup failed: {} ({flag})", exit_name(flag)));
        }
        Ok(me)
    }

    /// Number of constraints (simple bounds first).
    pub fn m(&self) -> usize {
        self.m
    }

    /// DAQP takes A row-major.
    fn copy_rows(&mut self, a: &Mat) {
        let n = self.n;
        for r in 0..a.nrows() {
            for c in 0..n {
                self.a[r * n + c] = a[(r, c)];
            }
        }
    }

    /// A new Hessian (same size): DAQP refactorises it (and re-forms its general rows) at the
    /// next solve.
    pub fn set_hessian(&mut self, h: &Mat) {
        self.h.copy_from_slice(h.as_slice());
        self.pending |= UPDATE_RINV | UPDATE_M;
    }

    /// New general rows (same size): re-formed at the next solve.
    pub fn set_rows(&mut self, a: &Mat) {
        self.copy_rows(a);
        self.pending |= UPDATE_M;
    }

    /// The working set to start the next solve from: `side[i]` = `+1` upper active, `−1` lower
    /// active, `0` inactive (one per constraint).
    pub fn set_start(&mut self, side: &[i8]) {
        for (s, &v) in self.sense.iter_mut().zip(side) {
            *s = match v {
                1 => ACTIVE,
                -1 => ACTIVE | LOWER,
                _ => 0,
            };
        }
        self.pending |= UPDATE_SENSE;
    }

    /// The working set DAQP ended with (`+1` upper, `−1` lower, `0` inactive) into `side`.
    pub fn final_sides(&self, side: &mut [i8]) {
        // SAFETY: after a successful setup the workspace's `sense` holds `m` entries.
        let sense = unsafe {
            let p = ltrmpc_daqp_sense(self.raw.as_ptr());
            if p.is_null() {
                side.iter_mut().for_each(|s| *s = 0);
                return;
            }
            std::slice::from_raw_parts(p, self.m)
        };
        for (s, &v) in side.iter_mut().zip(sense) {
            *s = if v & ACTIVE == 0 {
                0
            } else if v & LOWER != 0 {
                -1
            } else {
                1
            };
        }
    }

    /// Solve with the linear term `f` and the limits `lo`, `hi` (m each, ±∞ allowed) from the
    /// working set of [`set_start`](Self::set_start) (without it, DAQP keeps the working set of its
    /// last solve): writes
    /// `x` (n) and the signed multipliers `lam` (m; `> 0` upper, `< 0` lower) and returns
    /// DAQP's exit flag and iterations. `Err`: an update of the data failed (DAQP's flag).
    pub fn solve(
        &mut self,
        f: &[f64],
        lo: &[f64],
        hi: &[f64],
        x: &mut [f64],
        lam: &mut [f64],
    ) -> Result<(c_int, u32), String> {
        if f.len() != self.n
            || lo.len() != self.m
            || hi.len() != self.m
            || x.len() != self.n
            || lam.len() != self.m
        {
            return Err("inconsistent sizes".into());
        }
        self.f.copy_from_slice(f);
        for (d, &v) in self.bl.iter_mut().zip(lo) {
            *d = clamp_inf(v);
        }
        for (d, &v) in self.bu.iter_mut().zip(hi) {
            *d = clamp_inf(v);
        }
        let mask = self.pending | UPDATE_V | UPDATE_D;
        let mut iterations: c_int = 0;
        // SAFETY: the workspace is live; the data arrays have the sizes it was set up with, and
        // `x`/`lam` have n and m entries (checked above).
        let flag = unsafe {
            let u = ltrmpc_daqp_update(self.raw.as_ptr(), &mut *self.problem, mask);
            if u < 0 {
                return Err(format!("update failed: {} ({u})", exit_name(u)));
            }
            ltrmpc_daqp_solve(
                self.raw.as_ptr(),
                x.as_mut_ptr(),
                lam.as_mut_ptr(),
                &mut iterations,
            )
        };
        self.pending = 0;
        Ok((flag, u32::try_from(iterations.max(0)).unwrap_or(0)))
    }
}
