//! Discretisation, frequency response and L∞/H∞ norms against scipy / python-control / slycot
//! (`fixtures/c2d.json`, `fixtures/freq.json`, written by `scripts/fixtures/gen_freq.py`).
//! Run with `--nocapture` to see the measured worst-case errors.

use crate::common;

use common::{FixMat, FixSystem};
use ltrmpc::lti::{
    c2d, evalfr, expm, freqresp, hinfnorm, integral_expm, linfnorm, logspace, sigma, zoh,
    C2dMethod, CMat, LtiError, Mat, StateSpace,
};
use num_complex::Complex64;
use serde::Deserialize;
use std::collections::BTreeMap;

#[derive(Deserialize)]
struct C2dFile {
    systems: Vec<C2dSys>,
}

#[derive(Deserialize)]
struct C2dSys {
    name: String,
    expm: FixMat,
    zoh: Vec<ZohRef>,
    tustin: Vec<TustinRef>,
    prewarp: Vec<PrewarpRef>,
    gamma: Vec<GammaRef>,
    /// Badly scaled systems only: scipy's bilinear map of the balanced (exactly similar)
    /// realisation, transformed back.
    #[serde(default)]
    tustin_balanced: Vec<TustinBalRef>,
}

#[derive(Deserialize)]
struct TustinBalRef {
    ts: f64,
    a: FixMat,
    b: FixMat,
    c: FixMat,
    d: FixMat,
}

#[derive(Deserialize)]
struct ZohRef {
    ts: f64,
    a: FixMat,
    b: FixMat,
}

#[derive(Deserialize)]
struct TustinRef {
    ts: f64,
    cond: f64,
    a: FixMat,
    b: FixMat,
    c: FixMat,
    d: FixMat,
}

#[derive(Deserialize)]
struct PrewarpRef {
    ts: f64,
    omega: f64,
    a: FixMat,
    b: FixMat,
    c: FixMat,
    d: FixMat,
}

#[derive(Deserialize)]
struct GammaRef {
    ts: f64,
    g: FixMat,
}

#[derive(Deserialize)]
struct FixCMat {
    rows: usize,
    cols: usize,
    re: Vec<f64>,
    im: Vec<f64>,
}

impl FixCMat {
    fn cmat(&self) -> CMat {
        assert_eq!(self.re.len(), self.rows * self.cols);
        CMat::from_fn(self.rows, self.cols, |i, j| {
            Complex64::new(self.re[i * self.cols + j], self.im[i * self.cols + j])
        })
    }
}

#[derive(Deserialize)]
struct FreqFile {
    systems: Vec<FreqSys>,
}

#[derive(Deserialize)]
struct FreqSys {
    name: String,
    max_real_pole: f64,
    omega: Vec<f64>,
    g: Vec<FixCMat>,
    s0: Cplx,
    g_s0: FixCMat,
    ts_d: f64,
    zoh_a: FixMat,
    zoh_b: FixMat,
    omega_d: Vec<f64>,
    g_d: Vec<FixCMat>,
    linf: LinfRef,
    linf_zoh: Vec<LinfZohRef>,
}

#[derive(Deserialize)]
struct Cplx {
    re: f64,
    im: f64,
}

#[derive(Deserialize)]
struct LinfRef {
    infinite: bool,
    norm: Option<f64>,
    peak_frequency: Option<f64>,
    norm_raw: Option<f64>,
}

#[derive(Deserialize)]
struct LinfZohRef {
    infinite: bool,
    norm: Option<f64>,
    peak_frequency: Option<f64>,
    norm_raw: Option<f64>,
    ts: f64,
    a: FixMat,
    b: FixMat,
    max_abs_pole: f64,
}

/// ‖a − b‖_F / ‖b‖_F (0 when both vanish; absolute when only the reference vanishes).
fn rel(a: &Mat, b: &Mat) -> f64 {
    assert_eq!(a.shape(), b.shape());
    let d = (a - b).norm();
    let nb = b.norm();
    if nb == 0.0 {
        d
    } else {
        d / nb
    }
}

fn crel(a: &CMat, b: &CMat) -> f64 {
    assert_eq!(a.shape(), b.shape());
    let d = (a - b).norm();
    let nb = b.norm();
    if nb == 0.0 {
        d
    } else {
        d / nb
    }
}

/// Worst error per (quantity, category), with the system where it occurred.
#[derive(Default)]
struct Worst(BTreeMap<(String, String), (f64, String)>);

impl Worst {
    fn add(&mut self, what: &str, cat: &str, err: f64, who: &str) {
        let e = self
            .0
            .entry((what.to_string(), cat.to_string()))
            .or_insert((0.0, String::new()));
        if err > e.0 || e.1.is_empty() {
            *e = (err, who.to_string());
        }
    }
    fn print(&self, title: &str) {
        println!("\n== {title}: worst relative error per quantity and category ==");
        for ((what, cat), (e, who)) in &self.0 {
            println!("{what:>14} {cat:>15}: {e:9.2e}  ({who})");
        }
    }
    fn max_excluding(&self, what: &str, skip: &[&str]) -> (f64, String) {
        self.0
            .iter()
            .filter(|((w, c), _)| w == what && !skip.contains(&c.as_str()))
            .map(|(_, v)| v.clone())
            .fold((0.0, String::new()), |a, b| if b.0 > a.0 { b } else { a })
    }
    fn max(&self, what: &str) -> (f64, String) {
        self.max_excluding(what, &[])
    }
}

fn by_name() -> BTreeMap<String, FixSystem> {
    common::systems()
        .into_iter()
        .map(|s| (s.name.clone(), s))
        .collect()
}

#[test]
fn discretisation_matches_scipy() {
    let file: C2dFile = common::load("c2d.json");
    let systems = by_name();
    assert_eq!(file.systems.len(), systems.len());
    let mut w = Worst::default();
    for r in &file.systems {
        let fs = &systems[&r.name];
        let cat = fs.category.as_str();
        let sys = fs.ss();
        let e = expm(&sys.a).expect("expm");
        w.add("expm", cat, rel(&e, &r.expm.mat()), &r.name);
        for z in &r.zoh {
            let d = c2d(&sys, z.ts, C2dMethod::Zoh).expect("zoh");
            let who = format!("{} Ts={}", r.name, z.ts);
            w.add("zoh A", cat, rel(&d.a, &z.a.mat()), &who);
            w.add("zoh B", cat, rel(&d.b, &z.b.mat()), &who);
            assert_eq!(d.c, sys.c);
            assert_eq!(d.d, sys.d);
            assert_eq!(d.sample_time(), Some(z.ts));
            // Several held inputs at once: [B, B] gives [B_d, B_d] from the same exponential.
            let mut b2 = Mat::zeros(sys.nstates(), 2 * sys.ninputs());
            b2.columns_mut(0, sys.ninputs()).copy_from(&sys.b);
            b2.columns_mut(sys.ninputs(), sys.ninputs())
                .copy_from(&sys.b);
            let (ad2, bd2) = zoh(&sys.a, &b2, z.ts).expect("zoh block");
            w.add("zoh [B,B]", cat, rel(&ad2, &z.a.mat()), &who);
            w.add(
                "zoh [B,B]",
                cat,
                rel(
                    &bd2.columns(sys.ninputs(), sys.ninputs()).into_owned(),
                    &z.b.mat(),
                ),
                &who,
            );
        }
        for t in &r.tustin {
            let who = format!("{} Ts={} cond={:.1e}", r.name, t.ts, t.cond);
            let d = c2d(&sys, t.ts, C2dMethod::Tustin).expect("tustin");
            for (q, ours, theirs) in [
                ("tustin A", &d.a, &t.a),
                ("tustin B", &d.b, &t.b),
                ("tustin C", &d.c, &t.c),
                ("tustin D", &d.d, &t.d),
            ] {
                w.add(q, cat, rel(ours, &theirs.mat()), &who);
            }
        }
        for t in &r.tustin_balanced {
            let who = format!("{} Ts={}", r.name, t.ts);
            let d = c2d(&sys, t.ts, C2dMethod::Tustin).expect("tustin");
            for (q, ours, theirs) in [
                ("tustin-bal A", &d.a, &t.a),
                ("tustin-bal B", &d.b, &t.b),
                ("tustin-bal C", &d.c, &t.c),
                ("tustin-bal D", &d.d, &t.d),
            ] {
                w.add(q, cat, rel(ours, &theirs.mat()), &who);
            }
        }
        for p in &r.prewarp {
            let who = format!("{} Ts={} w={}", r.name, p.ts, p.omega);
            let d = c2d(&sys, p.ts, C2dMethod::TustinPrewarp { omega: p.omega }).expect("prewarp");
            assert_eq!(d.sample_time(), Some(p.ts));
            for (q, ours, theirs) in [
                ("prewarp A", &d.a, &p.a),
                ("prewarp B", &d.b, &p.b),
                ("prewarp C", &d.c, &p.c),
                ("prewarp D", &d.d, &p.d),
            ] {
                w.add(q, cat, rel(ours, &theirs.mat()), &who);
            }
        }
        for g in &r.gamma {
            let ours = integral_expm(&sys.a, g.ts).expect("gamma");
            w.add(
                "Gamma",
                cat,
                rel(&ours, &g.g.mat()),
                &format!("{} Ts={}", r.name, g.ts),
            );
        }
    }
    w.print("c2d vs scipy / python-control");
    // 1e-12 (relative Frobenius, per matrix) for everything ...
    for q in [
        "expm",
        "zoh A",
        "zoh B",
        "zoh [B,B]",
        "tustin A",
        "tustin B",
        "tustin C",
        "prewarp A",
        "prewarp B",
        "prewarp C",
        "prewarp D",
        "Gamma",
        "tustin-bal A",
        "tustin-bal B",
        "tustin-bal C",
        "tustin-bal D",
    ] {
        let (e, who) = w.max(q);
        assert!(e <= 1e-12, "{q}: {e:.3e} at {who}");
    }
    // ... but Tustin's D_d of the badly scaled systems against the unbalanced scipy reference:
    // there I − A·T/2 has condition number up to 4.6e15 from the state scaling alone, and scipy's
    // D_d = D + C B_d/2 of badly_scaled_5 at Ts = 0.01 is 2.2e-12 off (an mpmath 50-digit
    // evaluation agrees with ours and with scipy on the balanced realisation to 1.4e-16); the
    // balanced scipy reference above is met to 1e-12.
    let (e, who) = w.max_excluding("tustin D", &["badly_scaled"]);
    assert!(e <= 1e-12, "tustin D: {e:.3e} at {who}");
    let (e, who) = w.max("tustin D");
    assert!(e <= 5e-12, "tustin D (badly scaled): {e:.3e} at {who}");
}

#[test]
fn frequency_response_matches_numpy() {
    let file: FreqFile = common::load("freq.json");
    let systems = by_name();
    let mut w = Worst::default();
    for r in &file.systems {
        let fs = &systems[&r.name];
        let cat = fs.category.as_str();
        let sys = fs.ss();
        let g = freqresp(&sys, &r.omega).expect("freqresp");
        for (k, (ours, theirs)) in g.iter().zip(&r.g).enumerate() {
            w.add(
                "G(jw)",
                cat,
                crel(ours, &theirs.cmat()),
                &format!("{} w={:.3}", r.name, r.omega[k]),
            );
        }
        let s0 = Complex64::new(r.s0.re, r.s0.im);
        let g0 = evalfr(&sys, s0).expect("evalfr");
        w.add("G(s0)", cat, crel(&g0, &r.g_s0.cmat()), &r.name);
        let sysd = StateSpace::dss(
            r.zoh_a.mat(),
            r.zoh_b.mat(),
            sys.c.clone(),
            sys.d.clone(),
            r.ts_d,
        )
        .unwrap();
        let gd = freqresp(&sysd, &r.omega_d).expect("freqresp discrete");
        for (k, (ours, theirs)) in gd.iter().zip(&r.g_d).enumerate() {
            w.add(
                "G(e^jwT)",
                cat,
                crel(ours, &theirs.cmat()),
                &format!("{} w={:.3}", r.name, r.omega_d[k]),
            );
        }
        // sigma: descending, and σ̄ equals the 2-norm computed from the same response.
        let sv = sigma(&sys, &r.omega).expect("sigma");
        for (s, gk) in sv.iter().zip(&g) {
            assert!(s.windows(2).all(|p| p[0] >= p[1]));
            let fro = gk.norm();
            let sum_sq: f64 = s.iter().map(|v| v * v).sum();
            assert!((sum_sq.sqrt() - fro).abs() <= 1e-12 * fro.max(1e-300));
        }
    }
    w.print("frequency response vs numpy");
    for q in ["G(jw)", "G(s0)", "G(e^jwT)"] {
        let (e, who) = w.max(q);
        assert!(e <= 1e-10, "{q}: {e:.3e} at {who}");
    }
}

#[test]
fn linf_norm_matches_slycot_ab13dd() {
    let file: FreqFile = common::load("freq.json");
    let systems = by_name();
    let rtol = 1e-9;
    let mut w = Worst::default();
    let mut n_finite = 0;
    let mut n_infinite = 0;
    for r in &file.systems {
        let fs = &systems[&r.name];
        let cat = fs.category.as_str();
        let sys = fs.ss();
        let mut cases: Vec<(StateSpace, &LinfRef, String)> = Vec::new();
        let cref = &r.linf;
        cases.push((sys.clone(), cref, r.name.clone()));
        let zrefs: Vec<(StateSpace, LinfRef, String)> = r
            .linf_zoh
            .iter()
            .map(|z| {
                (
                    StateSpace::dss(z.a.mat(), z.b.mat(), sys.c.clone(), sys.d.clone(), z.ts)
                        .unwrap(),
                    LinfRef {
                        infinite: z.infinite,
                        norm: z.norm,
                        peak_frequency: z.peak_frequency,
                        norm_raw: z.norm_raw,
                    },
                    format!("{} zoh Ts={} max|z|={:.6}", r.name, z.ts, z.max_abs_pole),
                )
            })
            .collect();
        for (s, lr, who) in zrefs.iter() {
            cases.push((s.clone(), lr, who.clone()));
        }
        for (s, lr, who) in &cases {
            let domain = if s.is_continuous() { "cont" } else { "zoh" };
            let res = linfnorm(s, rtol);
            if lr.infinite {
                n_infinite += 1;
                assert!(
                    matches!(res, Err(LtiError::InfiniteNorm { .. })),
                    "{who}: ab13dd says infinite, got {res:?}"
                );
                assert!(hinfnorm(s, rtol).unwrap().norm.is_infinite(), "{who}");
                continue;
            }
            n_finite += 1;
            let want = lr.norm.unwrap();
            let got = res.unwrap_or_else(|e| panic!("{who}: {e}"));
            let err = (got.norm - want).abs() / want;
            w.add(&format!("linf {domain}"), cat, err, who);
            if let Some(raw) = lr.norm_raw {
                w.add(
                    &format!("ab13dd raw-bal {domain}"),
                    cat,
                    (raw - want).abs() / want,
                    who,
                );
            }
            // The reported peak frequency attains the norm.
            if got.peak_frequency.is_finite() {
                let g = sigma(s, &[got.peak_frequency]).unwrap()[0][0];
                assert!(
                    (g - got.norm).abs() <= 1e-10 * got.norm,
                    "{who}: σ̄ at the peak {g} vs {}",
                    got.norm
                );
            }
            if let Some(fp) = lr.peak_frequency {
                let df = (got.peak_frequency - fp).abs() / fp.max(1.0);
                w.add(&format!("peak freq {domain}"), cat, df, who);
            }
            // hinfnorm: equal for stable realisations, infinite otherwise.
            let stable = if s.is_continuous() {
                r.max_real_pole < 0.0
            } else {
                r.linf_zoh
                    .iter()
                    .find(|z| Some(z.ts) == s.sample_time())
                    .map(|z| z.max_abs_pole < 1.0)
                    .unwrap()
            };
            let h = hinfnorm(s, rtol).unwrap();
            if stable {
                assert_eq!(h, got, "{who}");
            } else {
                assert!(h.norm.is_infinite(), "{who}");
            }
        }
    }
    w.print("L∞ norm vs slycot ab13dd (python-control linfnorm, tol 1e-10)");
    println!("finite cases: {n_finite}, infinite (boundary poles) cases: {n_infinite}");
    assert!(n_finite > 150 && n_infinite > 20);
    for q in ["linf cont", "linf zoh"] {
        let (e, who) = w.max(q);
        assert!(e <= 1e-6, "{q}: {e:.3e} at {who}");
    }
}

#[test]
fn nan_and_inf_inputs_are_errors() {
    let fs = &common::systems()[0];
    let good = fs.ss();
    let mut bad = good.clone();
    bad.a[(0, 0)] = f64::NAN;
    let mut bad_d = good.clone();
    bad_d.d[(0, 0)] = f64::INFINITY;
    for s in [&bad, &bad_d] {
        assert!(matches!(
            c2d(s, 0.1, C2dMethod::Zoh),
            Err(LtiError::NonFinite { .. })
        ));
        assert!(matches!(
            c2d(s, 0.1, C2dMethod::Tustin),
            Err(LtiError::NonFinite { .. })
        ));
        assert!(matches!(
            freqresp(s, &[1.0]),
            Err(LtiError::NonFinite { .. })
        ));
        assert!(matches!(sigma(s, &[1.0]), Err(LtiError::NonFinite { .. })));
        assert!(matches!(
            evalfr(s, Complex64::new(0.0, 1.0)),
            Err(LtiError::NonFinite { .. })
        ));
        assert!(matches!(linfnorm(s, 1e-8), Err(LtiError::NonFinite { .. })));
        assert!(matches!(hinfnorm(s, 1e-8), Err(LtiError::NonFinite { .. })));
    }
    assert!(matches!(expm(&bad.a), Err(LtiError::NonFinite { .. })));
    assert!(matches!(
        integral_expm(&bad.a, 0.1),
        Err(LtiError::NonFinite { .. })
    ));
    assert!(matches!(
        zoh(&bad.a, &good.b, 0.1),
        Err(LtiError::NonFinite { .. })
    ));
    let mut bad_b = good.b.clone();
    bad_b[(0, 0)] = f64::NEG_INFINITY;
    assert!(matches!(
        zoh(&good.a, &bad_b, 0.1),
        Err(LtiError::NonFinite { .. })
    ));
    assert!(matches!(
        zoh(&good.a, &good.b, f64::NAN),
        Err(LtiError::SampleTime(_))
    ));
    assert!(matches!(
        freqresp(&good, &[1.0, f64::NAN]),
        Err(LtiError::NonFinite { .. })
    ));
    assert!(matches!(
        freqresp(&good, &[f64::INFINITY]),
        Err(LtiError::NonFinite { .. })
    ));
    assert!(matches!(
        evalfr(&good, Complex64::new(f64::NAN, 0.0)),
        Err(LtiError::NonFinite { .. })
    ));
    assert!(matches!(
        c2d(&good, 0.1, C2dMethod::TustinPrewarp { omega: f64::NAN }),
        Err(LtiError::Invalid { .. })
    ));
    assert!(matches!(
        linfnorm(&good, f64::NAN),
        Err(LtiError::Invalid { .. })
    ));
}

#[test]
fn boundary_poles_are_errors_everywhere() {
    for fs in common::systems()
        .iter()
        .filter(|s| s.category == "marginal")
    {
        let sys = fs.ss();
        assert!(
            matches!(linfnorm(&sys, 1e-8), Err(LtiError::InfiniteNorm { .. })),
            "{}",
            fs.name
        );
        // Integrators: G(j0) is a pole.
        assert!(
            matches!(freqresp(&sys, &[0.0]), Err(LtiError::AtPole { .. })),
            "{}",
            fs.name
        );
        let d = c2d(&sys, 0.1, C2dMethod::Zoh).unwrap();
        assert!(
            matches!(linfnorm(&d, 1e-8), Err(LtiError::InfiniteNorm { .. })),
            "{}",
            fs.name
        );
        assert!(
            matches!(freqresp(&d, &[0.0]), Err(LtiError::AtPole { .. })),
            "{}",
            fs.name
        );
        let h = hinfnorm(&d, 1e-8).unwrap();
        assert!(h.norm.is_infinite() && h.peak_frequency == 0.0);
    }
    // Undamped oscillator at 2 rad/s: the pole is hit at ω = 2, and a discrete one at e^{±j0.2}.
    let osc = StateSpace::strictly_proper(
        Mat::from_row_slice(2, 2, &[0.0, 1.0, -4.0, 0.0]),
        Mat::from_row_slice(2, 1, &[0.0, 1.0]),
        Mat::from_row_slice(1, 2, &[1.0, 0.0]),
    )
    .unwrap();
    assert!(matches!(
        freqresp(&osc, &[2.0]),
        Err(LtiError::AtPole { .. })
    ));
    assert!(matches!(
        linfnorm(&osc, 1e-8),
        Err(LtiError::InfiniteNorm { .. })
    ));
    let h = hinfnorm(&osc, 1e-8).unwrap();
    assert!(h.norm.is_infinite() && (h.peak_frequency - 2.0).abs() < 1e-12);
    let oscd = c2d(&osc, 0.1, C2dMethod::Zoh).unwrap();
    assert!(matches!(
        linfnorm(&oscd, 1e-8),
        Err(LtiError::InfiniteNorm { .. })
    ));
    assert!(matches!(
        freqresp(&oscd, &[2.0]),
        Err(LtiError::AtPole { .. })
    ));
    // z = −1 exactly (the bilinear map's singular point) is on the unit circle too.
    let alt = StateSpace::dss(
        Mat::from_element(1, 1, -1.0),
        Mat::from_element(1, 1, 1.0),
        Mat::from_element(1, 1, 1.0),
        Mat::zeros(1, 1),
        0.5,
    )
    .unwrap();
    assert!(matches!(
        linfnorm(&alt, 1e-8),
        Err(LtiError::InfiniteNorm { .. })
    ));
    let h = hinfnorm(&alt, 1e-8).unwrap();
    assert!(h.norm.is_infinite() && (h.peak_frequency - std::f64::consts::PI / 0.5).abs() < 1e-12);
}

#[test]
fn linfnorm_is_fast_enough() {
    // Timing with the test profile (opt-level 2) on a shared machine: loose bounds, printed.
    for (i, n) in [(0usize, 10usize), (1, 20), (2, 30)] {
        let sys = mimo_like(n, 3, 3, 100 + i as u64);
        let reps = 20;
        let t0 = std::time::Instant::now();
        let mut r = None;
        for _ in 0..reps {
            r = Some(linfnorm(&sys, 1e-8).unwrap());
        }
        let per = t0.elapsed().as_secs_f64() / reps as f64;
        println!(
            "linfnorm n = {n}, 3x3: {:.3} ms per call ({:?})",
            per * 1e3,
            r.unwrap()
        );
        if n == 10 {
            assert!(per < 5e-3, "n = 10 took {per} s");
        }
    }
    let w = logspace(-2.0, 2.0, 200);
    let sys = mimo_like(30, 3, 3, 7);
    let t0 = std::time::Instant::now();
    let g = freqresp(&sys, &w).unwrap();
    println!(
        "freqresp n = 30, 3x3, 200 frequencies: {:.3} ms",
        t0.elapsed().as_secs_f64() * 1e3
    );
    assert_eq!(g.len(), 200);
}

/// A deterministic stable random-ish system (LCG; no rand dependency).
fn mimo_like(n: usize, m: usize, p: usize, seed: u64) -> StateSpace {
    let mut state = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut next = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let mut a = Mat::from_fn(n, n, |_, _| next());
    // shift to make it stable: subtract (Gershgorin bound + 0.1) would overdamp; use the spectral
    // abscissa instead.
    let ev = a.clone().complex_eigenvalues();
    let shift = ev.iter().map(|l| l.re).fold(f64::NEG_INFINITY, f64::max) + 0.05;
    for i in 0..n {
        a[(i, i)] -= shift;
    }
    let b = Mat::from_fn(n, m, |_, _| next());
    let c = Mat::from_fn(p, n, |_, _| next());
    StateSpace::strictly_proper(a, b, c).unwrap()
}

#[test]
fn static_gains_and_empty_dimensions() {
    let d = Mat::from_row_slice(2, 2, &[1.0, 2.0, 0.0, -1.0]);
    let g = StateSpace::gain(d.clone(), ltrmpc::lti::Domain::Continuous).unwrap();
    for m in [
        C2dMethod::Zoh,
        C2dMethod::Tustin,
        C2dMethod::TustinPrewarp { omega: 1.0 },
    ] {
        let gd = c2d(&g, 0.1, m).unwrap();
        assert_eq!(gd.d, d);
        assert_eq!(gd.nstates(), 0);
    }
    let r = freqresp(&g, &[0.0, 5.0]).unwrap();
    assert_eq!(r[1].map(|v| v.re), d);
    // σ̄([[1, 2], [0, −1]]) = 1 + √2
    let want = 1.0 + 2f64.sqrt();
    let n = linfnorm(&g, 1e-10).unwrap();
    assert!((n.norm - want).abs() < 1e-14);
    assert_eq!(hinfnorm(&g, 1e-10).unwrap(), n);
    // no inputs: Γ-only use of zoh
    let a = Mat::from_row_slice(2, 2, &[-1.0, 1.0, 0.0, -2.0]);
    let (ad, bd) = zoh(&a, &Mat::zeros(2, 0), 0.5).unwrap();
    assert_eq!(bd.shape(), (2, 0));
    assert!(rel(&ad, &expm(&(&a * 0.5)).unwrap()) < 1e-15);
    // Γ for a nonsingular A equals A⁻¹(e^{AT} − I).
    let gam = integral_expm(&a, 0.5).unwrap();
    let want = a.clone().try_inverse().unwrap() * (&ad - Mat::identity(2, 2));
    assert!(rel(&gam, &want) < 1e-14);
}

/// Random systems (continuous, and their ZOH and Tustin discretisations): the L∞ norm bounds σ̄
/// on a dense grid from above, is attained at the reported peak, and nothing panics on wildly
/// scaled data (entries spanning 1e±20).
#[test]
fn linfnorm_bounds_a_dense_grid_on_random_systems() {
    let mut st = 2024u64;
    let mut next = move || {
        st = st
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (st >> 11) as f64 / (1u64 << 53) as f64
    };
    let grid = logspace(-3.0, 3.0, 400);
    let mut checked = 0;
    for it in 0..400 {
        let n = 1 + (next() * 8.0) as usize;
        let m = 1 + (next() * 3.0) as usize;
        let p = 1 + (next() * 3.0) as usize;
        let wild = it % 4 == 3;
        let mag = if wild {
            10f64.powf(next() * 40.0 - 20.0)
        } else {
            1.0
        };
        let mut gen = |r: usize, c: usize| {
            Mat::from_fn(r, c, |_, _| {
                let v = next() - 0.5;
                if wild {
                    v * mag.powf(next())
                } else {
                    2.0 * v
                }
            })
        };
        let a = gen(n, n);
        let b = gen(n, m);
        let c = gen(p, n);
        let d = if it % 3 == 0 {
            gen(p, m)
        } else {
            Mat::zeros(p, m)
        };
        let sys = StateSpace::ss(a, b, c, d).unwrap();
        let mut variants = vec![sys.clone()];
        for m in [C2dMethod::Zoh, C2dMethod::Tustin] {
            if let Ok(s) = c2d(&sys, 0.2, m) {
                variants.push(s);
            }
        }
        for s in &variants {
            let Ok(r) = linfnorm(s, 1e-9) else { continue };
            if wild {
                continue; // only "no panic" for the wild ones
            }
            let w: Vec<f64> = match s.sample_time() {
                None => grid.clone(),
                Some(ts) => grid
                    .iter()
                    .map(|w| w * std::f64::consts::PI / ts / 1e3)
                    .collect(),
            };
            let Ok(sv) = sigma(s, &w) else { continue };
            let gmax = sv.iter().map(|v| v[0]).fold(0.0, f64::max);
            assert!(
                gmax <= r.norm * (1.0 + 1e-9),
                "{it}: grid {gmax} > norm {}",
                r.norm
            );
            if r.peak_frequency.is_finite() {
                let g = sigma(s, &[r.peak_frequency]).unwrap()[0][0];
                assert!((g - r.norm).abs() <= 1e-10 * r.norm, "{it}: {g} vs {r:?}");
            }
            checked += 1;
        }
    }
    println!("random systems checked against a dense grid: {checked}");
    assert!(checked > 500);
}
