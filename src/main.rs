//! `teleop`: the one command-line tool of the teleop workspace. Argument parsing
//! and dispatch only; the work is done by the crates (`teleop-core`, `teleop-net`,
//! and the site and lab crates).

/// `println!` for a command's report that neither panics nor stops the work
/// when stdout is gone (`teleop netem … | head -1`, `certs issue … | head`):
/// the command finishes what it does (files, exit code) and the lines no one
/// reads are dropped.
macro_rules! outln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

/// `print!` as [`outln!`] does it.
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(std::io::stdout(), $($t)*);
    }};
}

mod bench;
mod bench_host;
mod bench_router;
mod bench_sites;
mod certs;
mod demo;
mod kin;
mod netem;
mod record_cmd;
mod replay;
mod router;
mod sites;
mod watch;

use anyhow::Context;
use clap::{Parser, Subcommand};
use std::io::Write;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "teleop", version, about = "Internet bilateral teleoperation", long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Kinematics as a tool: JSON lines on stdin, one JSON line out per line in.
    Kin {
        /// Which manipulator.
        #[arg(value_enum)]
        device: kin::Device,
        /// Which computation.
        #[arg(value_enum)]
        op: kin::Op,
    },
    /// Lab: run scenarios in virtual time (no argument: the chapter 5 set), print
    /// the comparison table and write it with plots and per-run folders; with
    /// --sweep, the scenarios over a grid of values of their keys.
    Lab {
        /// Scenario files (TOML); none: the shipped chapter 5 set.
        scenarios: Vec<std::path::PathBuf>,
        /// Output folder.
        #[arg(long, default_value = "lab-out")]
        out: std::path::PathBuf,
        /// Override every scenario's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// No progress on stderr.
        #[arg(long)]
        quiet: bool,
        /// Runs at a time (threads); default: every core of the machine. The
        /// files are the same whatever the number.
        #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
        jobs: Option<u16>,
        /// Sweep a numeric scenario key from FROM to TO by STEP
        /// (`link.delay_ms=0:500:50`); repeat for a grid. Needs scenario files;
        /// writes sweep.md, sweep.csv, sweep.json and sweep-<metric>.svg.
        #[arg(long, value_name = "KEY=FROM:TO:STEP")]
        sweep: Vec<String>,
    },
    /// The whole service on this machine: robot site, relay and operator site
    /// (scripted) as child processes over Zenoh through an emulated internet link;
    /// live progress, then a summary and plots in the output folder.
    Demo(demo::DemoFlags),
    /// A UDP/TCP relay running the link emulator in real time between two sites.
    Netem(netem::NetemFlags),
    /// The operator's site: the haptic master (simulated by default) over Zenoh.
    Master(sites::SiteFlags),
    /// The robot's site: the arm (simulated by default) over Zenoh, with its own safety.
    Slave(sites::SiteFlags),
    /// A live terminal view of a running cell: both sites' state and liveliness
    /// over Zenoh, refreshed a few times a second (one plain line each when not on
    /// a terminal).
    Watch(watch::WatchFlags),
    /// Session recordings: info, repair of a killed site's file, the link as a trace.
    #[command(subcommand)]
    Record(record_cmd::RecordWhat),
    /// A Zenoh router (embedded) that sites dial out to, across NAT; routers given
    /// as `connect` endpoints form a mesh.
    Router(router::RouterFlags),
    /// A deployment's CA and the certificates of its sites, observers and routers
    /// (mutual TLS; the names are the identities access control sees).
    Certs(certs::CertsFlags),
    /// Replays a recording through the same controllers and checks the outputs are
    /// bit-identical; with --scheme/--channel/--set, a what-if in the lab.
    Replay(replay::ReplayFlags),
    /// Speed figures, one JSON line per figure.
    #[command(subcommand)]
    Bench(BenchWhat),
}

#[derive(Subcommand)]
enum BenchWhat {
    /// FK, FK+Jacobian and IK of the CRS A465; FK+Jᵀ of the pantograph.
    Kin,
    /// The sites: round trips against bare Zenoh and raw UDP, the loop's jitter and
    /// compute while the demo runs (per wait strategy and scheduler), the relay's
    /// throughput and delivery-time error. Takes about 9 minutes with the default three rounds.
    Sites(bench_sites::SitesBenchFlags),
    /// What recording costs at 1 kHz: the loop's pushes, the recorder thread's
    /// work per tick, the file size.
    Record {
        /// Folder for the file written.
        #[arg(long, default_value = "bench-out")]
        out: std::path::PathBuf,
    },
    /// One `teleop router` serving N cells at 1 kHz (in-process client sessions):
    /// RTT p50/p99, loss and the router's CPU per N.
    Router(bench_router::RouterBenchFlags),
    /// What this host takes from a real-time thread, and when: one SCHED_FIFO
    /// thread per CPU in turn reads the clock; its gaps by phase in the
    /// millisecond (the floor under the loop's jitter).
    Host(bench_host::HostBenchFlags),
    /// The pong side of `bench sites`' bare Zenoh ping-pong, in its own process.
    #[command(hide = true)]
    Pong(bench_sites::PongFlags),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Kin { device, op } => kin::run(device, op),
        Command::Demo(f) => demo::run(f),
        Command::Netem(f) => netem::run(f),
        Command::Master(f) => sites::master(f),
        Command::Slave(f) => sites::slave(f),
        Command::Watch(f) => watch::run(f),
        Command::Record(w) => record_cmd::run(w),
        Command::Replay(f) => replay::run(f),
        Command::Router(f) => router::run(f),
        Command::Certs(f) => certs::run(f),
        Command::Lab {
            scenarios,
            out,
            seed,
            quiet,
            jobs,
            sweep,
        } => lab(
            teleop_lab::LabRequest {
                scenarios,
                out,
                seed,
                progress: !quiet,
            },
            jobs.map_or(0, usize::from),
            &sweep,
        ),
        Command::Bench(what) => match what {
            BenchWhat::Kin => bench::kin(),
            BenchWhat::Sites(f) => bench_sites::run(f),
            BenchWhat::Record { out } => bench::record(&out),
            BenchWhat::Router(f) => bench_router::run(f),
            BenchWhat::Host(f) => bench_host::run(f),
            BenchWhat::Pong(f) => bench_sites::pong(f),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // The reader went away (`teleop lab | head`): nothing left to say to it.
        Err(e) if is_broken_pipe(&e) => ExitCode::SUCCESS,
        // Ctrl-C: 128 + SIGINT, as a shell reports an interrupted command.
        Err(e) if e.downcast_ref::<demo::Interrupted>().is_some() => {
            eprintln!("teleop: {e:#}");
            let sig = e
                .downcast_ref::<demo::Interrupted>()
                .map_or(2, |i| i.signal);
            ExitCode::from(128 + sig.clamp(0, 127) as u8)
        }
        Err(e) => {
            eprintln!("teleop: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// `teleop lab`: a run of scenarios, or a sweep of them; prints the table.
fn lab(req: teleop_lab::LabRequest, jobs: usize, sweep: &[String]) -> anyhow::Result<()> {
    let (table, out) = if sweep.is_empty() {
        let r = teleop_lab::run_jobs(&req, jobs)?;
        (r.table, r.out)
    } else {
        let axes = sweep
            .iter()
            .map(|s| teleop_lab::sweep::Axis::parse(s))
            .collect::<Result<Vec<_>, _>>()?;
        let r = teleop_lab::sweep::run(&req, &axes, jobs)?;
        (r.table, r.out)
    };
    let mut stdout = std::io::stdout().lock();
    writeln!(stdout, "{table}\nwritten to {}", out.display())
        .and_then(|()| stdout.flush())
        .context("cannot write to stdout")
}

fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}
