//! The QP-sequence export (`ltrmpc::qp_sequence`, docs/qp-sequence.md): the recorded run is the
//! one the tracking study solves, the file survives a JSON round trip, malformed files are refused
//! with the field named, and the KKT check catches a wrong answer.

use std::sync::{Arc, OnceLock};

use ltrmpc::mpc::{ClarabelLaw, ClarabelSettings, Law, UnconstrainedLaw};
use ltrmpc::qp_sequence::{
    box_kkt_residuals, record_tracking, QpSequence, Recording, SequenceError, StepMethod, FORMAT,
};
use ltrmpc::quadrotor;
use ltrmpc::reference::quadrotor_reference;
use ltrmpc::session::{Prepared, SolverKind};
use ltrmpc::sim::quadrotor_truth;
use ltrmpc::study::{self, TrackingParams};
use ltrmpc::tuning::{self, TunedController, WeightPreset};

fn controller() -> Arc<TunedController> {
    static C: OnceLock<Arc<TunedController>> = OnceLock::new();
    C.get_or_init(|| {
        Arc::new(
            tuning::tune_without_sweep(
                &quadrotor::plant(),
                &quadrotor::spec(WeightPreset::InputDisturbance),
            )
            .expect("quadrotor tunes"),
        )
    })
    .clone()
}

fn params(duration: f64) -> TrackingParams {
    let mut p = TrackingParams::new(quadrotor_truth(), quadrotor_reference(true));
    p.duration = Some(duration);
    p
}

/// 5 s of the aggressive run (84 steps; the first move starts after the 2 s dwell).
fn short_recording() -> &'static Recording {
    static R: OnceLock<Recording> = OnceLock::new();
    R.get_or_init(|| {
        record_tracking(controller(), &params(5.0), SolverKind::ClarabelQp, "short").unwrap()
    })
}

fn field_of(e: SequenceError) -> String {
    match e {
        SequenceError::Invalid(e) => e.field,
        other => panic!("expected an Invalid error, got {other}"),
    }
}

#[test]
fn the_recorded_sequence_is_the_one_the_tracking_study_solves() {
    let mut p = params(8.0);
    p.solvers = vec![SolverKind::ClarabelQp];
    let rep = study::tracking(controller(), &p, &|_, _| true).unwrap();
    let rec = record_tracking(controller(), &p, SolverKind::ClarabelQp, "same").unwrap();
    let run = &rep.runs[0];
    assert_eq!(rec.steps.len(), rep.time.len());
    assert_eq!(rec.sequence.steps.len(), rep.time.len());
    for (k, st) in rec.steps.iter().enumerate() {
        for i in 0..2 {
            // bit for bit: the same session, plant, noise and reference
            assert_eq!(st.u[i], run.u_commanded[i][k], "step {k}, input {i}");
        }
        assert_eq!(st.reference.len(), 100, "the N·p preview");
        let s = &rec.sequence.steps[k];
        assert_eq!(s.k, k);
        assert!(s.x_ours[..2]
            .iter()
            .zip(&st.u)
            .all(|(a, b)| (a - b).abs() <= 1e-12));
        assert_eq!(st.solver_called, s.method == StepMethod::Solver);
    }
    // the run reaches the bounds within 8 s
    assert!(rec
        .sequence
        .steps
        .iter()
        .any(|s| matches!(s.method, StepMethod::Solver | StepMethod::Split)));
    // replaying the recorded law inputs through a fresh law gives the same inputs
    let prep = Prepared::new(controller()).unwrap();
    let mut law = ClarabelLaw::new(prep.qp().clone(), ClarabelSettings::default()).unwrap();
    for (k, st) in rec.steps.iter().enumerate() {
        let out = law.step_owned(&st.x, &st.u_prev, &st.reference).unwrap();
        assert!(
            out.u.iter().zip(&st.u).all(|(a, b)| (a - b).abs() <= 1e-9),
            "step {k}: {:?} vs {:?}",
            out.u,
            st.u
        );
    }
}

#[test]
fn a_sequence_survives_a_json_round_trip() {
    let seq = &short_recording().sequence;
    assert_eq!(seq.format, FORMAT);
    assert_eq!((seq.n_vars, seq.n_inputs, seq.horizon), (100, 2, 50));
    assert_eq!(seq.solver.name, "clarabel");
    seq.validate().unwrap();
    let dir = std::env::temp_dir().join(format!("ltrmpc-qpseq-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("short.json");
    seq.write_json(&path).unwrap();
    let back = QpSequence::read_json(&path).unwrap();
    assert_eq!(&back, seq, "exact round trip (float_roundtrip)");
    // field names of the documented format
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let s0 = &v["steps"][0];
    for f in [
        "k",
        "H",
        "q",
        "lower",
        "upper",
        "x_ours",
        "multipliers",
        "method",
        "status",
        "solver_status",
        "iterations",
        "polished",
        "solver_time_us",
        "step_time_us",
        "h_changed",
        "active",
    ] {
        assert!(s0.get(f).is_some(), "steps[0].{f} missing");
    }
    assert!(v["hessians"][0]["colptr"].is_array());
    assert!(v["solver"]["settings"]["tol_feas"].is_number());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn malformed_sequences_are_refused_with_the_field() {
    let good = short_recording().sequence.clone();
    let mut s = good.clone();
    s.format = "ltrmpc-qp-sequence/0".into();
    assert_eq!(field_of(s.validate().unwrap_err()), "format");
    let mut s = good.clone();
    s.steps[3].q.pop();
    assert_eq!(field_of(s.validate().unwrap_err()), "steps[3].q");
    let mut s = good.clone();
    s.steps[2].x_ours[7] = f64::NAN;
    assert_eq!(field_of(s.validate().unwrap_err()), "steps[2].x_ours[7]");
    let mut s = good.clone();
    s.steps[1].hessian = s.hessians.len();
    assert_eq!(field_of(s.validate().unwrap_err()), "steps[1].H");
    let mut s = good.clone();
    s.steps[0].lower[0] = 2.0;
    assert_eq!(field_of(s.validate().unwrap_err()), "steps[0].lower[0]");
    let mut s = good.clone();
    s.hessians[0].colptr[5] = 1_000_000;
    assert_eq!(field_of(s.validate().unwrap_err()), "hessians[0].colptr");
    let mut s = good.clone();
    let h = &mut s.hessians[0];
    let p = h.colptr[3];
    h.rowval[p] = 9; // below the diagonal of column 3
    assert_eq!(field_of(s.validate().unwrap_err()), "hessians[0].rowval");
    // a file that is not this format
    let dir = std::env::temp_dir().join(format!("ltrmpc-qpseq-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.json");
    std::fs::write(&path, "{\"format\": 1}").unwrap();
    assert!(matches!(
        QpSequence::read_json(&path),
        Err(SequenceError::Json { .. })
    ));
    assert!(matches!(
        QpSequence::read_json(&dir.join("missing.json")),
        Err(SequenceError::Io { .. })
    ));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_kkt_check_catches_a_wrong_answer() {
    let seq = &short_recording().sequence;
    let k = seq
        .steps
        .iter()
        .position(|s| matches!(s.method, StepMethod::Solver | StepMethod::Split) && s.active > 0)
        .expect("a solved step with an active bound");
    let s = &seq.steps[k];
    let h = seq.hessians[s.hessian].to_dense();
    let good = box_kkt_residuals(&h, &s.q, &s.lower, &s.upper, &s.x_ours, &s.multipliers);
    assert!(good.max() <= 1e-9, "{good:?}");
    // a free entry moved: stationarity fails
    let free = (0..seq.n_vars)
        .find(|&i| s.multipliers[i] == 0.0)
        .expect("a free entry");
    let mut w = s.x_ours.clone();
    w[free] += 1e-2;
    let r = box_kkt_residuals(&h, &s.q, &s.lower, &s.upper, &w, &s.multipliers);
    assert!(r.stationarity > 1e-6, "{r:?}");
    // an entry pushed beyond its bound: primal feasibility fails
    let mut w = s.x_ours.clone();
    w[free] = s.upper[free] + 0.1;
    assert!(box_kkt_residuals(&h, &s.q, &s.lower, &s.upper, &w, &s.multipliers).primal > 1e-6);
    // a multiplier on the wrong side: complementarity (and stationarity) fail
    let active = (0..seq.n_vars)
        .find(|&i| s.multipliers[i] != 0.0)
        .expect("an active entry");
    let mut lam = s.multipliers.clone();
    lam[active] = -lam[active];
    let r = box_kkt_residuals(&h, &s.q, &s.lower, &s.upper, &s.x_ours, &lam);
    assert!(r.complementarity > 1e-6 && r.stationarity > 1e-6, "{r:?}");
}

#[test]
fn only_qp_laws_keep_a_qp_record() {
    let prep = Prepared::new(controller()).unwrap();
    let unc = UnconstrainedLaw::new(prep.qp().clone(), true);
    assert!(unc.last_solve().is_none());
    let solver = ClarabelSettings {
        split: false,
        ..ClarabelSettings::default()
    };
    let mut clar = ClarabelLaw::new(prep.qp().clone(), solver).unwrap();
    assert!(clar.last_solve().is_none(), "no step yet");
    let x = vec![0.0; prep.qp().nstates()];
    let r = vec![4.0; 100];
    let out = clar.step_owned(&x, &[0.0, 0.0], &r).unwrap();
    let last = clar.last_solve().unwrap();
    assert!(last.solver_called && !out.info.unconstrained_feasible);
    assert!(last.solver_time_us.is_some_and(|t| t > 0.0));
    assert_eq!(last.solver_status.as_deref(), Some("Solved"));
    let out = clar.step_owned(&x, &[0.0, 0.0], &vec![0.0; 100]).unwrap();
    let last = clar.last_solve().unwrap();
    assert!(out.info.unconstrained_feasible && !last.solver_called);
    assert!(last.solver_time_us.is_none() && last.solver_status.is_none());
    // neither unconstrained law can be recorded
    assert_eq!(
        field_of(
            record_tracking(controller(), &params(1.0), SolverKind::UnconstrainedLs, "x")
                .unwrap_err()
        ),
        "solver"
    );
    let clipped = record_tracking(
        controller(),
        &params(1.0),
        SolverKind::UnconstrainedClipped,
        "x",
    )
    .unwrap_err();
    assert!(
        clipped
            .to_string()
            .contains("unconstrained_clipped is not a QP solver"),
        "{clipped}"
    );
    assert_eq!(field_of(clipped), "solver");
    let mut p = params(1.0);
    p.duration = Some(-1.0);
    assert_eq!(
        field_of(record_tracking(controller(), &p, SolverKind::ClarabelQp, "x").unwrap_err()),
        "duration"
    );
    // bad Clarabel settings for a recording are named as such
    let bad = ltrmpc::mpc::ClarabelSettings {
        tol_feas: -1.0,
        ..ltrmpc::mpc::ClarabelSettings::ipm_only()
    };
    let e = ltrmpc::qp_sequence::record_tracking_with(
        controller(),
        &params(1.0),
        SolverKind::ClarabelQp,
        Some(bad),
        "x",
    )
    .unwrap_err();
    assert!(e.to_string().contains("tol_feas"), "{e}");
    assert_eq!(field_of(e), "clarabel_settings");
}
