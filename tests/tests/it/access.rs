//! Access over loopback: the bearer token on every RPC but health (reflection included), sessions
//! owned by the token that opened them, and TLS (a self-signed certificate made at test time).

use ltrmpc_client::{Client, ClientError, ClientTls};
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::{ServerConfig, TlsConfig};
use ltrmpc_tests::{quadrotor_request, temp_dir, TestServer};
use tonic::Code;

fn code<T: std::fmt::Debug>(r: Result<T, ClientError>) -> Code {
    match r {
        Err(ClientError::Status(s)) => s.code(),
        other => panic!("expected a status, got {other:?}"),
    }
}

fn step(sid: &str, sequence: u64) -> pb::StepRequest {
    pb::StepRequest {
        applied_input: Vec::new(),
        bounds: None,
        session_id: sid.to_string(),
        sequence,
        y_measured: vec![0.0; 4],
        reference: vec![0.1, 0.2],
        solver: 0,
    }
}

/// The code every RPC of `c` answers (a valid controller and session id are used, so that only the
/// token can make a call fail), reflection included.
async fn every_rpc(
    c: &mut Client,
    url: &str,
    token: Option<&str>,
    cid: &str,
    sid: &str,
) -> Vec<(&'static str, Code)> {
    let mut out = Vec::new();
    let ok = |r: Result<(), ClientError>| match r {
        Ok(()) => Code::Ok,
        Err(ClientError::Status(s)) => s.code(),
        Err(e) => panic!("no status: {e}"),
    };
    out.push((
        "Tune",
        ok(c.tune(quadrotor_request(pb::WeightPreset::Inverse))
            .await
            .map(|_| ())),
    ));
    out.push(("GetController", ok(c.get_controller(cid).await.map(|_| ()))));
    let opened = c
        .open_session(cid, pb::Solver::UnconstrainedLs, vec![], vec![])
        .await;
    let own = opened.as_ref().ok().cloned();
    out.push(("OpenSession", ok(opened.map(|_| ()))));
    out.push(("Step", ok(c.step(step(sid, 1)).await.map(|_| ()))));
    // Control (step 2 of `sid`; the end of the stream closes `sid`): with a wrong token the status
    // comes with the call, the interceptor refusing before any message.
    let control = async {
        let (tx, mut rx) = c.control(4).await?;
        tx.send(step(sid, 2))
            .await
            .map_err(|_| ClientError::Token)?;
        rx.message().await?;
        Ok::<(), ClientError>(())
    };
    out.push(("Control", ok(control.await)));
    out.push((
        "CloseSession",
        ok(c.close_session(own.as_deref().unwrap_or("none")).await),
    ));
    // (the Study RPC's request gains fields with the studies issue)
    #[allow(clippy::needless_update)]
    let study = pb::StudyRequest {
        controller_id: cid.to_string(),
        ..Default::default()
    };
    let study = c
        .raw()
        .study(study)
        .await
        .map(|_| ())
        .map_err(ClientError::from);
    out.push(("Study", ok(study)));
    // reflection
    let channel = tonic::transport::Endpoint::from_shared(url.to_string())
        .expect("url")
        .connect()
        .await
        .expect("connect");
    let header: Option<tonic::metadata::MetadataValue<_>> =
        token.map(|t| format!("Bearer {t}").parse().expect("ascii"));
    // both reflection versions (v1alpha for the older tools), each behind the token
    macro_rules! reflection_code {
        ($v:ident) => {{
            use tonic_reflection::pb::$v::server_reflection_client::ServerReflectionClient;
            use tonic_reflection::pb::$v::server_reflection_request::MessageRequest;
            use tonic_reflection::pb::$v::ServerReflectionRequest;
            let header = header.clone();
            let mut refl = ServerReflectionClient::with_interceptor(
                channel.clone(),
                move |mut req: tonic::Request<()>| {
                    if let Some(h) = &header {
                        req.metadata_mut().insert("authorization", h.clone());
                    }
                    Ok(req)
                },
            );
            let list = ServerReflectionRequest {
                host: String::new(),
                message_request: Some(MessageRequest::ListServices(String::new())),
            };
            let r = async {
                let mut s = refl
                    .server_reflection_info(tokio_stream::iter(vec![list]))
                    .await?
                    .into_inner();
                s.message().await?;
                Ok::<(), tonic::Status>(())
            }
            .await;
            r.err().map_or(Code::Ok, |s| s.code())
        }};
    }
    out.push(("ServerReflectionInfo", reflection_code!(v1)));
    out.push(("ServerReflectionInfo v1alpha", reflection_code!(v1alpha)));
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn missing_or_wrong_token_is_unauthenticated_on_every_rpc_but_health() {
    let srv = TestServer::start(ServerConfig {
        data_dir: temp_dir("access"),
        token: Some("alpha-token,beta-token".into()),
        ..ServerConfig::default()
    })
    .await;
    let url = srv.url();
    let mut alpha = Client::connect(&url, Some("alpha-token"))
        .await
        .expect("connect");
    let cid = alpha
        .tune(quadrotor_request(pb::WeightPreset::Inverse))
        .await
        .expect("the right token tunes")
        .controller_id;
    let sid = alpha
        .open_session(&cid, pb::Solver::UnconstrainedLs, vec![], vec![])
        .await
        .expect("open");

    // Every RPC with the right token: no UNAUTHENTICATED anywhere (Study may be unimplemented).
    for (rpc, c) in every_rpc(&mut alpha, &url, Some("alpha-token"), &cid, &sid).await {
        assert_ne!(c, Code::Unauthenticated, "{rpc} with the right token");
        if rpc != "Study" {
            assert_eq!(c, Code::Ok, "{rpc} with the right token");
        }
    }
    // Missing, wrong, truncated, extended, wrong scheme: UNAUTHENTICATED on every RPC.
    let wrong: [Option<&str>; 5] = [
        None,
        Some("guess"),
        Some("alpha-toke"),
        Some("alpha-tokenX"),
        Some("alpha-token,beta-token"),
    ];
    for token in wrong {
        let mut c = Client::connect(&url, token).await.expect("connect");
        let codes = every_rpc(&mut c, &url, token, &cid, &sid).await;
        assert_eq!(codes.len(), 9);
        for (rpc, code) in codes {
            assert_eq!(code, Code::Unauthenticated, "{rpc} with token {token:?}");
        }
    }
    // "Bearer" is required as the scheme.
    let channel = tonic::transport::Endpoint::from_shared(url.clone())
        .expect("url")
        .connect()
        .await
        .expect("connect");
    let mut raw = pb::ltr_mpc_client::LtrMpcClient::with_interceptor(
        channel.clone(),
        |mut req: tonic::Request<()>| {
            req.metadata_mut()
                .insert("authorization", "Basic alpha-token".parse().expect("ascii"));
            Ok(req)
        },
    );
    let e = raw
        .get_controller(pb::GetControllerRequest {
            controller_id: cid.clone(),
        })
        .await
        .expect_err("wrong scheme");
    assert_eq!(e.code(), Code::Unauthenticated);
    // Health answers without a token.
    let mut health = tonic_health::pb::health_client::HealthClient::new(channel);
    let h = health
        .check(tonic_health::pb::HealthCheckRequest {
            service: String::new(),
        })
        .await
        .expect("health without a token");
    assert_eq!(
        h.into_inner().status,
        tonic_health::pb::health_check_response::ServingStatus::Serving as i32
    );
    srv.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn another_tokens_session_is_not_found() {
    let srv = TestServer::start(ServerConfig {
        data_dir: temp_dir("owner"),
        token: Some("alpha-token,beta-token".into()),
        ..ServerConfig::default()
    })
    .await;
    let mut alpha = Client::connect(&srv.url(), Some("alpha-token"))
        .await
        .expect("connect");
    let mut beta = Client::connect(&srv.url(), Some("beta-token"))
        .await
        .expect("connect");
    let cid = alpha
        .tune(quadrotor_request(pb::WeightPreset::Inverse))
        .await
        .expect("tune")
        .controller_id;
    // Controllers are shared (content-addressed): beta sees alpha's.
    beta.get_controller(&cid)
        .await
        .expect("controllers are not owned");
    let sid = alpha
        .open_session(&cid, pb::Solver::UnconstrainedLs, vec![], vec![])
        .await
        .expect("open");
    assert_eq!(sid.len(), 32, "128-bit hex id");
    assert!(sid.chars().all(|c| c.is_ascii_hexdigit()));
    // beta: unary step, stream, close → NOT_FOUND, and alpha's session is untouched.
    assert_eq!(code(beta.step(step(&sid, 1)).await), Code::NotFound);
    let (tx, mut rx) = beta.control(2).await.expect("stream opens");
    tx.send(step(&sid, 1)).await.expect("send");
    match rx.message().await {
        Err(s) => assert_eq!(s.code(), Code::NotFound),
        other => panic!("expected NOT_FOUND on the stream, got {other:?}"),
    }
    drop(tx);
    assert_eq!(code(beta.close_session(&sid).await), Code::NotFound);
    let first = alpha
        .step(step(&sid, 1))
        .await
        .expect("alpha still owns it");
    assert_eq!(first.sequence, 1);
    // ids are fresh random values: a thousand sessions, no repeats, and no shared prefix pattern.
    let mut seen = std::collections::HashSet::new();
    for _ in 0..200 {
        let s = alpha
            .open_session(&cid, pb::Solver::UnconstrainedLs, vec![], vec![])
            .await
            .expect("open");
        alpha.close_session(&s).await.expect("close");
        assert!(seen.insert(s), "a session id repeated");
    }
    // each hex digit position takes many values over 200 ids (not a counter)
    let ids: Vec<&String> = seen.iter().collect();
    for pos in 0..32 {
        let distinct: std::collections::HashSet<u8> =
            ids.iter().map(|s| s.as_bytes()[pos]).collect();
        assert!(
            distinct.len() >= 8,
            "position {pos}: only {} values",
            distinct.len()
        );
    }
    srv.stop().await;
}

/// A self-signed certificate for `localhost` and 127.0.0.1: (certificate PEM, key PEM).
fn self_signed() -> (String, String) {
    let ck = rcgen::generate_simple_self_signed(vec!["localhost".into(), "127.0.0.1".into()])
        .expect("certificate");
    (ck.cert.pem(), ck.signing_key.serialize_pem())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tls_round_trip_works_and_plaintext_fails() {
    let (cert, key) = self_signed();
    let srv = TestServer::start(ServerConfig {
        data_dir: temp_dir("tls"),
        token: Some("tls-token".into()),
        tls: Some(TlsConfig {
            cert_pem: cert.clone().into_bytes(),
            key_pem: key.into_bytes(),
        }),
        ..ServerConfig::default()
    })
    .await;
    let https = format!("https://localhost:{}", srv.addr.port());
    let tls = ClientTls {
        ca_pem: Some(cert.into_bytes()),
        domain: None,
    };
    // the round trip: tune, open, a few streamed steps
    let mut c = Client::connect_with(&https, Some("tls-token"), Some(&tls))
        .await
        .expect("TLS connect");
    let cid = c
        .tune(quadrotor_request(pb::WeightPreset::Inverse))
        .await
        .expect("tune over TLS")
        .controller_id;
    let sid = c
        .open_session(&cid, pb::Solver::UnconstrainedLs, vec![], vec![])
        .await
        .expect("open over TLS");
    let (tx, mut rx) = c.control(4).await.expect("stream over TLS");
    for k in 1..=20u64 {
        tx.send(step(&sid, k)).await.expect("send");
        let r = rx.message().await.expect("ok").expect("answer");
        assert_eq!(r.sequence, k);
    }
    drop(tx);
    // still needs the token over TLS
    let mut anon = Client::connect_with(&https, None, Some(&tls))
        .await
        .expect("TLS connect");
    assert_eq!(code(anon.get_controller(&cid).await), Code::Unauthenticated);
    // a plaintext client gets no answer from the TLS port
    let plain = Client::connect(&srv.url(), Some("tls-token")).await;
    match plain {
        Err(_) => {}
        Ok(mut p) => {
            let r =
                tokio::time::timeout(std::time::Duration::from_secs(10), p.get_controller(&cid))
                    .await
                    .expect("plaintext call ends");
            // Which transport error the plaintext client sees depends on timing (the TLS side
            // may close before or after the HTTP/2 preface is read); any error will do, an
            // answer will not.
            assert!(r.is_err(), "plaintext call to a TLS server must fail");
        }
    }
    // a client that does not trust the certificate fails the handshake
    let untrusted = Client::connect(&https, Some("tls-token")).await;
    match untrusted {
        Err(ClientError::Connect { .. }) | Err(ClientError::Tls(_)) => {}
        Ok(mut u) => assert!(u.get_controller(&cid).await.is_err()),
        Err(e) => panic!("unexpected error {e}"),
    }
    // TLS settings with an http:// URL are refused up front
    assert!(matches!(
        Client::connect_with(&srv.url(), None, Some(&tls)).await,
        Err(ClientError::Tls(_))
    ));
    srv.stop().await;
}

#[test]
fn tls_files_are_checked_when_read() {
    let dir = temp_dir("tls-files");
    let (cert, key) = self_signed();
    let (c, k, junk) = (
        dir.join("cert.pem"),
        dir.join("key.pem"),
        dir.join("junk.pem"),
    );
    std::fs::write(&c, cert).expect("write");
    std::fs::write(&k, key).expect("write");
    std::fs::write(
        &junk,
        "-----BEGIN CERTIFICATE-----\nnot base64\n-----END CERTIFICATE-----\n",
    )
    .expect("write");
    TlsConfig::from_files(&c, &k).expect("good pair");
    let missing = TlsConfig::from_files(&dir.join("nope.pem"), &k).expect_err("missing file");
    assert!(missing.to_string().contains("nope.pem"), "{missing}");
    let swapped = TlsConfig::from_files(&k, &c).expect_err("key as certificate");
    assert!(swapped.to_string().contains("TLS"), "{swapped}");
    let bad = TlsConfig::from_files(&junk, &k).expect_err("bad PEM");
    assert!(bad.to_string().contains("TLS"), "{bad}");
    let _ = std::fs::remove_dir_all(dir);
}
