//! Status codes of malformed requests over loopback: a message over the size limit answers
//! `RESOURCE_EXHAUSTED` (not tonic's `OUT_OF_RANGE`), bytes that are not a message
//! `INVALID_ARGUMENT` (not `INTERNAL`, the code of a caught panic); and an error never echoes
//! unbounded input back (a 1 MB id is cut to a short prefix).

use ltrmpc_client::{Client, ClientError};
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::convert::ECHO_MAX_CHARS;
use ltrmpc_server::service::{Limits, ServerConfig};
use ltrmpc_tests::{quadrotor_request, temp_dir, RawCodec, TestServer};
use tonic::{Code, Request, Status};

/// Send `body` as the request message of the unary `method`; the status it answers.
async fn raw_unary(url: &str, method: &'static str, body: Vec<u8>) -> Status {
    let channel = tonic::transport::Endpoint::from_shared(url.to_string())
        .expect("url")
        .connect()
        .await
        .expect("channel");
    let mut grpc = tonic::client::Grpc::new(channel);
    grpc.ready().await.expect("ready");
    let path = tonic::codegen::http::uri::PathAndQuery::from_static(method);
    match grpc.unary(Request::new(body), path, RawCodec).await {
        Ok(_) => panic!("{method}: answered OK"),
        Err(s) => s,
    }
}

/// The status of a client call that must fail.
fn status<T: std::fmt::Debug>(r: Result<T, ClientError>) -> Status {
    match r {
        Err(ClientError::Status(s)) => s,
        other => panic!("a status: {other:?}"),
    }
}

const LIMIT: usize = 64 << 10;

async fn server() -> TestServer {
    TestServer::start(ServerConfig {
        data_dir: temp_dir("codes"),
        limits: Limits {
            max_message_bytes: LIMIT,
            ..Limits::default()
        },
        ..ServerConfig::default()
    })
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_message_over_the_size_limit_answers_resource_exhausted() {
    let srv = server().await;
    let url = srv.url();
    // A well-formed StepRequest over the limit (a long reference), and raw bytes over it.
    let step = pb::StepRequest {
        applied_input: Vec::new(),
        bounds: None,
        session_id: "s".into(),
        sequence: 1,
        y_measured: vec![0.0; 4],
        reference: vec![0.5; LIMIT / 8 + 16],
        solver: 0,
    };
    let s = status(
        Client::connect(&url, None)
            .await
            .expect("connect")
            .step(step)
            .await,
    );
    assert_eq!(s.code(), Code::ResourceExhausted, "{}", s.message());
    for method in ["/ltrmpc.v1.LtrMpc/Tune", "/ltrmpc.v1.LtrMpc/GetController"] {
        let s = raw_unary(&url, method, vec![0u8; LIMIT + 1]).await;
        assert_eq!(
            s.code(),
            Code::ResourceExhausted,
            "{method}: {}",
            s.message()
        );
        assert!(s.message().contains("too large"), "{}", s.message());
    }
    // Within the limit, the same service answers as usual.
    let mut c = Client::connect(&url, None).await.expect("connect");
    c.tune(quadrotor_request(pb::WeightPreset::Inverse))
        .await
        .expect("a request within the limit");
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bytes_that_are_not_a_message_answer_invalid_argument() {
    let srv = server().await;
    let url = srv.url();
    let cases: [(&'static str, Vec<u8>); 4] = [
        // a truncated varint
        ("/ltrmpc.v1.LtrMpc/Tune", vec![0x08, 0xff]),
        // wire type 7 does not exist
        ("/ltrmpc.v1.LtrMpc/GetController", vec![0x0f, 0x00]),
        // a string field that is not UTF-8
        (
            "/ltrmpc.v1.LtrMpc/GetController",
            vec![0x0a, 0x02, 0xc3, 0x28],
        ),
        // a length past the end
        ("/ltrmpc.v1.LtrMpc/Step", vec![0x0a, 0x40, b'x']),
    ];
    for (method, body) in cases {
        let s = raw_unary(&url, method, body.clone()).await;
        assert_eq!(
            s.code(),
            Code::InvalidArgument,
            "{method} {body:02x?}: {}",
            s.message()
        );
        assert!(s.message().contains("decode"), "{}", s.message());
    }
    srv.stop().await;
}

/// A message echoing a 1 MB value is short and shows the value's first characters, then "…".
fn assert_cut(s: &Status, code: Code, value: &str) {
    assert_eq!(s.code(), code, "{:.200}", s.message());
    let prefix: String = value.chars().take(ECHO_MAX_CHARS).collect();
    assert!(
        s.message().len() < 400,
        "{} bytes: {:.200}…",
        s.message().len(),
        s.message()
    );
    assert!(
        s.message().contains(&format!("{prefix}…")),
        "{}",
        s.message()
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn errors_cut_an_echoed_request_value_to_a_short_prefix() {
    let srv = TestServer::start_default().await;
    let mut c = Client::connect(&srv.url(), None).await.expect("connect");
    let huge = "7".repeat(1 << 20);
    let s = status(
        c.step(pb::StepRequest {
            applied_input: Vec::new(),
            bounds: None,
            session_id: huge.clone(),
            sequence: 1,
            y_measured: vec![0.0; 4],
            reference: vec![],
            solver: 0,
        })
        .await,
    );
    assert_cut(&s, Code::NotFound, &huge);
    assert_cut(&status(c.close_session(&huge).await), Code::NotFound, &huge);
    assert_cut(
        &status(c.get_controller(&huge).await),
        Code::NotFound,
        &huge,
    );
    assert_cut(
        &status(
            c.open_session(&huge, pb::Solver::UnconstrainedLs, vec![], vec![])
                .await,
        ),
        Code::NotFound,
        &huge,
    );
    // A name: the driver of a prediction study.
    let id = c
        .tune(quadrotor_request(pb::WeightPreset::Inverse))
        .await
        .expect("tune")
        .controller_id;
    let r = c
        .study(pb::StudyRequest {
            controller_id: id,
            kind: Some(pb::study_request::Kind::Prediction(pb::PredictionStudy {
                driver: huge.clone(),
                ..Default::default()
            })),
        })
        .await;
    assert_cut(&status(r), Code::InvalidArgument, &huge);
    // A short id is echoed whole.
    let s = status(c.get_controller("abc").await);
    assert!(
        s.message().contains("controller_id abc:"),
        "{}",
        s.message()
    );
    srv.stop().await;
}
