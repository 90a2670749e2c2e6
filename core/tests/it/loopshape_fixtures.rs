//! Glover–McFarlane synthesis against γ_min from scipy's CARE and from slycot's Hankel singular
//! values (fixtures/loopshape.json), and the published S&P Example 9.3 value.

use crate::common;

use ltrmpc::loopshape::{self, glover_mcfarlane};
use ltrmpc::lti::{self, StateSpace};
use serde::Deserialize;

#[derive(Deserialize)]
struct Published {
    value: f64,
    tol: f64,
}

#[derive(Deserialize)]
struct Case {
    name: String,
    a: common::FixMat,
    b: common::FixMat,
    c: common::FixMat,
    d: common::FixMat,
    gamma_min: f64,
    published: Option<Published>,
}

#[test]
fn gamma_min_matches_the_references_and_the_margin_is_achieved() {
    let cases: Vec<Case> = common::load("loopshape.json");
    assert!(cases.len() >= 10);
    let mut worst = 0.0_f64;
    for case in &cases {
        let gs = StateSpace::ss(case.a.mat(), case.b.mat(), case.c.mat(), case.d.mat())
            .expect("fixture plant");
        let gm = glover_mcfarlane(&gs, 1.1).unwrap_or_else(|e| panic!("{}: {e}", case.name));
        let rel = (gm.gamma_min - case.gamma_min).abs() / case.gamma_min;
        worst = worst.max(rel);
        assert!(
            rel <= 1e-6,
            "{}: γ_min {} vs {}",
            case.name,
            gm.gamma_min,
            case.gamma_min
        );
        if let Some(p) = &case.published {
            assert!(
                (gm.gamma_min - p.value).abs() <= p.tol,
                "{}: published",
                case.name
            );
        }
        assert!((gm.gamma - 1.1 * gm.gamma_min).abs() <= 1e-12 * gm.gamma);
        assert!(gm.achieved <= gm.gamma * (1.0 + 1e-6), "{}", case.name);
        // negative feedback of Gs and Ks is stable
        let cl = loopshape::four_block(&gs, &gm.ks).expect("loop");
        assert!(
            lti::eigenvalues(&cl.a).iter().all(|p| p.re < 0.0),
            "{}",
            case.name
        );
    }
    println!("worst relative γ_min error: {worst:.2e}");
}

#[test]
fn gamma_factor_must_exceed_one() {
    let gs = StateSpace::ss(
        ltrmpc::lti::Mat::zeros(1, 1),
        ltrmpc::lti::Mat::identity(1, 1),
        ltrmpc::lti::Mat::identity(1, 1),
        ltrmpc::lti::Mat::zeros(1, 1),
    )
    .expect("integrator");
    assert!(glover_mcfarlane(&gs, 1.0).is_err());
    assert!(glover_mcfarlane(&gs, f64::NAN).is_err());
    let gm = glover_mcfarlane(&gs, 1.1).expect("integrator");
    assert!((gm.gamma_min - 2f64.sqrt()).abs() < 1e-12);
}
