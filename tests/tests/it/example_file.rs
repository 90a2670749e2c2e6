//! `examples/quadrotor.toml` describes exactly the library's quadrotor (docs/quadrotor.md).

use ltrmpc_client::file::TuneFile;
use ltrmpc_proto::v1 as pb;
use ltrmpc_tests::quadrotor_request;

#[test]
fn example_file_is_the_quadrotor() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/quadrotor.toml");
    let file = TuneFile::read(path).expect("example parses");
    let req = file.to_request().expect("example converts");
    let reference = quadrotor_request(pb::WeightPreset::Inverse);
    let limits = ltrmpc_server::service::Limits::default();
    let (p1, s1) = ltrmpc_server::service::convert::tune_request(&req, &limits).expect("valid");
    let (p2, s2) =
        ltrmpc_server::service::convert::tune_request(&reference, &limits).expect("valid");
    assert!((&p1.a - &p2.a).amax() < 1e-12, "A differs");
    assert!((&p1.b - &p2.b).amax() < 1e-12, "B differs");
    assert_eq!(p1.c_meas, p2.c_meas);
    assert_eq!(p1.c_control, p2.c_control);
    assert_eq!(p1.input_gain, p2.input_gain);
    assert_eq!(s1, s2);
}

#[test]
fn rate_and_output_limits_of_a_tune_file_reach_the_spec() {
    use ltrmpc::mpc::{OutputBounds, RateBounds};
    let inf = f64::INFINITY;
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../examples/quadrotor.toml");
    let base = std::fs::read_to_string(path).expect("example reads");
    // TOML: ±inf entries; the lower output limits left out (unbounded)
    let toml = format!(
        "{base}\n[spec.rate_bounds]\nlower = [-0.1, -inf]\nupper = [0.1, inf]\n\n\
         [spec.output_bounds]\nupper = [4.5, 4.5]\nsoft_weight = [10.0, 0.0]\nlast_step = 20\n"
    );
    let dir = ltrmpc_tests::temp_dir("tune-file");
    let toml_path = dir.join("limits.toml");
    std::fs::write(&toml_path, toml).expect("writes");
    let file = TuneFile::read(toml_path.to_str().expect("utf-8 path")).expect("parses");
    let limits = ltrmpc_server::service::Limits::default();
    let req = file.to_request().expect("converts");
    let (_, spec) =
        ltrmpc_server::service::convert::tune_request(&req, &limits).expect("valid limits");
    let rate = RateBounds::new(vec![-0.1, -inf], vec![0.1, inf]).expect("valid");
    let output =
        OutputBounds::new(vec![-inf; 2], vec![4.5; 2], vec![10.0, 0.0], 0, 20).expect("valid");
    assert_eq!(spec.rate_bounds.as_ref(), Some(&rate));
    assert_eq!(spec.output_bounds.as_ref(), Some(&output));

    // JSON: null entries are unbounded
    let mut json = serde_json::to_value(&file).expect("serialises");
    json["spec"]["rate_bounds"] = serde_json::json!({"lower": [-0.1, null], "upper": [0.1, null]});
    json["spec"]["output_bounds"] = serde_json::json!({
        "lower": [null, null], "upper": [4.5, 4.5], "soft_weight": [10.0, 0.0], "last_step": 20
    });
    let json_path = dir.join("limits.json");
    std::fs::write(&json_path, json.to_string()).expect("writes");
    let file = TuneFile::read(json_path.to_str().expect("utf-8 path")).expect("parses");
    let (_, from_json) = ltrmpc_server::service::convert::tune_request(
        &file.to_request().expect("converts"),
        &limits,
    )
    .expect("valid limits");
    assert_eq!(from_json, spec);
    let _ = std::fs::remove_dir_all(dir);
}
