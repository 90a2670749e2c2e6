//! Allocations per step of the laws (counted by a global allocator; one test in this file so
//! that nothing else allocates on the counted thread). The unconstrained law, the shortcut and
//! the law's own work around a solver call (linear term, shortcut test, polish, mapping) make
//! none; what remains in a QP step is what the solver itself allocates, measured here against
//! a bare Clarabel solve of the same data.

use crate::qp_support;

use clarabel::solver::IPSolver;
use ltrmpc::mpc::{ClarabelLaw, ClarabelSettings, Law, UnconstrainedLaw};
use qp_support::*;

use crate::alloc_count::allocs;

#[test]
fn steps_allocate_only_inside_the_solver() {
    let n_h = 30;
    let qp = quadrotor_qp(n_h, 1e-3);
    // a recorded aggressive run to replay
    let mut recorder = ClarabelLaw::new(qp.clone(), ClarabelSettings::default()).unwrap();
    let recs = simulate(&mut recorder, 120, |_, _, _| {});
    let mut unc = UnconstrainedLaw::new(qp.clone(), true);
    let mut clar = ClarabelLaw::new(qp.clone(), ClarabelSettings::default()).unwrap();
    let mut u = vec![0.0; 2];

    let before = allocs();
    for r in &recs {
        unc.step(&r.x, &r.u_prev, &r.reference, &mut u).unwrap();
        std::hint::black_box(&u);
    }
    assert_eq!(allocs() - before, 0, "the unconstrained law allocated");

    let (mut shortcut_allocs, mut qp_allocs, mut qp_steps) = (0, 0, 0);
    for r in &recs {
        let before = allocs();
        let info = clar.step(&r.x, &r.u_prev, &r.reference, &mut u).unwrap();
        let n = allocs() - before;
        if info.unconstrained_feasible {
            shortcut_allocs += n;
        } else {
            qp_allocs += n;
            qp_steps += 1;
        }
    }
    assert_eq!(shortcut_allocs, 0, "the shortcut path allocated");
    assert!(qp_steps > 20);

    // a bare Clarabel solve of the same kind of problem, for what the solver itself allocates
    let settings = ClarabelSettings::default().solver_settings().unwrap();
    let n = qp.ndecision();
    let p =
        ltrmpc::mpc::Csc::from_dense(&qp.solver_hessian(ltrmpc::mpc::QpVariables::Inputs), true);
    let pc = clarabel::algebra::CscMatrix::new(n, n, p.colptr, p.rowval, p.nzval);
    // [I; −I]
    let a = clarabel::algebra::CscMatrix::new(
        2 * n,
        n,
        (0..=n).map(|j| 2 * j).collect(),
        (0..n).flat_map(|j| [j, n + j]).collect(),
        (0..n).flat_map(|_| [1.0, -1.0]).collect(),
    );
    let b = vec![1.0; 2 * n];
    let mut bare = clarabel::solver::DefaultSolver::new(
        &pc,
        &vec![0.0; n],
        &a,
        &b,
        &[clarabel::solver::SupportedConeT::NonnegativeConeT(2 * n)],
        settings,
    )
    .unwrap();
    let q: Vec<f64> = (0..n).map(|i| 50.0 * ((i as f64) * 0.3).sin()).collect();
    bare.update_q(&q).unwrap();
    let before = allocs();
    bare.solve();
    let bare_allocs = allocs() - before;
    println!(
        "allocations per QP step: law {:.1}, bare Clarabel solve {bare_allocs}",
        qp_allocs as f64 / qp_steps as f64
    );
    // the law adds nothing of its own to what Clarabel allocates in a solve
    assert!(
        qp_allocs <= qp_steps * bare_allocs,
        "law {qp_allocs} over {qp_steps} steps vs {bare_allocs} per bare solve"
    );

    // the counter does count
    let before = allocs();
    std::hint::black_box(ClarabelLaw::new(qp, ClarabelSettings::default()).unwrap());
    assert!(allocs() > before);
}
