//! `teleop replay`: a recorded session fed back through the same controllers.
//!
//! Without what-if options: each recording's configuration (as the site ran it)
//! builds the site's controller around a driver that plays back the recorded
//! device readings; every tick gets the recorded restarts, gated sample, e-stop
//! and link state, in virtual time; the torques, the sample sent and the mode must
//! come out bit for bit as recorded. The first divergence is reported (tick,
//! signal, both values and their bits).
//!
//! With `--scheme`, `--channel` or `--set`: a what-if. The two sites'
//! recordings give the operator's script, the environment, the scheme and the
//! link as it was (per-datagram delay and loss, both ways, `teleop record
//! trace`); the lab reruns that session as it was and under the changes, and
//! writes both runs' summaries and plots side by side with the recorded figures.

use anyhow::{Context, bail};
use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use teleop_core::device::{MasterCommand, MasterReading, SlaveCommand, SlaveReading};
use teleop_master_site::MasterConfig;
use teleop_master_site::device::{MasterDriver, SiteView};
use teleop_shell::record::{self, IoRec, Recording, Select};
use teleop_shell::site::SiteController;
use teleop_shell::snapshot::{Role, Snapshot, mode_name};
use teleop_slave_site::SlaveConfig;
use teleop_slave_site::device::SlaveDriver;

/// `teleop replay FILE… [--scheme S] [--channel C] [--set KEY=TOML]… [--out DIR]`.
#[derive(clap::Args, Debug, Clone)]
pub struct ReplayFlags {
    /// Recordings: one site's, or both (a rotated series in any order).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// What-if: another scheme (kfb, peb, wave, wave_matrix, tdpa).
    #[arg(long)]
    pub scheme: Option<String>,
    /// What-if: another channel (plain, plain-hold, csm, wave-integral).
    #[arg(long)]
    pub channel: Option<String>,
    /// What-if: a lab scenario key, as TOML (`supervisor.force_scale=0.5`,
    /// `scheme.b=[…]`); repeatable.
    #[arg(long = "set")]
    pub set: Vec<String>,
    /// What-if output folder.
    #[arg(long, default_value = "replay-out")]
    pub out: PathBuf,
    /// Test aid: change the recorded joint angle q[0] at this tick by one ulp
    /// before replaying it (the replay must then report a divergence).
    #[arg(long, hide = true)]
    pub perturb_tick: Option<u64>,
}

/// Runs `teleop replay`.
pub fn run(f: ReplayFlags) -> anyhow::Result<()> {
    let what_if_asked = f.scheme.is_some() || f.channel.is_some() || !f.set.is_empty();
    let sets = load_all(&f.files, what_if_asked)?;
    if what_if_asked {
        return what_if(&f, &sets);
    }
    let (mut diverged, mut failed) = (Vec::new(), Vec::new());
    for (role, files, rec) in &sets {
        let names = files
            .iter()
            .map(|p| p.display().to_string())
            .collect::<Vec<_>>()
            .join(", ");
        match replay(*role, rec, f.perturb_tick) {
            Ok(r) => outln!(
                "{names}: the {} site, {} ticks replayed ({} to {}, {:.1} s), {} restarts: bit-identical (torques ×{}, sample sent ×7, mode)",
                role.as_str(),
                r.ticks,
                r.first,
                r.last,
                r.ticks as f64 / rec.sessions[0].rate_hz,
                r.restarts,
                r.joints,
            ),
            Err(e) => {
                outln!("{names}: the {} site: {}", role.as_str(), e.what);
                if e.diverged {
                    diverged.push(role.as_str());
                } else {
                    failed.push(role.as_str());
                }
            }
        }
    }
    match (diverged.is_empty(), failed.is_empty()) {
        (true, true) => Ok(()),
        (false, true) => bail!(
            "the replay diverged from the recording ({})",
            diverged.join(", ")
        ),
        (true, false) => bail!("could not replay the recording ({})", failed.join(", ")),
        (false, false) => bail!(
            "the replay diverged from the recording ({}) and could not replay the {} site's",
            diverged.join(", "),
            failed.join(", ")
        ),
    }
}

/// Why a site's replay stopped.
struct Failed {
    /// The controller's output differed from the recording's (else the
    /// recording could not be replayed at all).
    diverged: bool,
    what: String,
}

impl From<String> for Failed {
    fn from(what: String) -> Self {
        Failed {
            diverged: false,
            what,
        }
    }
}

/// One file's session, as far as grouping a series needs it.
struct Head {
    index: u32,
    path: PathBuf,
    /// Who wrote it: a series is one session's files.
    writer: (i64, String, String, String),
}

/// Reads every file, grouped by site, rotated series in order (the state and
/// datagram topics only for a what-if).
fn load_all(
    files: &[PathBuf],
    what_if: bool,
) -> anyhow::Result<Vec<(Role, Vec<PathBuf>, Recording)>> {
    let mut by_role: Vec<(Role, Vec<Head>)> = Vec::new();
    for p in files {
        let head = record::read(p, Select::default())?;
        let s = &head.sessions[0];
        let role = record::role_of(s)
            .with_context(|| format!("{}: unknown site role {:?}", p.display(), s.role))?;
        let h = Head {
            index: s.file_index,
            path: p.clone(),
            writer: (
                s.wall_offset_ns,
                s.boot_id.clone(),
                s.host.clone(),
                s.config.clone(),
            ),
        };
        match by_role.iter_mut().find(|(r, _)| *r == role) {
            Some((_, v)) => v.push(h),
            None => by_role.push((role, vec![h])),
        }
    }
    let mut out = Vec::new();
    for (role, mut v) in by_role {
        v.sort_by_key(|h| h.index);
        for w in v.windows(2) {
            let (a, b) = (&w[0], &w[1]);
            if b.writer != a.writer {
                bail!(
                    "the {} site's files are not one series: {} and {} were written by different sessions (start time, host or configuration differ)",
                    role.as_str(),
                    a.path.display(),
                    b.path.display()
                );
            }
            if b.index != a.index + 1 {
                bail!(
                    "the {} site's files are not one series: {} (file {}) then {} (file {})",
                    role.as_str(),
                    a.path.display(),
                    a.index,
                    b.path.display(),
                    b.index
                );
            }
        }
        let mut rec = Recording::default();
        let sel = Select {
            state: what_if,
            datagrams: what_if,
        };
        for (i, h) in v.iter().enumerate() {
            let p = &h.path;
            let bytes = std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))?;
            record::read_into(&bytes, p, sel, &mut rec)?;
            if let Some(t) = rec.truncated.take() {
                if i + 1 < v.len() {
                    // The ticks up to the next file's first are missing.
                    bail!(
                        "{t}, and the series goes on in {}: the ticks between are missing, so it cannot be replayed past this file (replay the files before it, or `teleop record repair` shows what is left)",
                        v[i + 1].path.display()
                    );
                }
                if record::being_written(p) {
                    eprintln!(
                        "note: {} is being written by a running site: replaying what it holds so far",
                        p.display()
                    );
                } else {
                    eprintln!("note: {t}: replaying what was recorded before it");
                }
            }
        }
        out.push((role, v.into_iter().map(|h| h.path).collect(), rec));
    }
    Ok(out)
}

struct Replayed {
    ticks: u64,
    first: u64,
    last: u64,
    restarts: u64,
    joints: usize,
}

/// What the replay driver hands the controller this tick.
#[derive(Default)]
struct Tape {
    q: [f64; 7],
    wrench: [f64; 6],
    button: bool,
    estop: bool,
    fault: bool,
}

struct TapeMaster {
    tape: Arc<Mutex<Tape>>,
    limits: [f64; 7],
}

impl MasterDriver for TapeMaster {
    fn read(&mut self) -> MasterReading {
        let t = self.tape.lock().unwrap_or_else(|e| e.into_inner());
        MasterReading {
            q: t.q,
            button: t.button,
            estop: t.estop,
        }
    }
    fn write(&mut self, _cmd: &MasterCommand, _view: &SiteView) {}
    fn torque_limits(&self) -> [f64; 7] {
        self.limits
    }
    fn fault(&self) -> bool {
        self.tape.lock().unwrap_or_else(|e| e.into_inner()).fault
    }
}

struct TapeSlave {
    tape: Arc<Mutex<Tape>>,
    limits: [f64; 6],
}

impl SlaveDriver for TapeSlave {
    fn read(&mut self) -> SlaveReading {
        let t = self.tape.lock().unwrap_or_else(|e| e.into_inner());
        let mut q = [0.0; 6];
        q.copy_from_slice(&t.q[..6]);
        SlaveReading {
            q,
            wrench: t.wrench,
            estop: t.estop,
        }
    }
    fn write(&mut self, _cmd: &SlaveCommand) {}
    fn torque_limits(&self) -> [f64; 6] {
        self.limits
    }
    fn fault(&self) -> bool {
        self.tape.lock().unwrap_or_else(|e| e.into_inner()).fault
    }
    fn environment_wrench(&self) -> [f64; 6] {
        [0.0; 6]
    }
    fn in_contact(&self) -> bool {
        false
    }
}

fn limits<const N: usize>(v: &[f64]) -> [f64; N] {
    let mut out = [0.0; N];
    for (o, x) in out.iter_mut().zip(v) {
        *o = *x;
    }
    out
}

fn replay(role: Role, rec: &Recording, perturb: Option<u64>) -> Result<Replayed, Failed> {
    let s = &rec.sessions[0];
    let file = PathBuf::from(&s.config_file);
    let tape = Arc::new(Mutex::new(Tape::default()));
    let (mut ctrl, joints): (Box<dyn SiteController>, usize) = match role {
        Role::Master => {
            let mut c: MasterConfig = teleop_shell::config::parse(&file, &s.config)
                .map_err(|e| format!("the recorded configuration does not load: {e}"))?;
            c.file = file.clone();
            c.source = s.config.clone();
            let ctrl = c
                .controller_with(TapeMaster {
                    tape: tape.clone(),
                    limits: limits(&s.torque_limits),
                })
                .map_err(|e| format!("the recorded configuration does not build: {e}"))?
                .with_driver_clamp(s.driver_clamp);
            (Box::new(ctrl), 7)
        }
        Role::Slave => {
            let mut c: SlaveConfig = teleop_shell::config::parse(&file, &s.config)
                .map_err(|e| format!("the recorded configuration does not load: {e}"))?;
            c.file = file.clone();
            c.source = s.config.clone();
            let ctrl = c
                .controller_with(TapeSlave {
                    tape: tape.clone(),
                    limits: limits(&s.torque_limits),
                })
                .map_err(|e| format!("the recorded configuration does not build: {e}"))?
                .with_driver_clamp(s.driver_clamp);
            (Box::new(ctrl), 6)
        }
    };
    let Some(first) = rec.io.first() else {
        return Err(String::from("the recording holds no controller tick").into());
    };
    if first.tick != 0 {
        return Err(Failed::from(format!(
            "the recording starts at tick {}, not 0: the controller's state before it is unknown (replay a rotated series from its first file)",
            first.tick
        )));
    }
    let mut restarts = 0u64;
    let mut prev: Option<u64> = None;
    for r in &rec.io {
        if let Some(p) = prev
            && r.tick != p + 1
        {
            return Err(Failed::from(if r.tick <= p {
                format!(
                    "tick {} follows tick {p}: the recording holds more than one run of the controller, which one replay cannot follow",
                    r.tick
                )
            } else {
                format!(
                    "ticks {}..{} are missing from the recording (the recorder dropped them, see /teleop/recorder): cannot replay past tick {p}",
                    p + 1,
                    r.tick - 1
                )
            }));
        }
        prev = Some(r.tick);
        {
            let mut t = tape.lock().unwrap_or_else(|e| e.into_inner());
            t.q = r.q;
            if perturb == Some(r.tick) {
                t.q[0] = f64::from_bits(t.q[0].to_bits() ^ 1);
            }
            t.wrench = r.wrench;
            t.button = r.button;
            t.estop = r.device_estop;
            t.fault = r.fault;
        }
        for clear in r.restart_codes() {
            ctrl.restart(clear);
            restarts += 1;
        }
        let mut snap = Snapshot {
            tick: r.tick,
            t_ns: r.t_ns,
            link: r.link_state(),
            ..Snapshot::default()
        };
        let io = r.controller_io();
        let out = ctrl.tick(r.tick, io.rx.as_ref(), r.estop, &mut snap);
        diverges(r, &snap, &out, joints).map_err(|what| Failed {
            diverged: true,
            what,
        })?;
    }
    Ok(Replayed {
        ticks: rec.io.len() as u64,
        first: first.tick,
        last: prev.unwrap_or(0),
        restarts,
        joints,
    })
}

fn diverges(
    r: &IoRec,
    snap: &Snapshot,
    out: &teleop_core::channel::Sample,
    joints: usize,
) -> Result<(), String> {
    let differ = |signal: String, rec: f64, got: f64| {
        Err(format!(
            "diverges at tick {}: {signal} recorded {rec:e} ({:#018x}), replayed {got:e} ({:#018x})",
            r.tick,
            rec.to_bits(),
            got.to_bits()
        ))
    };
    let same = |a: f64, b: f64| a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan());
    for i in 0..joints {
        if !same(r.tau[i], snap.io.tau[i]) {
            return differ(format!("tau[{i}]"), r.tau[i], snap.io.tau[i]);
        }
    }
    for i in 0..6 {
        if !same(r.out.value[i], out.value[i]) {
            return differ(format!("out.value[{i}]"), r.out.value[i], out.value[i]);
        }
    }
    if !same(r.out.energy, out.energy) {
        return differ("out.energy".into(), r.out.energy, out.energy);
    }
    let f = &out.flags;
    if (r.out.clutch, r.out.button, r.out.estop) != (f.clutch, f.button, f.estop) {
        return Err(format!(
            "diverges at tick {}: out flags recorded clutch/button/estop {}/{}/{}, replayed {}/{}/{}",
            r.tick, r.out.clutch, r.out.button, r.out.estop, f.clutch, f.button, f.estop
        ));
    }
    if mode_name(snap.mode) != r.mode {
        return Err(format!(
            "diverges at tick {}: mode recorded {}, replayed {}",
            r.tick,
            r.mode,
            mode_name(snap.mode)
        ));
    }
    Ok(())
}

// ---- What-if ----

fn table(text: &str, what: &str) -> anyhow::Result<toml::Table> {
    text.parse::<toml::Table>()
        .with_context(|| format!("the recorded {what} configuration is not TOML"))
}

/// Sets dotted `key` to `value` (TOML) in `t`.
fn set_key(t: &mut toml::Table, kv: &str) -> anyhow::Result<()> {
    let (key, value) = kv
        .split_once('=')
        .with_context(|| format!("--set {kv:?}: expected KEY=TOML"))?;
    let key = key.trim();
    let v: toml::Table = format!("v = {}", value.trim())
        .parse()
        .with_context(|| format!("--set {kv:?}: the value is not TOML"))?;
    let v = v.get("v").cloned().context("--set: no value")?;
    let mut cur = t;
    let parts: Vec<&str> = key.split('.').collect();
    for p in &parts[..parts.len() - 1] {
        cur = cur
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .with_context(|| format!("--set {kv:?}: {p} is not a table"))?;
    }
    cur.insert(parts[parts.len() - 1].to_string(), v);
    Ok(())
}

/// Figures of the recorded session itself (from the robot's and the operator's
/// state records), in the lab summary's terms.
struct Recorded {
    rmse_fk_cm: f64,
    max_force_n: f64,
    contact_s: f64,
    min_energy_j: f64,
    duration_s: f64,
    oscillating: bool,
    force_osc: teleop_lab::metrics::Oscillation,
}

fn recorded_figures(master: &Recording, slave: &Recording) -> Recorded {
    let rate = slave.sessions[0].rate_hz;
    let ms = &master.state;
    // As `teleop demo` reckons them: the master's pose mapped onto the slave's
    // from where both started following (each following stretch anew), the
    // environment's force, S = master port energy in − slave port energy out,
    // the sites paired by time on their loop clocks.
    let (mut se, mut n, mut contact_ns, mut max_f) = (0.0, 0usize, 0u64, 0.0f64);
    let mut min_e = f64::INFINITY;
    let mut anchors: Option<([f64; 6], [f64; 6])> = None;
    let mut j = 0usize;
    let mut prev_t: Option<u64> = None;
    let (mut force, mut contact, mut err) = (Vec::new(), Vec::new(), [vec![], vec![], vec![]]);
    for s in &slave.state {
        force.push((s.f_env[0].powi(2) + s.f_env[1].powi(2) + s.f_env[2].powi(2)).sqrt());
        contact.push(s.contact);
        while j + 1 < ms.len() && ms[j + 1].t_ns <= s.t_ns {
            j += 1;
        }
        let dt = prev_t.map_or(0, |p| s.t_ns.saturating_sub(p));
        prev_t = Some(s.t_ns);
        if s.contact {
            contact_ns += dt;
            let f = (s.f_env[0].powi(2) + s.f_env[1].powi(2) + s.f_env[2].powi(2)).sqrt();
            if f.is_finite() {
                max_f = max_f.max(f);
            }
        }
        let Some(m) = ms.get(j).filter(|m| m.t_ns <= s.t_ns) else {
            continue;
        };
        let e = m.port_energy_j - s.port_energy_j;
        if e.is_finite() {
            min_e = min_e.min(e);
        }
        let both = s.mode == "following" && m.mode == "following";
        if !both {
            anchors = None;
            for e in err.iter_mut() {
                e.push(0.0);
            }
            continue;
        }
        let (am, asl) = *anchors.get_or_insert((m.pose, s.pose));
        let d: [f64; 3] = core::array::from_fn(|i| asl[i] + (m.pose[i] - am[i]) - s.pose[i]);
        for (e, v) in err.iter_mut().zip(d) {
            e.push(v);
        }
        se += d.iter().map(|x| x * x).sum::<f64>();
        n += 1;
    }
    // The lab's oscillation detector on the recorded series, at the state rate.
    let rows_hz = match (slave.state.first(), slave.state.last()) {
        (Some(a), Some(b)) if slave.state.len() > 1 && b.t_ns > a.t_ns => {
            (slave.state.len() - 1) as f64 / ((b.t_ns - a.t_ns) as f64 * 1e-9)
        }
        _ => 100.0,
    };
    let cfg = teleop_lab::scenario::AnalysisSection::default();
    let start = (cfg.start_s * rows_hz).round() as usize;
    let of = teleop_lab::metrics::detect_oscillation_masked(
        &force,
        Some(&contact),
        rows_hz,
        start,
        &cfg,
        cfg.force_amplitude_n,
    );
    let oe = err.iter().any(|e| {
        teleop_lab::metrics::detect_oscillation(e, rows_hz, start, &cfg, cfg.error_amplitude_cm)
            .oscillating()
    });
    Recorded {
        rmse_fk_cm: if n > 0 {
            (se / n as f64).sqrt()
        } else {
            f64::NAN
        },
        max_force_n: max_f,
        contact_s: contact_ns as f64 * 1e-9,
        min_energy_j: min_e,
        duration_s: slave.io.len() as f64 / rate,
        oscillating: of.oscillating() || oe,
        force_osc: of,
    }
}

/// The translational RMSE (cm) of per-axis figures.
fn fk(p: &teleop_lab::metrics::PerAxis) -> f64 {
    (p.x_cm.powi(2) + p.y_cm.powi(2) + p.z_cm.powi(2)).sqrt()
}

fn what_if(f: &ReplayFlags, sets: &[(Role, Vec<PathBuf>, Recording)]) -> anyhow::Result<()> {
    let get = |role: Role| {
        sets.iter()
            .find(|(r, _, _)| *r == role)
            .map(|(_, files, rec)| (files, rec))
            .with_context(|| {
                format!(
                    "a what-if needs both sites' recordings (the operator's script and the link from the master's, the environment from the slave's); the {}'s is missing",
                    role.as_str()
                )
            })
    };
    let (mfiles, mrec) = get(Role::Master)?;
    let (sfiles, srec) = get(Role::Slave)?;
    std::fs::create_dir_all(&f.out)
        .with_context(|| format!("cannot create {}", f.out.display()))?;
    // The link as it was.
    let trace_dir = f.out.join("link");
    crate::record_cmd::trace_files(&mfiles[0], mrec, &sfiles[0], srec, &trace_dir)?;
    let mtab = table(&mrec.sessions[0].config, "master")?;
    let stab = table(&srec.sessions[0].config, "slave")?;
    // The operator exactly as the master site ran it (its effective script).
    let mfile = PathBuf::from(&mrec.sessions[0].config_file);
    let mut mcfg: MasterConfig = teleop_shell::config::parse(&mfile, &mrec.sessions[0].config)?;
    mcfg.file = mfile;
    let rate = mrec.sessions[0].rate_hz;
    let rec = recorded_figures(mrec, srec);
    let duration = rec.duration_s;
    let mut base = toml::Table::new();
    base.insert("seed".into(), toml::Value::Integer(1));
    base.insert(
        "duration_s".into(),
        toml::Value::Float(duration.floor().max(1.0)),
    );
    base.insert("rate_hz".into(), toml::Value::Float(rate));
    base.insert("experiment".into(), toml::Value::String("replay".into()));
    for key in ["scheme", "supervisor", "channel"] {
        if let Some(v) = mtab.get(key) {
            base.insert(key.into(), v.clone());
        }
    }
    // The robot site's own supervisor keys: its friction compensation, its
    // contact-force guard and its tool speed limit.
    for key in [
        "slave_friction",
        "contact_force_max_n",
        "tool_speed_max_m_s",
    ] {
        if let Some(v) = stab
            .get("supervisor")
            .and_then(|v| v.as_table())
            .and_then(|t| t.get(key))
        {
            let sup = base
                .entry("supervisor")
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            if let Some(t) = sup.as_table_mut() {
                t.insert(key.into(), v.clone());
            }
        }
    }
    if let Some(v) = stab.get("environment") {
        base.insert("environment".into(), v.clone());
    }
    let mut op = toml::Table::new();
    op.insert(
        "script".into(),
        toml::Value::try_from(mcfg.operator.script()).context("the operator's script")?,
    );
    op.insert(
        "hand".into(),
        toml::Value::try_from(&mcfg.operator.hand).context("the operator's hand")?,
    );
    base.insert("operator".into(), toml::Value::Table(op));
    let trace = |dir: &str| {
        let mut t = toml::Table::new();
        t.insert(
            "path".into(),
            toml::Value::String(trace_dir.join(format!("{dir}.csv")).display().to_string()),
        );
        t.insert("end".into(), toml::Value::String("hold".into()));
        let mut e = toml::Table::new();
        e.insert("trace".into(), toml::Value::Table(t));
        toml::Value::Table(e)
    };
    let mut link = toml::Table::new();
    link.insert("emulator".into(), trace("m2s"));
    link.insert("emulator_back".into(), trace("s2m"));
    base.insert("link".into(), toml::Value::Table(link));

    let mut original = base.clone();
    original.insert("name".into(), toml::Value::String("recorded-as-run".into()));
    original.insert(
        "description".into(),
        toml::Value::String(
            "the recorded session rerun in the lab: its scheme, script, environment and link"
                .into(),
        ),
    );
    let mut changed = base;
    changed.insert("name".into(), toml::Value::String("what-if".into()));
    let mut what = Vec::new();
    if let Some(s) = &f.scheme {
        // A new scheme: its own defaults, not the recorded scheme's parameters.
        let mut t = toml::Table::new();
        t.insert("kind".into(), toml::Value::String(s.clone()));
        changed.insert("scheme".into(), toml::Value::Table(t));
        what.push(format!("scheme {s}"));
    }
    if let Some(c) = &f.channel {
        let mut t = toml::Table::new();
        t.insert("kind".into(), toml::Value::String(c.clone()));
        changed.insert("channel".into(), toml::Value::Table(t));
        what.push(format!("channel {c}"));
    }
    for kv in &f.set {
        set_key(&mut changed, kv)?;
        what.push(kv.clone());
    }
    changed.insert(
        "description".into(),
        toml::Value::String(format!("the recorded session with {}", what.join(", "))),
    );
    let scen_dir = f.out.join("scenarios");
    std::fs::create_dir_all(&scen_dir)?;
    let mut paths = Vec::new();
    for (name, t) in [("recorded-as-run", &original), ("what-if", &changed)] {
        let p = scen_dir.join(format!("{name}.toml"));
        let text = format!(
            "# Written by `teleop replay` from {} and {}\n{}",
            mfiles[0].display(),
            sfiles[0].display(),
            toml::to_string(t).context("cannot write the scenario")?
        );
        std::fs::write(&p, text).with_context(|| format!("cannot write {}", p.display()))?;
        paths.push(p);
    }
    let report = teleop_lab::run(&teleop_lab::LabRequest {
        scenarios: paths,
        out: f.out.clone(),
        seed: None,
        progress: false,
    })?;
    let (a, b) = (&report.summaries[0], &report.summaries[1]);
    let osc = |o: &teleop_lab::metrics::Oscillation| {
        format!(
            "{} of {} (max {:.2} N RMS)",
            o.oscillating_windows, o.windows, o.max_amplitude
        )
    };
    let yes = |x: bool| if x { "yes" } else { "no" };
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# What-if replay\n\nRecorded: {} and {} ({:.1} s). Changed: {}.\n",
        mfiles[0].display(),
        sfiles[0].display(),
        rec.duration_s,
        what.join(", ")
    );
    let _ = writeln!(
        md,
        "| figure | recorded session | lab, as recorded | lab, what-if |"
    );
    let _ = writeln!(md, "|---|---|---|---|");
    let _ = writeln!(
        md,
        "| scheme / channel | {} / {} | {} / {} | {} / {} |",
        mrec.sessions[0].hello.scheme,
        mtab.get("channel")
            .and_then(|c| c.get("kind"))
            .and_then(|k| k.as_str())
            .unwrap_or("plain"),
        a.scheme,
        a.channel,
        b.scheme,
        b.channel
    );
    let _ = writeln!(
        md,
        "| RMSE position (FK, cm) | {:.2} | {:.2} | {:.2} |",
        rec.rmse_fk_cm,
        fk(&a.rmse_fk),
        fk(&b.rmse_fk)
    );
    let _ = writeln!(
        md,
        "| max contact force (N) | {:.2} | {:.2} | {:.2} |",
        rec.max_force_n, a.max_contact_force_n, b.max_contact_force_n
    );
    let _ = writeln!(
        md,
        "| contact time (s) | {:.1} | {:.1} | {:.1} |",
        rec.contact_s, a.contact_time_s, b.contact_time_s
    );
    let _ = writeln!(
        md,
        "| min channel energy S (J) | {:.3e} | {:.3e} | {:.3e} |",
        rec.min_energy_j, a.min_channel_energy_j, b.min_channel_energy_j
    );
    let _ = writeln!(
        md,
        "| oscillating | {} | {} | {} |",
        yes(rec.oscillating),
        yes(a.oscillating),
        yes(b.oscillating)
    );
    let _ = writeln!(
        md,
        "| contact-force windows oscillating | {} | {} | {} |",
        osc(&rec.force_osc),
        osc(&a.oscillation_force),
        osc(&b.oscillation_force)
    );
    let _ = writeln!(md, "| stable | | {} | {} |", yes(a.stable), yes(b.stable));
    let _ = writeln!(
        md,
        "\nThe lab runs replay the recorded link datagram by datagram (`link/m2s.csv`, `link/s2m.csv`), the operator's script and the environment; plots in `recorded-as-run/` and `what-if/`, scenarios in `scenarios/`."
    );
    let p = f.out.join("whatif.md");
    std::fs::write(&p, &md).with_context(|| format!("cannot write {}", p.display()))?;
    let json = serde_json::json!({
        "recorded": {"oscillating": rec.oscillating, "force_windows": rec.force_osc.windows, "force_windows_oscillating": rec.force_osc.oscillating_windows, "rmse_fk_cm": rec.rmse_fk_cm, "max_contact_force_n": rec.max_force_n, "contact_time_s": rec.contact_s, "min_channel_energy_j": rec.min_energy_j, "duration_s": rec.duration_s},
        "as_recorded": {"scheme": a.scheme, "channel": a.channel, "rmse_fk_cm": fk(&a.rmse_fk), "max_contact_force_n": a.max_contact_force_n, "min_channel_energy_j": a.min_channel_energy_j, "oscillating": a.oscillating, "force_windows": a.oscillation_force.windows, "force_windows_oscillating": a.oscillation_force.oscillating_windows, "stable": a.stable},
        "what_if": {"scheme": b.scheme, "channel": b.channel, "rmse_fk_cm": fk(&b.rmse_fk), "max_contact_force_n": b.max_contact_force_n, "min_channel_energy_j": b.min_channel_energy_j, "oscillating": b.oscillating, "force_windows": b.oscillation_force.windows, "force_windows_oscillating": b.oscillation_force.oscillating_windows, "stable": b.stable},
        "changed": what,
    });
    std::fs::write(
        f.out.join("whatif.json"),
        serde_json::to_string_pretty(&json)?,
    )?;
    outln!("{md}written to {}", f.out.display());
    Ok(())
}
