//! Shared helpers of the integration tests: an in-process server on a free loopback port, and the
//! quadrotor request.

use std::net::SocketAddr;
use std::path::PathBuf;

use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::{bind, serve_with_shutdown, ServerConfig};

/// A server running in this process until dropped (or `stop`ped).
pub struct TestServer {
    /// Its address.
    pub addr: SocketAddr,
    /// Its data directory.
    pub data_dir: PathBuf,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    handle: Option<tokio::task::JoinHandle<()>>,
}

impl TestServer {
    /// Start on port 0 with `config` (its `data_dir` is used as given).
    pub async fn start(config: ServerConfig) -> Self {
        let (listener, addr) = bind("127.0.0.1:0".parse().expect("literal address"))
            .await
            .expect("bind loopback");
        let (tx, rx) = tokio::sync::oneshot::channel::<()>();
        let data_dir = config.data_dir.clone();
        let handle = tokio::spawn(async move {
            serve_with_shutdown(config, listener, async {
                let _ = rx.await;
            })
            .await
            .expect("server runs");
        });
        Self {
            addr,
            data_dir,
            stop: Some(tx),
            handle: Some(handle),
        }
    }

    /// Start with default config in a fresh temporary data directory.
    pub async fn start_default() -> Self {
        Self::start(ServerConfig {
            data_dir: temp_dir("srv"),
            ..ServerConfig::default()
        })
        .await
    }

    /// `http://HOST:PORT`.
    pub fn url(&self) -> String {
        format!("http://{}", self.addr)
    }

    /// Stop gracefully and wait for the server task to end.
    pub async fn stop(mut self) {
        if let Some(tx) = self.stop.take() {
            let _ = tx.send(());
        }
        if let Some(h) = self.handle.take() {
            let _ = h.await;
        }
    }
}

/// A fresh directory under the system temp dir, kept after the test (a server may reopen it).
///
/// Created atomically with a random name, so tests running at once never share one (names made
/// from the clock did collide: two threads got the same directory and the second store open
/// failed with "Database already open").
pub fn temp_dir(tag: &str) -> PathBuf {
    match tempfile::Builder::new()
        .prefix(&format!("ltrmpc-{tag}-"))
        .tempdir()
    {
        Ok(d) => d.keep(),
        Err(e) => panic!("temp dir for {tag}: {e}"),
    }
}

/// A domain matrix as proto.
pub fn pm(m: &ltrmpc::lti::Mat) -> pb::Matrix {
    ltrmpc_server::service::convert::to_matrix(m)
}

/// The quadrotor `TuneRequest` with the given preset.
pub fn quadrotor_request(preset: pb::WeightPreset) -> pb::TuneRequest {
    let p = ltrmpc::quadrotor::plant();
    pb::TuneRequest {
        plant: Some(pb::Plant {
            model: Some(pb::StateSpace {
                a: Some(pm(&p.a)),
                b: Some(pm(&p.b)),
                c: Some(pm(&p.c_meas)),
                d: None,
            }),
            measured_output: None,
            controlled_output: Some(pm(&p.c_control)),
            input_gain: p
                .input_gain
                .iter()
                .map(|t| pb::InputGainTable {
                    abs_input: t.abs_input.clone(),
                    relative_gain: t.relative_gain.clone(),
                })
                .collect(),
            ..Default::default()
        }),
        spec: Some(pb::TuningSpec {
            sample_time: ltrmpc::quadrotor::TS,
            horizon: ltrmpc::quadrotor::HORIZON as u32,
            rho: ltrmpc::quadrotor::RHO,
            observer: Some(pb::ObserverDesign {
                design: Some(pb::observer_design::Design::LoopShaping(pb::LoopShaping {
                    bandwidth: ltrmpc::quadrotor::OMEGA_B,
                    preset: preset as i32,
                    integral_bandwidth: 0.0,
                    gamma_factor: 0.0,
                    w1: None,
                    input_weight: None,
                })),
            }),
            discretization: pb::Discretization::Unspecified as i32,
            formulation: pb::Formulation::Unspecified as i32,
            estimate: pb::EstimateForm::Unspecified as i32,
            bounds: None,
            rate_bounds: None,
            output_bounds: None,
        }),
    }
}

fn row_major(r: usize, c: usize, f: impl Fn(usize, usize) -> f64) -> pb::Matrix {
    let data = (0..r)
        .flat_map(|i| (0..c).map(move |j| (i, j)))
        .map(|(i, j)| f(i, j));
    pb::Matrix {
        rows: r as u32,
        cols: c as u32,
        data: data.collect(),
    }
}

fn h(i: usize, j: usize, s: usize) -> f64 {
    ((i * 7919 + j * 104_729 + s * 1_299_709) % 10_007) as f64 / 10_007.0 - 0.5
}

/// A stable n-state plant, m inputs, l outputs, Kalman observer, horizon N (the plants of the
/// tuning-time and memory measurements).
pub fn kalman_request(n: usize, m: usize, l: usize, horizon: u32) -> pb::TuneRequest {
    let scale = 0.2 / (n as f64).sqrt();
    pb::TuneRequest {
        plant: Some(pb::Plant {
            model: Some(pb::StateSpace {
                a: Some(row_major(n, n, |i, j| {
                    if i == j {
                        -1.0 - 0.1 * i as f64
                    } else {
                        scale * h(i, j, 1)
                    }
                })),
                b: Some(row_major(n, m, |i, j| h(i, j, 2))),
                c: Some(row_major(l, n, |i, j| h(i, j, 3))),
                d: None,
            }),
            ..Default::default()
        }),
        spec: Some(pb::TuningSpec {
            sample_time: 0.05,
            horizon,
            rho: 0.01,
            observer: Some(pb::ObserverDesign {
                design: Some(pb::observer_design::Design::Kalman(pb::Kalman {
                    disturbance: pb::DisturbanceModel::None as i32,
                    ..Default::default()
                })),
            }),
            ..Default::default()
        }),
    }
}

/// Row-major data of a proto matrix as a dense matrix.
pub fn mat_of(m: &Option<pb::Matrix>) -> ltrmpc::lti::Mat {
    let m = m.as_ref().expect("matrix present");
    ltrmpc::lti::Mat::from_row_slice(m.rows as usize, m.cols as usize, &m.data)
}

/// A tonic codec that sends and receives message bodies as they are (raw bytes as the body of any
/// RPC, to test the server's own decoding).
#[derive(Clone, Copy, Debug, Default)]
pub struct RawCodec;

impl tonic::codec::Codec for RawCodec {
    type Encode = Vec<u8>;
    type Decode = Vec<u8>;
    type Encoder = RawCodec;
    type Decoder = RawCodec;
    fn encoder(&mut self) -> RawCodec {
        RawCodec
    }
    fn decoder(&mut self) -> RawCodec {
        RawCodec
    }
}

impl tonic::codec::Encoder for RawCodec {
    type Item = Vec<u8>;
    type Error = tonic::Status;
    fn encode(
        &mut self,
        item: Vec<u8>,
        buf: &mut tonic::codec::EncodeBuf<'_>,
    ) -> Result<(), tonic::Status> {
        use bytes::BufMut;
        buf.put_slice(&item);
        Ok(())
    }
}

impl tonic::codec::Decoder for RawCodec {
    type Item = Vec<u8>;
    type Error = tonic::Status;
    fn decode(
        &mut self,
        buf: &mut tonic::codec::DecodeBuf<'_>,
    ) -> Result<Option<Vec<u8>>, tonic::Status> {
        use bytes::Buf;
        Ok(Some(buf.copy_to_bytes(buf.remaining()).to_vec()))
    }
}

/// Tune the quadrotor (inverse weight) through `client` and open an unconstrained session on it:
/// `(controller_id, session_id)`.
pub async fn open_quadrotor_session(client: &mut ltrmpc_client::Client) -> (String, String) {
    let id = client
        .tune(quadrotor_request(pb::WeightPreset::Inverse))
        .await
        .expect("tune")
        .controller_id;
    let sid = client
        .open_session(&id, pb::Solver::UnconstrainedLs, vec![], vec![])
        .await
        .expect("open");
    (id, sid)
}
