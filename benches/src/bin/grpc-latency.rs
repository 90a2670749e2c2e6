//! Per-step gRPC latency over loopback by interleaved rounds (quadrotor with fixed gains, the
//! unconstrained law, so the rows measure the service): ltrmpc's `Step` and `Control` against a
//! bare tonic echo of the same message sizes (`ltrmpc_benches::echo`), over TCP and over a Unix
//! domain socket, in one process and one sitting.
//!
//! Each variant is a server (its own multi-threaded runtime, one worker per core unless
//! `--workers`, or one with `srv1` in its name; with `--compare-echo` all servers share one such
//! runtime) and a client (one current-thread runtime shared by all clients, on this thread). Round r runs `--block` steps of every variant in turn, so load
//! from other processes hits all of them alike. Printed: per variant the median per-step time over
//! rounds and its ratio to the first variant of its mode.
//!
//! `target/release/grpc-latency --compare-echo` runs `echo`, `ltrmpc`, `echo-uds`, `ltrmpc-uds`
//! in both modes and prints, last, `ratio unary X stream Y` (ltrmpc over TCP / the echo over TCP).
//! `--variants shipped,srv1 --mode unary` is the older A/B of server settings.

use std::time::{Duration, Instant};

use clap::Parser;
use ltrmpc_benches::echo::{serve_echo_tcp, serve_echo_unix, EchoClient};
use ltrmpc_client::{connect_channel, Client};
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::{bind_unix, serve_service_unix, LtrMpcService, ServerConfig};
use ltrmpc_tests::{quadrotor_request, TestServer};
use tonic::transport::Channel;

#[derive(Parser, Debug)]
struct Args {
    /// `unary` or `stream` (ignored with --compare-echo, which runs both).
    #[arg(long, default_value = "unary")]
    mode: String,
    /// Comma-separated variants: `echo`, `echo-uds`, `ltrmpc-uds`, or any other name for
    /// ltrmpc over TCP (`srv1` in a name: one server worker). Every variant's server stays up for
    /// the whole run.
    #[arg(long, default_value = "shipped")]
    variants: String,
    /// Run the bare echo and ltrmpc, over TCP and the Unix socket, unary and streaming; print
    /// `ratio unary X stream Y` last.
    #[arg(long)]
    compare_echo: bool,
    /// Rounds (each runs every variant once).
    #[arg(long, default_value_t = 20)]
    rounds: usize,
    /// Steps per variant per round.
    #[arg(long, default_value_t = 2000)]
    block: usize,
    /// Server runtime workers (0: one per core, as `#[tokio::main]`).
    #[arg(long, default_value_t = 0)]
    workers: usize,
}

fn request(sid: &str, k: u64) -> pb::StepRequest {
    pb::StepRequest {
        session_id: sid.to_string(),
        sequence: k,
        y_measured: vec![0.01 * (k as f64).sin(), 0.0, 0.0, 0.0],
        reference: vec![0.5, -0.5],
        ..Default::default()
    }
}

enum Stub {
    Ltrmpc(Client),
    Echo(EchoClient<Channel>),
}

type StreamPair = (
    tokio::sync::mpsc::Sender<pb::StepRequest>,
    tonic::Streaming<pb::StepResponse>,
);

struct Variant {
    name: String,
    stream_mode: bool,
    stub: Stub,
    sid: String,
    seq: u64,
    stream: Option<StreamPair>,
    samples: Vec<f64>,
    cpu: Vec<f64>,
    switches: Vec<f64>,
    /// Wall time per step of the blocks during which other processes used < 5 % of the CPUs.
    quiet: Vec<f64>,
}

/// A server runtime: one worker per core unless `workers` says otherwise.
fn server_runtime(workers: usize) -> tokio::runtime::Runtime {
    let mut b = tokio::runtime::Builder::new_multi_thread();
    if workers > 0 {
        b.worker_threads(workers);
    }
    b.enable_all().build().expect("server runtime")
}

/// What keeps a variant's server alive.
enum Server {
    Tcp(#[allow(dead_code)] TestServer),
    Other,
}

/// Start the server of variant `name` on `rt`; its URL.
fn start_server(
    rt: &tokio::runtime::Runtime,
    name: &str,
    template: &pb::StepResponse,
) -> (String, Server) {
    let dir = ltrmpc_tests::temp_dir(&format!("lat-{name}"));
    let sock = dir.join("s.sock");
    let config = ServerConfig {
        data_dir: dir.join("data"),
        ..ServerConfig::default()
    };
    match name {
        "echo" => {
            let url = rt
                .block_on(serve_echo_tcp(template.clone()))
                .expect("echo server");
            (url, Server::Other)
        }
        "echo-uds" => {
            rt.block_on(serve_echo_unix(template.clone(), &sock))
                .expect("echo server");
            (format!("unix:{}", sock.display()), Server::Other)
        }
        "ltrmpc-uds" => {
            let service = LtrMpcService::new(config).expect("service");
            let listener = rt.block_on(bind_unix(&sock)).expect("bind");
            rt.spawn(serve_service_unix(
                service,
                listener,
                std::future::pending(),
            ));
            (format!("unix:{}", sock.display()), Server::Other)
        }
        _ => {
            let server = rt.block_on(TestServer::start(config));
            (server.url(), Server::Tcp(server))
        }
    }
}

/// The quadrotor with fixed gains (no schedule): the law costs about 0.3 µs.
fn fixed_quadrotor() -> pb::TuneRequest {
    let mut fixed = quadrotor_request(pb::WeightPreset::Inverse);
    if let Some(p) = fixed.plant.as_mut() {
        p.input_gain.clear();
    }
    fixed
}

/// A variant's client: for ltrmpc a session on the fixed quadrotor.
async fn open(url: &str, echo: bool, stream: bool) -> (Stub, String, Option<StreamPair>) {
    if echo {
        let mut c = EchoClient::new(connect_channel(url).await.expect("connect"));
        let s = if stream {
            let (tx, rx) = tokio::sync::mpsc::channel(4);
            let out = c
                .control(tokio_stream::wrappers::ReceiverStream::new(rx))
                .await
                .expect("control")
                .into_inner();
            Some((tx, out))
        } else {
            None
        };
        return (Stub::Echo(c), "echo".into(), s);
    }
    let mut client = Client::connect(url, None).await.expect("connect");
    let id = client
        .tune(fixed_quadrotor())
        .await
        .expect("tune")
        .controller_id;
    let sid = client
        .open_session(&id, pb::Solver::UnconstrainedLs, vec![], vec![])
        .await
        .expect("open");
    let s = if stream {
        Some(client.control(4).await.expect("control"))
    } else {
        None
    };
    (Stub::Ltrmpc(client), sid, s)
}

/// One real answer of ltrmpc, the echo's template (the sizes the server sends).
fn template(rt: &tokio::runtime::Runtime, server_rt: &tokio::runtime::Runtime) -> pb::StepResponse {
    let server = server_rt.block_on(TestServer::start(ServerConfig {
        data_dir: ltrmpc_tests::temp_dir("lat-template"),
        ..ServerConfig::default()
    }));
    let url = server.url();
    rt.block_on(async {
        let (stub, sid, _) = open(&url, false, false).await;
        match stub {
            Stub::Ltrmpc(mut c) => c.step(request(&sid, 1)).await.expect("step"),
            Stub::Echo(_) => unreachable!("opened as ltrmpc"),
        }
    })
}

fn main() {
    let args = Args::parse();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("client runtime");
    let (names, modes): (Vec<String>, Vec<bool>) = if args.compare_echo {
        (
            ["echo", "ltrmpc", "echo-uds", "ltrmpc-uds"]
                .map(String::from)
                .to_vec(),
            vec![false, true],
        )
    } else {
        let stream = match args.mode.as_str() {
            "unary" => false,
            "stream" => true,
            m => {
                eprintln!("--mode: unknown mode {m} (unary or stream)");
                std::process::exit(2);
            }
        };
        (
            args.variants.split(',').map(String::from).collect(),
            vec![stream],
        )
    };
    let template_rt = server_runtime(args.workers);
    let tpl = template(&rt, &template_rt);
    drop(template_rt);
    let mut variants = Vec::new();
    let mut runtimes = Vec::new();
    let mut servers = Vec::new();
    // --compare-echo: every server on one runtime (the same worker threads serve the echo and
    // ltrmpc, and no other runtime's idle workers change the wake-ups of one variant only)
    let shared = args.compare_echo.then(|| server_runtime(args.workers));
    for name in &names {
        let workers = if name.contains("srv1") {
            1
        } else {
            args.workers
        };
        let own = shared.is_none().then(|| server_runtime(workers));
        let server_rt = own.as_ref().or(shared.as_ref()).expect("a server runtime");
        let (url, server) = start_server(server_rt, name, &tpl);
        for &stream_mode in &modes {
            let (stub, sid, stream) =
                rt.block_on(open(&url, name.starts_with("echo"), stream_mode));
            variants.push(Variant {
                name: name.clone(),
                stream_mode,
                stub,
                sid,
                seq: 0,
                stream,
                samples: Vec::new(),
                cpu: Vec::new(),
                switches: Vec::new(),
                quiet: Vec::new(),
            });
        }
        runtimes.extend(own);
        servers.push(server);
    }
    // round 0 is the warm-up
    for round in 0..=args.rounds {
        for v in variants.iter_mut() {
            let (cpu0, cs0) = counters();
            let sys0 = system_busy_ns();
            let per = rt.block_on(run_block(v, args.block));
            let (cpu1, cs1) = counters();
            let sys1 = system_busy_ns();
            let wall_ns = per.as_secs_f64() * 1e9 * args.block as f64;
            let foreign = (sys1 - sys0 - (cpu1 - cpu0) as f64) / (2.0 * wall_ns);
            if round > 0 {
                if foreign < 0.05 {
                    v.quiet.push(per.as_secs_f64() * 1e6);
                }
                v.samples.push(per.as_secs_f64() * 1e6);
                v.cpu.push((cpu1 - cpu0) as f64 / 1e3 / args.block as f64);
                v.switches.push((cs1 - cs0) as f64 / args.block as f64);
            }
        }
    }
    println!("rounds {} block {}", args.rounds, args.block);
    let mut medians = Vec::new();
    for &mode in &modes {
        let base = variants
            .iter()
            .find(|v| v.stream_mode == mode)
            .map(|v| median(&mut v.samples.clone()))
            .unwrap_or(f64::NAN);
        for v in variants.iter_mut().filter(|v| v.stream_mode == mode) {
            let m = median(&mut v.samples);
            let lo = v.samples[v.samples.len() / 4];
            let hi = v.samples[(3 * v.samples.len()) / 4];
            let nq = v.quiet.len();
            let quiet = if nq > 0 {
                median(&mut v.quiet)
            } else {
                f64::NAN
            };
            println!(
                "{:<7} {:<12} median {:8.2} µs  (IQR {:.2}–{:.2})  ratio {:.3}  cpu {:.2} µs/step  \
                 switches {:.2}/step  quiet median {:.2} µs ({} blocks)",
                if mode { "stream" } else { "unary" },
                v.name,
                m,
                lo,
                hi,
                m / base,
                median(&mut v.cpu),
                median(&mut v.switches),
                quiet,
                nq
            );
            medians.push((v.name.clone(), mode, m));
        }
    }
    if args.compare_echo {
        let get = |name: &str, mode: bool| {
            medians
                .iter()
                .find(|(n, m, _)| n == name && *m == mode)
                .map_or(f64::NAN, |(_, _, t)| *t)
        };
        println!(
            "uds/tcp ltrmpc unary {:.3} stream {:.3}",
            get("ltrmpc-uds", false) / get("ltrmpc", false),
            get("ltrmpc-uds", true) / get("ltrmpc", true)
        );
        println!(
            "ratio unary {:.3} stream {:.3}",
            get("ltrmpc", false) / get("echo", false),
            get("ltrmpc", true) / get("echo", true)
        );
    }
    drop(variants);
    drop(servers);
    drop(runtimes);
    drop(shared);
}

async fn run_block(v: &mut Variant, n: usize) -> Duration {
    let start = Instant::now();
    for _ in 0..n {
        v.seq += 1;
        let req = request(&v.sid, v.seq);
        match (&mut v.stream, &mut v.stub) {
            (None, Stub::Ltrmpc(c)) => {
                c.step(req).await.expect("step");
            }
            (None, Stub::Echo(c)) => {
                c.step(req).await.expect("step");
            }
            (Some((tx, rx)), _) => {
                tx.send(req).await.expect("send");
                rx.message().await.expect("ok").expect("response");
            }
        }
    }
    start.elapsed() / n as u32
}

fn median(x: &mut [f64]) -> f64 {
    if x.is_empty() {
        return f64::NAN;
    }
    x.sort_by(|a, b| a.total_cmp(b));
    x[x.len() / 2]
}

/// CPU time (ns, all threads of this process) and voluntary context switches (waits).
fn counters() -> (u64, u64) {
    let mut cpu = 0u64;
    let mut cs = 0u64;
    if let Ok(tasks) = std::fs::read_dir("/proc/self/task") {
        for t in tasks.flatten() {
            let p = t.path();
            if let Ok(s) = std::fs::read_to_string(p.join("schedstat")) {
                cpu += s
                    .split_whitespace()
                    .next()
                    .and_then(|x| x.parse::<u64>().ok())
                    .unwrap_or(0);
            }
            if let Ok(s) = std::fs::read_to_string(p.join("status")) {
                for line in s.lines() {
                    if line.starts_with("voluntary_ctxt_switches") {
                        cs += line
                            .split_whitespace()
                            .last()
                            .and_then(|x| x.parse::<u64>().ok())
                            .unwrap_or(0);
                    }
                }
            }
        }
    }
    (cpu, cs)
}

/// Busy CPU time of the whole machine (all CPUs, /proc/stat user+nice+system+irq+softirq+steal), ns.
fn system_busy_ns() -> f64 {
    let s = std::fs::read_to_string("/proc/stat").unwrap_or_default();
    let line = s.lines().next().unwrap_or("");
    let v: Vec<f64> = line
        .split_whitespace()
        .skip(1)
        .filter_map(|x| x.parse().ok())
        .collect();
    if v.len() < 8 {
        return 0.0;
    }
    // USER_HZ = 100
    (v[0] + v[1] + v[2] + v[5] + v[6] + v[7]) * 1e7
}
