//! The per-step products of the MPC layer do not allocate (counted by a global allocator; this
//! file holds a single test so that no other test allocates concurrently on the counted thread).

use ltrmpc::lti::Mat;
use ltrmpc::mpc::{
    expand_reference_into, PredictionModel, RegulatorQp, RegulatorWeights, TrackingQp,
    TrackingWeights,
};

use crate::alloc_count::allocs;

#[test]
fn per_step_products_do_not_allocate() {
    let ts = 0.06;
    let a = Mat::from_row_slice(3, 3, &[1.0, ts, 0.0, 0.0, 1.0, ts, 0.0, -0.2, 0.8]);
    let b = Mat::from_row_slice(3, 2, &[0.0, 0.0, 0.01, 0.0, 0.3, 0.2]);
    let c = Mat::from_row_slice(2, 3, &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    let model = PredictionModel::new(
        a,
        b.clone(),
        b,
        Mat::identity(2, 2),
        c.clone(),
        c.rows(0, 1).into_owned(),
    )
    .unwrap();
    let n_h = 30;
    let tq = TrackingQp::new(&model, &TrackingWeights::paper(1, 2, 1e-2).unwrap(), n_h).unwrap();
    let rq = RegulatorQp::new(
        &model,
        &RegulatorWeights::paper(&model, 1e-2, Mat::identity(3, 3)).unwrap(),
        n_h,
    )
    .unwrap();
    let x = vec![0.1, -0.2, 0.3, 0.05, -0.05];
    let u_prev = vec![0.2, -0.1];
    let mut preview = vec![0.0; n_h];
    let mut out = vec![0.0; 2];
    let mut q = vec![0.0; 2 * n_h];
    let mut sol = vec![0.0; 2 * n_h];
    let mut useq = vec![0.0; 2 * n_h];

    let before = allocs();
    for k in 0..100 {
        let r = [0.01 * k as f64];
        expand_reference_into(&r, &mut preview).unwrap();
        tq.gains().apply(&x, &u_prev, &preview, &mut out).unwrap();
        tq.gains().apply_held(&x, &u_prev, &r, &mut out).unwrap();
        tq.next_input_into(&x, &u_prev, &preview, &mut out).unwrap();
        tq.linear_term_into(&x, &u_prev, &preview, &mut q).unwrap();
        tq.solution_into(&q, &mut sol).unwrap();
        tq.input_map().apply(&sol, &u_prev, &mut useq).unwrap();
        let _ = tq.objective(&sol, &q).unwrap();
        rq.first_move_into(&x, &mut out).unwrap();
        rq.linear_term_into(&x, &mut q).unwrap();
        rq.solution_into(&q, &mut sol).unwrap();
        std::hint::black_box((&out, &sol, &useq));
    }
    let after = allocs();
    assert_eq!(
        after - before,
        0,
        "per-step products allocated {} times",
        after - before
    );
    // the counter does count: building allocates
    let before = allocs();
    std::hint::black_box(
        TrackingQp::new(&model, &TrackingWeights::paper(1, 2, 1e-2).unwrap(), 5).unwrap(),
    );
    assert!(allocs() > before);
}
