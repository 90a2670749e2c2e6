//! Store integrity: one byte of a stored request altered on disk. The store refuses the record
//! (its content no longer hashes to its id), the server still starts, `GetController` and
//! `OpenSession` on that id answer `DATA_LOSS` (never a controller tuned from the altered
//! request), and the other ids are served as before.

use std::path::Path;

use ltrmpc_client::{load, Client, ClientError};
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::{bind, serve_with_shutdown, ServerConfig};
use ltrmpc_server::store::{Store, StoreError};
use redb::{ReadableTable, TableDefinition};

/// The store's table (as `server/src/store.rs` defines it).
const CONTROLLERS: TableDefinition<&str, &[u8]> = TableDefinition::new("controllers");

/// An in-process server on `dir` until `stop` is sent.
async fn start(
    dir: &Path,
) -> (
    String,
    tokio::sync::oneshot::Sender<()>,
    tokio::task::JoinHandle<()>,
) {
    let (listener, addr) = bind("127.0.0.1:0".parse().expect("address"))
        .await
        .expect("bind");
    let config = ServerConfig {
        data_dir: dir.to_path_buf(),
        ..ServerConfig::default()
    };
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let handle = tokio::spawn(async move {
        serve_with_shutdown(config, listener, async {
            let _ = rx.await;
        })
        .await
        .expect("the server starts and serves");
    });
    (format!("http://{addr}"), tx, handle)
}

/// The quadrotor example with `R = ρ I`.
fn request(rho: f64) -> pb::TuneRequest {
    let mut r = load::quadrotor_example().expect("the example parses");
    if let Some(s) = r.spec.as_mut() {
        s.rho = rho;
    }
    r
}

fn code<T: std::fmt::Debug>(r: &Result<T, ClientError>) -> (tonic::Code, String) {
    match r {
        Err(ClientError::Status(s)) => (s.code(), s.message().to_string()),
        other => panic!("a status: {other:?}"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_altered_record_is_refused_and_answers_data_loss_while_other_ids_work() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let dir = tmp.path();

    // Two controllers, stored; the server stopped (the file closed).
    let (url, stop, handle) = start(dir).await;
    let mut c = Client::connect(&url, None).await.expect("connect");
    let altered = c.tune(request(0.001)).await.expect("tune").controller_id;
    let intact = c.tune(request(0.002)).await.expect("tune").controller_id;
    drop(c);
    let _ = stop.send(());
    handle.await.expect("server task");

    // One character of the first record changed in place: ρ = 0.001 becomes 0.009.
    {
        let db = redb::Database::create(dir.join("controllers.redb")).expect("open the file");
        let txn = db.begin_write().expect("write");
        {
            let mut table = txn.open_table(CONTROLLERS).expect("table");
            let mut bytes = table
                .get(altered.as_str())
                .expect("read")
                .expect("stored")
                .value()
                .to_vec();
            let text = String::from_utf8(bytes.clone()).expect("JSON");
            let at =
                text.find("\"rho\":0.001").expect("ρ in the stored JSON") + "\"rho\":0.00".len();
            bytes[at] = b'9';
            table
                .insert(altered.as_str(), bytes.as_slice())
                .expect("rewrite");
        }
        txn.commit().expect("commit");
    }

    // The store refuses the altered record and keeps the other.
    {
        let mut store = Store::open(dir).expect("open");
        let e = store.get(&altered);
        assert!(
            matches!(&e, Err(StoreError::Corrupt { id, .. }) if *id == altered),
            "{e:?}"
        );
        let rho = store.get(&intact).expect("read").expect("stored").spec.rho;
        assert_eq!(rho, 0.002);
        let report = store.integrity_report().expect("report");
        assert_eq!(report.sound, 1);
        let ids: Vec<&str> = report.corrupt.iter().map(|c| c.id.as_str()).collect();
        assert_eq!(ids, [altered.as_str()]);
        assert!(store.check_integrity().is_err(), "the strict check fails");
    }

    // The server starts on it; the altered id answers DATA_LOSS, the other works.
    let (url, stop, handle) = start(dir).await;
    let mut c = Client::connect(&url, None).await.expect("connect");
    let (got, msg) = code(&c.get_controller(&altered).await);
    assert_eq!(got, tonic::Code::DataLoss, "{msg}");
    assert!(
        msg.contains(&format!("controller_id {altered}")) && msg.contains("corrupt"),
        "{msg}"
    );
    let (got, msg) = code(
        &c.open_session(&altered, pb::Solver::UnconstrainedLs, vec![], vec![])
            .await,
    );
    assert_eq!(got, tonic::Code::DataLoss, "{msg}");
    let served = c.get_controller(&intact).await.expect("the intact id");
    let r = served.controller.and_then(|k| k.r).expect("R");
    assert_eq!(r.data[0], 0.002);
    let sid = c
        .open_session(&intact, pb::Solver::UnconstrainedLs, vec![], vec![])
        .await
        .expect("a session on the intact id");
    c.close_session(&sid).await.expect("close");
    // Tuning the original request again stores it again under its id: served from then on.
    let again = c.tune(request(0.001)).await.expect("tune again");
    assert_eq!(again.controller_id, altered);
    c.get_controller(&altered)
        .await
        .expect("the re-stored record");
    drop(c);
    let _ = stop.send(());
    handle.await.expect("server task");
}
