//! `ltrmpc`: the command line of the ltrmpc service.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use ltrmpc_client::file::TuneFile;
use ltrmpc_client::Client;
use ltrmpc_proto::v1 as pb;

/// The server the commands talk to without `--server`.
const DEFAULT_SERVER: &str = "http://127.0.0.1:50051";

#[derive(Parser)]
#[command(
    name = "ltrmpc",
    version,
    about = "Tune and run output-feedback MPC by the frequency-domain method"
)]
struct Cli {
    /// Server URL (default http://127.0.0.1:50051; `demo` starts its own server without it);
    /// `sweep` and `load --resume` take it repeatedly (one URL per server, or one proxy URL).
    #[arg(long, global = true, action = clap::ArgAction::Append)]
    server: Vec<String>,
    /// Bearer token (default: $LTRMPC_TOKEN).
    #[arg(long, global = true, env = "LTRMPC_TOKEN", hide_env_values = true)]
    token: Option<String>,
    /// PEM file of the CA that signed the server's TLS certificate (with an https:// --server).
    #[arg(long, global = true)]
    tls_ca: Option<String>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Tune a controller from a TOML or JSON plant/spec file (see examples/quadrotor.toml).
    Tune {
        /// The file.
        file: String,
        /// Print the whole response as JSON-like debug output.
        #[arg(long)]
        full: bool,
        /// Write the loop-shape figures of the tuning (σ of the observer loop against the target
        /// ω_B/s, the shaped plant, G K, S and T, the poles) into this directory.
        #[arg(long, value_name = "DIR")]
        plot: Option<std::path::PathBuf>,
        /// Plot format of --plot: svg or png.
        #[arg(long, default_value = "svg", requires = "plot")]
        format: ltrmpc_client::plot::Format,
    },
    /// Controllers in the store.
    Controller {
        #[command(subcommand)]
        command: ControllerCommand,
    },
    /// Control sessions.
    Session {
        #[command(subcommand)]
        command: SessionCommand,
    },
    /// One control step of an open session.
    Step {
        /// Session id.
        session: String,
        /// Sequence number (1, 2, 3 ... per session).
        #[arg(long)]
        sequence: u64,
        /// Measured outputs, comma-separated.
        #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
        y: Vec<f64>,
        /// Reference (p values held, or N·p preview), comma-separated.
        #[arg(long, value_delimiter = ',', allow_negative_numbers = true)]
        reference: Vec<f64>,
    },
    /// The whole reproduction (tune the quadrotor, the three studies, normal and aggressive
    /// references) through a server started in process (or --server), with the report and plots.
    Demo {
        /// Output directory.
        #[arg(long, default_value = "ltrmpc-out")]
        out: std::path::PathBuf,
        /// Plot format: svg or png.
        #[arg(long, default_value = "svg")]
        format: ltrmpc_client::plot::Format,
        /// Shorten the simulated runs to this many seconds (default: the whole references).
        #[arg(long)]
        duration: Option<f64>,
        /// No progress bars.
        #[arg(long)]
        quiet: bool,
    },
    /// Plots and report.md of study report JSON files (no server needed).
    Plot(ltrmpc_client::plot_cmd::PlotArgs),
    /// Run a study on the server and write its report (JSON) to a file.
    Study {
        #[command(subcommand)]
        command: ltrmpc_client::study::StudyCommand,
    },
    /// Load test: K concurrent Control streams × S steps; reports throughput, latency, losses.
    Load(ltrmpc_client::load::LoadArgs),
    /// A grid of tracking studies (reference scale × solver × seed × ρ × N) spread over the
    /// --server URLs, merged into sweep.json, report.md and the RMSE-difference plot.
    Sweep(ltrmpc_client::sweep::SweepArgs),
}

#[derive(Subcommand)]
enum ControllerCommand {
    /// Show a stored controller.
    Show {
        /// Controller id.
        id: String,
        /// Print all matrices.
        #[arg(long)]
        full: bool,
    },
}

#[derive(Subcommand)]
enum SessionCommand {
    /// Open a session on a controller; prints the session id.
    Open {
        /// Controller id.
        controller: String,
    },
    /// Close a session.
    Close {
        /// Session id.
        session: String,
    },
}

fn print_tune(resp: &pb::TuneResponse, full: bool) {
    println!("controller_id: {}", resp.controller_id);
    if let Some(c) = &resp.controller {
        let dim = |m: &Option<pb::Matrix>| m.as_ref().map_or((0, 0), |m| (m.rows, m.cols));
        println!(
            "sample_time: {} s, horizon: {}, plant states: {}, disturbance states: {}",
            c.sample_time,
            c.horizon,
            dim(&c.a_nk).0,
            dim(&c.a_dk).0
        );
        if full {
            println!("{c:#?}");
        }
    }
    if let Some(d) = &resp.diagnostics {
        println!("gamma_min: {:.6}  gamma: {:.6}", d.gamma_min, d.gamma);
        println!("ltr_error: {:.4e}", d.ltr_error);
        println!(
            "dfl_discretization_error: {:.4e}",
            d.dfl_discretization_error
        );
        let rho = |v: &[pb::Complex]| v.iter().map(|c| c.re.hypot(c.im)).fold(0.0, f64::max);
        println!(
            "observer spectral radius: {:.6}, closed-loop spectral radius: {:.6}",
            rho(&d.observer_poles),
            rho(&d.closed_loop_poles)
        );
        for w in &d.warnings {
            println!("warning: {w}");
        }
    }
}

async fn run(cli: Cli) -> Result<(), String> {
    let tls = match &cli.tls_ca {
        Some(path) => {
            Some(ltrmpc_client::ClientTls::from_ca_file(path).map_err(|e| e.to_string())?)
        }
        None => None,
    };
    let several = match &cli.command {
        Command::Sweep(_) => true,
        Command::Load(args) => args.resume,
        _ => false,
    };
    if cli.server.len() > 1 && !several {
        return Err("--server: one URL (only `sweep` and `load --resume` take several)".into());
    }
    let server = cli.server.first().cloned();
    let connect = || async {
        Client::connect_with(
            server.as_deref().unwrap_or(DEFAULT_SERVER),
            cli.token.as_deref(),
            tls.as_ref(),
        )
        .await
        .map_err(|e| e.to_string())
    };
    match &cli.command {
        Command::Load(args) if args.resume => {
            let urls = if cli.server.is_empty() {
                vec![DEFAULT_SERVER.to_string()]
            } else {
                cli.server.clone()
            };
            ltrmpc_client::load_resume::run_cli(urls, cli.token.clone(), tls.clone(), args).await?
        }
        Command::Load(args) => ltrmpc_client::load::run_cli(connect().await?, args).await?,
        Command::Demo {
            out,
            format,
            duration,
            quiet,
        } => {
            let opts = ltrmpc_client::demo::DemoOptions {
                server: server.clone(),
                token: cli.token.clone(),
                out: out.clone(),
                format: *format,
                duration: *duration,
                progress: !quiet,
            };
            let outcome = ltrmpc_client::demo::run(&opts)
                .await
                .map_err(|e| e.to_string())?;
            print!("{}", outcome.summary);
            println!(
                "wrote {} and {} files in {:.1} s",
                outcome.report.display(),
                outcome.files.len(),
                outcome.elapsed.as_secs_f64()
            );
        }
        Command::Sweep(args) => {
            let servers = if cli.server.is_empty() {
                vec![DEFAULT_SERVER.to_string()]
            } else {
                cli.server.clone()
            };
            let opts = ltrmpc_client::sweep::SweepOptions {
                servers,
                token: cli.token.clone(),
                tls: tls.clone(),
                args: args.clone(),
            };
            let outcome = ltrmpc_client::sweep::run(&opts)
                .await
                .map_err(|e| e.to_string())?;
            for p in &outcome.report.points {
                let d = &p.rmse_difference;
                println!(
                    "scale {} ρ {:e} N {} {}: RMSE difference {:.4e} [{:.4e}, {:.4e}]",
                    p.scale, p.rho, p.horizon, p.solver, d.mean, d.low, d.high
                );
            }
            for f in &outcome.files {
                println!("wrote {}", f.display());
            }
        }
        Command::Plot(args) => {
            let (path, table) = ltrmpc_client::plot_cmd::run(args).map_err(|e| e.to_string())?;
            print!("{table}");
            println!("wrote {}", path.display());
        }
        Command::Tune {
            file,
            full,
            plot,
            format,
        } => {
            let req = TuneFile::read(file)
                .map_err(|e| e.to_string())?
                .to_request()?;
            let mut client = connect().await?;
            let resp = client.tune(req.clone()).await.map_err(|e| e.to_string())?;
            print_tune(&resp, *full);
            if let Some(dir) = plot {
                let files = ltrmpc_client::plot::tune_plots(&req, &resp, dir, *format)
                    .map_err(|e| e.to_string())?;
                for f in files {
                    println!("wrote {}", f.display());
                }
            }
        }
        Command::Controller {
            command: ControllerCommand::Show { id, full },
        } => {
            let mut client = connect().await?;
            let resp = client.get_controller(id).await.map_err(|e| e.to_string())?;
            print_tune(&resp, *full);
        }
        Command::Session {
            command: SessionCommand::Open { controller },
        } => {
            let mut client = connect().await?;
            let id = client
                .open_session(controller, pb::Solver::UnconstrainedLs, vec![], vec![])
                .await
                .map_err(|e| e.to_string())?;
            println!("{id}");
        }
        Command::Session {
            command: SessionCommand::Close { session },
        } => {
            let mut client = connect().await?;
            client
                .close_session(session)
                .await
                .map_err(|e| e.to_string())?;
        }
        Command::Step {
            session,
            sequence,
            y,
            reference,
        } => {
            let mut client = connect().await?;
            let resp = client
                .step(pb::StepRequest {
                    session_id: session.clone(),
                    sequence: *sequence,
                    y_measured: y.clone(),
                    reference: reference.clone(),
                    solver: pb::Solver::Unspecified as i32,
                    applied_input: Vec::new(),
                    bounds: None,
                })
                .await
                .map_err(|e| e.to_string())?;
            let fmt = |v: &[f64]| {
                v.iter()
                    .map(|x| format!("{x:.6}"))
                    .collect::<Vec<_>>()
                    .join(",")
            };
            println!("sequence: {}", resp.sequence);
            println!("u: {}", fmt(&resp.u));
            println!("state_estimate: {}", fmt(&resp.state_estimate));
            if let Some(info) = resp.info {
                println!(
                    "status: {:?}, solve_time_us: {:.1}",
                    pb::SolveStatus::try_from(info.status).unwrap_or(pb::SolveStatus::Unspecified),
                    info.solve_time_us
                );
            }
        }
        Command::Study { command } => {
            let mut client = connect().await?;
            ltrmpc_client::study::run(&mut client, command)
                .await
                .map_err(|e| e.to_string())?;
        }
    }
    Ok(())
}

#[tokio::main]
async fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
