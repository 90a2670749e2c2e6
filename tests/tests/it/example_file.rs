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
