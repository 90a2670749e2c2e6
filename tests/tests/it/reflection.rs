//! Server reflection in both protocol versions: `grpc.reflection.v1` and `v1alpha` (what
//! Python's grpcio-reflection and older grpcurl, Evans and Postman builds speak) list the same
//! services, and describe the ltrmpc service's file.

use ltrmpc_tests::TestServer;

const SERVICE: &str = "ltrmpc.v1.LtrMpc";

async fn channel(url: &str) -> tonic::transport::Channel {
    tonic::transport::Endpoint::from_shared(url.to_string())
        .expect("url")
        .connect()
        .await
        .expect("connect")
}

/// `async fn $name(url) -> (services listed, whether the ltrmpc file is described)` over the
/// reflection protocol version `$v` (the two versions' messages are the same, in other modules).
macro_rules! lister {
    ($name:ident, $v:ident) => {
        async fn $name(url: &str) -> (Vec<String>, bool) {
            use tonic_reflection::pb::$v::server_reflection_client::ServerReflectionClient;
            use tonic_reflection::pb::$v::server_reflection_request::MessageRequest;
            use tonic_reflection::pb::$v::server_reflection_response::MessageResponse;
            use tonic_reflection::pb::$v::ServerReflectionRequest;
            let mut client = ServerReflectionClient::new(channel(url).await);
            let req = |m| ServerReflectionRequest {
                host: String::new(),
                message_request: Some(m),
            };
            let mut stream = client
                .server_reflection_info(tokio_stream::iter(vec![
                    req(MessageRequest::ListServices(String::new())),
                    req(MessageRequest::FileContainingSymbol(SERVICE.into())),
                ]))
                .await
                .expect(concat!(stringify!($v), " reflection"))
                .into_inner();
            let mut names = Vec::new();
            let mut described = false;
            while let Some(r) = stream.message().await.expect("reflection message") {
                match r.message_response {
                    Some(MessageResponse::ListServicesResponse(l)) => {
                        names = l.service.into_iter().map(|s| s.name).collect();
                    }
                    Some(MessageResponse::FileDescriptorResponse(f)) => {
                        described = !f.file_descriptor_proto.is_empty();
                    }
                    other => panic!("unexpected answer {other:?}"),
                }
            }
            (names, described)
        }
    };
}

lister!(v1, v1);
lister!(v1alpha, v1alpha);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reflection_answers_over_v1_and_v1alpha_alike() {
    let srv = TestServer::start_default().await;
    let url = srv.url();
    let (a, da) = v1(&url).await;
    let (b, db) = v1alpha(&url).await;
    println!("services over v1: {a:?}; over v1alpha: {b:?}");
    // each version lists its own reflection service, and otherwise the same services
    assert!(
        a.iter().any(|s| s == "grpc.reflection.v1.ServerReflection"),
        "{a:?}"
    );
    assert!(
        b.iter()
            .any(|s| s == "grpc.reflection.v1alpha.ServerReflection"),
        "{b:?}"
    );
    let others = |v: Vec<String>| {
        let mut v: Vec<String> = v
            .into_iter()
            .filter(|s| !s.starts_with("grpc.reflection."))
            .collect();
        v.sort();
        v
    };
    let (a, b) = (others(a), others(b));
    assert!(a.iter().any(|s| s == SERVICE), "{a:?}");
    assert!(a.iter().any(|s| s == "grpc.health.v1.Health"), "{a:?}");
    assert_eq!(a, b, "v1 and v1alpha list different services");
    assert!(da && db, "the ltrmpc service's file is not described");
    srv.stop().await;
}
