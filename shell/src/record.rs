//! Session recording: every site writes its session to an MCAP file.
//!
//! ```text
//! loop thread ── snapshot ring (with the controller's inputs and outputs) ──┐
//!             └─ datagram ring (every datagram in and out, with its verdict) ┤ drain (async, 10 ms)
//!                                                                           └─> bounded channel ─> recorder thread ─> MCAP
//! ```
//!
//! The loop only pushes into its rings (a full ring drops and counts); the async
//! side's drain batches what it took every 10 ms and hands the batch to the
//! recorder thread through a bounded channel with `try_send` (a full channel drops
//! the batch and counts its ticks); the recorder thread encodes JSON, compresses
//! chunks and writes. Drops of every kind are themselves recorded (topic
//! `/teleop/recorder`), so a gap in a recording is always explained in it.
//!
//! Topics, all JSON (`message_encoding = "json"`) with a JSON Schema each, so
//! Foxglove plots any field (`/teleop/io.tau[0]`) and any MCAP reader opens them:
//!
//! | topic | rate | what |
//! |---|---|---|
//! | `/teleop/session` | once per file | role, cell, the configuration file as it ran, the Hello, the rate, the device's torque limits |
//! | `/teleop/io` | every tick | the controller's inputs (reading, gated sample, e-stop, link, restarts) and outputs (torques, sample sent) |
//! | `/teleop/state` | `[record] state_hz` (200 Hz) | pose, forces, energies, RTT, jitter-buffer fill, packet counters, timing |
//! | `/teleop/datagram/tx` | every datagram sent | bytes (hex), decoded header, tick |
//! | `/teleop/datagram/rx` | every datagram received | bytes (hex), arrival time, verdict, decoded header |
//! | `/teleop/event` | on change | link state, mode, e-stop, session, link losses, restarts, safety events, hello accepted/refused |
//! | `/teleop/recorder` | 1 Hz and at the end | drops by cause, messages written by topic |
//!
//! Log times are wall-clock ns (the monotonic stamp plus the offset measured at
//! start), so a tool shows the real date; every message also carries its
//! monotonic `t_ns`. Chunks are zstd-compressed and written whole (the writer does
//! not seek back), so a site killed mid-run leaves a file readable up to its last
//! complete chunk; [`repair`] writes the summary section back.
//!
//! Floats are written by `serde_json` in their shortest round-trip form, so a
//! value read back has the same bits (NaN and ±∞ are written as `null`).

use crate::link::LinkState;
use crate::queue::Datagram;
use crate::snapshot::{ControllerIo, Role, Snapshot, mode_name};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use teleop_core::channel::{Flags, Sample};
use teleop_core::scheme::Mode;

/// The topics, in the order their channels are declared.
pub const TOPICS: [&str; 7] = [
    TOPIC_SESSION,
    TOPIC_IO,
    TOPIC_STATE,
    TOPIC_TX,
    TOPIC_RX,
    TOPIC_EVENT,
    TOPIC_RECORDER,
];
/// Session description, once per file.
pub const TOPIC_SESSION: &str = "/teleop/session";
/// Controller inputs and outputs, every tick.
pub const TOPIC_IO: &str = "/teleop/io";
/// The tick's state, at `[record] state_hz` (200 Hz).
pub const TOPIC_STATE: &str = "/teleop/state";
/// Datagrams sent.
pub const TOPIC_TX: &str = "/teleop/datagram/tx";
/// Datagrams received.
pub const TOPIC_RX: &str = "/teleop/datagram/rx";
/// Events.
pub const TOPIC_EVENT: &str = "/teleop/event";
/// The recorder's own counters.
pub const TOPIC_RECORDER: &str = "/teleop/recorder";

/// `[record]`: session recording. Defaults in brackets.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecordSection {
    /// The MCAP file [none: no recording]. With rotation, later files are
    /// `<stem>.1.mcap`, `<stem>.2.mcap`, …
    pub path: Option<String>,
    /// Start a new file once this one is this many MB on disk (compressed; it
    /// grows a whole chunk at a time) [never].
    pub rotate_mb: Option<f64>,
    /// Start a new file after this many seconds [never].
    pub rotate_s: Option<f64>,
    /// Uncompressed chunk size (KiB): what a kill can lose at most [1024].
    pub chunk_kb: u64,
    /// `zstd` or `none` [`zstd`].
    pub compression: String,
    /// Rate of `/teleop/state` (Hz), up to the loop's; `/teleop/io` is always
    /// recorded at every tick [200].
    pub state_hz: f64,
}

impl Default for RecordSection {
    fn default() -> Self {
        RecordSection {
            path: None,
            rotate_mb: None,
            rotate_s: None,
            chunk_kb: 1024,
            compression: "zstd".into(),
            state_hz: 200.0,
        }
    }
}

impl RecordSection {
    /// Checks values; `Err((key, message))`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        if let Some(p) = &self.path
            && !p.ends_with(".mcap")
        {
            return Err((
                "record.path".into(),
                format!("record.path must name an .mcap file, got {p:?}"),
            ));
        }
        if let Some(m) = self.rotate_mb
            && !(m.is_finite() && m >= 1.0)
        {
            return Err((
                "record.rotate_mb".into(),
                format!("record.rotate_mb must be ≥ 1 MB, got {m}"),
            ));
        }
        if let Some(s) = self.rotate_s
            && !(s.is_finite() && s >= 1.0)
        {
            return Err((
                "record.rotate_s".into(),
                format!("record.rotate_s must be ≥ 1 s, got {s}"),
            ));
        }
        if !(16..=65536).contains(&self.chunk_kb) {
            return Err((
                "record.chunk_kb".into(),
                format!(
                    "record.chunk_kb must be in [16, 65536] KiB, got {}",
                    self.chunk_kb
                ),
            ));
        }
        if !(self.state_hz.is_finite() && (1.0..=10_000.0).contains(&self.state_hz)) {
            return Err((
                "record.state_hz".into(),
                format!(
                    "record.state_hz must be in [1, 10000] Hz, got {}",
                    self.state_hz
                ),
            ));
        }
        if !matches!(self.compression.as_str(), "zstd" | "none") {
            return Err((
                "record.compression".into(),
                format!(
                    "record.compression must be \"zstd\" or \"none\", got {:?}",
                    self.compression
                ),
            ));
        }
        Ok(())
    }
}

/// What the receive endpoint (or the loop) did with a datagram.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Verdict {
    /// We sent it.
    #[default]
    Sent,
    /// Accepted.
    Accepted,
    /// CRC mismatch.
    CrcRejected,
    /// Failed another decode check.
    Malformed,
    /// Another session's.
    WrongSession,
    /// A kind this transmission does not carry.
    UnexpectedKind,
    /// An index already received.
    Duplicate,
    /// Not newer than the newest accepted.
    Stale,
    /// Refused by the receiving block.
    RefusedByBlock,
    /// Arrived while no session existed.
    NoSession,
}

impl Verdict {
    /// Lower-case name (the recording's `verdict`).
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Sent => "sent",
            Verdict::Accepted => "accepted",
            Verdict::CrcRejected => "crc",
            Verdict::Malformed => "malformed",
            Verdict::WrongSession => "wrong_session",
            Verdict::UnexpectedKind => "unexpected_kind",
            Verdict::Duplicate => "duplicate",
            Verdict::Stale => "stale",
            Verdict::RefusedByBlock => "refused_by_block",
            Verdict::NoSession => "no_session",
        }
    }
}

/// One datagram as the loop saw it (copied into the recorder's ring).
#[derive(Debug, Clone, Copy)]
pub struct RecDatagram {
    /// The loop tick that sent or took it.
    pub tick: u64,
    /// What happened to it.
    pub verdict: Verdict,
    /// The bytes, and the creation (sent) or arrival (received) time.
    pub d: Datagram,
}

impl Default for RecDatagram {
    fn default() -> Self {
        RecDatagram {
            tick: 0,
            verdict: Verdict::Sent,
            d: Datagram::from_bytes(0, &[]),
        }
    }
}

/// The session's description (`/teleop/session`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionInfo {
    /// `master` or `slave`.
    pub role: String,
    /// The cell.
    pub cell: String,
    /// teleop's version.
    pub version: String,
    /// The configuration file.
    pub config_file: String,
    /// Its text as the site ran it (flags applied as `[record] flags`).
    pub config: String,
    /// Command-line overrides applied on top of the file (`KEY = value` lines).
    pub overrides: String,
    /// The Hello: scheme, protocol, parameter hash (hex).
    pub hello: HelloInfo,
    /// Loop rate (Hz).
    pub rate_hz: f64,
    /// The device's per-joint torque limits (N·m).
    pub torque_limits: Vec<f64>,
    /// Wall-clock minus monotonic clock at start (ns): log time = t_ns + this.
    pub wall_offset_ns: i64,
    /// Index of this file in a rotated series (0 first).
    pub file_index: u32,
    /// The host's boot id (`/proc/sys/kernel/random/boot_id`): two recordings
    /// with the same one share the monotonic clock.
    #[serde(default)]
    pub boot_id: String,
    /// The host's name.
    #[serde(default)]
    pub host: String,
    /// The site clamped each command to its driver's own torque limits (since
    /// 2026-12-25; a recording without the field was made before, and replays
    /// without the clamp).
    #[serde(default)]
    pub driver_clamp: bool,
}

/// This host's boot id, empty where the system does not tell.
pub fn boot_id() -> String {
    std::fs::read_to_string("/proc/sys/kernel/random/boot_id")
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

/// This host's name, empty where the system does not tell.
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_default()
}

/// The Hello as recorded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HelloInfo {
    /// The scheme's name.
    pub scheme: String,
    /// Protocol version.
    pub protocol: u16,
    /// Parameter hash (16 hex digits).
    pub params_hash: String,
}

impl HelloInfo {
    /// From the wire's Hello and the scheme's name.
    pub fn new(h: &teleop_net::wire::Hello, scheme: &str) -> Self {
        HelloInfo {
            scheme: format!("{scheme} (id {})", h.scheme),
            protocol: h.protocol,
            params_hash: format!("{:016x}", h.params_hash),
        }
    }
}

/// A sample as recorded.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SampleRec {
    /// Values per DOF.
    #[serde(with = "floats")]
    pub value: [f64; 6],
    /// TDPA's energy side value.
    #[serde(with = "float")]
    pub energy: f64,
    /// Clutch flag.
    pub clutch: bool,
    /// Start-up button flag.
    pub button: bool,
    /// E-stop flag.
    pub estop: bool,
}

impl From<&Sample> for SampleRec {
    fn from(s: &Sample) -> Self {
        SampleRec {
            value: s.value,
            energy: s.energy,
            clutch: s.flags.clutch,
            button: s.flags.button,
            estop: s.flags.estop,
        }
    }
}

impl From<&SampleRec> for Sample {
    fn from(s: &SampleRec) -> Self {
        Sample {
            value: s.value,
            energy: s.energy,
            flags: Flags {
                clutch: s.clutch,
                button: s.button,
                estop: s.estop,
            },
        }
    }
}

/// `/teleop/io`: one tick of the controller.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IoRec {
    /// Tick.
    pub tick: u64,
    /// Tick start (monotonic ns).
    pub t_ns: u64,
    /// Restarts before the step, in order: `restart`, `restart_clear`.
    pub restarts: Vec<String>,
    /// Joint angles read (rad).
    #[serde(with = "floats")]
    pub q: [f64; 7],
    /// F/T reading (slave).
    #[serde(with = "floats")]
    pub wrench: [f64; 6],
    /// Operator's button (master).
    pub button: bool,
    /// The device's e-stop input.
    pub device_estop: bool,
    /// The driver's fault flag.
    pub fault: bool,
    /// The latched e-stop given to the controller.
    pub estop: bool,
    /// The link state given to the controller.
    pub link: String,
    /// The gated sample (`null`: none).
    pub rx: Option<SampleRec>,
    /// Torques written (N·m).
    #[serde(with = "floats")]
    pub tau: [f64; 7],
    /// The sample returned for sending.
    pub out: SampleRec,
    /// The side's mode after the step.
    pub mode: String,
}

impl IoRec {
    /// From a snapshot.
    pub fn new(s: &Snapshot) -> Self {
        let io = &s.io;
        IoRec {
            tick: s.tick,
            t_ns: s.t_ns,
            restarts: io
                .restarts
                .iter()
                .take_while(|&&r| r != 0)
                .map(|&r| {
                    if r == crate::snapshot::RESTART_CLEAR {
                        "restart_clear".to_string()
                    } else {
                        "restart".to_string()
                    }
                })
                .collect(),
            q: io.q,
            wrench: io.wrench,
            button: io.button,
            device_estop: io.device_estop,
            fault: io.fault,
            estop: io.estop,
            link: s.link.as_str().into(),
            rx: io.rx.as_ref().map(SampleRec::from),
            tau: io.tau,
            out: SampleRec::from(&io.out),
            mode: mode_name(s.mode).into(),
        }
    }

    /// The link state it names.
    pub fn link_state(&self) -> LinkState {
        match self.link.as_str() {
            "engaged" => LinkState::Engaged,
            "degraded" => LinkState::Degraded,
            "lost" => LinkState::Lost,
            _ => LinkState::Connecting,
        }
    }

    /// The restart codes ([`crate::snapshot::RESTART`], [`crate::snapshot::RESTART_CLEAR`]).
    pub fn restart_codes(&self) -> impl Iterator<Item = bool> + '_ {
        self.restarts.iter().map(|r| r == "restart_clear")
    }

    /// As the loop's [`ControllerIo`] (inputs only are meaningful for replay).
    pub fn controller_io(&self) -> ControllerIo {
        let mut restarts = [0u8; 4];
        for (i, clear) in self.restart_codes().take(4).enumerate() {
            restarts[i] = if clear {
                crate::snapshot::RESTART_CLEAR
            } else {
                crate::snapshot::RESTART
            };
        }
        ControllerIo {
            q: self.q,
            wrench: self.wrench,
            button: self.button,
            device_estop: self.device_estop,
            fault: self.fault,
            estop: self.estop,
            restarts,
            rx: self.rx.as_ref().map(Sample::from),
            tau: self.tau,
            out: Sample::from(&self.out),
        }
    }
}

/// Mode by its recorded name.
pub fn mode_by_name(name: &str) -> Option<Mode> {
    [
        Mode::WaitingForStart,
        Mode::Following,
        Mode::Clutched,
        Mode::Holding,
        Mode::EStopped,
        Mode::ForceLimited,
    ]
    .into_iter()
    .find(|&m| mode_name(m) == name)
}

/// `/teleop/datagram/{tx,rx}`: one datagram.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatagramRec {
    /// The tick that sent or took it.
    pub tick: u64,
    /// Made (tx) or arrived (rx), monotonic ns.
    pub at_ns: u64,
    /// `sent`, `accepted`, or the refusal's cause.
    pub verdict: String,
    /// Length (bytes).
    pub len: u16,
    /// The bytes, hex.
    pub hex: String,
    /// Decoded header, `null` when the bytes do not decode.
    pub header: Option<HeaderRec>,
}

/// A decoded packet header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeaderRec {
    /// Packet kind.
    pub kind: String,
    /// Session id (hex).
    pub session: String,
    /// Index.
    pub index: u64,
    /// The sender's send time (µs of its own clock).
    pub sent_us: u64,
}

impl DatagramRec {
    fn new(r: &RecDatagram) -> Self {
        let bytes = r.d.as_slice();
        let mut hex = String::with_capacity(bytes.len() * 2);
        for b in bytes {
            use std::fmt::Write as _;
            let _ = write!(hex, "{b:02x}");
        }
        let header = teleop_net::wire::decode(bytes).ok().map(|p| HeaderRec {
            kind: format!("{:?}", p.kind()),
            session: format!("{:016x}", p.header.session),
            index: p.header.index,
            sent_us: p.header.sent_us,
        });
        DatagramRec {
            tick: r.tick,
            at_ns: r.d.at_ns,
            verdict: r.verdict.as_str().into(),
            len: r.d.len,
            hex,
            header,
        }
    }
}

/// `/teleop/event`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EventRec {
    /// Tick (0 for events of the async side before the first tick).
    pub tick: u64,
    /// Monotonic ns.
    pub t_ns: u64,
    /// `link`, `mode`, `estop`, `session`, `link_lost`, `restart`, `safety`,
    /// `hello_accepted`, `hello_refused`, `peer_alive`, `estop_request`, `clear_request`.
    pub kind: String,
    /// Human-readable detail.
    pub detail: String,
}

/// `/teleop/recorder`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct RecorderRec {
    /// Monotonic ns.
    pub t_ns: u64,
    /// Snapshots the loop could not queue (its ring was full): ticks missing from
    /// `/teleop/io` and `/teleop/state`.
    pub snapshots_dropped: u64,
    /// Datagram records the loop could not queue.
    pub datagrams_dropped: u64,
    /// Ticks in batches the recorder thread could not take in time.
    pub batch_ticks_dropped: u64,
    /// Datagrams in batches the recorder thread could not take in time.
    pub batch_datagrams_dropped: u64,
    /// Events of the async side in batches the recorder thread could not take in
    /// time.
    #[serde(default)]
    pub batch_events_dropped: u64,
    /// Messages written so far by topic (this file).
    pub messages: BTreeMap<String, u64>,
    /// The file is complete (written at the end or at a rotation).
    pub last: bool,
}

/// What the async side hands the recorder every drain.
#[derive(Debug, Default)]
pub struct Batch {
    /// Snapshots, in tick order.
    pub snaps: Vec<Snapshot>,
    /// Datagrams, in the loop's order.
    pub datagrams: Vec<RecDatagram>,
    /// Events of the async side: (monotonic ns, kind, detail).
    pub events: Vec<(u64, &'static str, String)>,
    /// The loop's snapshot-ring drops so far.
    pub snapshots_dropped: u64,
    /// The loop's datagram-ring drops so far.
    pub datagrams_dropped: u64,
}

/// Counters the recorder shares with the site's metrics.
#[derive(Debug, Default)]
pub struct RecorderCounters {
    /// Messages written, by topic index ([`TOPICS`]), over all files.
    pub messages: [AtomicU64; 7],
    /// Ticks lost because the channel to the recorder thread was full.
    pub batch_ticks_dropped: AtomicU64,
    /// Datagrams lost with those batches.
    pub batch_datagrams_dropped: AtomicU64,
    /// Events of the async side lost with those batches.
    pub batch_events_dropped: AtomicU64,
    /// Bytes written (all files).
    pub bytes: AtomicU64,
    /// Files started.
    pub files: AtomicU64,
    /// Write errors (the recording stopped at the first).
    pub errors: AtomicU64,
}

/// The async side's handle on the recorder thread.
pub struct Recorder {
    tx: Option<SyncSender<Batch>>,
    join: Option<std::thread::JoinHandle<Result<Vec<PathBuf>, String>>>,
    /// Shared counters (metrics).
    pub counters: Arc<RecorderCounters>,
    /// An earlier session's files found at the recording's path, and where
    /// [`Recorder::start`] moved them (old, new), to be logged.
    pub set_aside: Vec<(PathBuf, PathBuf)>,
}

/// Recorder errors.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// File system.
    #[error("{what} {path}: {cause}")]
    Io {
        /// What was done.
        what: &'static str,
        /// The file.
        path: String,
        /// The cause.
        cause: std::io::Error,
    },
    /// MCAP.
    #[error("MCAP {what} {path}: {cause}")]
    Mcap {
        /// What was done.
        what: &'static str,
        /// The file.
        path: String,
        /// The cause.
        cause: mcap::McapError,
    },
    /// Not a teleop recording, or unreadable.
    #[error("{0}")]
    Format(String),
}

/// The wall clock minus the monotonic clock (ns).
pub fn wall_offset_ns() -> i64 {
    let wall = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0);
    wall - crate::clock::monotonic_ns() as i64
}

impl Recorder {
    /// Creates the first file (an error names it) and starts the recorder thread.
    pub fn start(section: &RecordSection, info: SessionInfo) -> Result<Self, RecordError> {
        let path = PathBuf::from(section.path.as_deref().unwrap_or("session.mcap"));
        if let Some(dir) = path.parent()
            && !dir.as_os_str().is_empty()
        {
            std::fs::create_dir_all(dir).map_err(|e| RecordError::Io {
                what: "cannot create the folder of",
                path: path.display().to_string(),
                cause: e,
            })?;
        }
        // A site restarted with the same configuration (after a crash, say)
        // finds its last session there: that one is kept, never overwritten.
        let set_aside = set_aside(&path)?;
        let counters = Arc::new(RecorderCounters::default());
        let out = McapOut::create(&path, section, &info, &counters)?;
        // About 2.5 s of batches (one per 10 ms drain).
        let (tx, rx) = std::sync::mpsc::sync_channel::<Batch>(256);
        let c = counters.clone();
        let sec = section.clone();
        let path_shown = path.display().to_string();
        let join = std::thread::Builder::new()
            .name(format!("teleop-{}-record", info.role))
            .spawn(move || {
                lower_priority();
                record_thread(rx, out, sec, info, path, c)
            })
            .map_err(|e| RecordError::Io {
                what: "cannot start the recorder thread for",
                path: path_shown,
                cause: e,
            })?;
        Ok(Recorder {
            tx: Some(tx),
            join: Some(join),
            counters,
            set_aside,
        })
    }

    /// Hands a batch over; if the recorder thread is behind, the batch is dropped
    /// and its ticks, datagrams and events counted (and recorded as dropped).
    /// Never blocks.
    pub fn send(&self, batch: Batch) {
        let Some(tx) = &self.tx else { return };
        match tx.try_send(batch) {
            Ok(()) => {}
            Err(TrySendError::Full(b)) | Err(TrySendError::Disconnected(b)) => {
                let c = &self.counters;
                c.batch_ticks_dropped
                    .fetch_add(b.snaps.len() as u64, Ordering::Relaxed);
                c.batch_datagrams_dropped
                    .fetch_add(b.datagrams.len() as u64, Ordering::Relaxed);
                c.batch_events_dropped
                    .fetch_add(b.events.len() as u64, Ordering::Relaxed);
            }
        }
    }

    /// Hands the session's last batch over, waiting for room if the recorder
    /// thread is behind (at shutdown, off the loop), then finishes the files.
    pub fn finish_with(self, batch: Batch) -> Result<Vec<PathBuf>, String> {
        if let Some(tx) = &self.tx
            && let Err(e) = tx.send(batch)
        {
            // The recorder thread has stopped: what it wrote is what finish says.
            self.send(e.0);
        }
        self.finish()
    }

    /// Flushes and finishes the files (the summary section written); the files written.
    pub fn finish(mut self) -> Result<Vec<PathBuf>, String> {
        drop(self.tx.take());
        match self.join.take() {
            Some(j) => j
                .join()
                .unwrap_or_else(|_| Err("the recorder thread panicked".into())),
            None => Ok(Vec::new()),
        }
    }
}

/// Writes `batches` to a new recording on this thread, as the recorder thread
/// does (for benchmarks): the files written, the wall time spent writing and the
/// CPU time this thread spent on it (user and system: the work itself, whatever
/// else the machine runs meanwhile).
pub fn write_batches(
    section: &RecordSection,
    info: SessionInfo,
    batches: Vec<Batch>,
) -> Result<(Vec<PathBuf>, std::time::Duration, std::time::Duration), String> {
    let path = PathBuf::from(section.path.as_deref().unwrap_or("session.mcap"));
    // A benchmark's scratch file: the previous run's goes.
    let _ = std::fs::remove_file(&path);
    let counters = Arc::new(RecorderCounters::default());
    let out = McapOut::create(&path, section, &info, &counters).map_err(|e| e.to_string())?;
    let (tx, rx) = std::sync::mpsc::sync_channel::<Batch>(batches.len().max(1));
    for b in batches {
        let _ = tx.send(b);
    }
    drop(tx);
    let (t0, c0) = (std::time::Instant::now(), thread_cpu_ns());
    let files = record_thread(rx, out, section.clone(), info, path, counters)?;
    let cpu = std::time::Duration::from_nanos(thread_cpu_ns().saturating_sub(c0));
    Ok((files, t0.elapsed(), cpu))
}

/// CPU time of the calling thread (ns, `CLOCK_THREAD_CPUTIME_ID`).
fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Puts the calling thread at nice 10 (Linux's nice is per thread): the
/// recorder's bursts (a chunk compressed) then yield to a loop on the normal
/// scheduler as they do to one under SCHED_FIFO. Its queue absorbs the delay.
fn lower_priority() {
    // SAFETY: plain syscalls on the calling thread's own id.
    unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, 10);
    }
}

/// Moves the files of an earlier series at `first` (the file itself and
/// every rotated `<stem>.N.mcap` beside it, gaps and all) to
/// `<stem>.<UTC time the newest was last written>.mcap` and that name's
/// rotated files, with `-2`, `-3`, … added where the name is taken: (old, new)
/// for each. A series that holds no controller tick (a site that stopped
/// before its loop ran, as a service restarted over and over does) is
/// removed instead: there is nothing in it to keep.
pub fn set_aside(first: &Path) -> Result<Vec<(PathBuf, PathBuf)>, RecordError> {
    let stem = first
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let dir = match first.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let mut old: Vec<(u32, PathBuf)> = Vec::new();
    if first.exists() {
        old.push((0, first.to_path_buf()));
    }
    if let Ok(entries) = std::fs::read_dir(dir) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            let index = name
                .strip_prefix(&format!("{stem}."))
                .and_then(|r| r.strip_suffix(".mcap"))
                .and_then(|n| n.parse::<u32>().ok())
                .filter(|&n| n > 0 && name == format!("{stem}.{n}.mcap"));
            if let Some(n) = index {
                old.push((n, e.path()));
            }
        }
    }
    if old.is_empty() {
        return Ok(Vec::new());
    }
    old.sort();
    // Read only when small: a file with ticks in it is soon larger (and
    // decoding a long session would hold up the site's start).
    let empty = old.iter().all(|(_, p)| {
        std::fs::metadata(p).is_ok_and(|m| m.len() == 0)
            || (std::fs::metadata(p).is_ok_and(|m| m.len() < 256 << 10)
                && read(p, Select::default()).is_ok_and(|r| r.io.is_empty()))
    });
    if empty {
        for (_, p) in &old {
            std::fs::remove_file(p).map_err(io("cannot remove an earlier empty recording", p))?;
        }
        return Ok(Vec::new());
    }
    let mut newest = std::time::UNIX_EPOCH;
    for (_, p) in &old {
        let t = std::fs::metadata(p)
            .and_then(|m| m.modified())
            .map_err(io("cannot read the time of", p))?;
        newest = newest.max(t);
    }
    let secs = newest
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    let stamp = utc_stamp(secs);
    let free = |base: &Path| old.iter().all(|(i, _)| !rotated_path(base, *i).exists());
    let mut base = first.with_file_name(format!("{stem}.{stamp}.mcap"));
    let mut n = 2;
    while !free(&base) {
        base = first.with_file_name(format!("{stem}.{stamp}-{n}.mcap"));
        n += 1;
    }
    let mut moved = Vec::new();
    for (i, p) in old {
        let to = rotated_path(&base, i);
        std::fs::rename(&p, &to)
            .map_err(io("cannot move an earlier session's recording aside:", &p))?;
        moved.push((p, to));
    }
    sync_parent(first);
    Ok(moved)
}

/// `YYYYMMDDTHHMMSSZ` for Unix time `secs` (UTC; proleptic Gregorian).
fn utc_stamp(secs: i64) -> String {
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Days since 1970-01-01 to a civil date (the era algorithm of H. Hinnant).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// A site is writing this recording now (its writer holds the file's lock):
/// it ends at its newest chunk because the rest is still coming, not because
/// it was cut off.
pub fn being_written(path: &Path) -> bool {
    use std::os::fd::AsRawFd;
    let Ok(f) = File::open(path) else {
        return false;
    };
    // SAFETY: flock(2) on a descriptor we own; a shared lock we take is
    // released when `f` closes.
    let r = unsafe { libc::flock(f.as_raw_fd(), libc::LOCK_SH | libc::LOCK_NB) };
    r != 0 && std::io::Error::last_os_error().kind() == std::io::ErrorKind::WouldBlock
}

/// The [`RecordError::Io`] of `what` on `path`, for `map_err`.
fn io(what: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> RecordError {
    let path = path.display().to_string();
    move |cause| RecordError::Io { what, path, cause }
}

/// Syncs the folder `path` is in, so its entry survives a power cut (best
/// effort: not every file system syncs a folder).
fn sync_parent(path: &Path) {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
}

/// Batches in a row on which the recorder may fail (a second of them) before
/// it stops and closes the file.
const MAX_FAULTS_IN_A_ROW: u64 = 100;

/// The path of file `index` of a rotated series starting at `first`.
pub fn rotated_path(first: &Path, index: u32) -> PathBuf {
    if index == 0 {
        return first.to_path_buf();
    }
    let stem = first
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    first.with_file_name(format!("{stem}.{index}.mcap"))
}

struct McapOut {
    w: mcap::Writer<File>,
    /// The same file, for its size on disk.
    file: File,
    path: PathBuf,
    channels: [u16; 7],
    seq: [u32; 7],
    started_ns: u64,
    written: BTreeMap<String, u64>,
    buf: Vec<u8>,
    wall_offset_ns: i64,
}

fn schema_of(topic: &str) -> &'static str {
    match topic {
        TOPIC_SESSION => SCHEMA_SESSION,
        TOPIC_IO => SCHEMA_IO,
        TOPIC_STATE => SCHEMA_STATE,
        TOPIC_TX | TOPIC_RX => SCHEMA_DATAGRAM,
        TOPIC_EVENT => SCHEMA_EVENT,
        _ => SCHEMA_RECORDER,
    }
}

fn schema_name(topic: &str) -> &'static str {
    match topic {
        TOPIC_SESSION => "teleop.Session",
        TOPIC_IO => "teleop.ControllerIo",
        TOPIC_STATE => "teleop.State",
        TOPIC_TX | TOPIC_RX => "teleop.Datagram",
        TOPIC_EVENT => "teleop.Event",
        _ => "teleop.Recorder",
    }
}

impl McapOut {
    fn create(
        path: &Path,
        sec: &RecordSection,
        info: &SessionInfo,
        counters: &RecorderCounters,
    ) -> Result<Self, RecordError> {
        let p = path.display().to_string();
        // Never over an existing file: a session's recording is not lost to
        // the next one's.
        let file = File::options()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(|e| RecordError::Io {
                what: "cannot create the recording",
                path: p.clone(),
                cause: e,
            })?;
        let mcap_err = |what, e| RecordError::Mcap {
            what,
            path: p.clone(),
            cause: e,
        };
        // Held while the site writes (the lock goes with the file's last
        // handle): `record info`, `repair` and `replay` can tell a live file
        // from one its writer left.
        {
            use std::os::fd::AsRawFd;
            // SAFETY: flock(2) on a descriptor this function owns.
            unsafe {
                libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB);
            }
        }
        let size_handle = file.try_clone().map_err(|e| RecordError::Io {
            what: "cannot open",
            path: p.clone(),
            cause: e,
        })?;
        let compression = match sec.compression.as_str() {
            "none" => None,
            _ => Some(mcap::Compression::Zstd),
        };
        let mut w = mcap::WriteOptions::new()
            .profile("teleop")
            .library(concat!("teleop ", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            // Compressed on the recorder thread itself (at nice 10), not on
            // zstd workers, one per core at the normal priority, that compete
            // with the loop.
            .compression_threads(0)
            .chunk_size(Some(sec.chunk_kb * 1024))
            // Chunks are buffered and written whole: a kill leaves whole chunks.
            .disable_seeking(true)
            .create(file)
            .map_err(|e| mcap_err("cannot start", e))?;
        let mut channels = [0u16; 7];
        for (i, topic) in TOPICS.iter().enumerate() {
            let sid = w
                .add_schema(
                    schema_name(topic),
                    "jsonschema",
                    schema_of(topic).as_bytes(),
                )
                .map_err(|e| mcap_err("cannot add a schema to", e))?;
            channels[i] = w
                .add_channel(sid, topic, "json", &BTreeMap::new())
                .map_err(|e| mcap_err("cannot add a channel to", e))?;
        }
        let mut meta = BTreeMap::new();
        meta.insert("role".to_string(), info.role.clone());
        meta.insert("cell".to_string(), info.cell.clone());
        meta.insert("version".to_string(), info.version.clone());
        meta.insert("scheme".to_string(), info.hello.scheme.clone());
        meta.insert("file_index".to_string(), info.file_index.to_string());
        w.write_metadata(&mcap::records::Metadata {
            name: "teleop.session".into(),
            metadata: meta,
        })
        .map_err(|e| mcap_err("cannot write metadata to", e))?;
        counters.files.fetch_add(1, Ordering::Relaxed);
        let mut out = McapOut {
            w,
            file: size_handle,
            path: path.to_path_buf(),
            channels,
            seq: [0; 7],
            started_ns: crate::clock::monotonic_ns(),
            written: BTreeMap::new(),
            buf: Vec::with_capacity(4096),
            wall_offset_ns: info.wall_offset_ns,
        };
        out.write(0, out.started_ns, info, counters)?;
        // The new file's name, to the disk.
        sync_parent(path);
        Ok(out)
    }

    fn write<T: Serialize>(
        &mut self,
        topic: usize,
        t_ns: u64,
        msg: &T,
        counters: &RecorderCounters,
    ) -> Result<(), RecordError> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, msg)
            .map_err(|e| RecordError::Format(format!("cannot encode a message: {e}")))?;
        let log_time = (t_ns as i64 + self.wall_offset_ns).max(0) as u64;
        self.seq[topic] = self.seq[topic].wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: self.channels[topic],
            sequence: self.seq[topic],
            log_time,
            publish_time: log_time,
        };
        self.w
            .write_to_known_channel(&header, &self.buf)
            .map_err(|e| RecordError::Mcap {
                what: "cannot write to",
                path: self.path.display().to_string(),
                cause: e,
            })?;
        *self.written.entry(TOPICS[topic].to_string()).or_insert(0) += 1;
        counters.messages[topic].fetch_add(1, Ordering::Relaxed);
        counters
            .bytes
            .fetch_add(self.buf.len() as u64, Ordering::Relaxed);
        Ok(())
    }

    /// The whole chunks written so far, to the disk itself.
    fn sync(&self) -> Result<(), RecordError> {
        self.file.sync_data().map_err(|e| RecordError::Io {
            what: "cannot sync",
            path: self.path.display().to_string(),
            cause: e,
        })
    }

    /// Bytes on disk so far (whole chunks; the one being filled is in memory).
    fn size(&self) -> u64 {
        self.file.metadata().map(|m| m.len()).unwrap_or(0)
    }

    fn finish(mut self) -> Result<PathBuf, RecordError> {
        self.w.finish().map_err(|e| RecordError::Mcap {
            what: "cannot finish",
            path: self.path.display().to_string(),
            cause: e,
        })?;
        let f = self.w.into_inner();
        f.sync_all().map_err(|e| RecordError::Io {
            what: "cannot sync",
            path: self.path.display().to_string(),
            cause: e,
        })?;
        Ok(self.path)
    }
}

/// Derives events from consecutive snapshots.
#[derive(Default)]
struct EventTracker {
    prev: Option<Snapshot>,
    /// Per safety counter ([`crate::snapshot::safety_counts`]): the tick its current run of
    /// increments began, while it increments every tick.
    runs: [Option<u64>; crate::snapshot::SAFETY_COUNTERS],
}

impl EventTracker {
    fn events(&mut self, s: &Snapshot, out: &mut Vec<EventRec>) {
        let ev = |kind: &str, detail: String| EventRec {
            tick: s.tick,
            t_ns: s.t_ns,
            kind: kind.into(),
            detail,
        };
        for r in s.io.restarts.iter().take_while(|&&r| r != 0) {
            let what = if *r == crate::snapshot::RESTART_CLEAR {
                "restart with e-stop clear: through start-up"
            } else {
                "restart: through start-up"
            };
            out.push(ev("restart", what.into()));
        }
        let Some(p) = self.prev.replace(*s) else {
            out.push(ev(
                "start",
                format!(
                    "first tick: link {}, mode {}",
                    s.link.as_str(),
                    mode_name(s.mode)
                ),
            ));
            return;
        };
        if p.link != s.link {
            out.push(ev(
                "link",
                format!("{} -> {}", p.link.as_str(), s.link.as_str()),
            ));
        }
        if p.mode != s.mode {
            out.push(ev(
                "mode",
                format!("{} -> {}", mode_name(p.mode), mode_name(s.mode)),
            ));
        }
        if p.estop != s.estop {
            out.push(ev(
                "estop",
                if s.estop { "latched" } else { "cleared" }.into(),
            ));
        }
        if p.session != s.session {
            out.push(ev("session", format!("{:016x}", s.session)));
        }
        if s.link_losses > p.link_losses {
            out.push(ev(
                "link_lost",
                format!(
                    "no valid packet within the watchdog (loss {})",
                    s.link_losses
                ),
            ));
        }
        // A safety counter that increments tick after tick (a torque saturated
        // through a contact) is one event when it begins and one when it ends.
        for (i, ((name, was), (_, now))) in crate::snapshot::safety_counts(&p.events)
            .into_iter()
            .zip(crate::snapshot::safety_counts(&s.events))
            .enumerate()
        {
            match (now > was, self.runs[i]) {
                (true, None) => {
                    self.runs[i] = Some(s.tick);
                    out.push(ev("safety", format!("{name}: began (count {now})")));
                }
                (false, Some(from)) => {
                    self.runs[i] = None;
                    out.push(ev(
                        "safety",
                        format!("{name}: ended after {} ticks (count {was})", s.tick - from),
                    ));
                }
                _ => {}
            }
        }
        if s.tick > p.tick + 1 {
            out.push(ev(
                "gap",
                format!(
                    "ticks {}..{} missing from the recording (snapshot drops)",
                    p.tick + 1,
                    s.tick
                ),
            ));
        }
    }
}

fn record_thread(
    rx: Receiver<Batch>,
    first: McapOut,
    sec: RecordSection,
    mut info: SessionInfo,
    first_path: PathBuf,
    counters: Arc<RecorderCounters>,
) -> Result<Vec<PathBuf>, String> {
    let mut out = first;
    let mut done = Vec::new();
    let mut tracker = EventTracker::default();
    let mut events = Vec::new();
    let mut rec = RecorderRec::default();
    let mut last_report = crate::clock::monotonic_ns();
    let state_every = ((info.rate_hz / sec.state_hz).round() as u64).max(1);
    let fail = |e: RecordError, c: &RecorderCounters| {
        c.errors.fetch_add(1, Ordering::Relaxed);
        tracing::error!("recording stopped: {e}");
        e.to_string()
    };
    let report = |out: &mut McapOut, rec: &mut RecorderRec, last: bool, c: &RecorderCounters| {
        rec.t_ns = crate::clock::monotonic_ns();
        rec.batch_ticks_dropped = c.batch_ticks_dropped.load(Ordering::Relaxed);
        rec.batch_datagrams_dropped = c.batch_datagrams_dropped.load(Ordering::Relaxed);
        rec.batch_events_dropped = c.batch_events_dropped.load(Ordering::Relaxed);
        rec.last = last;
        rec.messages = out.written.clone();
        // The report counts itself.
        *rec.messages.entry(TOPIC_RECORDER.to_string()).or_insert(0) += 1;
        let t = rec.t_ns;
        out.write(6, t, &*rec, c)
    };
    let (mut faults, mut in_a_row) = (0u64, 0u64);
    let mut sync_failed_said = false;
    while let Ok(batch) = rx.recv() {
        rec.snapshots_dropped = batch.snapshots_dropped;
        rec.datagrams_dropped = batch.datagrams_dropped;
        // A bug that panics on one batch costs that batch, not the session's
        // recording: the batch is left, the fault recorded and counted
        // (`teleop_record_errors_total`), and the next batches are written.
        let step = std::panic::catch_unwind(std::panic::AssertUnwindSafe(
            || -> Result<(), RecordError> {
                #[cfg(test)]
                if batch.events.iter().any(|e| e.1 == "test_panic") {
                    panic!("injected by a test");
                }
                for (t, kind, detail) in &batch.events {
                    let tick = tracker.prev.map(|p| p.tick).unwrap_or(0);
                    let e = EventRec {
                        tick,
                        t_ns: *t,
                        kind: (*kind).into(),
                        detail: detail.clone(),
                    };
                    out.write(5, *t, &e, &counters)?;
                }
                // Datagrams and ticks interleaved in tick order.
                let mut di = 0;
                for s in &batch.snaps {
                    while di < batch.datagrams.len() && batch.datagrams[di].tick <= s.tick {
                        let d = &batch.datagrams[di];
                        let topic = if d.verdict == Verdict::Sent { 3 } else { 4 };
                        out.write(topic, d.d.at_ns, &DatagramRec::new(d), &counters)?;
                        di += 1;
                    }
                    out.write(1, s.t_ns, &IoRec::new(s), &counters)?;
                    if s.tick.is_multiple_of(state_every) {
                        out.write(2, s.t_ns, &StateRec::new(s), &counters)?;
                    }
                    events.clear();
                    tracker.events(s, &mut events);
                    for e in &events {
                        out.write(5, e.t_ns, e, &counters)?;
                    }
                }
                for d in &batch.datagrams[di..] {
                    let topic = if d.verdict == Verdict::Sent { 3 } else { 4 };
                    out.write(topic, d.d.at_ns, &DatagramRec::new(d), &counters)?;
                }
                let now = crate::clock::monotonic_ns();
                if now - last_report >= 1_000_000_000 {
                    last_report = now;
                    report(&mut out, &mut rec, false, &counters)?;
                    // What is on disk stays there through a power cut too (a
                    // file system that cannot sync, or a failed sync, is said
                    // once; the recording goes on).
                    if let Err(e) = out.sync()
                        && !std::mem::replace(&mut sync_failed_said, true)
                    {
                        tracing::warn!(
                            "the recorder cannot sync its file to the disk ({e}); it goes on writing, but a power cut may lose more than the last second"
                        );
                    }
                }
                Ok(())
            },
        ));
        let step = step.inspect(|_| in_a_row = 0);
        let step = step.unwrap_or_else(|panic| {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "a panic".into());
            counters.errors.fetch_add(1, Ordering::Relaxed);
            faults += 1;
            if faults == 1 {
                tracing::error!("the recorder failed on a batch of {} ticks ({what}); it goes on with the next ones (teleop_record_errors_total counts the failures)", batch.snaps.len());
            }
            let t = crate::clock::monotonic_ns();
            let e = EventRec {
                tick: tracker.prev.map(|p| p.tick).unwrap_or(0),
                t_ns: t,
                kind: "recorder_fault".into(),
                detail: format!("a batch of {} ticks not written: {what}", batch.snaps.len()),
            };
            in_a_row += 1;
            out.write(5, t, &e, &counters)
        });
        if let Err(e) = step {
            return Err(fail(e, &counters));
        }
        if in_a_row >= MAX_FAULTS_IN_A_ROW {
            // Not a batch's bad luck but a recorder that fails on everything:
            // the file is closed whole with what it holds, and said so.
            tracing::error!(
                "the recorder failed on {in_a_row} batches in a row; recording stopped, the file keeps what came before"
            );
            let t = crate::clock::monotonic_ns();
            let e = EventRec {
                tick: tracker.prev.map(|p| p.tick).unwrap_or(0),
                t_ns: t,
                kind: "recorder_stopped".into(),
                detail: format!("{in_a_row} batches in a row failed"),
            };
            if let Err(e) = out.write(5, t, &e, &counters) {
                return Err(fail(e, &counters));
            }
            break;
        }
        // Rotation.
        let by_size = sec
            .rotate_mb
            .is_some_and(|mb| out.size() as f64 >= mb * 1e6);
        let by_time = sec
            .rotate_s
            .is_some_and(|s| (crate::clock::monotonic_ns() - out.started_ns) as f64 >= s * 1e9);
        if by_size || by_time {
            if let Err(e) = report(&mut out, &mut rec, true, &counters) {
                return Err(fail(e, &counters));
            }
            info.file_index += 1;
            let next = rotated_path(&first_path, info.file_index);
            match out.finish() {
                Ok(p) => done.push(p),
                Err(e) => return Err(fail(e, &counters)),
            }
            out = match McapOut::create(&next, &sec, &info, &counters) {
                Ok(o) => o,
                Err(e) => return Err(fail(e, &counters)),
            };
        }
    }
    if let Err(e) = report(&mut out, &mut rec, true, &counters) {
        return Err(fail(e, &counters));
    }
    match out.finish() {
        Ok(p) => done.push(p),
        Err(e) => return Err(fail(e, &counters)),
    }
    Ok(done)
}

/// `/teleop/state`: the tick's state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateRec {
    /// Tick.
    pub tick: u64,
    /// Tick start (monotonic ns).
    pub t_ns: u64,
    /// Period since the previous tick (ns).
    pub period_ns: u64,
    /// Compute time (ns).
    pub compute_ns: u64,
    /// Device time (ns).
    pub device_ns: u64,
    /// Deadline misses so far.
    pub deadline_misses: u64,
    /// Link state.
    pub link: String,
    /// Mode.
    pub mode: String,
    /// E-stop latched.
    pub estop: bool,
    /// Session id (hex).
    pub session: String,
    /// Pose by FK: x y z (cm), yaw pitch roll (rad).
    #[serde(with = "floats")]
    pub pose: [f64; 6],
    /// Force displayed (master) or measured (slave).
    #[serde(with = "floats")]
    pub force: [f64; 6],
    /// Environment wrench (slave, simulation).
    #[serde(with = "floats")]
    pub f_env: [f64; 6],
    /// In contact.
    pub contact: bool,
    /// Tracking error (cm, rad).
    #[serde(with = "floats")]
    pub tracking_error: [f64; 6],
    /// Port power (W).
    #[serde(with = "float")]
    pub port_power_w: f64,
    /// Port energy (J).
    #[serde(with = "float")]
    pub port_energy_j: f64,
    /// Passivity margin (J), `null` where none is kept.
    #[serde(with = "float")]
    pub margin_j: f64,
    /// RTT (µs).
    pub rtt_us: u64,
    /// µs since the newest valid packet (`null` before the first).
    pub since_packet_us: Option<u64>,
    /// Jitter-buffer fill.
    #[serde(with = "float")]
    pub buffer_fill: f64,
    /// Packets sent.
    pub sent: u64,
    /// Datagrams received.
    pub received: u64,
    /// Accepted.
    pub accepted: u64,
    /// Refused (all causes).
    pub refused: u64,
    /// Lost (index gaps).
    pub lost: u64,
    /// CSM compressions.
    pub compressions: u64,
    /// CSM expansions.
    pub expansions: u64,
}

impl StateRec {
    /// From a snapshot.
    pub fn new(s: &Snapshot) -> Self {
        StateRec {
            tick: s.tick,
            t_ns: s.t_ns,
            period_ns: s.period_ns,
            compute_ns: s.compute_ns,
            device_ns: s.device_ns,
            deadline_misses: s.deadline_misses,
            link: s.link.as_str().into(),
            mode: mode_name(s.mode).into(),
            estop: s.estop,
            session: format!("{:016x}", s.session),
            pose: s.pose,
            force: s.force,
            f_env: s.f_env,
            contact: s.contact,
            tracking_error: s.tracking_error,
            port_power_w: s.port_power_w,
            port_energy_j: s.port_energy_j,
            margin_j: s.margin_j,
            rtt_us: s.rtt_us,
            since_packet_us: (s.since_packet_us != u64::MAX).then_some(s.since_packet_us),
            buffer_fill: s.buffer_fill,
            sent: s.sent,
            received: s.rx.datagrams,
            accepted: s.rx.accepted,
            refused: s.rx.refused(),
            lost: s.lost,
            compressions: s.compressions,
            expansions: s.expansions,
        }
    }
}

/// One float: non-finite as `null`, `null` read back as NaN.
mod float {
    use serde::{Deserialize, Deserializer, Serializer};
    pub fn serialize<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
        if x.is_finite() {
            s.serialize_f64(*x)
        } else {
            s.serialize_none()
        }
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// A float array: non-finite as `null`.
mod floats {
    use serde::ser::SerializeTuple;
    use serde::{Deserialize, Deserializer, Serializer};
    pub fn serialize<S: Serializer, const N: usize>(x: &[f64; N], s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(N)?;
        for v in x {
            t.serialize_element(&v.is_finite().then_some(*v))?;
        }
        t.end()
    }
    pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
        d: D,
    ) -> Result<[f64; N], D::Error> {
        let v = Vec::<Option<f64>>::deserialize(d)?;
        if v.len() != N {
            return Err(serde::de::Error::invalid_length(
                v.len(),
                &"a fixed-size array",
            ));
        }
        let mut out = [0.0; N];
        for (o, x) in out.iter_mut().zip(v) {
            *o = x.unwrap_or(f64::NAN);
        }
        Ok(out)
    }
}

// ---- JSON Schemas (draft 2020-12, as Foxglove reads them) ----

macro_rules! num_array {
    ($n:literal) => {
        concat!(
            r#"{"type":"array","items":{"type":["number","null"]},"minItems":"#,
            $n,
            r#","maxItems":"#,
            $n,
            "}"
        )
    };
}

const SCHEMA_SESSION: &str = r#"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"teleop.Session","type":"object","properties":{"role":{"type":"string","enum":["master","slave"]},"cell":{"type":"string"},"version":{"type":"string"},"config_file":{"type":"string"},"config":{"type":"string"},"overrides":{"type":"string"},"hello":{"type":"object","properties":{"scheme":{"type":"string"},"protocol":{"type":"integer"},"params_hash":{"type":"string"}}},"rate_hz":{"type":"number"},"torque_limits":{"type":"array","items":{"type":"number"}},"wall_offset_ns":{"type":"integer"},"file_index":{"type":"integer"},"boot_id":{"type":"string"},"host":{"type":"string"},"driver_clamp":{"type":"boolean"}},"required":["role","cell","config","hello","rate_hz"]}"#;

const SCHEMA_IO: &str = concat!(
    r#"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"teleop.ControllerIo","type":"object","properties":{"tick":{"type":"integer"},"t_ns":{"type":"integer"},"restarts":{"type":"array","items":{"type":"string","enum":["restart","restart_clear"]}},"q":"#,
    num_array!(7),
    r#","wrench":"#,
    num_array!(6),
    r#","button":{"type":"boolean"},"device_estop":{"type":"boolean"},"fault":{"type":"boolean"},"estop":{"type":"boolean"},"link":{"type":"string","enum":["connecting","engaged","degraded","lost"]},"rx":{"anyOf":[{"type":"null"},"#,
    r#"{"type":"object","properties":{"value":"#,
    num_array!(6),
    r#","energy":{"type":["number","null"]},"clutch":{"type":"boolean"},"button":{"type":"boolean"},"estop":{"type":"boolean"}}}"#,
    r#"]},"tau":"#,
    num_array!(7),
    r#","out":"#,
    r#"{"type":"object","properties":{"value":"#,
    num_array!(6),
    r#","energy":{"type":["number","null"]},"clutch":{"type":"boolean"},"button":{"type":"boolean"},"estop":{"type":"boolean"}}}"#,
    r#","mode":{"type":"string"}},"required":["tick","t_ns","q","tau","out","mode","link"]}"#
);

const SCHEMA_STATE: &str = concat!(
    r#"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"teleop.State","type":"object","properties":{"tick":{"type":"integer"},"t_ns":{"type":"integer"},"period_ns":{"type":"integer"},"compute_ns":{"type":"integer"},"device_ns":{"type":"integer"},"deadline_misses":{"type":"integer"},"link":{"type":"string"},"mode":{"type":"string"},"estop":{"type":"boolean"},"session":{"type":"string"},"pose":"#,
    num_array!(6),
    r#","force":"#,
    num_array!(6),
    r#","f_env":"#,
    num_array!(6),
    r#","contact":{"type":"boolean"},"tracking_error":"#,
    num_array!(6),
    r#","port_power_w":{"type":["number","null"]},"port_energy_j":{"type":["number","null"]},"margin_j":{"type":["number","null"]},"rtt_us":{"type":"integer"},"since_packet_us":{"type":["integer","null"]},"buffer_fill":{"type":["number","null"]},"sent":{"type":"integer"},"received":{"type":"integer"},"accepted":{"type":"integer"},"refused":{"type":"integer"},"lost":{"type":"integer"},"compressions":{"type":"integer"},"expansions":{"type":"integer"}},"required":["tick","t_ns","link","mode","pose","force"]}"#
);

const SCHEMA_DATAGRAM: &str = r#"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"teleop.Datagram","type":"object","properties":{"tick":{"type":"integer"},"at_ns":{"type":"integer"},"verdict":{"type":"string","enum":["sent","accepted","crc","malformed","wrong_session","unexpected_kind","duplicate","stale","refused_by_block","no_session"]},"len":{"type":"integer"},"hex":{"type":"string"},"header":{"anyOf":[{"type":"null"},{"type":"object","properties":{"kind":{"type":"string"},"session":{"type":"string"},"index":{"type":"integer"},"sent_us":{"type":"integer"}}}]}},"required":["tick","at_ns","verdict","len","hex"]}"#;

const SCHEMA_EVENT: &str = r#"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"teleop.Event","type":"object","properties":{"tick":{"type":"integer"},"t_ns":{"type":"integer"},"kind":{"type":"string"},"detail":{"type":"string"}},"required":["tick","t_ns","kind","detail"]}"#;

const SCHEMA_RECORDER: &str = r#"{"$schema":"https://json-schema.org/draft/2020-12/schema","title":"teleop.Recorder","type":"object","properties":{"t_ns":{"type":"integer"},"snapshots_dropped":{"type":"integer"},"datagrams_dropped":{"type":"integer"},"batch_ticks_dropped":{"type":"integer"},"batch_datagrams_dropped":{"type":"integer"},"batch_events_dropped":{"type":"integer"},"messages":{"type":"object","additionalProperties":{"type":"integer"}},"last":{"type":"boolean"}},"required":["t_ns","messages","last"]}"#;

// ---- Reading ----

/// A recording read back.
#[derive(Debug, Default)]
pub struct Recording {
    /// The session description(s), one per file read.
    pub sessions: Vec<SessionInfo>,
    /// Every tick of the controller.
    pub io: Vec<IoRec>,
    /// The tick states.
    pub state: Vec<StateRec>,
    /// Datagrams sent.
    pub tx: Vec<DatagramRec>,
    /// Datagrams received.
    pub rx: Vec<DatagramRec>,
    /// Events.
    pub events: Vec<EventRec>,
    /// Recorder reports.
    pub recorder: Vec<RecorderRec>,
    /// Messages by topic.
    pub counts: BTreeMap<String, u64>,
    /// Where reading stopped early (a killed writer's last chunk), if it did.
    pub truncated: Option<String>,
}

/// Which topics to decode (all are counted).
#[derive(Debug, Clone, Copy, Default)]
pub struct Select {
    /// `/teleop/state`.
    pub state: bool,
    /// `/teleop/datagram/*`.
    pub datagrams: bool,
}

/// Reads a recording (or a killed writer's part of one) from start to end;
/// decodes `/teleop/io`, `/teleop/session`, events and recorder reports always,
/// the rest as `select` says.
pub fn read(path: &Path, select: Select) -> Result<Recording, RecordError> {
    let bytes = std::fs::read(path).map_err(|e| RecordError::Io {
        what: "cannot read",
        path: path.display().to_string(),
        cause: e,
    })?;
    let mut rec = Recording::default();
    read_into(&bytes, path, select, &mut rec)?;
    Ok(rec)
}

/// Like [`read`], appending to `rec` (files of a rotated series, in order).
pub fn read_into(
    bytes: &[u8],
    path: &Path,
    select: Select,
    rec: &mut Recording,
) -> Result<(), RecordError> {
    use mcap::records::Record;
    let p = path.display().to_string();
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(RecordError::Format(format!(
            "{p} is not an MCAP file (no MCAP magic at its start)"
        )));
    }
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let bad = |topic: &str, e: serde_json::Error| {
        RecordError::Format(format!("{p}: a {topic} message does not decode: {e}"))
    };
    let truncated = each_record(bytes, path, |r| {
        match r {
            Record::Channel(c) => {
                topics.insert(c.id, c.topic);
            }
            Record::Message { header, data } => {
                let Some(topic) = topics.get(&header.channel_id) else {
                    return Ok(());
                };
                *rec.counts.entry(topic.clone()).or_insert(0) += 1;
                match topic.as_str() {
                    TOPIC_IO => rec
                        .io
                        .push(serde_json::from_slice(&data).map_err(|e| bad(topic, e))?),
                    TOPIC_SESSION => rec
                        .sessions
                        .push(serde_json::from_slice(&data).map_err(|e| bad(topic, e))?),
                    TOPIC_EVENT => rec
                        .events
                        .push(serde_json::from_slice(&data).map_err(|e| bad(topic, e))?),
                    TOPIC_RECORDER => rec
                        .recorder
                        .push(serde_json::from_slice(&data).map_err(|e| bad(topic, e))?),
                    TOPIC_STATE if select.state => rec
                        .state
                        .push(serde_json::from_slice(&data).map_err(|e| bad(topic, e))?),
                    TOPIC_TX if select.datagrams => rec
                        .tx
                        .push(serde_json::from_slice(&data).map_err(|e| bad(topic, e))?),
                    TOPIC_RX if select.datagrams => rec
                        .rx
                        .push(serde_json::from_slice(&data).map_err(|e| bad(topic, e))?),
                    _ => {}
                }
            }
            _ => {}
        }
        Ok(())
    })?;
    if rec.sessions.is_empty() {
        return Err(RecordError::Format(match truncated {
            Some(why) => format!("{why}; no {TOPIC_SESSION} message before that"),
            None => format!("{p} is not a teleop recording (no {TOPIC_SESSION} message)"),
        }));
    }
    if truncated.is_some() {
        rec.truncated = truncated;
    }
    Ok(())
}

/// Calls `f` with every record of the file in order, the records inside each
/// complete chunk included; a chunk cut off by a killed writer is not read (the
/// standard readers stop there too). Returns where reading stopped early, if it did.
fn each_record(
    bytes: &[u8],
    path: &Path,
    mut f: impl FnMut(mcap::records::Record<'_>) -> Result<(), RecordError>,
) -> Result<Option<String>, RecordError> {
    use mcap::records::Record;
    let p = path.display().to_string();
    let reader = mcap::read::LinearReader::new_with_options(
        bytes,
        mcap::read::Options::IgnoreEndMagic.into(),
    )
    .map_err(|e| RecordError::Mcap {
        what: "cannot read",
        path: p.clone(),
        cause: e,
    })?;
    for r in reader {
        let r = match r {
            Ok(r) => r,
            Err(e) => return Ok(Some(format!("{p}: {e}"))),
        };
        match r {
            Record::Chunk { header, data } => {
                let plain = match chunk_bytes(&header, &data) {
                    Ok(b) => b,
                    Err(why) => return Ok(Some(format!("{p}: a damaged chunk: {why}"))),
                };
                // Within the chunk's own bytes, so no record can claim more.
                for r in mcap::read::LinearReader::sans_magic(&plain) {
                    match r {
                        Ok(r) => f(r)?,
                        Err(e) => return Ok(Some(format!("{p}: a damaged chunk: {e}"))),
                    }
                }
            }
            Record::DataEnd(_) | Record::Footer(_) => return Ok(None),
            r => f(r)?,
        }
    }
    // Whole records to the end, but no end: the writer stopped (a kill) between
    // two chunks, its usual place, since it writes chunks whole.
    Ok(Some(format!(
        "{p}: ends after a whole chunk without its summary section (the site stopped before it finished the file)"
    )))
}

/// The largest chunk, uncompressed, that a recording is read with (bytes):
/// 256 MiB, four times the largest `record.chunk_kb` a site writes.
const CHUNK_BYTES_LIMIT: u64 = 256 << 20;

/// A chunk's records, uncompressed, checked against the size its header
/// declares (and [`CHUNK_BYTES_LIMIT`]) before anything is allocated: a damaged
/// or hostile header cannot make the reader allocate more.
fn chunk_bytes<'a>(
    header: &mcap::records::ChunkHeader,
    data: &'a [u8],
) -> Result<std::borrow::Cow<'a, [u8]>, String> {
    let size = header.uncompressed_size;
    if size > CHUNK_BYTES_LIMIT {
        return Err(format!(
            "it declares {size} bytes uncompressed, more than the {CHUNK_BYTES_LIMIT} read"
        ));
    }
    let out = match header.compression.as_str() {
        "" => std::borrow::Cow::Borrowed(data),
        "zstd" => std::borrow::Cow::Owned(
            zstd::bulk::decompress(data, size as usize).map_err(|e| format!("zstd: {e}"))?,
        ),
        other => return Err(format!("compression {other:?} is not read here")),
    };
    if out.len() as u64 != size {
        return Err(format!(
            "{} bytes uncompressed, its header says {size}",
            out.len()
        ));
    }
    // 0: the writer computed no CRC.
    let crc = crc32fast::hash(&out);
    if header.uncompressed_crc != 0 && crc != header.uncompressed_crc {
        return Err(format!(
            "its CRC is {crc:#010x}, its header says {:#010x}",
            header.uncompressed_crc
        ));
    }
    Ok(out)
}

/// What [`repair`] did.
#[derive(Debug, Clone)]
pub struct RepairReport {
    /// Messages copied.
    pub messages: u64,
    /// Where reading stopped, if it stopped early.
    pub truncated: Option<String>,
    /// The file written.
    pub out: PathBuf,
}

/// Copies every complete record of `input` (a killed writer's file) into `out`
/// with a fresh summary section, so indexed readers open it.
pub fn repair(input: &Path, out: &Path) -> Result<RepairReport, RecordError> {
    use mcap::records::Record;
    let p = input.display().to_string();
    if being_written(input) {
        return Err(RecordError::Format(format!(
            "{p} is being written by a running site: repair it once that site has stopped (a site that stops closes it whole)"
        )));
    }
    let bytes = std::fs::read(input).map_err(|e| RecordError::Io {
        what: "cannot read",
        path: p.clone(),
        cause: e,
    })?;
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(RecordError::Format(format!(
            "{p} is not an MCAP file (no MCAP magic at its start)"
        )));
    }
    let mcap_err = |what, path: &Path, e| RecordError::Mcap {
        what,
        path: path.display().to_string(),
        cause: e,
    };
    // Written next to the output and renamed over it at the end: an input and
    // output that are the same file lose nothing if the copy fails.
    let tmp = out.with_extension("mcap.partial");
    let file = File::create(&tmp).map_err(|e| RecordError::Io {
        what: "cannot create",
        path: tmp.display().to_string(),
        cause: e,
    })?;
    let mut w = mcap::WriteOptions::new()
        .profile("teleop")
        .library(concat!("teleop ", env!("CARGO_PKG_VERSION"), " (repair)"))
        .compression(Some(mcap::Compression::Zstd))
        .create(std::io::BufWriter::new(file))
        .map_err(|e| mcap_err("cannot start", &tmp, e))?;
    let mut schemas: BTreeMap<u16, u16> = BTreeMap::new();
    let mut channels: BTreeMap<u16, u16> = BTreeMap::new();
    let mut messages = 0u64;
    let (mut session_channel, mut sessions) = (None, 0u64);
    let copied = each_record(&bytes, input, |r| {
        match r {
            Record::Schema { header, data } => {
                let id = w
                    .add_schema(&header.name, &header.encoding, &data)
                    .map_err(|e| mcap_err("cannot write", &tmp, e))?;
                schemas.insert(header.id, id);
            }
            Record::Channel(c) => {
                let sid = schemas.get(&c.schema_id).copied().unwrap_or(0);
                let id = w
                    .add_channel(sid, &c.topic, &c.message_encoding, &c.metadata)
                    .map_err(|e| mcap_err("cannot write", &tmp, e))?;
                channels.insert(c.id, id);
                if c.topic == TOPIC_SESSION {
                    session_channel = Some(c.id);
                }
            }
            Record::Message { header, data } => {
                if session_channel == Some(header.channel_id) {
                    sessions += 1;
                }
                if let Some(&id) = channels.get(&header.channel_id) {
                    let h = mcap::records::MessageHeader {
                        channel_id: id,
                        ..header
                    };
                    w.write_to_known_channel(&h, &data)
                        .map_err(|e| mcap_err("cannot write", &tmp, e))?;
                    messages += 1;
                }
            }
            Record::Metadata(m) => w
                .write_metadata(&m)
                .map_err(|e| mcap_err("cannot write", &tmp, e))?,
            _ => {}
        }
        Ok(())
    });
    let truncated = match copied {
        Ok(None) if sessions == 0 => Err(RecordError::Format(format!(
            "{p} is not a teleop recording, or was cut off before its first chunk (no {TOPIC_SESSION} message): nothing to repair"
        ))),
        Ok(Some(why)) if sessions == 0 => Err(RecordError::Format(format!(
            "{why}; no {TOPIC_SESSION} message before that: nothing to repair"
        ))),
        other => other,
    }
    .inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })?;
    // On the disk before it replaces anything (with `--in-place`, the only
    // copy); the half-written file goes on any failure.
    let done = (|| {
        w.finish().map_err(|e| mcap_err("cannot finish", &tmp, e))?;
        let f = w
            .into_inner()
            .into_inner()
            .map_err(|e| io("cannot write", &tmp)(e.into_error()))?;
        f.sync_all().map_err(io("cannot sync", &tmp))?;
        drop(f);
        std::fs::rename(&tmp, out).map_err(io("cannot rename the repaired file to", out))?;
        sync_parent(out);
        Ok(())
    })();
    if done.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    done?;
    Ok(RepairReport {
        messages,
        truncated,
        out: out.to_path_buf(),
    })
}

/// The role named in a session.
pub fn role_of(info: &SessionInfo) -> Option<Role> {
    match info.role.as_str() {
        "master" => Some(Role::Master),
        "slave" => Some(Role::Slave),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A new, empty scratch folder of this test process.
    fn fresh_dir(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("teleop-record-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// The default `[record]` at `path`.
    fn at(path: &Path) -> RecordSection {
        RecordSection {
            path: Some(path.display().to_string()),
            ..RecordSection::default()
        }
    }

    fn info() -> SessionInfo {
        SessionInfo {
            role: "slave".into(),
            cell: "t".into(),
            version: "0".into(),
            config_file: "x.toml".into(),
            config: "[scheme]\nkind = \"wave\"\n".into(),
            overrides: String::new(),
            hello: HelloInfo {
                scheme: "wave".into(),
                protocol: 1,
                params_hash: "0".into(),
            },
            rate_hz: 1000.0,
            torque_limits: vec![1.0; 6],
            wall_offset_ns: 0,
            file_index: 0,
            boot_id: String::new(),
            host: String::new(),
            driver_clamp: true,
        }
    }

    fn snap(tick: u64) -> Snapshot {
        let mut s = Snapshot {
            tick,
            t_ns: 1_000_000 * (tick + 1),
            ..Snapshot::default()
        };
        // Values whose shortest decimal forms are long: the round trip must keep
        // every bit.
        let x = 0.1 + tick as f64 * std::f64::consts::PI * 1e-7;
        s.io.q = [x, -x, x / 3.0, 1e-300, -0.0, 5e-324, x * 7.0];
        s.io.tau = [x.sin(), 0.0, -x.cos(), 1.0 / 3.0, 2.0f64.sqrt(), 0.0, 0.0];
        s.io.rx = tick.is_multiple_of(2).then_some(Sample {
            value: [x; 6],
            energy: x * 1e-9,
            flags: Flags {
                clutch: true,
                button: false,
                estop: false,
            },
        });
        s
    }

    #[test]
    fn the_section_refuses_bad_values_naming_the_key() {
        let ok = RecordSection::default();
        assert!(ok.validate().is_ok());
        for (s, key) in [
            (
                RecordSection {
                    path: Some("a.csv".into()),
                    ..ok.clone()
                },
                "record.path",
            ),
            (
                RecordSection {
                    rotate_mb: Some(0.5),
                    ..ok.clone()
                },
                "record.rotate_mb",
            ),
            (
                RecordSection {
                    rotate_s: Some(f64::NAN),
                    ..ok.clone()
                },
                "record.rotate_s",
            ),
            (
                RecordSection {
                    chunk_kb: 1,
                    ..ok.clone()
                },
                "record.chunk_kb",
            ),
            (
                RecordSection {
                    compression: "lz4".into(),
                    ..ok.clone()
                },
                "record.compression",
            ),
            (
                RecordSection {
                    state_hz: 0.0,
                    ..ok.clone()
                },
                "record.state_hz",
            ),
        ] {
            assert_eq!(s.validate().unwrap_err().0, key);
        }
    }

    #[test]
    fn a_recording_reads_back_bit_for_bit_and_a_cut_file_repairs_to_its_complete_chunks() {
        let dir = fresh_dir("unit");
        let path = dir.join("s.mcap");
        let sec = RecordSection {
            chunk_kb: 16,
            ..at(&path)
        };
        let r = Recorder::start(&sec, info()).unwrap();
        let n = 3000u64;
        for b in 0..(n / 10) {
            let mut batch = Batch::default();
            for k in 0..10 {
                let s = snap(b * 10 + k);
                batch.datagrams.push(RecDatagram {
                    tick: s.tick,
                    verdict: Verdict::Sent,
                    d: Datagram::from_bytes(s.t_ns, &[1, 2, 3, (s.tick % 256) as u8]),
                });
                batch.snaps.push(s);
            }
            r.send(batch);
            // Never more than the channel holds at once.
            std::thread::sleep(std::time::Duration::from_micros(200));
        }
        let files = r.finish().unwrap();
        assert_eq!(files, vec![path.clone()]);
        let rec = read(
            &path,
            Select {
                state: true,
                datagrams: true,
            },
        )
        .unwrap();
        assert!(rec.truncated.is_none());
        assert_eq!(rec.io.len() as u64, n);
        for (i, io) in rec.io.iter().enumerate() {
            let want = snap(i as u64);
            let got = io.controller_io();
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got.q), bits(&want.io.q), "q at {i}");
            assert_eq!(bits(&got.tau), bits(&want.io.tau), "tau at {i}");
            assert_eq!(got.rx, want.io.rx, "rx at {i}");
        }
        assert_eq!(rec.tx.len() as u64, n);
        assert_eq!(rec.tx[7].hex, "01020307");
        assert_eq!(rec.counts[TOPIC_IO], n);
        assert_eq!(rec.counts[TOPIC_STATE], n / 5, "state at 200 Hz of 1000");
        assert_eq!(rec.recorder.last().unwrap().messages, rec.counts);

        // Cut the file in the middle: what is read is whole chunks only, and
        // repair writes exactly those with a summary.
        let bytes = std::fs::read(&path).unwrap();

        // A chunk header that lies is a damaged chunk, not an allocation: its
        // uncompressed size (body offset 16) beyond what is read, or its CRC
        // (offset 24) wrong. In the last chunk: read up to it; in the first
        // (before the session message): an error saying both.
        let chunks = chunk_bodies(&bytes);
        assert!(chunks.len() > 2, "{} chunks", chunks.len());
        let bad = dir.join("bad.mcap");
        for (at, patch, why) in [
            (
                16,
                (1u64 << 45).to_le_bytes().to_vec(),
                "declares 35184372088832 bytes",
            ),
            (24, vec![0x5a, 0x5a, 0x5a, 0x5a], "its CRC is"),
        ] {
            let mut b = bytes.clone();
            let last = chunks[chunks.len() - 1];
            b[last + at..last + at + patch.len()].copy_from_slice(&patch);
            std::fs::write(&bad, &b).unwrap();
            let r = read(&bad, Select::default()).unwrap();
            let t = r.truncated.clone().unwrap_or_default();
            assert!(t.contains("a damaged chunk") && t.contains(why), "{t}");
            assert!(!r.io.is_empty() && (r.io.len() as u64) < n);
            let mut b = bytes.clone();
            b[chunks[0] + at..chunks[0] + at + patch.len()].copy_from_slice(&patch);
            std::fs::write(&bad, &b).unwrap();
            let e = read(&bad, Select::default()).unwrap_err().to_string();
            assert!(
                e.contains(why) && e.contains("no /teleop/session message before that"),
                "{e}"
            );
            let e = repair(&bad, &dir.join("bad-fixed.mcap"))
                .unwrap_err()
                .to_string();
            assert!(e.contains(why) && e.contains("nothing to repair"), "{e}");
            assert!(!dir.join("bad-fixed.mcap").exists());
        }
        let cut = dir.join("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
        let c = read(&cut, Select::default()).unwrap();
        assert!(c.truncated.is_some());
        assert!(
            c.io.len() > 100 && (c.io.len() as u64) < n,
            "{}",
            c.io.len()
        );
        assert!(c.io.iter().enumerate().all(|(i, r)| r.tick == i as u64));
        let fixed = dir.join("fixed.mcap");
        let rep = repair(&cut, &fixed).unwrap();
        assert!(rep.truncated.is_some());
        let f = read(&fixed, Select::default()).unwrap();
        assert!(f.truncated.is_none());
        assert_eq!(f.counts, c.counts);
        assert_eq!(rep.messages, c.counts.values().sum::<u64>());
        // Cut between two chunks, where a kill usually leaves the file: whole
        // records to its end, but no summary: cut off, said so, and repaired.
        let last = chunks[chunks.len() - 1] - 9;
        std::fs::write(&cut, &bytes[..last]).unwrap();
        let c = read(&cut, Select::default()).unwrap();
        let t = c.truncated.clone().unwrap_or_default();
        assert!(t.contains("without its summary section"), "{t:?}");
        assert!(c.io.len() > 100 && (c.io.len() as u64) < n);
        let rep = repair(&cut, &fixed).unwrap();
        assert_eq!(rep.truncated, c.truncated);
        assert!(read(&fixed, Select::default()).unwrap().truncated.is_none());
        // Cut inside its first chunk: nothing to repair, said so, nothing written.
        std::fs::write(&cut, &bytes[..100]).unwrap();
        let none = dir.join("none.mcap");
        let e = repair(&cut, &none).unwrap_err().to_string();
        assert!(e.contains("nothing to repair"), "{e}");
        assert!(!none.exists() && !none.with_extension("mcap.partial").exists());
        // A missing file: the cause said once, by the error and its chain of
        // sources as `teleop` prints them.
        let e = read(&dir.join("missing.mcap"), Select::default()).unwrap_err();
        let mut chain = e.to_string();
        let mut src = std::error::Error::source(&e);
        while let Some(s) = src {
            chain += &format!(": {s}");
            src = s.source();
        }
        assert_eq!(chain.matches("No such file").count(), 1, "{chain}");
        // Not an MCAP file at all: a clear error.
        std::fs::write(&cut, b"hello").unwrap();
        let e = read(&cut, Select::default()).unwrap_err().to_string();
        assert!(e.contains("not an MCAP file"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Where the body of each chunk record of an MCAP file starts (after its
    /// opcode 0x06 and 8-byte length), walking the records from the magic on.
    fn chunk_bodies(bytes: &[u8]) -> Vec<usize> {
        let mut at = mcap::MAGIC.len();
        let mut out = Vec::new();
        while at + 9 <= bytes.len() {
            let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
            if bytes[at] == 0x06 {
                out.push(at + 9);
            }
            at += 9 + len;
        }
        out
    }

    /// `n` ticks from `first` on, a datagram sent each, and one event of the async
    /// side.
    fn batch(first: u64, n: u64) -> Batch {
        let mut b = Batch::default();
        for tick in first..first + n {
            let s = snap(tick);
            b.datagrams.push(RecDatagram {
                tick,
                verdict: Verdict::Sent,
                d: Datagram::from_bytes(s.t_ns, &tick.to_le_bytes()),
            });
            b.snaps.push(s);
        }
        b.events
            .push((snap(first).t_ns, "peer_alive", format!("batch at {first}")));
        b
    }

    #[test]
    fn a_recorder_behind_drops_whole_batches_and_records_every_tick_datagram_and_event_lost() {
        let dir = fresh_dir("drop");
        let path = dir.join("d.mcap");
        let sec = at(&path);
        let r = Recorder::start(&sec, info()).unwrap();
        // Far more batches at once than the channel holds (256): the recorder
        // thread encodes a 50-tick batch in about a millisecond, the loop side
        // hands all 400 over in microseconds.
        let (n, per) = (400u64, 50u64);
        let batches: Vec<Batch> = (0..n).map(|b| batch(b * per, per)).collect();
        for b in batches {
            r.send(b);
        }
        let dropped = r.counters.batch_ticks_dropped.load(Ordering::Relaxed);
        assert!(dropped >= 100 * per, "only {dropped} ticks dropped");
        // One batch more once the thread has caught up: the ticks before it that
        // are missing show as a gap.
        while r.counters.messages[1].load(Ordering::Relaxed) + dropped < n * per {
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        r.send(batch(n * per, per));
        r.finish().unwrap();
        let rec = read(
            &path,
            Select {
                state: false,
                datagrams: true,
            },
        )
        .unwrap();
        let total = (n + 1) * per;
        let last = rec.recorder.last().unwrap();
        assert!(last.last);
        assert_eq!(last.batch_ticks_dropped, dropped);
        assert_eq!(rec.io.len() as u64 + last.batch_ticks_dropped, total);
        assert_eq!(rec.tx.len() as u64 + last.batch_datagrams_dropped, total);
        assert_eq!(last.batch_datagrams_dropped, dropped);
        let alive = rec.events.iter().filter(|e| e.kind == "peer_alive").count() as u64;
        assert_eq!(alive + last.batch_events_dropped, n + 1);
        assert_eq!(last.batch_events_dropped * per, dropped);
        // Every missing tick is inside a recorded gap.
        let gaps: u64 = rec
            .events
            .iter()
            .filter(|e| e.kind == "gap")
            .map(|e| {
                let range = e.detail.split_whitespace().nth(1).unwrap();
                let (a, b) = range.split_once("..").unwrap();
                b.parse::<u64>().unwrap() - a.parse::<u64>().unwrap()
            })
            .sum();
        assert_eq!(gaps, dropped);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_batch_the_recorder_fails_on_costs_that_batch_not_the_recording() {
        let dir = fresh_dir("fault");
        let path = dir.join("f.mcap");
        let sec = at(&path);
        let per = 20u64;
        let mut batches: Vec<Batch> = (0..5).map(|b| batch(b * per, per)).collect();
        batches[2].events.push((0, "test_panic", String::new()));
        let (files, _, _) = write_batches(&sec, info(), batches).unwrap();
        assert_eq!(files, vec![path.clone()]);
        let rec = read(&path, Select::default()).unwrap();
        assert!(rec.recorder.last().is_some_and(|r| r.last), "not closed");
        assert_eq!(rec.io.len() as u64, 4 * per, "the other batches' ticks");
        let faults: Vec<_> = rec
            .events
            .iter()
            .filter(|e| e.kind == "recorder_fault")
            .collect();
        assert_eq!(faults.len(), 1, "{:?}", rec.events);
        assert!(
            faults[0]
                .detail
                .contains("20 ticks not written: injected by a test"),
            "{}",
            faults[0].detail
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_recorder_that_fails_on_every_batch_stops_after_a_second_of_them_and_closes_the_file() {
        let dir = fresh_dir("faults");
        let path = dir.join("f.mcap");
        let sec = at(&path);
        let per = 10u64;
        // Three good batches, then every one fails (one in between that does
        // not resets the run).
        let mut batches: Vec<Batch> = (0..300).map(|b| batch(b * per, per)).collect();
        for (i, b) in batches.iter_mut().enumerate().skip(3) {
            if i != 50 {
                b.events.push((0, "test_panic", String::new()));
            }
        }
        let (files, _, _) = write_batches(&sec, info(), batches).unwrap();
        assert_eq!(files, vec![path.clone()]);
        let rec = read(&path, Select::default()).unwrap();
        assert!(rec.recorder.last().is_some_and(|r| r.last), "not closed");
        assert_eq!(rec.io.len() as u64, 4 * per, "the good batches' ticks");
        let count = |k: &str| rec.events.iter().filter(|e| e.kind == k).count();
        // 47 before the good one, then 100 in a row.
        assert_eq!(count("recorder_fault"), 147);
        assert_eq!(count("recorder_stopped"), 1);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn rotation_by_size_starts_a_new_file_once_this_one_is_that_large_on_disk() {
        let dir = fresh_dir("size");
        let path = dir.join("r.mcap");
        let sec = RecordSection {
            rotate_mb: Some(1.0),
            chunk_kb: 64,
            ..at(&path)
        };
        let per = 10u64;
        let batches: Vec<Batch> = (0..2500).map(|b| batch(b * per, per)).collect();
        let (files, _, _) = write_batches(&sec, info(), batches).unwrap();
        let sizes: Vec<u64> = files
            .iter()
            .map(|f| std::fs::metadata(f).unwrap().len())
            .collect();
        assert!(files.len() >= 3, "{sizes:?}");
        // All but the last: past 1 MB by less than a chunk (64 KiB before
        // compression) and the summary section.
        for s in &sizes[..sizes.len() - 1] {
            assert!((1_000_000..1_150_000).contains(s), "{sizes:?}");
        }
        let mut io = 0;
        for (i, f) in files.iter().enumerate() {
            assert_eq!(*f, rotated_path(&path, i as u32));
            io += read(f, Select::default()).unwrap().io.len();
        }
        assert_eq!(io as u64, 2500 * per);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_safety_counter_counting_tick_after_tick_is_one_event_as_it_begins_and_one_as_it_ends() {
        let mut t = EventTracker::default();
        let mut out = Vec::new();
        let mut s = Snapshot::default();
        for tick in 0..100u64 {
            s.tick = tick;
            // Saturated on ticks 10..=59, then again on 80 alone.
            if (10..60).contains(&tick) || tick == 80 {
                s.events.saturated += 1;
            }
            t.events(&s, &mut out);
        }
        let safety: Vec<(u64, &str)> = out
            .iter()
            .filter(|e| e.kind == "safety")
            .map(|e| (e.tick, e.detail.as_str()))
            .collect();
        assert_eq!(
            safety,
            [
                (10, "saturated: began (count 1)"),
                (60, "saturated: ended after 50 ticks (count 50)"),
                (80, "saturated: began (count 51)"),
                (81, "saturated: ended after 1 ticks (count 51)"),
            ]
        );
    }

    #[test]
    fn a_site_restarted_on_the_same_path_keeps_the_earlier_session_and_its_rotated_files() {
        let dir = fresh_dir("aside");
        let path = dir.join("r.mcap");
        let sec = RecordSection {
            rotate_mb: Some(1.0),
            chunk_kb: 64,
            ..at(&path)
        };
        // An earlier session in three files, then one in a single file.
        let per = 10u64;
        let first: Vec<Batch> = (0..2500).map(|b| batch(b * per, per)).collect();
        let (old, _, _) = write_batches(&sec, info(), first).unwrap();
        assert!(old.len() >= 3, "{old:?}");
        let r = Recorder::start(&sec, info()).unwrap();
        assert_eq!(r.set_aside.len(), old.len());
        r.send(batch(0, per));
        let files = r.finish().unwrap();
        assert_eq!(files, vec![path.clone()]);
        assert_eq!(read(&path, Select::default()).unwrap().io.len() as u64, per);
        // The earlier session, whole, under one stamped stem, in order.
        let base = &r_set_aside_base(&dir);
        let mut io = 0;
        for i in 0..old.len() {
            let f = rotated_path(base, i as u32);
            let rec = read(&f, Select::default()).unwrap();
            assert_eq!(rec.sessions[0].role, "slave");
            io += rec.io.len();
        }
        assert_eq!(io as u64, 2500 * per);
        // A third start moves the second session aside too, under another name.
        let r = Recorder::start(&sec, info()).unwrap();
        assert_eq!(r.set_aside.len(), 1);
        assert_ne!(r.set_aside[0].1, *base);
        assert!(r.set_aside[0].1.exists() && !rotated_path(&r.set_aside[0].1, 1).exists());
        // This one records no tick; beside it, a rotated file behind a gap
        // (no `.1`, `.2`): the next start moves both aside, the stray one too,
        // so no later rotation of the new session meets it.
        drop(r.finish());
        std::fs::copy(base, rotated_path(&path, 3)).unwrap();
        let r = Recorder::start(&sec, info()).unwrap();
        let moved: Vec<_> = r.set_aside.iter().map(|(a, _)| a.clone()).collect();
        assert_eq!(moved, [path.clone(), rotated_path(&path, 3)]);
        // A series with no tick in it (a site that stopped before its loop
        // ran, again and again under a service manager) is not kept.
        drop(r.finish());
        let r = Recorder::start(&sec, info()).unwrap();
        assert!(r.set_aside.is_empty(), "{:?}", r.set_aside);
        assert!(path.exists());
        drop(r.finish());
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// The first set-aside file of the earlier series in `dir`.
    fn r_set_aside_base(dir: &Path) -> PathBuf {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with("r.") && n.ends_with("Z.mcap"))
            .collect();
        names.sort();
        assert_eq!(names.len(), 1, "{names:?}");
        dir.join(&names[0])
    }

    #[test]
    fn a_file_being_written_is_told_from_one_cut_off_and_is_not_repaired() {
        let dir = fresh_dir("live");
        let path = dir.join("live.mcap");
        let sec = RecordSection {
            chunk_kb: 16,
            ..at(&path)
        };
        let r = Recorder::start(&sec, info()).unwrap();
        for b in 0..50 {
            r.send(batch(b * 10, 10));
        }
        std::thread::sleep(std::time::Duration::from_millis(300));
        assert!(being_written(&path));
        let e = repair(&path, &path).unwrap_err().to_string();
        assert!(e.contains("being written by a running site"), "{e}");
        r.finish().unwrap();
        assert!(!being_written(&path));
        assert!(read(&path, Select::default()).unwrap().truncated.is_none());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn set_aside_stamps_are_utc_dates() {
        assert_eq!(utc_stamp(0), "19700101T000000Z");
        assert_eq!(utc_stamp(951_782_400), "20000229T000000Z");
        assert_eq!(utc_stamp(1_798_200_000), "20261225T120000Z");
        assert_eq!(utc_stamp(4_102_444_799), "20991231T235959Z");
        assert_eq!(utc_stamp(-1), "19691231T235959Z");
    }

    #[test]
    fn rotated_files_are_numbered_after_the_first() {
        let p = Path::new("/x/rec.mcap");
        assert_eq!(rotated_path(p, 0), Path::new("/x/rec.mcap"));
        assert_eq!(rotated_path(p, 2), Path::new("/x/rec.2.mcap"));
    }
}
