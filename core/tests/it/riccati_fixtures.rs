//! CARE and DARE against `fixtures/riccati.json` (scipy and SLICOT via python-control), written by
//! `scripts/fixtures/gen_riccati.py`. Run with `--nocapture` to see the worst errors.

use crate::common;

use common::{load, rel_diff, FixCVec, FixMat};
use ltrmpc::lti::{eigenvalues, Mat};
use ltrmpc::riccati::{care, dare, RiccatiError, RiccatiSolution};
use num_complex::Complex64;
use serde::Deserialize;
use std::collections::HashMap;

#[derive(Debug, Deserialize)]
struct RicFile {
    ts: f64,
    systems: Vec<RicSystem>,
    cases: Vec<RicCase>,
    skipped: Vec<Skipped>,
}

#[derive(Debug, Deserialize)]
struct RicSystem {
    name: String,
    a: FixMat,
    b: FixMat,
    c: FixMat,
    ad: FixMat,
    bd: FixMat,
}

#[derive(Debug, Deserialize)]
struct RicCase {
    name: String,
    system: Option<String>,
    category: String,
    equation: String,
    eps: Option<f64>,
    rho: Option<f64>,
    a: Option<FixMat>,
    b: Option<FixMat>,
    q: Option<FixMat>,
    r: Option<FixMat>,
    x: Option<SymMat>,
    expect_error: Option<String>,
    modes: Option<FixCVec>,
    well_conditioned: bool,
    ref_agreement: Option<f64>,
    ref_residual: Option<f64>,
    cond: Option<f64>,
}

/// A symmetric matrix stored by its upper triangle, row by row.
#[derive(Debug, Deserialize)]
struct SymMat {
    n: usize,
    upper: Vec<f64>,
}

impl SymMat {
    fn mat(&self) -> Mat {
        assert_eq!(
            self.upper.len(),
            self.n * (self.n + 1) / 2,
            "fixture matrix size"
        );
        let mut x = Mat::zeros(self.n, self.n);
        let mut it = self.upper.iter();
        for i in 0..self.n {
            for j in i..self.n {
                let v = *it.next().unwrap();
                x[(i, j)] = v;
                x[(j, i)] = v;
            }
        }
        x
    }
}

#[derive(Debug, Deserialize)]
struct Skipped {
    name: String,
}

/// The data of one equation: (A, B, Q, R).
struct Data {
    a: Mat,
    b: Mat,
    q: Mat,
    r: Mat,
}

struct Fixtures {
    file: RicFile,
    systems: HashMap<String, usize>,
}

impl Fixtures {
    fn load() -> Self {
        let file: RicFile = load("riccati.json");
        assert!((file.ts - 0.1).abs() < 1e-15);
        let systems = file
            .systems
            .iter()
            .enumerate()
            .map(|(i, s)| (s.name.clone(), i))
            .collect();
        Fixtures { file, systems }
    }

    /// Matrices of a system case: Q = CᵀC + eps·I, R = rho·I, as in the generator.
    fn system_data(&self, name: &str, discrete: bool, eps: f64, rho: f64) -> Data {
        let s = &self.file.systems[self.systems[name]];
        let (a, b) = if discrete {
            (s.ad.mat(), s.bd.mat())
        } else {
            (s.a.mat(), s.b.mat())
        };
        let c = s.c.mat();
        let n = a.nrows();
        let q = c.transpose() * &c + Mat::identity(n, n) * eps;
        let r = Mat::identity(b.ncols(), b.ncols()) * rho;
        Data { a, b, q, r }
    }

    fn data(&self, case: &RicCase) -> Data {
        match &case.system {
            Some(name) => self.system_data(
                name,
                case.equation == "dare",
                case.eps.expect("eps"),
                case.rho.expect("rho"),
            ),
            None => Data {
                a: case.a.as_ref().expect("a").mat(),
                b: case.b.as_ref().expect("b").mat(),
                q: case.q.as_ref().expect("q").mat(),
                r: case.r.as_ref().expect("r").mat(),
            },
        }
    }
}

fn solve(equation: &str, d: &Data) -> Result<RiccatiSolution, RiccatiError> {
    match equation {
        "care" => care(&d.a, &d.b, &d.q, &d.r),
        "dare" => dare(&d.a, &d.b, &d.q, &d.r),
        other => panic!("unknown equation {other}"),
    }
}

/// Independent residual of the Riccati equation at X:
/// (‖ℛ‖_F / max(1, ‖X‖_F), ‖ℛ‖_F / Σ‖terms‖_F, Σ‖terms‖_F / max(1, ‖X‖_F)).
///
/// The DARE is evaluated in the closed-loop (Joseph) form `A_clᵀXA_cl + KᵀRK + Q − X` with
/// `K = (R + BᵀXB)⁻¹BᵀXA`, which equals `ℛ(X)` exactly and is stationary in `K`: with `R = 1e-10·I`,
/// `R + BᵀXB` can have a condition number of 1e9 and the textbook form then loses every digit
/// to rounding (checked against a 60-digit evaluation in mpmath for `stable_4`).
fn residuals(equation: &str, d: &Data, x: &Mat) -> (f64, f64, f64) {
    let (res, terms) = if equation == "care" {
        let rinv = d.r.clone().lu().try_inverse().expect("R invertible");
        let xa = x * &d.a;
        let xgx = x * &d.b * &rinv * d.b.transpose() * x;
        let res = &xa + xa.transpose() - &xgx + &d.q;
        (res, d.q.norm() + 2.0 * xa.norm() + xgx.norm())
    } else {
        let k = gain(equation, d, x);
        let acl = &d.a - &d.b * &k;
        let axa = acl.transpose() * x * &acl;
        let krk = k.transpose() * &d.r * &k;
        let res = &axa + &krk + &d.q - x;
        (res, d.q.norm() + axa.norm() + krk.norm() + x.norm())
    };
    let rn = res.norm();
    let xs = x.norm().max(1.0);
    (rn / xs, rn / terms.max(f64::MIN_POSITIVE), terms / xs)
}

/// Componentwise (scale-aware) relative residual `max_ij |ℛ_ij| / Δ_ij`, with `Δ` the first-order
/// change of `ℛ` when every entry of `X` moves by its own magnitude:
/// CARE `Δ = |A_K|ᵀ|X| + |X||A_K| + |Q|`, DARE `Δ = |A_K|ᵀ|X||A_K| + |X| + |Q|` (`A_K = A − BK`,
/// the derivative of `ℛ` being `A_KᵀδX + δXA_K` resp. `A_KᵀδXA_K − δX`), plus `|K|ᵀ|R||K|`.
/// Invariant under diagonal state scaling, and of the order of eps for `X` rounded to double
/// precision; evaluated here in double precision in the closed-loop form, whose rounding error is
/// itself bounded by a modest multiple of eps·Δ.
/// Returns (the residual, ‖Δ‖_F).
fn componentwise_residual(equation: &str, d: &Data, x: &Mat) -> (f64, f64) {
    let abs = |m: &Mat| m.map(f64::abs);
    let k = gain(equation, d, x);
    let acl = &d.a - &d.b * &k;
    let krk = k.transpose() * &d.r * &k;
    let (res, den) = if equation == "care" {
        let xa = x * &acl;
        let res = &xa + xa.transpose() + &krk + &d.q;
        let den = abs(&acl).transpose() * abs(x) + abs(x) * abs(&acl);
        (res, den)
    } else {
        let res = acl.transpose() * x * &acl + &krk + &d.q - x;
        let den = abs(&acl).transpose() * abs(x) * abs(&acl) + abs(x);
        (res, den)
    };
    let den = den + abs(&k).transpose() * abs(&d.r) * abs(&k) + abs(&d.q);
    let cw = res
        .iter()
        .zip(den.iter())
        .map(|(r, dd)| if *r == 0.0 { 0.0 } else { r.abs() / dd })
        .fold(0.0, f64::max);
    (cw, den.norm())
}

/// The gain of the equation at X, computed independently.
fn gain(equation: &str, d: &Data, x: &Mat) -> Mat {
    let (lhs, rhs) = if equation == "care" {
        (d.r.clone(), d.b.transpose() * x)
    } else {
        (
            &d.r + d.b.transpose() * x * &d.b,
            d.b.transpose() * x * &d.a,
        )
    };
    lhs.lu().solve(&rhs).expect("gain equation solvable")
}

fn stable(equation: &str, poles: &[Complex64]) -> bool {
    poles.iter().all(|p| {
        if equation == "care" {
            p.re < 0.0
        } else {
            p.norm() < 1.0
        }
    })
}

/// Checks every property of a returned solution; returns (plain residual, termwise residual)
/// or what is wrong.
fn check_solution(
    equation: &str,
    d: &Data,
    sol: &RiccatiSolution,
    name: &str,
) -> Result<(f64, f64, f64), String> {
    let n = d.a.nrows();
    let fail = |what: String| Err(format!("{name}: {what}"));
    if sol.x.shape() != (n, n) || sol.k.shape() != (d.b.ncols(), n) {
        return fail("wrong shapes".into());
    }
    if (&sol.x - sol.x.transpose()).norm() > 1e-14 * sol.x.norm() {
        return fail("X not symmetric".into());
    }
    let (plain, termwise, scale) = residuals(equation, d, &sol.x);
    let (cw, delta_norm) = componentwise_residual(equation, d, &sol.x);
    if std::env::var("RPRINT").is_ok() {
        println!("RES {name} {plain:e} {termwise:e} {cw:e}");
    }
    // Scale-aware acceptance: relative to max(1, ‖X‖), or entry by entry relative to the
    // magnitudes of the terms (the double-precision evaluation of the former is itself inaccurate
    // for badly scaled data; the latter is not).
    if plain.min(cw) > 1e-10 {
        return fail(format!(
            "residual {plain:e} (relative to max(1, ‖X‖)), {termwise:e} (termwise), {cw:e} (componentwise)"
        ));
    }
    // The reported residual is evaluated more accurately (double-double); ours carries a rounding
    // error bounded by about (n + m)·eps·‖Δ‖_F: the two agree within a factor 10 or that error.
    let level = 4.0 * (n + d.b.ncols() + 2) as f64 * f64::EPSILON * delta_norm
        / sol.x.norm().max(1.0)
        + 1e-15 * scale;
    if sol.residual > 10.0 * plain + level || plain > 10.0 * sol.residual + level {
        return fail(format!("reported residual {:e} vs {plain:e}", sol.residual));
    }
    // K solves S K = V (S = R or R + BᵀXB); its attainable accuracy is about cond(S)·eps.
    let k = gain(equation, d, &sol.x);
    let s = if equation == "care" {
        d.r.clone()
    } else {
        &d.r + d.b.transpose() * &sol.x * &d.b
    };
    let sv = s.singular_values();
    let cond_s = sv.max() / sv.min();
    let kerr = rel_diff(&sol.k, &k);
    if kerr > 1e-12 + 100.0 * cond_s * f64::EPSILON {
        return fail(format!(
            "K inconsistent with X: {kerr:e} (cond(S) = {cond_s:e})"
        ));
    }
    let acl = &d.a - &d.b * &sol.k;
    let poles = eigenvalues(&acl);
    if !stable(equation, &poles) || !stable(equation, &sol.closed_loop_poles) {
        return fail(format!("closed loop unstable: {poles:?}"));
    }
    if sol.closed_loop_poles.len() != n {
        return fail("wrong number of closed-loop poles".into());
    }
    Ok((plain, termwise, cw))
}

/// Panic listing every failure, if any.
fn report_failures(failures: &[String]) {
    for f in failures {
        println!("FAIL {f}");
    }
    assert!(
        failures.is_empty(),
        "{} failures, first: {}",
        failures.len(),
        failures[0]
    );
}

#[derive(Default)]
struct Worst {
    value: f64,
    name: String,
}

impl Worst {
    fn update(&mut self, value: f64, name: &str) {
        if value > self.value || self.name.is_empty() {
            self.value = value;
            self.name = name.to_string();
        }
    }
}

#[test]
fn solutions_agree_with_references_where_well_conditioned() {
    let fx = Fixtures::load();
    let mut worst: HashMap<String, Worst> = HashMap::new();
    let mut count = 0;
    for case in fx.file.cases.iter().filter(|c| c.well_conditioned) {
        let Some(xref) = &case.x else { continue };
        let d = fx.data(case);
        let sol = solve(&case.equation, &d)
            .unwrap_or_else(|e| panic!("{}: unexpected error: {e}", case.name));
        let err = rel_diff(&sol.x, &xref.mat());
        let key = format!("{} {}", case.equation, case.category);
        worst.entry(key).or_default().update(err, &case.name);
        assert!(
            err <= 1e-8,
            "{}: relative difference {err:e} to the reference (cond {:?}, refs agree to {:?})",
            case.name,
            case.cond,
            case.ref_agreement
        );
        count += 1;
    }
    assert!(count > 800, "only {count} well-conditioned cases");
    let mut keys: Vec<_> = worst.keys().cloned().collect();
    keys.sort();
    println!("worst relative difference to the reference, well-conditioned cases ({count}):");
    for k in keys {
        let w = &worst[&k];
        println!("  {k:28} {:.2e}  ({})", w.value, w.name);
    }
}

#[test]
fn residual_and_closed_loop_everywhere() {
    let fx = Fixtures::load();
    let mut worst_plain: HashMap<String, Worst> = HashMap::new();
    let mut worst_termwise = Worst::default();
    let mut worst_cw = Worst::default();
    let mut worst_ref = Worst::default();
    let mut failures = Vec::new();
    let mut count = 0;
    for case in fx.file.cases.iter().filter(|c| c.expect_error.is_none()) {
        let d = fx.data(case);
        let sol = match solve(&case.equation, &d) {
            Ok(sol) => sol,
            Err(e) => {
                failures.push(format!("{}: unexpected error: {e}", case.name));
                continue;
            }
        };
        let (plain, termwise, cw) = match check_solution(&case.equation, &d, &sol, &case.name) {
            Ok(v) => v,
            Err(f) => {
                failures.push(f);
                continue;
            }
        };
        let key = match case.rho {
            Some(rho) => format!("{} rho={rho:e}", case.equation),
            None => format!("{} constructed", case.equation),
        };
        worst_plain
            .entry(key)
            .or_default()
            .update(plain, &case.name);
        worst_termwise.update(termwise, &case.name);
        worst_cw.update(cw, &case.name);
        // Against the (possibly inaccurate) reference: within its own first-order error bound.
        if let (Some(xref), Some(cond), Some(res)) = (&case.x, case.cond, case.ref_residual) {
            let err = rel_diff(&sol.x, &xref.mat());
            let bound = 1e-8 + 10.0 * cond * res + case.ref_agreement.unwrap_or(0.0);
            worst_ref.update(err / bound, &case.name);
            if err > bound {
                failures.push(format!(
                    "{}: relative difference {err:e} beyond the reference's accuracy {bound:e}",
                    case.name
                ));
            }
        }
        count += 1;
    }
    println!("worst residual ‖ℛ‖/max(1,‖X‖) over {count} solved cases:");
    let mut keys: Vec<_> = worst_plain.keys().cloned().collect();
    keys.sort();
    for k in keys {
        let w = &worst_plain[&k];
        println!("  {k:22} {:.2e}  ({})", w.value, w.name);
    }
    println!(
        "worst termwise residual ‖ℛ‖/Σ‖terms‖: {:.2e} ({})",
        worst_termwise.value, worst_termwise.name
    );
    println!(
        "worst componentwise residual: {:.2e} ({})",
        worst_cw.value, worst_cw.name
    );
    println!(
        "worst difference to the reference / its error bound: {:.2e} ({})",
        worst_ref.value, worst_ref.name
    );
    report_failures(&failures);
    assert!(count > 1200, "only {count} cases");
}

#[test]
fn cheap_control_r_1e_minus_10_works() {
    let fx = Fixtures::load();
    let mut count = 0;
    let mut worst = Worst::default();
    let mut worst_cw = Worst::default();
    let mut failures = Vec::new();
    for case in fx
        .file
        .cases
        .iter()
        .filter(|c| c.expect_error.is_none() && c.rho == Some(1e-10))
    {
        let d = fx.data(case);
        count += 1;
        match solve(&case.equation, &d) {
            Ok(sol) => match check_solution(&case.equation, &d, &sol, &case.name) {
                Ok((plain, _, cw)) => {
                    worst.update(plain, &case.name);
                    worst_cw.update(cw, &case.name);
                }
                Err(f) => failures.push(f),
            },
            Err(e) => failures.push(format!("{}: unexpected error: {e}", case.name)),
        }
    }
    println!(
        "R = 1e-10 I: {count} cases, worst residual {:.2e} ({}), worst componentwise {:.2e} ({})",
        worst.value, worst.name, worst_cw.value, worst_cw.name
    );
    report_failures(&failures);
    assert!(count >= 130, "only {count} cheap-control cases");
}

#[test]
fn cases_the_references_reject_are_solved_or_refused_cleanly() {
    // Cases where scipy and SLICOT both fail on structurally solvable data: we either return a
    // verified solution or an error, never an unverified matrix.
    let fx = Fixtures::load();
    for sk in &fx.file.skipped {
        let parts: Vec<&str> = sk.name.split('/').collect();
        let eps: f64 = parts[2].trim_start_matches("eps=").parse().unwrap();
        let rho: f64 = parts[3].trim_start_matches("rho=").parse().unwrap();
        let d = fx.system_data(parts[0], parts[1] == "dare", eps, rho);
        match solve(parts[1], &d) {
            Ok(sol) => {
                let (plain, termwise, cw) = check_solution(parts[1], &d, &sol, &sk.name).unwrap();
                println!(
                    "{}: solved, residual {plain:.2e} / termwise {termwise:.2e} / componentwise {cw:.2e}",
                    sk.name
                );
            }
            Err(e) => println!("{}: refused: {e}", sk.name),
        }
    }
}

#[test]
fn textbook_cases_match_published_values() {
    let fx = Fixtures::load();
    let mut count = 0;
    for case in fx
        .file
        .cases
        .iter()
        .filter(|c| c.system.is_none() && c.category == "textbook")
    {
        let d = fx.data(case);
        let sol = solve(&case.equation, &d).unwrap();
        let err = rel_diff(&sol.x, &case.x.as_ref().unwrap().mat());
        assert!(err <= 1e-12, "{}: {err:e}", case.name);
        count += 1;
    }
    assert!(count >= 9);
    // The double integrator: K = [1, √3] (Q = I, R = 1).
    let a = Mat::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]);
    let b = Mat::from_row_slice(2, 1, &[0.0, 1.0]);
    let sol = care(&a, &b, &Mat::identity(2, 2), &Mat::identity(1, 1)).unwrap();
    assert!((sol.k[(0, 0)] - 1.0).abs() < 1e-13 && (sol.k[(0, 1)] - 3f64.sqrt()).abs() < 1e-13);
}

#[test]
fn error_cases_return_the_right_variant() {
    let fx = Fixtures::load();
    let mut count = 0;
    for case in fx.file.cases.iter().filter(|c| c.expect_error.is_some()) {
        let d = fx.data(case);
        let err = solve(&case.equation, &d).expect_err(&case.name);
        let expected = case.expect_error.as_deref().unwrap();
        let (modes, discrete) = match (&err, expected) {
            (RiccatiError::NotStabilizable { modes, discrete }, "not_stabilizable") => {
                (modes.clone(), *discrete)
            }
            (RiccatiError::NotDetectable { modes, discrete }, "not_detectable") => {
                (modes.clone(), *discrete)
            }
            _ => panic!("{}: expected {expected}, got {err:?}", case.name),
        };
        assert_eq!(discrete, case.equation == "dare", "{}", case.name);
        let want = case.modes.as_ref().unwrap().values();
        for w in &want {
            assert!(
                modes
                    .iter()
                    .any(|m| (m - w).norm() <= 1e-6 * w.norm().max(1.0)),
                "{}: expected mode {w} in {modes:?}",
                case.name
            );
        }
        println!("{}: {err}", case.name);
        count += 1;
    }
    assert!(count >= 10, "only {count} error cases");
}

#[test]
fn non_finite_inputs_are_errors() {
    let fx = Fixtures::load();
    let case = fx
        .file
        .cases
        .iter()
        .find(|c| c.system.as_deref() == Some("quadrotor") && c.expect_error.is_none())
        .unwrap();
    for eq in ["care", "dare"] {
        for which in 0..4 {
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let mut d = fx.data(case);
                let m = match which {
                    0 => &mut d.a,
                    1 => &mut d.b,
                    2 => &mut d.q,
                    _ => &mut d.r,
                };
                m[(0, 0)] = bad;
                match solve(eq, &d) {
                    Err(RiccatiError::NonFinite { .. }) => {}
                    other => panic!("{eq}, matrix {which}, {bad}: {other:?}"),
                }
            }
        }
    }
}

#[test]
fn solve_times() {
    // Not a benchmark: rough figures for the report, printed with --nocapture.
    let fx = Fixtures::load();
    let time = |eq: &str, d: &Data, reps: usize| {
        let t0 = std::time::Instant::now();
        for _ in 0..reps {
            solve(eq, d).unwrap();
        }
        t0.elapsed().as_secs_f64() / reps as f64 * 1e6
    };
    for eq in ["care", "dare"] {
        let d = fx.system_data("quadrotor", eq == "dare", 1e-4, 1e-3);
        println!(
            "quadrotor (n = 6) {eq}: {:.0} µs per solve",
            time(eq, &d, 50)
        );
        let (mut worst, mut name) = (0.0, String::new());
        for s in fx
            .file
            .systems
            .iter()
            .filter(|s| s.name.starts_with("mimo"))
        {
            let d = fx.system_data(&s.name, eq == "dare", 1e-4, 1e-3);
            let t = time(eq, &d, 3);
            if t > worst {
                (worst, name) = (t, format!("{} (n = {})", s.name, d.a.nrows()));
            }
        }
        println!("slowest MIMO {eq}: {worst:.0} µs per solve, {name}");
    }
}
