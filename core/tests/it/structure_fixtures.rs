//! Structural LTI operations against python-control / slycot (`fixtures/structure.json`, written
//! by `scripts/fixtures/gen_structure.py`): minimal realisation orders and transfer values,
//! staircase and Kalman dimensions, invariant zeros, connections, transfer-matrix realisation,
//! and error handling of malformed inputs.

use crate::common;

use common::{load, systems, FixCVec, FixMat, FixSystem};
use ltrmpc::lti::{
    append, controllable_staircase, feedback, hstack, kalman_decomposition, minreal, negate,
    parallel, series, vstack, zeros, Domain, LtiError, Mat, StateSpace, TransferMatrix,
};
use nalgebra::DMatrix;
use num_complex::Complex64;
use serde::Deserialize;
use std::collections::HashMap;

type CMat = DMatrix<Complex64>;

#[derive(Debug, Deserialize)]
struct FixCMat {
    rows: usize,
    cols: usize,
    re: Vec<f64>,
    im: Vec<f64>,
}

impl FixCMat {
    fn mat(&self) -> CMat {
        assert_eq!(self.re.len(), self.rows * self.cols);
        CMat::from_fn(self.rows, self.cols, |i, j| {
            let k = i * self.cols + j;
            Complex64::new(self.re[k], self.im[k])
        })
    }
}

#[derive(Debug, Deserialize)]
struct SysEntry {
    name: String,
    minreal_order: usize,
    ctrb_order: usize,
    obsv_order: usize,
    obsv_consistent: bool,
    zeros: FixCVec,
    pc_zeros: FixCVec,
    pc_zeros_agree: bool,
    values: Vec<FixCMat>,
}

#[derive(Debug, Deserialize)]
struct ExtraSystem {
    name: String,
    a: FixMat,
    b: FixMat,
    c: FixMat,
    d: FixMat,
    minreal_order: usize,
    zeros: FixCVec,
    values: Vec<FixCMat>,
}

#[derive(Debug, Deserialize)]
struct ConnEntry {
    kind: String,
    g1: String,
    g2: String,
    nstates: usize,
    zeros: Option<FixCVec>,
    values: Vec<FixCMat>,
}

#[derive(Debug, Deserialize)]
struct TfEntry {
    name: String,
    dt: Option<f64>,
    num: Vec<Vec<Vec<f64>>>,
    den: Vec<Vec<Vec<f64>>>,
    order: usize,
    pc_order: usize,
    zeros: FixCVec,
    values: Vec<FixCMat>,
    textbook_zeros: Option<Vec<f64>>,
    textbook_order: Option<usize>,
}

#[derive(Debug, Deserialize)]
struct Structure {
    points: FixCVec,
    systems: Vec<SysEntry>,
    extra_systems: Vec<ExtraSystem>,
    connections: Vec<ConnEntry>,
    tfs: Vec<TfEntry>,
}

fn fixture() -> Structure {
    load("structure.json")
}

fn system_map() -> HashMap<String, FixSystem> {
    systems().into_iter().map(|s| (s.name.clone(), s)).collect()
}

/// `G(s) = C (sI − A)⁻¹ B + D` by a dense complex LU solve.
fn transfer(sys: &StateSpace, s: Complex64) -> CMat {
    let n = sys.nstates();
    let c = |m: &Mat| m.map(|v| Complex64::new(v, 0.0));
    let mut g = c(&sys.d);
    if n > 0 {
        let si = CMat::identity(n, n) * s - c(&sys.a);
        let x = si
            .lu()
            .solve(&c(&sys.b))
            .expect("evaluation point is not a pole");
        g += c(&sys.c) * x;
    }
    g
}

/// ‖a − b‖_F / max(‖b‖_F, 1e-300).
fn crel(a: &CMat, b: &CMat) -> f64 {
    assert_eq!(a.shape(), b.shape(), "shapes differ");
    (a - b).norm() / b.norm().max(1e-300)
}

/// Worst relative transfer error of `sys` against reference values at the fixture points.
fn worst_value_error(sys: &StateSpace, points: &[Complex64], refs: &[FixCMat]) -> f64 {
    points
        .iter()
        .zip(refs)
        .map(|(&s, r)| crel(&transfer(sys, s), &r.mat()))
        .fold(0.0, f64::max)
}

/// Match two sets of complex numbers one to one: the worst `|a − b| / max(1, |b|)` over an
/// optimal-enough greedy pairing (each reference zero takes its nearest unused computed zero).
fn set_distance(ours: &[Complex64], reference: &[Complex64]) -> Option<f64> {
    if ours.len() != reference.len() {
        return None;
    }
    let mut used = vec![false; ours.len()];
    let mut worst: f64 = 0.0;
    let mut order: Vec<usize> = (0..reference.len()).collect();
    // match the best-separated reference values first
    order.sort_by(|&i, &j| reference[i].norm().total_cmp(&reference[j].norm()));
    for i in order {
        let z = reference[i];
        let (k, d) = ours
            .iter()
            .enumerate()
            .filter(|(k, _)| !used[*k])
            .map(|(k, w)| (k, (w - z).norm() / z.norm().max(1.0)))
            .min_by(|a, b| a.1.total_cmp(&b.1))?;
        used[k] = true;
        worst = worst.max(d);
    }
    Some(worst)
}

fn unitary_error(t: &Mat) -> f64 {
    (t.transpose() * t - Mat::identity(t.nrows(), t.ncols())).amax()
}

#[test]
fn minreal_orders_and_values_match_python_control() {
    let fx = fixture();
    let sys = system_map();
    let points = fx.points.values();
    let mut worst: f64 = 0.0;
    for e in &fx.systems {
        let g = sys[&e.name].ss();
        let r = minreal(&g, None).unwrap();
        assert_eq!(r.nstates(), e.minreal_order, "{}: minreal order", e.name);
        let err = worst_value_error(&r, &points, &e.values);
        assert!(
            err <= 1e-8,
            "{}: reduced transfer differs by {err:.3e}",
            e.name
        );
        // the original realisation agrees with python-control's evaluation too
        let err0 = worst_value_error(&g, &points, &e.values);
        assert!(err0 <= 1e-10, "{}: evaluator differs by {err0:.3e}", e.name);
        // a minimal realisation is its own minimal realisation
        assert_eq!(
            minreal(&r, None).unwrap().nstates(),
            r.nstates(),
            "{}",
            e.name
        );
        worst = worst.max(err);
    }
    for e in &fx.extra_systems {
        let g = StateSpace::ss(e.a.mat(), e.b.mat(), e.c.mat(), e.d.mat()).unwrap();
        let r = minreal(&g, None).unwrap();
        assert_eq!(r.nstates(), e.minreal_order, "{}: minreal order", e.name);
        let err = worst_value_error(&r, &points, &e.values);
        assert!(
            err <= 1e-8,
            "{}: reduced transfer differs by {err:.3e}",
            e.name
        );
        worst = worst.max(err);
    }
    println!("minreal: worst relative transfer error {worst:.3e}");
}

#[test]
fn staircase_and_kalman_dimensions_match_slycot() {
    let fx = fixture();
    let sys = system_map();
    let points = fx.points.values();
    let mut worst_orth: f64 = 0.0;
    let mut worst_val: f64 = 0.0;
    let mut inconsistent = 0;
    let mut worst_scaled: f64 = 0.0;
    for e in &fx.systems {
        let g = sys[&e.name].ss();
        let n = g.nstates();
        let st = controllable_staircase(&g.a, &g.b, 0.0).unwrap();
        assert_eq!(st.ncont, e.ctrb_order, "{}: controllable dimension", e.name);
        assert_eq!(st.blocks.iter().sum::<usize>(), st.ncont, "{}", e.name);
        worst_orth = worst_orth.max(unitary_error(&st.z));
        let back = st.z.transpose() * &g.a * &st.z;
        assert!(
            (back - &st.a).amax() <= 1e-12 * g.a.amax().max(1.0),
            "{}",
            e.name
        );
        assert_eq!(
            st.a.view((st.ncont, 0), (n - st.ncont, st.ncont)).amax(),
            0.0,
            "{}: uncontrollable block couples back",
            e.name
        );
        if st.ncont < n {
            assert_eq!(st.b.rows(st.ncont, n - st.ncont).amax(), 0.0, "{}", e.name);
        }

        let kd = kalman_decomposition(&g).unwrap();
        assert_eq!(kd.n_co + kd.n_cuo + kd.n_uco + kd.n_ucuo, n, "{}", e.name);
        assert_eq!(kd.n_co + kd.n_cuo, e.ctrb_order, "{}: controllable", e.name);
        if e.obsv_consistent {
            assert_eq!(kd.n_co + kd.n_uco, e.obsv_order, "{}: observable", e.name);
        } else {
            inconsistent += 1;
        }
        assert_eq!(kd.n_co, e.minreal_order, "{}: minimal part", e.name);
        worst_orth = worst_orth.max(unitary_error(&kd.t));
        let m = kd.minimal().unwrap();
        let err = worst_value_error(&m, &points, &e.values)
            .max(worst_value_error(&kd.system, &points, &e.values));
        if e.name.starts_with("badly_scaled") {
            // κ(sI − A) reaches 1e16 here: in orthogonal coordinates the evaluation itself
            // loses up to κ·ε (the original coordinates keep it at 1e-14)
            assert!(err <= 1e-6, "{}: kalman transfer error {err:.3e}", e.name);
            worst_scaled = worst_scaled.max(err);
        } else {
            worst_val = worst_val.max(err);
        }
    }
    // slycot's full-system observable order contradicts its own minimal order on
    // nonminimal_5 and nonminimal_6 only (see gen_structure.py)
    assert!(
        inconsistent <= 2,
        "{inconsistent} systems without an observable-order reference"
    );
    assert!(worst_orth < 1e-12, "orthogonality {worst_orth:.3e}");
    assert!(worst_val <= 1e-8, "kalman transfer error {worst_val:.3e}");
    println!(
        "staircase/kalman: orthogonality {worst_orth:.3e}, transfer error {worst_val:.3e} \
         (badly scaled: {worst_scaled:.3e})"
    );
}

#[test]
fn zeros_match_slycot_ab08nd() {
    let fx = fixture();
    let sys = system_map();
    let mut worst: f64 = 0.0;
    let mut worst_name = String::new();
    let mut unbalanced_off = 0;
    for e in &fx.systems {
        let g = sys[&e.name].ss();
        let z = zeros(&g).unwrap();
        let reference = e.zeros.values();
        let d = set_distance(&z, &reference).unwrap_or_else(|| {
            panic!(
                "{}: {} zeros, python-control has {}: {z:?} vs {reference:?}",
                e.name,
                z.len(),
                reference.len()
            )
        });
        assert!(
            d <= 1e-6,
            "{}: zeros differ by {d:.3e}: {z:?} vs {reference:?}",
            e.name
        );
        if e.pc_zeros_agree {
            // python-control's own zeros() (ab08nd without balancing) where it is accurate
            let d2 = set_distance(&z, &e.pc_zeros.values()).expect("zero count");
            assert!(
                d2 <= 1e-6,
                "{}: python-control zeros differ by {d2:.3e}",
                e.name
            );
        } else {
            unbalanced_off += 1;
        }
        if d > worst {
            worst = d;
            worst_name = e.name.clone();
        }
    }
    for e in &fx.extra_systems {
        let g = StateSpace::ss(e.a.mat(), e.b.mat(), e.c.mat(), e.d.mat()).unwrap();
        let z = zeros(&g).unwrap();
        let reference = e.zeros.values();
        let d = set_distance(&z, &reference)
            .unwrap_or_else(|| panic!("{}: zeros {z:?} vs {reference:?}", e.name));
        assert!(d <= 1e-6, "{}: zeros differ by {d:.3e}", e.name);
        if d > worst {
            worst = d;
            worst_name = e.name.clone();
        }
    }
    // ab08nd without balancing is off on three badly scaled systems (see gen_structure.py)
    assert!(unbalanced_off <= 3, "{unbalanced_off}");
    println!("zeros: worst relative distance {worst:.3e} ({worst_name})");
}

#[test]
fn connections_match_python_control() {
    let fx = fixture();
    let sys = system_map();
    let points = fx.points.values();
    let mut worst: HashMap<String, f64> = HashMap::new();
    let mut worst_zero: f64 = 0.0;
    let (mut with_zeros, mut unclear) = (0, 0);
    for e in &fx.connections {
        let (g1, g2) = (sys[&e.g1].ss(), sys[&e.g2].ss());
        let c = match e.kind.as_str() {
            "series" => series(&g1, &g2),
            "parallel" => parallel(&g1, &g2),
            "feedback_neg" => feedback(&g1, &g2, -1.0),
            "feedback_pos" => feedback(&g1, &g2, 1.0),
            "append" => append(&g1, &g2),
            other => panic!("unknown connection {other}"),
        }
        .unwrap();
        assert_eq!(c.nstates(), e.nstates);
        let err = worst_value_error(&c, &points, &e.values);
        assert!(err <= 1e-8, "{} {} {}: {err:.3e}", e.kind, e.g1, e.g2);
        // same state equations up to the order of the states: the same invariant zeros
        let z = zeros(&c).unwrap();
        match &e.zeros {
            Some(reference) => {
                let dz = set_distance(&z, &reference.values())
                    .unwrap_or_else(|| panic!("{} {} {}: zeros {z:?}", e.kind, e.g1, e.g2));
                assert!(
                    dz <= 1e-6,
                    "{} {} {}: zeros differ by {dz:.3e}",
                    e.kind,
                    e.g1,
                    e.g2
                );
                worst_zero = worst_zero.max(dz);
                with_zeros += 1;
            }
            None => unclear += 1,
        }
        let w = worst.entry(e.kind.clone()).or_insert(0.0);
        *w = w.max(err);
    }
    for kind in [
        "series",
        "parallel",
        "feedback_neg",
        "feedback_pos",
        "append",
    ] {
        assert!(worst.contains_key(kind), "no {kind} case in the fixture");
    }
    // ab08nd's rank decisions depend on the tolerance for a few (see gen_structure.py)
    assert!(
        unclear <= 6 && with_zeros >= 80,
        "{with_zeros} with zeros, {unclear} without"
    );
    println!(
        "connections: worst relative errors {worst:?}, zeros {worst_zero:.3e} \
         ({with_zeros} compared, {unclear} without a clear reference)"
    );
}

#[test]
fn stacking_and_negation_match_python_control_values() {
    let fx = fixture();
    let sys = system_map();
    let points = fx.points.values();
    let by_name: HashMap<&str, &SysEntry> =
        fx.systems.iter().map(|e| (e.name.as_str(), e)).collect();
    let names: Vec<&str> = fx.systems.iter().map(|e| e.name.as_str()).collect();
    let mut worst: f64 = 0.0;
    let mut count = 0;
    for (i, a) in names.iter().enumerate() {
        // a few partners each, deterministic
        for b in names.iter().skip(i).step_by(7) {
            let (g1, g2) = (sys[*a].ss(), sys[*b].ss());
            let (r1, r2) = (&by_name[a].values, &by_name[b].values);
            if g1.ninputs() == g2.ninputs() {
                let v = vstack(&g1, &g2).unwrap();
                for (k, &s) in points.iter().enumerate() {
                    let (x, y) = (r1[k].mat(), r2[k].mat());
                    let mut want = CMat::zeros(x.nrows() + y.nrows(), x.ncols());
                    want.rows_mut(0, x.nrows()).copy_from(&x);
                    want.rows_mut(x.nrows(), y.nrows()).copy_from(&y);
                    worst = worst.max(crel(&transfer(&v, s), &want));
                }
                count += 1;
            } else {
                assert!(matches!(vstack(&g1, &g2), Err(LtiError::Invalid { .. })));
            }
            if g1.noutputs() == g2.noutputs() {
                let h = hstack(&g1, &g2).unwrap();
                for (k, &s) in points.iter().enumerate() {
                    let (x, y) = (r1[k].mat(), r2[k].mat());
                    let mut want = CMat::zeros(x.nrows(), x.ncols() + y.ncols());
                    want.columns_mut(0, x.ncols()).copy_from(&x);
                    want.columns_mut(x.ncols(), y.ncols()).copy_from(&y);
                    worst = worst.max(crel(&transfer(&h, s), &want));
                }
                count += 1;
            } else {
                assert!(matches!(hstack(&g1, &g2), Err(LtiError::Invalid { .. })));
            }
        }
        let g = sys[*a].ss();
        let neg = negate(&g).unwrap();
        for (k, &s) in points.iter().enumerate() {
            let want = -by_name[a].values[k].mat();
            worst = worst.max(crel(&transfer(&neg, s), &want));
        }
    }
    assert!(count > 50, "too few stacking cases: {count}");
    assert!(worst <= 1e-10, "stacking error {worst:.3e}");
    println!("stacking/negation: {count} cases, worst relative error {worst:.3e}");
}

fn tf_of(e: &TfEntry) -> TransferMatrix {
    let domain = match e.dt {
        None => Domain::Continuous,
        Some(ts) => Domain::Discrete { ts },
    };
    TransferMatrix::from_coeffs(&e.num, &e.den, domain).unwrap()
}

#[test]
fn transfer_matrix_realisations_are_minimal_and_match() {
    let fx = fixture();
    let points = fx.points.values();
    let mut worst_val: f64 = 0.0;
    let mut worst_eval: f64 = 0.0;
    let mut worst_zero: f64 = 0.0;
    let mut pc_not_minimal = Vec::new();
    for e in &fx.tfs {
        let g = tf_of(e);
        for (k, &s) in points.iter().enumerate() {
            worst_eval = worst_eval.max(crel(&g.eval(s), &e.values[k].mat()));
        }
        let r = g.realize().unwrap();
        assert_eq!(r.nstates(), e.order, "{}: realisation order", e.name);
        if e.pc_order != e.order {
            // python-control's minreal(ss(tf)) is not minimal there (see gen_structure.py)
            pc_not_minimal.push(e.name.clone());
        }
        assert_eq!(r.domain, g.domain(), "{}: domain", e.name);
        assert_eq!((r.noutputs(), r.ninputs()), (g.noutputs(), g.ninputs()));
        // minimal: nothing left to remove
        assert_eq!(minreal(&r, None).unwrap().nstates(), e.order, "{}", e.name);
        let kd = kalman_decomposition(&r).unwrap();
        assert_eq!(kd.n_co, e.order, "{}: not minimal", e.name);
        let err = worst_value_error(&r, &points, &e.values);
        assert!(
            err <= 1e-8,
            "{}: realised transfer differs by {err:.3e}",
            e.name
        );
        worst_val = worst_val.max(err);
        let z = zeros(&r).unwrap();
        let d = set_distance(&z, &e.zeros.values())
            .unwrap_or_else(|| panic!("{}: zeros {z:?} vs {:?}", e.name, e.zeros.values()));
        assert!(d <= 1e-6, "{}: zeros differ by {d:.3e}", e.name);
        worst_zero = worst_zero.max(d);
        if let (Some(tz), Some(to)) = (&e.textbook_zeros, e.textbook_order) {
            // published numbers (Skogestad & Postlethwaite 2005), see gen_structure.py
            assert_eq!(r.nstates(), to, "{}: textbook McMillan degree", e.name);
            let tzc: Vec<Complex64> = tz.iter().map(|&v| Complex64::new(v, 0.0)).collect();
            let d = set_distance(&z, &tzc).expect("textbook zero count");
            assert!(d <= 1e-8, "{}: textbook zeros {d:.3e}", e.name);
        }
    }
    assert!(worst_eval <= 1e-13, "tf evaluation {worst_eval:.3e}");
    assert!(pc_not_minimal.len() <= 1, "{pc_not_minimal:?}");
    assert!(fx.tfs.len() >= 20);
    println!(
        "tf: eval error {worst_eval:.3e}, realisation transfer error {worst_val:.3e}, \
         zeros {worst_zero:.3e}; python-control not minimal on {pc_not_minimal:?}"
    );
}

#[test]
fn malformed_inputs_are_errors_not_panics() {
    let sys = system_map();
    let g = sys["with_feedthrough"].ss();
    let mut nan = g.clone();
    nan.a[(0, 1)] = f64::NAN;
    let mut inf = g.clone();
    inf.c[(1, 0)] = f64::INFINITY;
    let mut badshape = g.clone();
    badshape.b = Mat::zeros(3, 2);
    for bad in [&nan, &inf, &badshape] {
        assert!(minreal(bad, None).is_err());
        assert!(zeros(bad).is_err());
        assert!(kalman_decomposition(bad).is_err());
        assert!(series(bad, &g).is_err());
        assert!(series(&g, bad).is_err());
        assert!(parallel(bad, &g).is_err());
        assert!(feedback(&g, bad, -1.0).is_err());
        assert!(append(bad, &g).is_err());
        assert!(vstack(&g, bad).is_err());
        assert!(hstack(bad, &g).is_err());
        assert!(negate(bad).is_err());
    }
    assert!(matches!(
        controllable_staircase(&g.a, &Mat::zeros(3, 1), 0.0),
        Err(LtiError::Shape { .. })
    ));
    assert!(controllable_staircase(&nan.a, &g.b, 0.0).is_err());
    assert!(minreal(&g, Some(f64::NAN)).is_err());
    assert!(minreal(&g, Some(-1.0)).is_err());
    assert!(feedback(&g, &g, f64::NAN).is_err());
    // domain mismatch
    let gd = StateSpace::dss(g.a.clone(), g.b.clone(), g.c.clone(), g.d.clone(), 0.05).unwrap();
    assert!(matches!(series(&g, &gd), Err(LtiError::DomainMismatch(..))));
    assert!(matches!(
        feedback(&g, &gd, -1.0),
        Err(LtiError::DomainMismatch(..))
    ));
    let gd2 = StateSpace::dss(g.a.clone(), g.b.clone(), g.c.clone(), g.d.clone(), 0.1).unwrap();
    assert!(matches!(
        parallel(&gd, &gd2),
        Err(LtiError::DomainMismatch(..))
    ));
    // transfer matrices
    let c = Domain::Continuous;
    let ok = vec![vec![1.0]];
    assert!(
        TransferMatrix::from_coeffs(&[vec![vec![f64::NAN]]], &[vec![vec![1.0, 1.0]]], c).is_err()
    );
    assert!(
        TransferMatrix::from_coeffs(&[vec![vec![1.0]]], &[vec![vec![f64::INFINITY, 1.0]]], c)
            .is_err()
    );
    assert!(TransferMatrix::from_coeffs(&[vec![vec![1.0, 0.0]]], &[vec![vec![1.0]]], c).is_err());
    assert!(TransferMatrix::from_coeffs(&[vec![vec![1.0]]], &[vec![vec![0.0, 0.0]]], c).is_err());
    assert!(TransferMatrix::from_coeffs(&[], &[], c).is_err());
    assert!(TransferMatrix::from_coeffs(&[ok.clone(), vec![]], &[ok.clone(), vec![]], c).is_err());
    let one_row = std::slice::from_ref(&ok);
    assert!(TransferMatrix::from_coeffs(one_row, &[ok.clone(), ok.clone()], c).is_err());
    assert!(TransferMatrix::from_coeffs(one_row, one_row, Domain::Discrete { ts: -1.0 }).is_err());
    assert!(TransferMatrix::from_coeffs(one_row, one_row, c).is_ok());
    // an algebraic loop that is exactly singular: D_g = D_k = I, positive feedback
    let i2 = StateSpace::gain(Mat::identity(2, 2), c).unwrap();
    assert!(matches!(
        feedback(&i2, &i2, 1.0),
        Err(LtiError::Invalid { .. })
    ));
    assert!(feedback(&i2, &i2, -1.0).is_ok());
}

#[test]
fn degenerate_shapes_are_handled() {
    // no states, no inputs or no outputs
    let c = Domain::Continuous;
    let gain = StateSpace::gain(Mat::from_element(2, 3, 1.5), c).unwrap();
    assert_eq!(minreal(&gain, None).unwrap().nstates(), 0);
    assert!(zeros(&gain).unwrap().is_empty());
    assert_eq!(kalman_decomposition(&gain).unwrap().n_co, 0);
    let a = Mat::from_row_slice(2, 2, &[-1.0, 0.3, 0.0, -2.0]);
    let no_input = StateSpace::ss(
        a.clone(),
        Mat::zeros(2, 0),
        Mat::identity(2, 2),
        Mat::zeros(2, 0),
    )
    .unwrap();
    assert_eq!(minreal(&no_input, None).unwrap().nstates(), 0);
    let kd = kalman_decomposition(&no_input).unwrap();
    assert_eq!((kd.n_co, kd.n_uco), (0, 2));
    // x2 is neither controllable nor observable: det [[A - λI, B], [C, 0]] = λ + 2
    let diag = Mat::from_row_slice(2, 2, &[-1.0, 0.0, 0.0, -2.0]);
    let dec = StateSpace::strictly_proper(
        diag,
        Mat::from_row_slice(2, 1, &[1.0, 0.0]),
        Mat::from_row_slice(1, 2, &[1.0, 0.0]),
    )
    .unwrap();
    let z = zeros(&dec).unwrap();
    assert!(
        set_distance(&z, &[Complex64::new(-2.0, 0.0)]).unwrap() < 1e-12,
        "{z:?}"
    );
    let kd = kalman_decomposition(&dec).unwrap();
    assert_eq!((kd.n_co, kd.n_cuo, kd.n_uco, kd.n_ucuo), (1, 0, 0, 1));
    // with B = 0 and C = I nothing drops the rank of [[A - λI], [I]]: no zeros
    let z = zeros(
        &StateSpace::strictly_proper(a.clone(), Mat::zeros(2, 1), Mat::identity(2, 2)).unwrap(),
    )
    .unwrap();
    assert!(z.is_empty(), "{z:?}");
    let no_output =
        StateSpace::ss(a, Mat::identity(2, 1), Mat::zeros(0, 2), Mat::zeros(0, 1)).unwrap();
    assert_eq!(minreal(&no_output, None).unwrap().nstates(), 0);
    // no outputs, B = e₁: x₂ is not reached, [A − λI, B] loses rank at λ = −2 only
    let z = zeros(&no_output).unwrap();
    assert!(
        set_distance(&z, &[Complex64::new(-2.0, 0.0)]).unwrap() < 1e-12,
        "{z:?}"
    );
    let kd = kalman_decomposition(&no_output).unwrap();
    assert_eq!((kd.n_co, kd.n_cuo, kd.n_uco, kd.n_ucuo), (0, 1, 0, 1));
    // no inputs, C = I: [A − λI; I] has full column rank: no zeros
    assert!(zeros(&no_input).unwrap().is_empty());
    // connections with static gains and empty dimensions
    let g0 = StateSpace::gain(Mat::zeros(2, 0), c).unwrap();
    assert_eq!(append(&g0, &gain).unwrap().ninputs(), 3);
    assert!(series(&no_output, &StateSpace::gain(Mat::zeros(1, 0), c).unwrap()).is_ok());
    let k = StateSpace::gain(Mat::from_element(3, 2, 0.1), c).unwrap();
    let loop_ = feedback(&gain, &k, -1.0).unwrap();
    assert_eq!((loop_.noutputs(), loop_.ninputs()), (2, 3));
}
