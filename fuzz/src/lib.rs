//! The shared harness of the fuzz targets: one in-process `LtrMpcService` (small limits, so that
//! inputs stay fast), a tuned quadrotor controller and a pool of open sessions, and the check that
//! every answer is `Ok` or a status with a message that is not `INTERNAL`/`UNKNOWN` (the handlers
//! turn a caught panic into `INTERNAL`, so that counts as a crash too).

use std::sync::OnceLock;

use ltrmpc_server::service::{Limits, LtrMpcService, ServerConfig};
use ltrmpc_proto::v1 as pb;
use ltrmpc_proto::v1::ltr_mpc_server::LtrMpc;
use tonic::{Code, Request, Response, Status};

/// The service and what the targets point requests at.
pub struct Harness {
    /// Runs the async handlers.
    pub rt: tokio::runtime::Runtime,
    /// The service under test.
    pub svc: LtrMpcService,
    /// A tuned controller (the quadrotor, inverse preset).
    pub controller_id: String,
    /// Open sessions on it (unconstrained and Clarabel).
    pub sessions: Vec<String>,
}

/// The quadrotor `TuneRequest`.
pub fn quadrotor() -> pb::TuneRequest {
    use ltrmpc::quadrotor as q;
    use ltrmpc_server::service::convert::to_matrix;
    let p = q::plant();
    pb::TuneRequest {
        plant: Some(pb::Plant {
            model: Some(pb::StateSpace {
                a: Some(to_matrix(&p.a)),
                b: Some(to_matrix(&p.b)),
                c: Some(to_matrix(&p.c_meas)),
                d: None,
            }),
            measured_output: None,
            controlled_output: Some(to_matrix(&p.c_control)),
            input_gain: vec![],
            ..Default::default()
        }),
        spec: Some(pb::TuningSpec {
            sample_time: q::TS,
            horizon: 10,
            rho: q::RHO,
            observer: Some(pb::ObserverDesign {
                design: Some(pb::observer_design::Design::LoopShaping(pb::LoopShaping {
                    bandwidth: q::OMEGA_B,
                    preset: pb::WeightPreset::Inverse as i32,
                    ..Default::default()
                })),
            }),
            ..Default::default()
        }),
    }
}

/// The harness, built on first use.
pub fn harness() -> &'static Harness {
    static H: OnceLock<Harness> = OnceLock::new();
    H.get_or_init(|| {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("runtime");
        let dir = std::env::temp_dir().join(format!("ltrmpc-fuzz-{}", std::process::id()));
        let svc = LtrMpcService::new(ServerConfig {
            data_dir: dir,
            limits: Limits {
                max_states: 8,
                max_inputs: 4,
                max_outputs: 8,
                max_horizon: 20,
                max_dimension: 16,
                max_decision_variables: 40,
                max_qp_decision_variables: 40,
                ..Limits::default()
            },
            max_sessions: 64,
            ..ServerConfig::default()
        })
        .expect("service");
        let (controller_id, sessions) = rt.block_on(async {
            let id = svc
                .tune(Request::new(quadrotor()))
                .await
                .expect("quadrotor tunes")
                .into_inner()
                .controller_id;
            let mut sessions = Vec::new();
            for solver in [pb::Solver::UnconstrainedLs, pb::Solver::ClarabelQp] {
                let req = pb::OpenSessionRequest {
                    controller_id: id.clone(),
                    solver: solver as i32,
                    ..Default::default()
                };
                let sid = svc
                    .open_session(Request::new(req))
                    .await
                    .expect("open")
                    .into_inner()
                    .session_id;
                sessions.push(sid);
            }
            (id, sessions)
        });
        Harness {
            rt,
            svc,
            controller_id,
            sessions,
        }
    })
}

/// Panics (a crash for libFuzzer) unless `r` is `Ok` or a proper status.
pub fn check<T>(what: &str, r: &Result<Response<T>, Status>) {
    if let Err(s) = r {
        assert!(
            !s.message().is_empty(),
            "{what}: {:?} without a message",
            s.code()
        );
        assert!(
            !matches!(s.code(), Code::Internal | Code::Unknown),
            "{what}: {:?}: {}",
            s.code(),
            s.message()
        );
    }
}
