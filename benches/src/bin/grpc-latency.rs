//! A/B driver of the per-step gRPC latency (quadrotor with fixed gains, unconstrained law) over
//! loopback, for profiling and for choosing transport settings by interleaved measurement.
//!
//! Each variant is a server (its own runtime) and a client (one current-thread runtime shared by
//! all clients, on this thread). Rounds interleave the variants: round r runs `--block` steps of
//! every variant in turn, so load from other processes hits all of them alike. Printed: the median
//! per-step time over rounds of each variant and its ratio to the first variant.
//!
//! `cargo run --profile bench -p ltrmpc-benches --example grpc_latency -- --mode unary \
//!   --variants shipped,srv1 --rounds 30 --block 2000`

use std::time::{Duration, Instant};

use clap::Parser;
use ltrmpc_client::Client;
use ltrmpc_proto::v1 as pb;
use ltrmpc_server::service::ServerConfig;
use ltrmpc_tests::{quadrotor_request, TestServer};

#[derive(Parser, Debug)]
struct Args {
    /// `unary` or `stream`.
    #[arg(long, default_value = "unary")]
    mode: String,
    /// Comma-separated variant names (`srv1` in a name: one server worker). Caution: every
    /// variant's server stays up for the whole run, and idle workers of one server change the
    /// wake-up latency of the others (measure a single variant per process for absolute numbers).
    #[arg(long, default_value = "shipped")]
    variants: String,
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
        applied_input: Vec::new(),
        bounds: None,
        session_id: sid.to_string(),
        sequence: k,
        y_measured: vec![0.01 * (k as f64).sin(), 0.0, 0.0, 0.0],
        reference: vec![0.5, -0.5],
        solver: pb::Solver::Unspecified as i32,
    }
}

struct Variant {
    name: String,
    client: Client,
    sid: String,
    seq: u64,
    stream: Option<(
        tokio::sync::mpsc::Sender<pb::StepRequest>,
        tonic::Streaming<pb::StepResponse>,
    )>,
    samples: Vec<f64>,
    cpu: Vec<f64>,
    switches: Vec<f64>,
    /// Wall time per step of the blocks during which other processes used < 5 % of the CPUs.
    quiet: Vec<f64>,
    _server_rt: tokio::runtime::Runtime,
    _server: TestServer,
}

fn start_server(
    workers: usize,
    dir: std::path::PathBuf,
) -> (tokio::runtime::Runtime, String, TestServer) {
    let mut b = tokio::runtime::Builder::new_multi_thread();
    if workers > 0 {
        b.worker_threads(workers);
    }
    let rt = b.enable_all().build().expect("server runtime");
    let server = rt.block_on(TestServer::start(ServerConfig {
        data_dir: dir,
        ..ServerConfig::default()
    }));
    let url = server.url();
    (rt, url, server)
}

fn main() {
    let args = Args::parse();
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("client runtime");
    let mut fixed = quadrotor_request(pb::WeightPreset::Inverse);
    if let Some(p) = fixed.plant.as_mut() {
        p.input_gain.clear();
    }
    let stream = match args.mode.as_str() {
        "unary" => false,
        "stream" => true,
        m => panic!("unknown mode {m}"),
    };
    let mut variants = Vec::new();
    for name in args.variants.split(',') {
        let dir = ltrmpc_tests::temp_dir(&format!("lat-{name}"));
        // `srv1`: a one-worker server runtime.
        let workers = if name.contains("srv1") {
            1
        } else {
            args.workers
        };
        let (server_rt, url, server) = start_server(workers, dir);
        let mut client = rt.block_on(Client::connect(&url, None)).expect("connect");
        let id = rt
            .block_on(client.tune(fixed.clone()))
            .expect("tune")
            .controller_id;
        let sid = rt
            .block_on(client.open_session(&id, pb::Solver::UnconstrainedLs, vec![], vec![]))
            .expect("open");
        let stream = if stream {
            Some(rt.block_on(client.control(4)).expect("control"))
        } else {
            None
        };
        variants.push(Variant {
            name: name.to_string(),
            client,
            sid,
            seq: 0,
            stream,
            samples: Vec::new(),
            cpu: Vec::new(),
            switches: Vec::new(),
            quiet: Vec::new(),
            _server_rt: server_rt,
            _server: server,
        });
    }
    // warm-up: one block each
    for round in 0..=args.rounds {
        for v in variants.iter_mut() {
            let (cpu0, cs0) = counters();
            let sys0 = system_busy_ns();
            let per = rt.block_on(run_block(v, args.block));
            let (cpu1, cs1) = counters();
            let sys1 = system_busy_ns();
            let wall_ns = per.as_secs_f64() * 1e9 * args.block as f64;
            let foreign = (sys1 - sys0 - (cpu1 - cpu0) as f64) / (2.0 * wall_ns);
            if round > 0 && foreign < 0.05 {
                v.quiet.push(per.as_secs_f64() * 1e6);
            }
            if round > 0 {
                v.samples.push(per.as_secs_f64() * 1e6);
                v.cpu.push((cpu1 - cpu0) as f64 / 1e3 / args.block as f64);
                v.switches.push((cs1 - cs0) as f64 / args.block as f64);
            }
        }
    }
    let base = median(&mut variants[0].samples.clone());
    println!(
        "mode {} rounds {} block {}",
        args.mode, args.rounds, args.block
    );
    for v in variants.iter_mut() {
        let m = median(&mut v.samples);
        let lo = v.samples[v.samples.len() / 4];
        let hi = v.samples[(3 * v.samples.len()) / 4];
        let cpu = median(&mut v.cpu);
        let cs = median(&mut v.switches);
        let nq = v.quiet.len();
        let quiet = if nq > 0 {
            median(&mut v.quiet)
        } else {
            f64::NAN
        };
        println!(
            "{:<24} median {:8.2} µs  (IQR {:.2}–{:.2})  ratio {:.3}  cpu {:.2} µs/step  \
             switches {:.2}/step  quiet median {:.2} µs ({} blocks)",
            v.name,
            m,
            lo,
            hi,
            m / base,
            cpu,
            cs,
            quiet,
            nq
        );
    }
}

async fn run_block(v: &mut Variant, n: usize) -> Duration {
    let start = Instant::now();
    for _ in 0..n {
        v.seq += 1;
        let req = request(&v.sid, v.seq);
        match &mut v.stream {
            None => {
                v.client.step(req).await.expect("step");
            }
            Some((tx, rx)) => {
                tx.send(req).await.expect("send");
                rx.message().await.expect("ok").expect("response");
            }
        }
    }
    start.elapsed() / n as u32
}

fn median(x: &mut [f64]) -> f64 {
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
