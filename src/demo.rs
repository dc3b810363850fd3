//! `teleop demo`: the whole service on this machine. Starts `teleop slave`,
//! `teleop netem` and `teleop master` (scripted operator) as child processes of
//! this binary — exactly what a deployment runs —, with the master's Zenoh links
//! going through the relay (UDP for the real-time data with the profile's delay
//! and loss, TCP for Zenoh's own traffic with the delay only). Shows live progress
//! scraped from the sites' Prometheus endpoints, then merges the two sites'
//! per-tick series into a summary table, `summary.json`, `series.csv` and the
//! lab's plots under the output folder.

use anyhow::{Context, bail};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use teleop_lab::record::Row;
use teleop_shell::series::{self, SeriesRow};

/// Flags of `teleop demo`.
#[derive(clap::Args, Debug, Clone)]
pub struct DemoFlags {
    /// Scheme: kfb, peb, wave, wave_matrix, tdpa.
    #[arg(long, default_value = "wave")]
    pub scheme: String,
    /// Channel: plain, csm, wave-integral (the last two for wave schemes)
    /// [default: csm for the wave schemes, plain for the others].
    #[arg(long)]
    pub channel: Option<String>,
    /// The relay's link profile (ideal, lan, wifi, transatlantic, internet, mobile-bad, satellite, lossy-ci).
    #[arg(long, default_value = "internet")]
    pub profile: String,
    /// Or explicit `[link.emulator]` keys for the relay (as `teleop netem --set`).
    #[arg(long = "set", conflicts_with = "profile")]
    pub set: Vec<String>,
    /// Seconds the operator works (the press-and-glide script takes about 18 s).
    #[arg(long, default_value_t = 20.0)]
    pub duration: f64,
    /// Output folder.
    #[arg(long, default_value = "demo-out")]
    pub out: PathBuf,
    /// Seed of the relay's emulator.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// First of 7 consecutive ports to use (default: free ports chosen by the OS).
    #[arg(long)]
    pub base_port: Option<u16>,
    /// Cell name (keys `teleop/<cell>/…`).
    #[arg(long, default_value = "demo")]
    pub cell: String,
    /// No live progress.
    #[arg(long)]
    pub quiet: bool,
    /// A `[loop]` key for both sites, as TOML: `--loop wait=\"sleep-spin\"`,
    /// `--loop fifo_priority=10` (repeatable).
    #[arg(long = "loop")]
    pub loop_keys: Vec<String>,
    /// No relay: the operator site connects straight to the robot site (no
    /// emulated delay or loss; for measuring the sites' own latency).
    #[arg(long, conflicts_with_all = ["profile", "set"])]
    pub direct: bool,
    /// Do not record the sites' sessions (by default each writes `<role>.mcap` in
    /// the output folder).
    #[arg(long)]
    pub no_record: bool,
    /// Force scale: the robot's contact force is shown at the handle times this
    /// (`[supervisor] force_scale` of both sites; the pantograph renders at most
    /// 2.25 / 0.5 / 2.6 N, table 5.1, so contacts of 5–10 N are shown at 1/4).
    #[arg(long, default_value_t = 0.25)]
    pub force_scale: f64,
    /// The scripted operator's grip on the handle, `STIFFNESS,DAMPING` (N/m,
    /// N·s/m; `[operator.hand]`), for example `100,5` for the light grip with
    /// which KFB rings on the stiff surface [the hand's defaults].
    #[arg(long, value_parser = parse_hand)]
    pub hand: Option<(f64, f64)>,
    /// The relay's SCHED_FIFO priority (`teleop netem --fifo-priority`; 0: the
    /// normal scheduler).
    #[arg(long, default_value_t = teleop_shell::relay::RelayConfig::DEFAULT_FIFO_PRIORITY)]
    pub relay_fifo_priority: i32,
    /// The relay's spin before a due time, µs (`teleop netem --spin-us`).
    #[arg(long, default_value_t = teleop_shell::relay::RelayConfig::DEFAULT_SPIN_US)]
    pub relay_spin_us: u32,
    /// The relay's CPU latency request, µs (`teleop netem --cpu-latency-us`;
    /// -1: none).
    #[arg(long, default_value_t = 0, allow_negative_numbers = true)]
    pub relay_cpu_latency_us: i32,
    /// The sites' packet watchdog, ms (`[site] watchdog_ms`; 2–10000): a gap
    /// this long between valid packets is a lost link and a restart through
    /// start-up [from the link: 1.5 × the longest gap between deliveries of a
    /// 1 kHz stream over 60 s of the relay's link without its blackouts (the
    /// outages it is there to catch), emulated here with the same seed, and at
    /// least 30 ms].
    #[arg(long)]
    pub watchdog_ms: Option<f64>,
    /// The robot site's contact-force guard, N, or `off` (`[supervisor]
    /// contact_force_max_n`; README, "The contact-force guard"): over it the arm
    /// yields, holds, and waits for the operator's start-up.
    #[arg(long, value_parser = parse_force_guard, default_value = "40")]
    pub contact_force_max: Limit,
    /// The robot site's tool speed limit, m/s, or `off` (`[supervisor]
    /// tool_speed_max_m_s`; README, "The contact-force guard"): faster, the
    /// arm gets joint damping alone, so it meets a surface with less momentum.
    #[arg(long, value_parser = parse_speed_limit, default_value = "off")]
    pub tool_speed_max: Limit,
    /// Do not print the summary table (the bench reads the returned figures).
    #[arg(skip)]
    pub quiet_summary: bool,
}

impl DemoFlags {
    /// The channel: `--channel`, or CSM for the wave schemes and the plain
    /// channel for the others (which send no waves).
    pub fn channel(&self) -> &str {
        self.channel
            .as_deref()
            .unwrap_or(if self.scheme.starts_with("wave") {
                "csm"
            } else {
                "plain"
            })
    }
}

/// The shortest watchdog the demo sets (ms): what the sites default to.
const MIN_WATCHDOG_MS: f64 = 30.0;

/// The sites' watchdog (ms) and Zenoh's handshake timeout (ms) the demo sets on
/// `link` (seeded `seed`), from one emulated stream ([`LinkRhythm`]); the
/// sites' defaults when the link cannot be emulated.
fn link_timing(link: &teleop_net::emulator::LinkConfig, seed: u64) -> (f64, u64) {
    LinkRhythm::of(link, seed).map_or((MIN_WATCHDOG_MS, 2000), |r| {
        (r.watchdog_ms(), r.open_timeout_ms())
    })
}

/// What a 1 kHz stream of 96-byte datagrams meets over 60 s of a link without
/// its blackouts (emulated with the relay's seed).
struct LinkRhythm {
    /// The longest gap between two deliveries (ms).
    longest_gap_ms: u64,
    /// The longest time from sending to delivery (ms).
    longest_delay_ms: u64,
}

impl LinkRhythm {
    fn of(link: &teleop_net::emulator::LinkConfig, seed: u64) -> Option<LinkRhythm> {
        let path = teleop_net::emulator::LinkConfig {
            blackouts: Vec::new(),
            ..link.clone()
        };
        let mut e = teleop_net::emulator::LinkEmulator::new(path, seed).ok()?;
        let mut buf = vec![0u8; link.max_datagram.max(96)];
        let (mut last, mut longest_gap_ms, mut longest_delay_ms) = (None::<u64>, 0u64, 0u64);
        // Each datagram carries the ms it was sent; 60 s, then 2 s for the last
        // to arrive.
        for ms in 0..62_000u64 {
            let now = Duration::from_millis(ms);
            if ms < 60_000 {
                let mut d = [0u8; 96];
                d[..8].copy_from_slice(&ms.to_le_bytes());
                e.send(now, &d);
            }
            while let Some(n) = e.poll(now, &mut buf) {
                if let Some(l) = last {
                    longest_gap_ms = longest_gap_ms.max(ms - l);
                }
                last = Some(ms);
                // (a corrupted one may carry any number)
                if n >= 8 {
                    let sent = u64::from_le_bytes(buf[..8].try_into().expect("8 bytes"));
                    if sent <= ms {
                        longest_delay_ms = longest_delay_ms.max(ms - sent);
                    }
                }
            }
        }
        Some(LinkRhythm {
            longest_gap_ms,
            longest_delay_ms,
        })
    }

    /// The watchdog the link needs (ms): 1.5 × the longest gap between
    /// deliveries, at least [`MIN_WATCHDOG_MS`], at most the sites' 10 s. A
    /// path whose delay swings by tens of ms in order (`mobile-bad`) leaves gaps
    /// far beyond 30 ms many times a minute, each a lost link and a restart
    /// through start-up: with the sites' default the demo on such a link hardly
    /// follows at all. A blackout is the outage the watchdog is there to catch,
    /// not the path's rhythm (the stream runs without them): a watchdog
    /// stretched over it would have the robot follow a silent link to its end.
    fn watchdog_ms(&self) -> f64 {
        (1.5 * self.longest_gap_ms as f64)
            .ceil()
            .clamp(MIN_WATCHDOG_MS, 10_000.0)
    }

    /// Zenoh's handshake timeout (ms, `[zenoh] open_timeout_ms`): the
    /// handshake crosses the path four times (two round trips), so 6 × the
    /// longest one-way delay plus 100 ms, in [500, 2000] (2000 is the sites'
    /// default). A handshake that lost one of its messages is tried again only
    /// after it, so over a lossy path each failed try of the UDP link cost the
    /// sites' 2 s while the data waited.
    fn open_timeout_ms(&self) -> u64 {
        (6 * self.longest_delay_ms + 100).clamp(500, 2000)
    }
}

/// `STIFFNESS,DAMPING`: two finite non-negative numbers.
/// `--contact-force-max`, `--tool-speed-max`: a limit, or none (`off`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limit(pub Option<f64>);

impl Limit {
    /// The contact-force guard the demo sets unless told otherwise (N): above
    /// every stable run's peak on the demo's surface in the lab (29 N, PEB's
    /// first impact at 0 ms), under the unstable runs' pounding (79–149 N),
    /// which it stops after the first impact.
    pub const DEMO_FORCE: Limit = Limit(Some(40.0));
    /// The tool speed limit the demo sets unless told otherwise: none (the
    /// README's "The contact-force guard" says why).
    pub const DEMO_TOOL_SPEED: Limit = Limit(None);
}

fn parse_limit(s: &str, flag: &str, unit: &str) -> Result<Limit, String> {
    if s == "off" {
        return Ok(Limit(None));
    }
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(Limit(Some(v))),
        _ => Err(format!("{flag} {s:?}: expected {unit} > 0, or off")),
    }
}

fn parse_speed_limit(s: &str) -> Result<Limit, String> {
    parse_limit(s, "--tool-speed-max", "a speed in m/s")
}

fn parse_force_guard(s: &str) -> Result<Limit, String> {
    parse_limit(s, "--contact-force-max", "a force in newtons")
}

fn parse_hand(s: &str) -> Result<(f64, f64), String> {
    let (k, c) = s.split_once(',').ok_or_else(|| {
        format!("--hand {s:?}: expected STIFFNESS,DAMPING (N/m,N·s/m), like 100,5")
    })?;
    let num = |x: &str, what: &str| -> Result<f64, String> {
        match x.trim().parse::<f64>() {
            Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
            _ => Err(format!(
                "--hand {s:?}: the {what} {x:?} is not a finite number ≥ 0"
            )),
        }
    };
    Ok((num(k, "stiffness")?, num(c, "damping")?))
}

struct Ports {
    slave_tcp: u16,
    slave_udp: u16,
    relay_udp: u16,
    relay_tcp: u16,
    slave_metrics: u16,
    master_metrics: u16,
    relay_metrics: u16,
}

/// A free loopback port not in `taken` ([`teleop_shell::ports::free_loopback_port`]).
pub(crate) fn free_port(udp: bool, taken: &mut Vec<u16>) -> anyhow::Result<u16> {
    Ok(teleop_shell::ports::free_loopback_port(udp, taken)?)
}

impl Ports {
    fn choose(base: Option<u16>) -> anyhow::Result<Ports> {
        Ok(match base {
            Some(b) => {
                if b > u16::MAX - 7 {
                    bail!("--base-port {b}: needs 7 ports below 65536");
                }
                Ports {
                    slave_tcp: b,
                    slave_udp: b + 1,
                    relay_udp: b + 2,
                    relay_tcp: b + 3,
                    slave_metrics: b + 4,
                    master_metrics: b + 5,
                    relay_metrics: b + 6,
                }
            }
            None => {
                let t = &mut Vec::with_capacity(7);
                Ports {
                    slave_tcp: free_port(false, t)?,
                    slave_udp: free_port(true, t)?,
                    relay_udp: free_port(true, t)?,
                    relay_tcp: free_port(false, t)?,
                    slave_metrics: free_port(false, t)?,
                    master_metrics: free_port(false, t)?,
                    relay_metrics: free_port(false, t)?,
                }
            }
        })
    }
}

/// Children that are stopped (SIGINT, then SIGKILL) when dropped.
struct Children(Vec<(String, Child)>);

impl Children {
    fn stop(&mut self, name: &str, grace: Duration) -> Option<std::process::ExitStatus> {
        let i = self.0.iter().position(|(n, _)| n == name)?;
        let (_, mut c) = self.0.remove(i);
        signal(&c, libc::SIGINT);
        let t0 = Instant::now();
        loop {
            if let Ok(Some(s)) = c.try_wait() {
                return Some(s);
            }
            if t0.elapsed() > grace {
                let _ = c.kill();
                return c.wait().ok();
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }
    fn exited(&mut self) -> Option<(String, std::process::ExitStatus)> {
        for (n, c) in &mut self.0 {
            if let Ok(Some(s)) = c.try_wait() {
                return Some((n.clone(), s));
            }
        }
        None
    }
}

impl Drop for Children {
    /// SIGINT to all, as `stop` does, then the same 5 s for them to close
    /// their recordings before SIGKILL.
    fn drop(&mut self) {
        for (_, c) in &mut self.0 {
            signal(c, libc::SIGINT);
        }
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(5)
            && self
                .0
                .iter_mut()
                .any(|(_, c)| matches!(c.try_wait(), Ok(None)))
        {
            std::thread::sleep(Duration::from_millis(20));
        }
        for (_, c) in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn signal(c: &Child, sig: i32) {
    // SAFETY: kill(2) on our own child's pid.
    unsafe {
        libc::kill(c.id() as i32, sig);
    }
}

fn spawn(out: &Path, name: &str, args: &[String]) -> anyhow::Result<Child> {
    let exe = std::env::current_exe().context("cannot find this program's path")?;
    let log = std::fs::File::create(out.join(format!("{name}.log")))
        .with_context(|| format!("cannot create {name}.log"))?;
    let mut cmd = Command::new(exe);
    cmd.args(args)
        .stdin(Stdio::null())
        .stdout(log.try_clone()?)
        .stderr(log)
        .env("NO_COLOR", "1");
    // The child stops (SIGTERM: the sites close their recordings) when the demo
    // dies, even by SIGKILL: a killed demo left both sites and the relay running.
    let parent = std::process::id();
    // SAFETY: between fork and exec the closure calls only prctl(2), getppid(2)
    // and raise(3), which are async-signal-safe, and allocates nothing.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            // The demo died before prctl took effect.
            if libc::getppid() as u32 != parent {
                libc::raise(libc::SIGTERM);
            }
            Ok(())
        });
    }
    cmd.spawn()
        .with_context(|| format!("cannot start teleop {name}"))
}

/// GET /metrics on `port` of this host.
fn scrape(port: u16) -> Option<Vec<(String, f64)>> {
    teleop_shell::metrics::scrape(([127, 0, 0, 1], port).into())
}

fn metric(m: &[(String, f64)], name: &str, label: Option<&str>) -> f64 {
    m.iter()
        .filter(|(k, _)| {
            (k == name || k.starts_with(&format!("{name}{{")))
                && label.is_none_or(|l| k.contains(l))
        })
        .map(|(_, v)| *v)
        .sum()
}

fn link_name(code: f64) -> &'static str {
    match code as i64 {
        0 => "connecting",
        1 => "engaged",
        2 => "degraded",
        3 => "lost",
        _ => "?",
    }
}

/// The share of the simulated arm's Coulomb friction the demo's robot site
/// compensates, and the compensation's tanh speed (rad/s): under the plant's
/// (`FrictionCompensation`'s docs: passive only when not overestimated). On the
/// demo's task over `internet` (the lab, 100 links) the wave scheme's force
/// RMSE, displayed against the environment, fell 6.17 → 3.42 N and its FK RMSE
/// 1.69 → 1.19 cm; 1.0 of F_c and 0.03 rad/s gained a little more and left
/// less margin.
const DEMO_FRICTION_SHARE: f64 = 0.8;
const DEMO_FRICTION_SPEED: f64 = 0.05;

/// `[supervisor.slave_friction]` for the demo's simulated arm, except under
/// KFB, which shows the F/T sensor's force, not the controller's effort: there
/// the compensation buys no transparency, and on the demo's task it made KFB's
/// contact ring in 12 of 22 windows instead of 7; and under PEB, which has no
/// passivity over a delayed link and leans on every damping the slave has (on
/// the demo's task in the lab it peaked at 81 N without, 111 N with it).
fn friction_toml(scheme: &str) -> String {
    if scheme == "kfb" || scheme == "peb" {
        return String::new();
    }
    let fc = teleop_core::sim::ArmParams::default()
        .coulomb_nm
        .map(|c| (c * DEMO_FRICTION_SHARE * 1e3).round() / 1e3);
    format!(
        "\n# The arm's gear friction, compensated below its model (F_c x {DEMO_FRICTION_SHARE}):\n# the schemes that reflect the controller's effort would otherwise show it.\n[supervisor.slave_friction]\ncoulomb_nm = {fc:?}\nsmoothing_rad_s = {DEMO_FRICTION_SPEED:?}\n"
    )
}

fn site_toml(
    role: &str,
    f: &DemoFlags,
    p: &Ports,
    out: &Path,
    watchdog_ms: f64,
    open_timeout_ms: u64,
) -> String {
    let scale = f.force_scale;
    let degraded = watchdog_ms.min(10.0);
    let common = format!(
        "[site]\ncell = {cell:?}\nmetrics = \"127.0.0.1:{metrics}\"\nseries = {series:?}\nwatchdog_ms = {watchdog_ms:?}\ndegraded_ms = {degraded:?}\n\n[loop]\nrate_hz = 1000\n{loop_keys}\n[scheme]\nkind = {scheme:?}\n\n[supervisor]\nforce_scale = {scale:?}\n{guard}\n[channel]\nkind = {channel:?}\n\n",
        cell = f.cell,
        guard = if role == "slave" {
            let mut g = String::new();
            if let Some(n) = f.contact_force_max.0 {
                g += &format!("contact_force_max_n = {n:?}\n");
            }
            if let Some(v) = f.tool_speed_max.0 {
                g += &format!("tool_speed_max_m_s = {v:?}\n");
            }
            g
        } else {
            String::new()
        },
        metrics = if role == "slave" {
            p.slave_metrics
        } else {
            p.master_metrics
        },
        series = out.join(format!("{role}-series.csv")).display().to_string(),
        scheme = f.scheme,
        channel = f.channel(),
        loop_keys = f
            .loop_keys
            .iter()
            .map(|k| format!("{k}\n"))
            .collect::<String>(),
    );
    let common = if f.no_record {
        common
    } else {
        format!(
            "{common}[record]\npath = {:?}\n\n",
            out.join(format!("{role}.mcap")).display().to_string()
        )
    };
    let (via_tcp, via_udp) = if f.direct {
        (p.slave_tcp, p.slave_udp)
    } else {
        (p.relay_tcp, p.relay_udp)
    };
    if role == "slave" {
        format!(
            "# Written by `teleop demo`: the robot site as the demo ran it.\n{common}[zenoh]\nmode = \"peer\"\nlisten = [\"tcp/127.0.0.1:{}\", \"udp/127.0.0.1:{}\"]\nopen_timeout_ms = {open_timeout_ms}\n\n[environment]\nkind = \"stiff_surface\"\npoint_cm = [35.0, 0.0, 33.86]\nstiffness_n_per_m = 30000.0\n{}",
            p.slave_tcp,
            p.slave_udp,
            friction_toml(&f.scheme)
        )
    } else {
        format!(
            "# Written by `teleop demo`: the operator site as the demo ran it. Both links go\n# through `teleop netem` (unless --direct): TCP (delay only) for Zenoh's session,\n# UDP (delay and loss) for the real-time data.\n{common}[zenoh]\nmode = \"peer\"\nconnect = [\"tcp/127.0.0.1:{}\", \"udp/127.0.0.1:{}?prio=1-1;rel=0#exit_on_failure=false;retry_period_init_ms=200;retry_period_max_ms=1000\"]\nconnect_timeout_ms = 10000\n# Zenoh's handshake timeout, from the link's delay (a lost handshake message is\n# tried again after it).\nopen_timeout_ms = {open_timeout_ms}\n\n[operator]\npreset = \"press-and-glide\"\ndepth_cm = 2.0\n{}",
            via_tcp,
            via_udp,
            f.hand.map_or(String::new(), |(k, c)| format!(
                "\n[operator.hand]\nstiffness_n_per_m = {k:?}\ndamping_ns_per_m = {c:?}\n"
            ))
        )
    }
}

impl Children {
    /// Waits until the child `name` serves its metrics (or a stop signal came).
    fn wait_for_metrics(&mut self, port: u16, name: &str, out: &Path) -> anyhow::Result<()> {
        match self.0.iter_mut().find(|(n, _)| n == name) {
            Some((_, c)) => wait_for_metrics(port, c, name, out),
            None => Ok(()),
        }
    }
}

fn wait_for_metrics(port: u16, child: &mut Child, name: &str, out: &Path) -> anyhow::Result<()> {
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(15) {
        if scrape(port).is_some() || stop_signal().is_some() {
            return Ok(());
        }
        if let Ok(Some(s)) = child.try_wait() {
            bail!(
                "teleop {name} exited ({s}) before it was up:\n{}",
                tail(&out.join(format!("{name}.log")))
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    bail!(
        "teleop {name} did not come up within 15 s:\n{}",
        tail(&out.join(format!("{name}.log")))
    )
}

fn tail(p: &Path) -> String {
    let t = std::fs::read_to_string(p).unwrap_or_default();
    let lines: Vec<&str> = t.lines().collect();
    lines[lines.len().saturating_sub(15)..].join("\n")
}

/// `teleop demo`.
pub fn run(f: DemoFlags) -> anyhow::Result<()> {
    run_summary(f).map(|_| ())
}

/// `teleop demo`, returning its merged figures; Ctrl-C ends it with
/// [`Interrupted`] once what ran is summarized (a bench of several runs stops
/// there too).
pub fn run_summary(f: DemoFlags) -> anyhow::Result<DemoSummary> {
    let valid_schemes = ["kfb", "peb", "wave", "wave_matrix", "tdpa"];
    if !valid_schemes.contains(&f.scheme.as_str()) {
        bail!(
            "--scheme {:?}: must be one of {}",
            f.scheme,
            valid_schemes.join(", ")
        );
    }
    if !["plain", "csm", "wave-integral"].contains(&f.channel()) {
        bail!(
            "--channel {:?}: must be plain, csm or wave-integral",
            f.channel()
        );
    }
    if !f.scheme.starts_with("wave") && f.channel() != "plain" {
        bail!(
            "--channel {} carries waves; --scheme {} sends none (use --channel plain)",
            f.channel(),
            f.scheme
        );
    }
    if !(f.duration.is_finite() && (1.0..=3600.0).contains(&f.duration)) {
        bail!("--duration must be in [1, 3600] s, got {}", f.duration);
    }
    if !(0..=99).contains(&f.relay_fifo_priority) {
        bail!(
            "--relay-fifo-priority must be 0 (off) or 1..=99, got {}",
            f.relay_fifo_priority
        );
    }
    if f.relay_spin_us > 500 {
        bail!(
            "--relay-spin-us must be in [0, 500] µs, got {}",
            f.relay_spin_us
        );
    }
    if !(-1..=100_000).contains(&f.relay_cpu_latency_us) {
        bail!(
            "--relay-cpu-latency-us must be -1 (none) or in [0, 100000] µs, got {}",
            f.relay_cpu_latency_us
        );
    }
    // Check the relay's link before starting anything.
    let netem_flags = crate::netem::NetemFlags {
        listen: vec![],
        forward: vec![],
        list_profiles: false,
        profile: f.set.is_empty().then(|| f.profile.clone()),
        link: None,
        set: f.set.clone(),
        seed: f.seed,
        metrics: None,
        duration: None,
        fifo_priority: f.relay_fifo_priority,
        spin_us: f.relay_spin_us,
        cpu_latency_us: f.relay_cpu_latency_us,
        udp_idle_s: teleop_shell::relay::RelayConfig::DEFAULT_UDP_IDLE_S,
        tcp_stall_s: teleop_shell::relay::RelayConfig::DEFAULT_TCP_STALL_S,
        deliver_corrupt: false,
        log_json: false,
    };
    let link = if f.direct {
        teleop_net::emulator::LinkConfig::default()
    } else {
        crate::netem::link_from_flags(&netem_flags)?
    };
    std::fs::create_dir_all(&f.out)
        .with_context(|| format!("cannot create {}", f.out.display()))?;
    let out = f.out.canonicalize()?;
    // The run removes what an earlier one left (below): only in a folder of
    // the demo's own, never a user's files of the same names.
    let ours = out.join(DEMO_MARK).exists()
        || (out.join("slave.log").exists() && out.join("master.log").exists());
    if !ours && let Some(name) = OUTPUTS.iter().find(|n| out.join(n).exists()) {
        bail!(
            "{} holds a {name} that no teleop demo wrote there: give --out a folder of its own (an empty one, or one an earlier demo wrote)",
            out.display()
        );
    }
    std::fs::write(
        out.join(DEMO_MARK),
        "teleop demo writes this folder; each run replaces its files\n",
    )
    .with_context(|| format!("cannot write in {}", out.display()))?;
    let p = Ports::choose(f.base_port)?;
    let slave_cfg = out.join("slave.toml");
    let master_cfg = out.join("master.toml");
    if let Some(w) = f.watchdog_ms
        && !(w.is_finite() && (2.0..=10_000.0).contains(&w))
    {
        bail!("--watchdog-ms must be in [2, 10000] ms, got {w}");
    }
    let (link_watchdog_ms, open_timeout_ms) = if f.direct {
        (MIN_WATCHDOG_MS, 500)
    } else {
        link_timing(&link, f.seed)
    };
    if !(f.force_scale.is_finite() && f.force_scale >= 0.0) {
        bail!("--force-scale must be a number ≥ 0, got {}", f.force_scale);
    }
    for kv in &f.loop_keys {
        let key = kv.split('=').next().unwrap_or("").trim();
        if !kv.contains('=') || key.is_empty() {
            bail!("--loop {kv:?}: give KEY=VALUE, as TOML (`--loop wait=\"sleep-spin\"`)");
        }
        if key == "rate_hz" {
            bail!(
                "--loop rate_hz: the demo runs both sites at 1 kHz (its summary counts ticks as milliseconds); run `teleop slave` and `teleop master` with configurations of your own for another rate"
            );
        }
    }
    let watchdog_ms = f.watchdog_ms.unwrap_or(link_watchdog_ms);
    let site = |role| site_toml(role, &f, &p, &out, watchdog_ms, open_timeout_ms);
    std::fs::write(&slave_cfg, site("slave"))?;
    std::fs::write(&master_cfg, site("master"))?;
    // Parse them the way the sites will, so a mistake shows here, named (and
    // leaves no configuration behind that no run used).
    let checked = teleop_slave_site::SlaveConfig::load(&slave_cfg)
        .map(|_| ())
        .and_then(|()| teleop_master_site::MasterConfig::load(&master_cfg).map(|_| ()));
    if let Err(e) = checked {
        let _ = std::fs::remove_file(&slave_cfg);
        let _ = std::fs::remove_file(&master_cfg);
        return Err(e.into());
    }
    // What an earlier run left: nothing of it may pass for this run's.
    for name in OUTPUTS {
        let _ = std::fs::remove_file(out.join(name));
    }

    // Ctrl-C (and SIGTERM, SIGHUP): stop waiting, stop the children, still
    // write what was recorded; from here on, before the first child starts.
    let _signals = StopSignals::install();
    let mut kids = Children(Vec::new());
    let path = if f.direct {
        "straight to the robot site (no relay)".to_string()
    } else {
        format!(
            "through `teleop netem` ({} ms ± {} ms one way, {})",
            link.delay.mean_ms,
            link.delay.jitter_ms,
            if f.set.is_empty() {
                format!("profile {}", f.profile)
            } else {
                "custom link".into()
            }
        )
    };
    say!(
        "teleop demo: {} over {} {path}, {} s, watchdog {watchdog_ms} ms; output in {}",
        f.scheme,
        f.channel(),
        f.duration,
        out.display()
    );
    let s = |v: &str| v.to_string();
    // Each child is in `kids` from its start: whatever ends the demo stops it.
    kids.0.push((
        s("slave"),
        spawn(
            &out,
            "slave",
            &[s("slave"), s("--config"), slave_cfg.display().to_string()],
        )?,
    ));
    kids.wait_for_metrics(p.slave_metrics, "slave", &out)?;
    let mut netem_args = vec![
        s("netem"),
        s("--listen"),
        format!("udp/127.0.0.1:{}", p.relay_udp),
        s("--forward"),
        format!("udp/127.0.0.1:{}", p.slave_udp),
        s("--listen"),
        format!("tcp/127.0.0.1:{}", p.relay_tcp),
        s("--forward"),
        format!("tcp/127.0.0.1:{}", p.slave_tcp),
        s("--seed"),
        f.seed.to_string(),
        s("--metrics"),
        format!("127.0.0.1:{}", p.relay_metrics),
        s("--fifo-priority"),
        f.relay_fifo_priority.to_string(),
        s("--spin-us"),
        f.relay_spin_us.to_string(),
        s("--cpu-latency-us"),
        f.relay_cpu_latency_us.to_string(),
    ];
    if f.set.is_empty() {
        netem_args.extend([s("--profile"), f.profile.clone()]);
    } else {
        for kv in &f.set {
            netem_args.extend([s("--set"), kv.clone()]);
        }
    }
    if !f.direct && stop_signal().is_none() {
        kids.0
            .push((s("netem"), spawn(&out, "netem", &netem_args)?));
        kids.wait_for_metrics(p.relay_metrics, "netem", &out)?;
    }
    if stop_signal().is_none() {
        kids.0.push((
            s("master"),
            spawn(
                &out,
                "master",
                &[s("master"), s("--config"), master_cfg.display().to_string()],
            )?,
        ));
    }
    let t0 = Instant::now();
    let mut engaged_at: Option<Instant> = None;
    let mut last_print = Instant::now() - Duration::from_secs(2);
    let mut failure: Option<String> = None;
    let mut interrupted_after_s: Option<f64> = None;
    loop {
        if let Some(sig) = stop_signal() {
            say!(
                "interrupted: stopping the sites and the relay ({})",
                signal_name(sig)
            );
            interrupted_after_s = Some(engaged_at.map_or(0.0, |a| a.elapsed().as_secs_f64()));
            break;
        }
        if let Some((name, st)) = kids.exited() {
            let rec = out.join(format!("{name}.mcap"));
            // A site that did not stop itself left its recording without its
            // summary section; every complete chunk of it is still there.
            let repair = if name != "netem" && !f.no_record && !st.success() && rec.exists() {
                format!(
                    "\nits recording was not closed; what it holds up to the end: teleop record repair {}",
                    rec.display()
                )
            } else {
                String::new()
            };
            failure = Some(format!(
                "teleop {name} exited early ({st}):\n{}{repair}",
                tail(&out.join(format!("{name}.log")))
            ));
            break;
        }
        if let Some(at) = engaged_at
            && at.elapsed().as_secs_f64() >= f.duration
        {
            break;
        }
        if engaged_at.is_none() && t0.elapsed() > Duration::from_secs(30) {
            failure = Some(format!(
                "the sites did not engage within 30 s:\n--- master.log\n{}\n--- slave.log\n{}",
                tail(&out.join("master.log")),
                tail(&out.join("slave.log"))
            ));
            break;
        }
        if last_print.elapsed() >= Duration::from_secs(1) {
            last_print = Instant::now();
            let (m, sl) = (scrape(p.master_metrics), scrape(p.slave_metrics));
            if let (Some(m), Some(sl)) = (&m, &sl) {
                let up = |x: &[(String, f64)]| {
                    matches!(metric(x, "teleop_link_state", None) as i64, 1 | 2)
                };
                if engaged_at.is_none() && up(m) && up(sl) {
                    engaged_at = Some(Instant::now());
                }
                if !f.quiet {
                    let loss = |x: &[(String, f64)]| {
                        let lost = metric(x, "teleop_packets_lost_total", None);
                        let acc = metric(x, "teleop_packets_accepted_total", None);
                        if lost + acc > 0.0 {
                            100.0 * lost / (lost + acc)
                        } else {
                            0.0
                        }
                    };
                    say!(
                        "t {:5.1} s | link {}/{} | rtt {:6.1} ms | loss m→s {:4.1} % s→m {:4.1} % | buffer {:4.2} | err {:5.2} cm | force {:5.2} N | port energy m {:7.3} J s {:7.3} J | slave {}",
                        engaged_at.map_or(0.0, |a| a.elapsed().as_secs_f64()),
                        link_name(metric(m, "teleop_link_state", None)),
                        link_name(metric(sl, "teleop_link_state", None)),
                        metric(m, "teleop_rtt_seconds", None) * 1e3,
                        loss(sl),
                        loss(m),
                        metric(sl, "teleop_jitter_buffer_fill_ratio", None),
                        metric(sl, "teleop_tracking_error_cm", None),
                        metric(sl, "teleop_contact_force_newtons", None),
                        metric(m, "teleop_port_energy_joules", None),
                        metric(sl, "teleop_port_energy_joules", None),
                        mode_name(metric(sl, "teleop_mode", None)),
                    );
                }
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let grace = Duration::from_secs(5);
    kids.stop("master", grace);
    kids.stop("slave", grace);
    kids.stop("netem", grace);
    // Ctrl-C is this run's no longer: after it, as before it, it stops the
    // process (a bench between two demo runs).
    let stopped_by = stop_signal();
    drop(_signals);
    if let Some(msg) = failure {
        bail!("{msg}");
    }
    let netem_log = if f.direct {
        String::new()
    } else {
        std::fs::read_to_string(out.join("netem.log")).unwrap_or_default()
    };
    let sig = stopped_by.unwrap_or(libc::SIGINT);
    let sum = match summarize(&f, &out, &netem_log, interrupted_after_s) {
        Err(e) if interrupted_after_s.is_some() => {
            return Err(anyhow::Error::new(Interrupted {
                signal: sig,
                what: format!(
                    "interrupted ({}) before the sites wrote anything to summarize ({e:#}); their logs are in {}",
                    signal_name(sig),
                    out.display()
                ),
            }));
        }
        r => r?,
    };
    if let Some(after) = interrupted_after_s {
        return Err(anyhow::Error::new(Interrupted {
            signal: sig,
            what: format!(
                "interrupted ({}) {after:.1} s after the sites engaged; the summary of that run is in {}",
                signal_name(sig),
                out.display()
            ),
        }));
    }
    Ok(sum)
}

/// `v` with `prec` decimals, `n/a` when there is no figure (NaN: no tick to
/// take it from, a run stopped early).
fn na(v: f64, prec: usize) -> String {
    if v.is_nan() {
        "n/a".into()
    } else {
        format!("{v:.prec$}")
    }
}

/// The file that marks a folder as the demo's own.
const DEMO_MARK: &str = ".teleop-demo";

/// Every file the demo writes in its folder but its configurations and logs
/// (which each run writes anew): removed before a run, so a run that fails or
/// is stopped leaves nothing of an earlier one beside its own.
const OUTPUTS: [&str; 11] = [
    "master-series.csv",
    "slave-series.csv",
    "master.mcap",
    "slave.mcap",
    "summary.md",
    "summary.json",
    "series.csv",
    "positions.svg",
    "errors.svg",
    "forces.svg",
    "energy.svg",
];

/// Progress for the terminal: a reader that went away (`teleop demo | head`)
/// does not end the run, which still writes its summary.
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}
use say;

/// The signal that asked this run to stop (SIGINT, SIGTERM, SIGHUP), 0 for none.
static STOP_SIGNAL: std::sync::atomic::AtomicI32 = std::sync::atomic::AtomicI32::new(0);

extern "C" fn on_stop_signal(sig: i32) {
    STOP_SIGNAL.store(sig, std::sync::atomic::Ordering::Relaxed);
}

fn stop_signal() -> Option<i32> {
    match STOP_SIGNAL.load(std::sync::atomic::Ordering::Relaxed) {
        0 => None,
        s => Some(s),
    }
}

fn signal_name(sig: i32) -> &'static str {
    match sig {
        libc::SIGINT => "Ctrl-C",
        libc::SIGTERM => "SIGTERM",
        libc::SIGHUP => "SIGHUP",
        _ => "a signal",
    }
}

/// The demo's handlers for SIGINT, SIGTERM and SIGHUP while it runs; dropped,
/// the dispositions from before are back (a bench between two demo runs stops
/// on Ctrl-C as any command does). SIGHUP, if the demo was started with it
/// ignored (`nohup`), stays ignored, for the demo and its children.
struct StopSignals {
    saved: Vec<(i32, libc::sigaction)>,
}

const STOP_SIGNALS: [i32; 3] = [libc::SIGINT, libc::SIGTERM, libc::SIGHUP];

impl StopSignals {
    fn install() -> Self {
        STOP_SIGNAL.store(0, std::sync::atomic::Ordering::Relaxed);
        let mut saved = Vec::new();
        for sig in STOP_SIGNALS {
            // SAFETY: sigaction(2) with a zeroed struct we own; the handler
            // only stores to an atomic.
            unsafe {
                let mut old: libc::sigaction = std::mem::zeroed();
                // SIGHUP ignored at start is `nohup`'s wish; SIGINT ignored
                // is only what a shell gives every background job, and a
                // `kill -INT` must still stop the run.
                if libc::sigaction(sig, std::ptr::null(), &mut old) != 0
                    || (sig == libc::SIGHUP && old.sa_sigaction == libc::SIG_IGN)
                {
                    continue;
                }
                let mut new: libc::sigaction = std::mem::zeroed();
                new.sa_sigaction = on_stop_signal as *const () as libc::sighandler_t;
                libc::sigemptyset(&mut new.sa_mask);
                if libc::sigaction(sig, &new, std::ptr::null_mut()) == 0 {
                    saved.push((sig, old));
                }
            }
        }
        StopSignals { saved }
    }
}

impl Drop for StopSignals {
    fn drop(&mut self) {
        for (sig, old) in &self.saved {
            // SAFETY: restores the disposition read at install.
            unsafe {
                libc::sigaction(*sig, old, std::ptr::null_mut());
            }
        }
    }
}

/// `teleop demo` stopped by Ctrl-C, SIGTERM or SIGHUP: the children are
/// stopped and what they wrote is summarized; the command exits with 128 + the
/// signal (130 for Ctrl-C), as an interrupted command does.
#[derive(Debug)]
pub struct Interrupted {
    /// The signal.
    pub signal: i32,
    /// What was done.
    pub what: String,
}

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.what)
    }
}

impl std::error::Error for Interrupted {}

fn mode_name(code: f64) -> &'static str {
    match code as i64 {
        0 => "waiting",
        1 => "following",
        2 => "clutched",
        3 => "holding",
        4 => "e-stopped",
        5 => "force-limited",
        _ => "?",
    }
}

/// The master's row at or before `t_ns` (series sorted by time).
fn at_or_before(rows: &[SeriesRow], t_ns: u64) -> Option<&SeriesRow> {
    let i = rows.partition_point(|r| r.t_ns <= t_ns);
    (i > 0).then(|| &rows[i - 1])
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * q).round() as usize]
}

/// Merged figures of a demo run.
#[derive(Debug, serde::Serialize)]
pub struct DemoSummary {
    /// Scheme.
    pub scheme: String,
    channel: String,
    link: String,
    following_s: f64,
    min_channel_energy_j: f64,
    pub passive: bool,
    rtt_ms_p50: f64,
    rtt_ms_p99: f64,
    loss_m2s: f64,
    loss_s2m: f64,
    max_contact_force_n: f64,
    contact_s: f64,
    rmse_fk_cm: f64,
    rmse_ctrl_cm: f64,
    loop_period_us_p50: f64,
    loop_period_us_p99: f64,
    loop_period_us_p999: f64,
    /// |period − nominal| quantiles, µs.
    pub jitter_us_p50: f64,
    /// p99.
    pub jitter_us_p99: f64,
    /// p99.9.
    pub jitter_us_p999: f64,
    /// Deadline misses and overruns, both sites.
    pub deadline_misses: u64,
    /// Per-tick compute (without the device) quantiles, µs.
    pub compute_us_p50: f64,
    /// p99.
    pub compute_us_p99: f64,
    /// p99.9.
    pub compute_us_p999: f64,
    /// The simulated devices' read + write per tick, p99, µs.
    pub device_us_p99: f64,
    /// RTT quantiles in µs (the echo's, without the peer's hold).
    pub rtt_us: [f64; 3],
    /// The relay's delivery-time error p50 / p99 / p99.9 (µs), if a relay ran.
    pub relay_delivery_error_us: Option<[f64; 3]>,
    pub master_ticks: usize,
    slave_ticks: usize,
    /// Ctrl-C stopped the run this many seconds after the sites engaged (0:
    /// before they did); `None`: it ran its whole duration.
    pub interrupted_after_s: Option<f64>,
    /// Times the robot's contact-force guard tripped, and the time it yielded (s).
    force_guard_trips: u64,
    force_guard_s: f64,
}

/// The master's pose carried to the slave's frame by the anchors taken when both
/// started following (`(master, slave)` then; none: the slave's own pose), and the
/// FK error, that minus the slave's pose. Angles are differences wrapped to
/// (−π, π]: a roll near ±π (the tool pointing down) crosses the cut without being
/// a turn.
fn fk_error(
    anchors: Option<([f64; 6], [f64; 6])>,
    master: &[f64; 6],
    slave: &[f64; 6],
) -> ([f64; 6], [f64; 6]) {
    let wrap = |i: usize, d: f64| {
        if i < 3 {
            d
        } else {
            teleop_core::kinematics::wrap_angle(d)
        }
    };
    let mapped = anchors.map_or(*slave, |(am, as_)| {
        core::array::from_fn(|i| as_[i] + wrap(i, master[i] - am[i]))
    });
    let err = core::array::from_fn(|i| wrap(i, mapped[i] - slave[i]));
    (mapped, err)
}

fn summarize(
    f: &DemoFlags,
    out: &Path,
    netem_log: &str,
    interrupted_after_s: Option<f64>,
) -> anyhow::Result<DemoSummary> {
    let m =
        series::read(&out.join("master-series.csv")).context("cannot read the master's series")?;
    let s =
        series::read(&out.join("slave-series.csv")).context("cannot read the slave's series")?;
    if m.is_empty() || s.is_empty() {
        bail!(
            "a site wrote no series (master {} rows, slave {} rows)",
            m.len(),
            s.len()
        );
    }
    // S(t) = energy into the channel at the master port up to t minus energy out
    // at the slave port up to t, on the host's shared monotonic clock, at every
    // slave tick.
    let mut min_e = 0.0f64;
    let mut rows = Vec::new();
    let mut anchors: Option<([f64; 6], [f64; 6])> = None;
    let t_first = s.iter().find(|r| r.following).map_or(s[0].t_ns, |r| r.t_ns);
    let (mut fk_sq, mut fk_n, mut ctrl_sq, mut following_ticks, mut contact_ticks) =
        (0.0, 0u64, 0.0, 0u64, 0u64);
    let mut max_force = 0.0f64;
    let trips = s
        .windows(2)
        .filter(|w| w[1].force_limited && !w[0].force_limited)
        .count() as u64
        + u64::from(s[0].force_limited);
    let yield_ticks = s.iter().filter(|r| r.force_limited).count();
    for (k, sr) in s.iter().enumerate() {
        let Some(mr) = at_or_before(&m, sr.t_ns) else {
            continue;
        };
        let e = mr.port_energy_j - sr.port_energy_j;
        min_e = min_e.min(e);
        let both = sr.following && mr.following;
        if both && anchors.is_none() {
            anchors = Some((mr.pose, sr.pose));
        }
        if !both {
            anchors = None;
        }
        let (mapped, err_fk) = fk_error(anchors, &mr.pose, &sr.pose);
        if both {
            following_ticks += 1;
            fk_sq += err_fk[..3].iter().map(|x| x * x).sum::<f64>();
            ctrl_sq += sr.err.iter().map(|x| x * x).sum::<f64>();
            fk_n += 1;
        }
        if sr.contact {
            contact_ticks += 1;
            max_force = max_force
                .max((sr.f_env[0].powi(2) + sr.f_env[1].powi(2) + sr.f_env[2].powi(2)).sqrt());
        }
        if k % 10 == 0 {
            rows.push(Row {
                t: (sr.t_ns as f64 - t_first as f64) * 1e-9,
                master: mapped,
                slave: sr.pose,
                err_ctrl: [sr.err[0], sr.err[1], sr.err[2], 0.0, 0.0, 0.0],
                err_fk,
                f_env: [sr.f_env[0], sr.f_env[1], sr.f_env[2], 0.0, 0.0, 0.0],
                f_display: [mr.force[0], mr.force[1], mr.force[2], 0.0, 0.0, 0.0],
                energy_j: e,
                contact: sr.contact,
                following: both,
            });
        }
    }
    let mut rtt: Vec<f64> = m
        .iter()
        .filter(|r| r.rtt_us > 0)
        .map(|r| r.rtt_us as f64 / 1000.0)
        .collect();
    let loss = |rows: &[SeriesRow]| {
        let l = rows.last().map_or((0, 0), |r| (r.lost, r.accepted));
        if l.0 + l.1 > 0 {
            l.0 as f64 / (l.0 + l.1) as f64
        } else {
            0.0
        }
    };
    let mut period: Vec<f64> = s
        .iter()
        .chain(m.iter())
        .filter(|r| r.period_ns > 0)
        .map(|r| r.period_ns as f64 / 1000.0)
        .collect();
    let mut compute: Vec<f64> = s
        .iter()
        .chain(m.iter())
        .map(|r| r.compute_ns as f64 / 1000.0)
        .collect();
    let mut device: Vec<f64> = s
        .iter()
        .chain(m.iter())
        .map(|r| r.device_ns as f64 / 1000.0)
        .collect();
    let nominal_us = 1000.0;
    let mut jitter: Vec<f64> = period.iter().map(|p| (p - nominal_us).abs()).collect();
    let mut rtt_us: Vec<f64> = rtt.iter().map(|ms| ms * 1000.0).collect();
    let misses =
        m.last().map_or(0, |r| r.deadline_misses) + s.last().map_or(0, |r| r.deadline_misses);
    let relay_err = netem_log
        .lines()
        .filter(|l| l.starts_with('{'))
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .find_map(|v| {
            let e = v.get("delivery_error_us")?;
            Some([e["p50"].as_f64()?, e["p99"].as_f64()?, e["p999"].as_f64()?])
        });
    let sum = DemoSummary {
        scheme: f.scheme.clone(),
        channel: f.channel().to_string(),
        link: if f.set.is_empty() {
            f.profile.clone()
        } else {
            f.set.join(" ")
        },
        following_s: following_ticks as f64 * 1e-3,
        force_guard_trips: trips,
        force_guard_s: yield_ticks as f64 * 1e-3,
        min_channel_energy_j: min_e,
        passive: min_e >= -1e-9,
        rtt_ms_p50: quantile(&mut rtt, 0.5),
        rtt_ms_p99: quantile(&mut rtt, 0.99),
        loss_m2s: loss(&s),
        loss_s2m: loss(&m),
        max_contact_force_n: max_force,
        contact_s: contact_ticks as f64 * 1e-3,
        rmse_fk_cm: if fk_n > 0 {
            (fk_sq / fk_n as f64).sqrt()
        } else {
            f64::NAN
        },
        rmse_ctrl_cm: if fk_n > 0 {
            (ctrl_sq / fk_n as f64).sqrt()
        } else {
            f64::NAN
        },
        loop_period_us_p50: quantile(&mut period, 0.5),
        loop_period_us_p99: quantile(&mut period, 0.99),
        loop_period_us_p999: quantile(&mut period, 0.999),
        jitter_us_p50: quantile(&mut jitter, 0.5),
        jitter_us_p99: quantile(&mut jitter, 0.99),
        jitter_us_p999: quantile(&mut jitter, 0.999),
        deadline_misses: misses,
        compute_us_p50: quantile(&mut compute, 0.5),
        compute_us_p99: quantile(&mut compute, 0.99),
        compute_us_p999: quantile(&mut compute, 0.999),
        device_us_p99: quantile(&mut device, 0.99),
        rtt_us: [
            quantile(&mut rtt_us, 0.5),
            quantile(&mut rtt_us, 0.99),
            quantile(&mut rtt_us, 0.999),
        ],
        relay_delivery_error_us: relay_err,
        master_ticks: m.len(),
        slave_ticks: s.len(),
        interrupted_after_s,
    };
    teleop_lab::output::csv::write_file(&out.join("series.csv"), &rows)?;
    teleop_lab::output::plot::write_all(out, "teleop demo", &rows, f.force_scale)?;
    std::fs::write(
        out.join("summary.json"),
        serde_json::to_string_pretty(&sum)? + "\n",
    )?;
    let mut t = String::new();
    use std::fmt::Write as _;
    let _ = writeln!(t, "| figure | value |\n|---|---|");
    if let Some(after) = interrupted_after_s {
        let _ = writeln!(
            t,
            "| run | interrupted ({}) {after:.1} s after the sites engaged, of the {:.0} s asked |",
            signal_name(stop_signal().unwrap_or(libc::SIGINT)),
            f.duration
        );
    }
    let _ = writeln!(
        t,
        "| scheme / channel / link | {} / {} / {} |",
        sum.scheme, sum.channel, sum.link
    );
    let _ = writeln!(t, "| time following | {:.1} s |", sum.following_s);
    let _ = writeln!(
        t,
        "| min channel energy S(k) over {} slave ticks | {:.3e} J ({}) |",
        sum.slave_ticks,
        sum.min_channel_energy_j,
        if sum.passive {
            "passive"
        } else {
            "NOT passive"
        }
    );
    let _ = writeln!(
        t,
        "| RTT p50 / p99 | {} / {} ms |",
        na(sum.rtt_ms_p50, 1),
        na(sum.rtt_ms_p99, 1)
    );
    let _ = writeln!(
        t,
        "| loss m→s / s→m | {:.1} % / {:.1} % |",
        100.0 * sum.loss_m2s,
        100.0 * sum.loss_s2m
    );
    let _ = writeln!(
        t,
        "| contact: time / max force | {:.1} s / {:.2} N |",
        sum.contact_s, sum.max_contact_force_n
    );
    let _ = writeln!(
        t,
        "| robot's contact-force guard ({}, tool speed {}): trips / time yielding | {} / {:.3} s{} |",
        f.contact_force_max
            .0
            .map_or("off".to_string(), |n| format!("{n} N")),
        f.tool_speed_max
            .0
            .map_or("off".to_string(), |v| format!("{v} m/s")),
        sum.force_guard_trips,
        sum.force_guard_s,
        if sum.force_guard_trips > 0 {
            " (the slave then waits for the operator's start-up)"
        } else {
            ""
        }
    );
    let _ = writeln!(
        t,
        "| RMSE position (FK) / controller | {} / {} cm |",
        na(sum.rmse_fk_cm, 2),
        na(sum.rmse_ctrl_cm, 2)
    );
    let _ = writeln!(
        t,
        "| loop period p50 / p99 / p99.9 | {} / {} / {} µs |",
        na(sum.loop_period_us_p50, 1),
        na(sum.loop_period_us_p99, 1),
        na(sum.loop_period_us_p999, 1)
    );
    let _ = writeln!(
        t,
        "| loop jitter p50 / p99 / p99.9 (\\|period − 1 ms\\|) | {} / {} / {} µs |",
        na(sum.jitter_us_p50, 1),
        na(sum.jitter_us_p99, 1),
        na(sum.jitter_us_p999, 1)
    );
    let _ = writeln!(
        t,
        "| deadline misses (both sites) | {} |",
        sum.deadline_misses
    );
    let _ = writeln!(
        t,
        "| compute per tick p50 / p99 / p99.9 (without the device) | {} / {} / {} µs |",
        na(sum.compute_us_p50, 2),
        na(sum.compute_us_p99, 2),
        na(sum.compute_us_p999, 2)
    );
    let _ = writeln!(
        t,
        "| simulated devices per tick p99 | {:.2} µs |",
        sum.device_us_p99
    );
    for (figure, value) in relay_rows(netem_log) {
        let _ = writeln!(t, "| {figure} | {value} |");
    }
    std::fs::write(out.join("summary.md"), &t)?;
    if !f.quiet_summary {
        outln!(
            "\n{t}\nwritten to {}: summary.md, summary.json, series.csv, positions.svg, errors.svg, forces.svg, energy.svg, the sites' configs, series, recordings (master.mcap, slave.mcap) and logs",
            out.display()
        );
    }
    Ok(sum)
}

/// The summary table's rows for the relay's exit report (`teleop netem`'s JSON
/// lines): one per direction (the operator's site is the relay's client, so
/// `->` is master to slave) and one for the delivery-time error. A line that
/// does not parse is shown as it is.
fn relay_rows(netem_log: &str) -> Vec<(String, String)> {
    let mut rows = Vec::new();
    for line in netem_log.lines().filter(|l| l.starts_with('{')) {
        let Ok(v) = serde_json::from_str::<serde_json::Value>(line) else {
            rows.push(("relay".to_string(), format!("`{line}`")));
            continue;
        };
        let n = |k: &str| v[k].as_u64().map_or("?".to_string(), |x| x.to_string());
        if let Some(dir) = v["direction"].as_str() {
            let way = if dir.ends_with("->") {
                "m→s"
            } else if dir.ends_with("<-") {
                "s→m"
            } else {
                "?"
            };
            let loss = v["loss_rate"]
                .as_f64()
                .map_or("?".to_string(), |l| format!("{:.1} %", 100.0 * l));
            rows.push((
                format!("relay {way} ({dir})"),
                format!(
                    "sent {}, delivered {}, lost {} ({loss}), duplicated {}, reordered {}, corrupted {} (dropped {}, as the receiver's UDP checksum would), send failed {}",
                    n("sent"),
                    n("delivered"),
                    n("lost"),
                    n("duplicated"),
                    n("reordered"),
                    n("corrupted"),
                    n("checksum_dropped"),
                    n("send_failed"),
                ),
            ));
        } else if let Some(e) = v.get("delivery_error_us") {
            let q = |k: &str| e[k].as_f64().map_or("?".to_string(), |x| format!("{x:.1}"));
            let worst = v["worst_due_s"].as_f64().map_or(String::new(), |s| {
                format!(" (the latest was due {s:.1} s after the relay started)")
            });
            rows.push((
                "relay delivery error p50 / p99 / p99.9 / max".to_string(),
                format!(
                    "{} / {} / {} / {} µs{worst}",
                    q("p50"),
                    q("p99"),
                    q("p999"),
                    q("max")
                ),
            ));
        } else {
            rows.push(("relay".to_string(), format!("`{line}`")));
        }
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    fn watchdog_for(link: &teleop_net::emulator::LinkConfig, seed: u64) -> f64 {
        link_timing(link, seed).0
    }

    fn open_timeout_for(link: &teleop_net::emulator::LinkConfig, seed: u64) -> u64 {
        link_timing(link, seed).1
    }
    use std::f64::consts::PI;

    #[test]
    fn the_channel_defaults_to_one_the_scheme_can_use() {
        use clap::Parser;
        #[derive(Parser)]
        struct Cli {
            #[command(flatten)]
            f: DemoFlags,
        }
        let channel = |args: &[&str]| {
            let cli = Cli::try_parse_from(std::iter::once("demo").chain(args.iter().copied()));
            cli.unwrap().f.channel().to_string()
        };
        assert_eq!(channel(&[]), "csm");
        assert_eq!(channel(&["--scheme", "wave_matrix"]), "csm");
        for scheme in ["kfb", "peb", "tdpa"] {
            assert_eq!(channel(&["--scheme", scheme]), "plain", "{scheme}");
        }
        // Given, it is kept (and a wave channel without waves refused at start).
        assert_eq!(channel(&["--scheme", "kfb", "--channel", "csm"]), "csm");
        assert_eq!(channel(&["--channel", "wave-integral"]), "wave-integral");
    }

    #[test]
    fn the_robots_contact_force_guard_is_on_unless_turned_off() {
        use clap::Parser;
        #[derive(Parser)]
        struct Cli {
            #[command(flatten)]
            f: DemoFlags,
        }
        let parse = |args: &[&str]| {
            Cli::try_parse_from(std::iter::once("demo").chain(args.iter().copied()))
                .map(|c| c.f)
                .map_err(|e| e.to_string())
        };
        let ports = Ports {
            relay_tcp: 1,
            relay_udp: 2,
            slave_tcp: 3,
            slave_udp: 4,
            master_metrics: 5,
            slave_metrics: 6,
            relay_metrics: 7,
        };
        let slave = |f: &DemoFlags| site_toml("slave", f, &ports, Path::new("/o"), 30.0, 500);
        let f = parse(&[]).unwrap();
        assert_eq!(f.contact_force_max, Limit::DEMO_FORCE);
        assert_eq!(f.tool_speed_max, Limit::DEMO_TOOL_SPEED);
        assert!(
            slave(&f).contains("[supervisor]\nforce_scale = 0.25\ncontact_force_max_n = 40.0\n")
        );
        assert!(!slave(&f).contains("tool_speed"));
        // The operator's site has no such key (the Hellos would not mind).
        assert!(
            !site_toml("master", &f, &ports, Path::new("/o"), 30.0, 500).contains("contact_force")
                && !site_toml("master", &f, &ports, Path::new("/o"), 30.0, 500)
                    .contains("tool_speed")
        );
        let f = parse(&["--contact-force-max", "25"]).unwrap();
        assert!(slave(&f).contains("contact_force_max_n = 25.0\n"));
        let f = parse(&["--contact-force-max", "off"]).unwrap();
        assert!(!slave(&f).contains("contact_force"));
        for bad in ["0", "-3", "nan", "inf", "much"] {
            let e = parse(&[&format!("--contact-force-max={bad}")]).unwrap_err();
            assert!(
                e.contains("expected a force in newtons > 0, or off"),
                "{bad}: {e}"
            );
        }
        let f = parse(&["--tool-speed-max", "0.25"]).unwrap();
        assert!(slave(&f).contains("contact_force_max_n = 40.0\ntool_speed_max_m_s = 0.25\n"));
        let f = parse(&["--tool-speed-max", "off"]).unwrap();
        assert!(!slave(&f).contains("tool_speed"));
        for bad in ["0", "-3", "nan", "fast"] {
            let e = parse(&[&format!("--tool-speed-max={bad}")]).unwrap_err();
            assert!(
                e.contains("expected a speed in m/s > 0, or off"),
                "{bad}: {e}"
            );
        }
        // What the demo writes is a configuration its robot site accepts.
        let text = slave(&parse(&[]).unwrap());
        let cfg: teleop_slave_site::config::SlaveConfig =
            teleop_shell::config::parse(Path::new("slave.toml"), &text).unwrap();
        assert_eq!(cfg.supervisor.contact_force_max_n, Some(40.0));
        assert_eq!(cfg.supervisor.tool_speed_max_m_s, None);
        let text = slave(&parse(&["--tool-speed-max", "0.1"]).unwrap());
        let cfg: teleop_slave_site::config::SlaveConfig =
            teleop_shell::config::parse(Path::new("slave.toml"), &text).unwrap();
        assert_eq!(cfg.supervisor.tool_speed_max_m_s, Some(0.1));
    }

    #[test]
    fn the_handshake_timeout_follows_the_links_delay() {
        use teleop_net::emulator::LinkConfig;
        let t = |name: &str| open_timeout_for(&LinkConfig::profile(name).unwrap(), 1);
        // Short paths: the floor. The internet profile's longest one-way delay
        // (40 ± 10 ms, ρ 0.95) keeps it within a few ms of it.
        for name in ["ideal", "lan", "wifi"] {
            assert_eq!(t(name), 500, "{name}");
        }
        assert!((500..=700).contains(&t("internet")), "{}", t("internet"));
        // 300 ± 10 ms one way: 6 × 330 + 100 is above the sites' default.
        assert_eq!(t("satellite"), 2000);
        // 80 ± 40 ms Pareto-normal: between.
        assert!(
            (900..2000).contains(&t("mobile-bad")),
            "{}",
            t("mobile-bad")
        );
    }

    #[test]
    fn the_watchdog_covers_the_gaps_of_the_link_it_runs_over() {
        use teleop_net::emulator::LinkConfig;
        // The default link keeps the sites' 30 ms; an ideal one too.
        for name in ["ideal", "internet"] {
            let w = watchdog_for(&LinkConfig::profile(name).unwrap(), 1);
            assert_eq!(w, MIN_WATCHDOG_MS, "{name}");
        }
        // A path whose delay swings by tens of ms in order leaves longer gaps.
        let mobile = LinkConfig::profile("mobile-bad").unwrap();
        let w = watchdog_for(&mobile, 1);
        assert!(w > 60.0 && w <= 10_000.0, "mobile-bad: {w} ms");
        // A blackout is the outage the watchdog must catch: it does not stretch
        // it (a 2 s one in a lossless link, or in mobile-bad, changes nothing).
        let blackout = vec![teleop_net::emulator::loss::Blackout {
            start_s: 1.0,
            end_s: 3.0,
        }];
        let out = LinkConfig {
            blackouts: blackout.clone(),
            ..LinkConfig::default()
        };
        assert_eq!(watchdog_for(&out, 1), MIN_WATCHDOG_MS);
        let mobile_out = LinkConfig {
            blackouts: blackout,
            ..mobile.clone()
        };
        assert_eq!(watchdog_for(&mobile_out, 1), w);
        // Bursts of loss are the path's: 100 datagrams lost in a row each time
        // the bad state is entered (Gilbert–Elliott, r = 1 %) leave gaps of
        // about 100 ms, which the watchdog covers.
        let bursty = LinkConfig {
            loss: teleop_net::emulator::loss::LossConfig::GilbertElliott {
                p: 0.0005,
                r: Some(0.01),
                one_minus_h: 1.0,
                one_minus_k: 0.0,
            },
            ..LinkConfig::default()
        };
        assert!(
            watchdog_for(&bursty, 1) > 100.0,
            "{}",
            watchdog_for(&bursty, 1)
        );
    }

    #[test]
    fn the_relays_exit_report_reads_as_rows() {
        let log = r#"2026-12-24T18:19:10Z  INFO teleop::netem: netem relay running
{"checksum_dropped":3,"corrupted":3,"delivered":20210,"direction":"udp 127.0.0.1:1 127.0.0.1:2 ->","duplicated":0,"loss_rate":0.020216,"lost":417,"reordered":0,"send_failed":0,"sent":20627}
{"corrupted":0,"delivered":20363,"direction":"udp 127.0.0.1:1 127.0.0.1:2 <-","duplicated":1,"loss_rate":0.018792,"lost":390,"reordered":0,"send_failed":0,"sent":20753}
{"delivery_error_us":{"max":5242.808,"p50":19.25,"p99":121.152,"p999":281.797},"worst_due_s":21.12}
{"something":"else"}
"#;
        let rows = relay_rows(log);
        assert_eq!(rows.len(), 4, "{rows:?}");
        assert_eq!(rows[0].0, "relay m→s (udp 127.0.0.1:1 127.0.0.1:2 ->)");
        assert_eq!(
            rows[0].1,
            "sent 20627, delivered 20210, lost 417 (2.0 %), duplicated 0, reordered 0, corrupted 3 (dropped 3, as the receiver's UDP checksum would), send failed 0"
        );
        assert!(rows[1].0.starts_with("relay s→m") && rows[1].1.contains("duplicated 1"));
        assert_eq!(
            rows[2].1,
            "19.2 / 121.2 / 281.8 / 5242.8 µs (the latest was due 21.1 s after the relay started)"
        );
        assert_eq!(
            rows[3],
            (
                "relay".to_string(),
                "`{\"something\":\"else\"}`".to_string()
            )
        );
    }

    #[test]
    fn a_roll_across_pi_is_a_small_error_not_a_turn() {
        // Both started following with the roll at +π − 0.01 (master) and
        // −π + 0.01 (slave: 0.02 rad away, across the cut).
        let am = [35.0, 0.0, 34.0, 0.0, 0.0, PI - 0.01];
        let as_ = [35.0, 0.0, 34.0, 0.0, 0.0, -PI + 0.01];
        // The master's roll has since crossed +π (read back as −π + 0.01), x moved 1 cm.
        let m = [36.0, 0.0, 34.0, 0.0, 0.0, -PI + 0.01];
        let s = [35.5, 0.0, 34.0, 0.0, 0.0, PI - 0.02];
        let (mapped, err) = fk_error(Some((am, as_)), &m, &s);
        assert!((mapped[0] - 36.0).abs() < 1e-12);
        assert!((err[0] - 0.5).abs() < 1e-12);
        // Mapped roll: −π + 0.01 + 0.02 = −π + 0.03; the slave at π − 0.02 is
        // 0.05 rad behind it, not 2π − 0.05.
        assert!((err[5] - 0.05).abs() < 1e-9, "roll error {}", err[5]);
        // Without anchors the slave is its own reference: no error.
        let (mapped, err) = fk_error(None, &m, &s);
        assert_eq!(mapped, s);
        assert!(err.iter().all(|e| e.abs() < 1e-12));
    }
}
