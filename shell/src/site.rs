//! A site: the loop thread around a [`SiteController`] and the async side around
//! Zenoh, shared by the operator's and the robot's sites.
//!
//! ```text
//! loop thread (owns controller, endpoints, link supervisor)   async side (tokio) + pump thread
//!   rx ring ─> ReceiveEndpoint ─> link gate ─> controller ─> SendEndpoint ─> tx ring ─> zenoh put  <own data key>
//!   zenoh sub <peer data key> ─> rx ring                                    snapshot ring ─> metrics, state JSON, series
//!   endpoints ring <─ hello accepted (new session) ─ ctrl subscriber        atomics: peer alive, e-stops, clear
//! ```
//!
//! Per tick, on the loop thread, in this order: take new endpoints (a new
//! session: the controller restarts), apply a local e-stop clear, feed every
//! received datagram to the receive endpoint (only accepted packets refresh the
//! link), take the endpoint's sample, update the link state (a transition to
//! `lost` restarts the controller, so following resumes only through start-up),
//! give the controller the sample only while the link is engaged or degraded,
//! encode what it returns, push it and the tick's snapshot. Nothing there
//! allocates, locks or logs.
//!
//! Sessions: the master picks a random session id at start (and a new one when
//! the slave's liveliness goes), sends its Hello on `ctrl` until the slave's Hello
//! for that session comes back; the slave builds its endpoints for a session when
//! it accepts that session's Hello and answers with its own. A Hello that does not
//! match ([`teleop_net::wire::check_hello`]) is refused on both sides and logged
//! with what differs. Data flow only after both Hellos are accepted.
//!
//! The Zenoh session: a site that dials a best-effort link beside the reliable
//! one closes its session when its last reliable link goes and opens it again,
//! the reliable link first ([`Binding`]; docs/links.md, "When the whole path
//! goes"); meanwhile the peer counts as gone, and the send thread gets the new
//! data publisher through a ring.
//!
//! Direction on `ctrl`: both sites publish and subscribe the one key, so each
//! tells its own packets from the peer's by the packet index: the master's
//! control packets carry odd indices, the slave's even ones.
//!
//! E-stop: a local e-stop (SIGUSR1, or the device's input) latches here and goes
//! out in every data packet's flags and as EStop packets on `ctrl`; a received
//! EStop of the current session latches here too. Only a local clear (SIGUSR2)
//! unlatches, and it restarts the controller through start-up. After a clear the
//! peer's (still latched) e-stop flag is ignored until the peer's samples show it
//! cleared as well, so each site is cleared by its own action, in either order;
//! while one site is still stopped the other cannot follow (a stopped master
//! sends the clutch flag, a stopped slave holds).

use crate::ShellError;
use crate::clock::monotonic_ns;
use crate::link::{LinkState, LinkSupervisor};
use crate::metrics::SiteMetrics;
use crate::net::{CellKeys, ZenohSection};
use crate::queue::{
    Consumer, Datagram, DropCounter, Producer, RingBuffer, SharedProducer, push_or_drop,
};
use crate::record::{RecDatagram, Verdict};
use crate::rt::{Flow, LoopConfig, LoopTiming, TickTiming};
use crate::series::SeriesWriter;
use crate::snapshot::{RESTART, RESTART_CLEAR, Role, Snapshot, Trip, mode_name};
use serde_json::json;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Duration;
use teleop_core::channel::Sample;
use teleop_core::scheme::Mode;
use teleop_net::endpoint::{EndpointConfig, ReceiveEndpoint, Received, SendEndpoint};
use teleop_net::wire::{self, EStopReason, Header, Hello, Packet, Payload};
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority, Reliability};

/// Datagrams the loop takes from its receive ring per tick, at most (each a
/// decode and a CRC, about 0.1 µs).
pub const MAX_RX_PER_TICK: usize = 64;

/// Clamps each torque to ±its limit (limits finite and ≥ 0) before it goes
/// to a device; a torque that reads no number becomes 0.
pub fn clamp_to<const N: usize>(tau: &mut [f64; N], limits: &[f64; N]) {
    for (t, l) in tau.iter_mut().zip(limits) {
        *t = if t.is_finite() { t.clamp(-l, *l) } else { 0.0 };
    }
}

/// What a site runs on its loop thread: the device and the scheme's side.
pub trait SiteController: Send + 'static {
    /// One tick: `rx` is the sample for the scheme (`None`: nothing, or the link
    /// is not up), `estop` the site's latched e-stop, `snap.link` the link state. Reads the device, steps the
    /// scheme, writes the device; fills the controller's part of `snap` (mode,
    /// pose, force, port, events, `device_ns`) and returns the sample to send.
    fn tick(&mut self, tick: u64, rx: Option<&Sample>, estop: bool, snap: &mut Snapshot) -> Sample;
    /// Back to start-up (the scheme side's `restart`).
    fn restart(&mut self, clear_estop: bool);
    /// Called on the loop thread in the spin before each release (only with
    /// `sleep-spin`): the scheme side's `warm`, which runs the next tick's
    /// slow-rate work on the last reading and discards it, so the tick finds its
    /// code and data in the caches. Changes nothing; the default does nothing.
    fn warm(&mut self) {}
    /// The device's own e-stop input is pressed.
    fn local_estop(&self) -> bool {
        false
    }
    /// The device's per-joint torque limits (N·m), for the recording.
    fn torque_limits(&self) -> Vec<f64> {
        Vec::new()
    }
    /// The snapshot's pose from its joint angles (`snap.io.q`), computed on the
    /// async side as the snapshots are drained, so the forward kinematics costs
    /// the loop thread nothing (the pantograph's is about a microsecond, a
    /// fifth of the master's tick). `None`: the controller fills `snap.pose`.
    fn pose_of(&self) -> Option<PoseFn> {
        None
    }
}

/// Joint angles (rad; the slave uses the first six) to a pose as
/// [`Snapshot::pose`] holds it (cm, rad), or `None` where undefined.
pub type PoseFn = Box<dyn Fn(&[f64; 7]) -> Option<[f64; 6]> + Send>;

/// Fills `s.pose` through `pose_of` (a snapshot just taken off the ring).
fn with_pose(pose_of: &Option<PoseFn>, mut s: Snapshot) -> Snapshot {
    if let Some(f) = pose_of
        && let Some(p) = f(&s.io.q)
    {
        s.pose = p;
    }
    s
}

/// Both endpoints of one session, built on the async side.
pub struct Endpoints {
    /// Session id.
    pub session: u64,
    /// Our direction's sender.
    pub tx: SendEndpoint,
    /// The peer's direction's receiver.
    pub rx: ReceiveEndpoint,
    sent_us: Box<[u64; SENT_RING]>,
}

const SENT_RING: usize = 8192;
/// Refused hello sessions remembered (each logged once) before the set starts
/// over.
const MAX_REFUSED_SESSIONS: usize = 256;

impl Endpoints {
    /// Endpoints for `session`: `ours` for what we send, `theirs` for what we receive.
    pub fn new(
        session: u64,
        ours: &EndpointConfig,
        theirs: &EndpointConfig,
    ) -> Result<Self, String> {
        let ours = EndpointConfig { session, ..*ours };
        let theirs = EndpointConfig { session, ..*theirs };
        let mut sent_us = Box::new([0; SENT_RING]);
        // Written once here (volatile, so not elided), so the loop never faults a
        // lazily mapped page of it in.
        for x in sent_us.iter_mut() {
            // SAFETY: `x` is a valid, aligned, exclusive reference.
            unsafe { std::ptr::write_volatile(x, 0) };
        }
        Ok(Endpoints {
            session,
            tx: SendEndpoint::new(&ours).map_err(|e| e.to_string())?,
            rx: ReceiveEndpoint::new(&theirs).map_err(|e| e.to_string())?,
            sent_us,
        })
    }
}

/// What the send thread does next ([`Anticipation::next`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Next {
    /// Park (an unpark from the tick ends it early) for at most this long.
    Park(Duration),
    /// Spin, watching the queue, until this time (ns, monotonic).
    SpinUntil(u64),
}

/// The send thread's schedule: once datagrams flow, one is made every period,
/// so the thread wakes `spin` before the next one is due and spins until the
/// tick hands it over. A datagram that does not come within `spin` after it was
/// due (the link went, the loop stopped, an overrun moved the schedule) sends
/// the thread back to being woken by the tick, until datagrams flow again.
#[derive(Debug, Clone)]
pub struct Anticipation {
    period_ns: u64,
    spin_ns: u64,
    /// When the next datagram should be made (ns), if they flow.
    due_ns: Option<u64>,
}

impl Anticipation {
    /// A schedule for one datagram per `period_ns`, spinning `spin_ns` (0: never).
    pub fn new(period_ns: u64, spin_ns: u64) -> Self {
        Anticipation {
            period_ns,
            // The spin runs from `spin` before a due time to `spin` after it:
            // at most a quarter period each way, so the thread spins at most half
            // of each period and never into the next datagram's window.
            spin_ns: spin_ns.min(period_ns / 4),
            due_ns: None,
        }
    }

    /// A datagram made at `at_ns` was taken from the queue.
    pub fn made(&mut self, at_ns: u64) {
        if self.spin_ns > 0 {
            self.due_ns = Some(at_ns + self.period_ns);
        }
    }

    /// The spin ended without a datagram.
    pub fn missed(&mut self) {
        self.due_ns = None;
    }

    /// What to do at `now_ns`, the queue empty.
    pub fn next(&self, now_ns: u64) -> Next {
        const IDLE: Duration = Duration::from_millis(5);
        match self.due_ns {
            None => Next::Park(IDLE),
            Some(due) if now_ns + self.spin_ns >= due => Next::SpinUntil(due + self.spin_ns),
            Some(due) => Next::Park(Duration::from_nanos(due - self.spin_ns - now_ns)),
        }
    }
}

/// Flags shared by the loop thread and the async side (atomics only).
#[derive(Default)]
pub struct Shared {
    /// Stop the loop.
    pub stop: Arc<AtomicBool>,
    /// The peer's Hello for the current session was accepted.
    pub hello_ok: AtomicBool,
    /// The peer's liveliness token is present.
    pub peer_alive: AtomicBool,
    /// Local e-stop requested (latched until a clear).
    pub local_estop: AtomicBool,
    /// E-stop received from the peer (latched until a local clear).
    pub remote_estop: AtomicBool,
    /// Count of local clear requests.
    pub clears: AtomicU64,
    /// After a local clear, the peer's e-stop flag is ignored until the peer's
    /// samples show it cleared too (otherwise the two latches would re-latch each
    /// other forever); a new press at the peer then latches again.
    pub peer_estop_masked: AtomicBool,
    /// The loop's e-stop state (for the async side's EStop packets).
    pub estopped: AtomicBool,
    /// The loop's current session.
    pub session: AtomicU64,
    /// Send-queue drops.
    pub tx_drops: DropCounter,
    /// Snapshot-queue drops.
    pub snap_drops: DropCounter,
    /// The data may be sent: a best-effort link to the peer exists (or none is
    /// required, `zenoh.data_link`).
    pub data_link_up: AtomicBool,
    /// Datagrams the send thread held back while it did not.
    pub held_back: AtomicU64,
    /// Datagram records dropped because the recorder's queue was full.
    pub rec_drops: DropCounter,
}

struct LoopState<C: SiteController> {
    ctrl: C,
    link: LinkSupervisor,
    ep: Option<Box<Endpoints>>,
    rx: Consumer<Datagram>,
    tx: Producer<Datagram>,
    snaps: Producer<Snapshot>,
    ep_in: Consumer<Box<Endpoints>>,
    ep_out: Producer<Box<Endpoints>>,
    shared: Arc<Shared>,
    sender: std::thread::Thread,
    wake_sender: bool,
    clears_seen: u64,
    was_lost: bool,
    rtt_us: u64,
    last_echo: u64,
    sent: u64,
    first_index: u64,
    watchdog_us: u64,
    degraded_us: u64,
    /// Every datagram in and out, for the recorder (none: not recording).
    rec: Option<Producer<RecDatagram>>,
}

fn verdict(r: Received) -> Verdict {
    match r {
        Received::Accepted => Verdict::Accepted,
        Received::CrcRejected(_) => Verdict::CrcRejected,
        Received::Malformed(_) => Verdict::Malformed,
        Received::WrongSession { .. } => Verdict::WrongSession,
        Received::UnexpectedKind(_) => Verdict::UnexpectedKind,
        Received::Duplicate { .. } => Verdict::Duplicate,
        Received::Stale { .. } => Verdict::Stale,
        Received::RefusedByBlock(_) => Verdict::RefusedByBlock,
    }
}

impl<C: SiteController> crate::rt::LoopBody for LoopState<C> {
    fn warm(&mut self) {
        self.ctrl.warm();
    }

    fn tick(&mut self, t: &TickTiming, timing: &LoopTiming) -> Flow {
        let now_us = t.start_ns / 1000;
        let sh = &*self.shared;
        let mut restarts = [0u8; 4];
        let mut nr = 0usize;
        let mut note = |code: u8| {
            if nr < restarts.len() {
                restarts[nr] = code;
                nr += 1;
            }
        };
        // A new session's endpoints are taken only when the old ones can go
        // back to the async side to be freed there (never on this thread).
        let room = self.ep.is_none() || self.ep_out.slots() > 0;
        if room && let Ok(new) = self.ep_in.pop() {
            sh.session.store(new.session, Ordering::Relaxed);
            if let Some(old) = self.ep.replace(new) {
                // Cannot fail: only this thread pushes, and there was room.
                let _ = self.ep_out.push(old);
            }
            let losses = self.link.losses;
            self.link = LinkSupervisor::new(self.watchdog_us, self.degraded_us);
            self.link.losses = losses;
            self.was_lost = false;
            self.rtt_us = 0;
            self.last_echo = 0;
            self.first_index = 0;
            self.ctrl.restart(false);
            note(RESTART);
        }
        let clears = sh.clears.load(Ordering::Acquire);
        if clears != self.clears_seen {
            self.clears_seen = clears;
            // The latches were released by the clear itself, before it was
            // counted: a press that comes after it (even before this tick)
            // stays latched.
            sh.peer_estop_masked.store(true, Ordering::Relaxed);
            self.ctrl.restart(true);
            note(RESTART_CLEAR);
        }
        self.link
            .set_hello(sh.hello_ok.load(Ordering::Acquire) && self.ep.is_some());
        self.link
            .set_peer_alive(sh.peer_alive.load(Ordering::Relaxed));
        let mut sample = None;
        let mut snap = Snapshot {
            tick: t.tick,
            t_ns: t.start_ns,
            period_ns: t.period_ns,
            deadline_misses: timing.deadline_misses,
            overruns: timing.overruns,
            margin_j: f64::NAN,
            ..Snapshot::default()
        };
        let rec = self.rec.is_some();
        match self.ep.as_deref_mut() {
            Some(ep) => {
                let mut arrived_us = now_us;
                // At most MAX_RX_PER_TICK a tick: a flood on the data key costs
                // the tick a bounded time (the full ring drops and counts the
                // rest); a backlog after a stall drains within a few ticks.
                for _ in 0..MAX_RX_PER_TICK {
                    let Ok(d) = self.rx.pop() else { break };
                    // The arrival time (stamped by the subscriber) is the receive
                    // time for the echo: the RTT then measures the path and both
                    // stacks, not the wait for the next tick.
                    let at_us = (d.at_ns / 1000).min(now_us);
                    let r = ep.rx.on_datagram(at_us, d.as_slice());
                    if rec && let Some(p) = self.rec.as_mut() {
                        let item = RecDatagram {
                            tick: t.tick,
                            verdict: verdict(r),
                            d,
                        };
                        push_or_drop(p, item, &sh.rec_drops);
                    }
                    if r == Received::Accepted {
                        self.link.on_valid_packet(now_us);
                        arrived_us = at_us;
                        if self.first_index == 0 {
                            // The peer's indices count its ticks since it started.
                            self.first_index = ep.rx.last_index();
                        }
                    }
                }
                if let Some(echo) = ep.rx.peer_echo()
                    && echo.index != self.last_echo
                    && echo.index > 0
                {
                    self.last_echo = echo.index;
                    let sent = ep.sent_us[(echo.index as usize) % SENT_RING];
                    if let Some(rtt) = echo.rtt_us(arrived_us, sent) {
                        self.rtt_us = rtt;
                    }
                }
                sample = ep.rx.tick(t.tick);
                let st = ep.rx.stats();
                snap.rx = *st;
                let span = ep
                    .rx
                    .last_index()
                    .saturating_add(1)
                    .saturating_sub(self.first_index.max(1));
                snap.lost = span.saturating_sub(st.accepted + st.stale);
                snap.session = ep.session;
                if let Some(csm) = ep.rx.csm() {
                    snap.buffer_fill = csm.fill();
                    (snap.compressions, snap.expansions) = csm.compand_events();
                }
                if let Some(wi) = ep.rx.wave_integral() {
                    snap.margin_j = (0..6)
                        .map(|d| wi.energy_received(d) - wi.energy_out(d))
                        .sum();
                }
            }
            None => {
                while let Ok(d) = self.rx.pop() {
                    if let Some(p) = self.rec.as_mut() {
                        let item = RecDatagram {
                            tick: t.tick,
                            verdict: Verdict::NoSession,
                            d,
                        };
                        push_or_drop(p, item, &sh.rec_drops);
                    }
                }
            }
        }
        let state = self.link.update(now_us);
        let lost = state == LinkState::Lost;
        if lost && !self.was_lost {
            self.ctrl.restart(false);
            note(RESTART);
        }
        self.was_lost = lost;
        let mut gated = match state {
            LinkState::Engaged | LinkState::Degraded => sample,
            _ => None,
        };
        if let Some(g) = gated.as_mut()
            && sh.peer_estop_masked.load(Ordering::Relaxed)
        {
            if g.flags.estop {
                // The peer is still stopped: stay in start-up until it clears too.
                g.flags.estop = false;
                self.ctrl.restart(false);
                note(RESTART);
            } else {
                sh.peer_estop_masked.store(false, Ordering::Relaxed);
            }
        }
        if self.ctrl.local_estop() {
            sh.local_estop.store(true, Ordering::Relaxed);
        }
        let estop =
            sh.local_estop.load(Ordering::Relaxed) || sh.remote_estop.load(Ordering::Relaxed);
        snap.link = state;
        snap.io.restarts = restarts;
        let out = self.ctrl.tick(t.tick, gated.as_ref(), estop, &mut snap);
        if let Some(ep) = self.ep.as_deref_mut()
            && sh.hello_ok.load(Ordering::Relaxed)
        {
            // Stamped when the datagram is made, after the controller: the echo
            // RTT then measures the path and both sites' stacks, not the device.
            let made_ns = monotonic_ns();
            let made_us = made_ns / 1000;
            let echo = ep.rx.echo(made_us);
            let mut d = Datagram {
                len: 0,
                at_ns: made_ns,
                bytes: [0; crate::queue::SLOT_BYTES],
            };
            if let Ok(n) = ep.tx.encode(t.tick, made_us, &out, echo, &mut d.bytes) {
                d.len = n as u16;
                ep.sent_us[((t.tick + 1) as usize) % SENT_RING] = made_us;
                if rec && let Some(p) = self.rec.as_mut() {
                    let item = RecDatagram {
                        tick: t.tick,
                        verdict: Verdict::Sent,
                        d,
                    };
                    push_or_drop(p, item, &sh.rec_drops);
                }
                if push_or_drop(&mut self.tx, d, &sh.tx_drops) {
                    self.sent += 1;
                    self.wake_sender = true;
                }
            }
        }
        sh.estopped
            .store(snap.mode == Mode::EStopped, Ordering::Relaxed);
        snap.estop = snap.mode == Mode::EStopped;
        snap.rtt_us = self.rtt_us;
        snap.link_losses = self.link.losses;
        snap.since_packet_us = self.link.age_us(now_us).unwrap_or(u64::MAX);
        snap.sent = self.sent;
        snap.send_queue_drops = sh.tx_drops.get();
        snap.compute_ns = monotonic_ns()
            .saturating_sub(t.start_ns)
            .saturating_sub(snap.device_ns);
        push_or_drop(&mut self.snaps, snap, &sh.snap_drops);
        // Last, once the tick's work is done: wake the send thread (one futex
        // wake). Earlier, the woken thread could preempt the tick on a 2-core
        // machine; a send thread pacing itself on the loop's clock instead cost
        // about 70 µs more round trip (BENCHMARKS.md, "Sites").
        if std::mem::take(&mut self.wake_sender) {
            self.sender.unpark();
        }
        Flow::Continue
    }
}

/// `[site]`: what every site's configuration shares. Defaults in brackets.
#[derive(Debug, Clone, PartialEq, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SiteSection {
    /// The cell: the pair of sites, and the `<cell>` of every key [`default`].
    pub cell: String,
    /// Prometheus endpoint address, like `127.0.0.1:9101` [none].
    pub metrics: Option<String>,
    /// Per-tick series CSV file [none].
    pub series: Option<String>,
    /// Watchdog (ms): no valid packet this long and the link is lost: the robot
    /// holds, the master's force goes, following resumes only through start-up
    /// [30].
    pub watchdog_ms: f64,
    /// The link is degraded past this packet age (ms) [10].
    pub degraded_ms: f64,
    /// Stop after this long (s), at most 10⁷ [run until SIGINT/SIGTERM].
    pub duration_s: Option<f64>,
    /// State JSON rate (Hz) [100].
    pub state_hz: f64,
    /// One progress line per second on stderr [false].
    pub progress: bool,
}

impl Default for SiteSection {
    fn default() -> Self {
        SiteSection {
            cell: "default".into(),
            metrics: None,
            series: None,
            watchdog_ms: 30.0,
            degraded_ms: 10.0,
            duration_s: None,
            state_hz: 100.0,
            progress: false,
        }
    }
}

impl SiteSection {
    /// Checks values; `Err((key, message))`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        if !crate::net::valid_cell(&self.cell) {
            return Err((
                "site.cell".into(),
                format!(
                    "site.cell must be 1–64 characters of A–Z a–z 0–9 _ -, got {:?}",
                    self.cell
                ),
            ));
        }
        if let Some(m) = &self.metrics
            && m.parse::<std::net::SocketAddr>().is_err()
        {
            return Err((
                "site.metrics".into(),
                format!("site.metrics must be an address like \"127.0.0.1:9101\", got {m:?}"),
            ));
        }
        if !(self.watchdog_ms.is_finite() && (2.0..=10_000.0).contains(&self.watchdog_ms)) {
            return Err((
                "site.watchdog_ms".into(),
                format!(
                    "site.watchdog_ms must be in [2, 10000] ms, got {}",
                    self.watchdog_ms
                ),
            ));
        }
        if !(self.degraded_ms.is_finite()
            && self.degraded_ms > 0.0
            && self.degraded_ms <= self.watchdog_ms)
        {
            return Err((
                "site.degraded_ms".into(),
                format!(
                    "site.degraded_ms must be in (0, watchdog_ms = {}] ms, got {}",
                    self.watchdog_ms, self.degraded_ms
                ),
            ));
        }
        if let Some(d) = self.duration_s {
            crate::config::check_duration("site.duration_s", d)
                .map_err(|m| ("site.duration_s".to_string(), m))?;
        }
        if !(self.state_hz.is_finite() && (1.0..=1000.0).contains(&self.state_hz)) {
            return Err((
                "site.state_hz".into(),
                format!(
                    "site.state_hz must be in [1, 1000] Hz, got {}",
                    self.state_hz
                ),
            ));
        }
        Ok(())
    }
}

/// Everything a site needs besides its controller.
#[derive(Debug, Clone)]
pub struct SiteSpec {
    /// Which site.
    pub role: Role,
    /// The cell name.
    pub cell: String,
    /// The loop.
    pub loop_cfg: LoopConfig,
    /// The Zenoh session.
    pub zenoh: ZenohSection,
    /// Metrics endpoint.
    pub metrics: Option<std::net::SocketAddr>,
    /// Per-tick series file.
    pub series: Option<PathBuf>,
    /// Our Hello.
    pub hello: Hello,
    /// What we send.
    pub ours: EndpointConfig,
    /// What the peer sends.
    pub theirs: EndpointConfig,
    /// Watchdog (µs): no valid packet this long → lost.
    pub watchdog_us: u64,
    /// Degraded threshold (µs).
    pub degraded_us: u64,
    /// Stop after this long (none: until a signal).
    pub duration: Option<Duration>,
    /// State JSON rate (Hz).
    pub state_hz: f64,
    /// Print a one-line progress to stderr every second.
    pub progress: bool,
    /// Session recording (`[record] path` set: on).
    pub record: crate::record::RecordSection,
    /// The configuration file and its text as it ran, for the recording.
    pub config_file: PathBuf,
    /// The configuration text.
    pub config_text: String,
    /// The scheme's name.
    pub scheme_name: String,
    /// Command-line overrides applied on top of the file, for the recording.
    pub overrides: String,
}

/// How a site run ended.
#[derive(Debug, Clone)]
pub struct SiteReport {
    /// The last snapshot.
    pub last: Snapshot,
    /// Loop timing.
    pub timing: LoopTiming,
    /// Snapshots received by the async side.
    pub snapshots: u64,
    /// Warnings of the real-time set-up.
    pub rt_warnings: Vec<String>,
    /// The recording's files.
    pub recorded: Vec<PathBuf>,
}

fn ctrl_packet(session: u64, index: u64, payload: Payload) -> Vec<u8> {
    let p = Packet {
        header: Header {
            flags: wire::Flags::default(),
            dof: teleop_net::endpoint::ENDPOINT_DOF,
            session,
            index,
            sent_us: monotonic_ns() / 1000,
            echo: None,
        },
        payload,
    };
    let mut buf = [0u8; wire::MAX_PACKET_LEN];
    match wire::encode(&p, &mut buf) {
        Ok(n) => buf[..n].to_vec(),
        Err(_) => Vec::new(),
    }
}

/// A random 64-bit session id (from the OS's entropy via std's hasher seed, the
/// clock and the process id), never 0.
pub fn random_session() -> u64 {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u64(monotonic_ns());
    h.write_u32(std::process::id());
    h.finish() | 1
}

enum CtrlMsg {
    Packet(Vec<u8>),
    PeerAlive(bool),
    /// A link of the transport to `zid` added or removed (on the session
    /// opened `generation`-th).
    Link {
        generation: u64,
        zid: zenoh::session::ZenohId,
        reliable: bool,
        added: bool,
    },
}

/// A Zenoh error while `what`.
fn zerr(what: &str, e: zenoh::Error) -> ShellError {
    ShellError::Zenoh(format!("{what}: {e}"))
}

/// What a site declares to its peer: the subscribers and the liveliness token.
#[derive(Clone)]
struct Interest {
    data_key: String,
    ctrl_key: String,
    token_key: String,
    alive_key: String,
    rx: Arc<SharedProducer<Datagram>>,
    ctrl: tokio::sync::mpsc::Sender<CtrlMsg>,
}

/// Held while declared; dropping it undeclares everything.
struct Declared {
    _data: zenoh::pubsub::Subscriber<()>,
    _ctrl: zenoh::pubsub::Subscriber<()>,
    _token: zenoh::liveliness::LivelinessToken,
    _alive: zenoh::pubsub::Subscriber<()>,
}

impl Interest {
    async fn declare(&self, session: &zenoh::Session) -> Result<Declared, ShellError> {
        let rxp = self.rx.clone();
        let data = session
            .declare_subscriber(self.data_key.clone())
            .callback(move |s| {
                let bytes = s.payload().to_bytes();
                rxp.push(Datagram::from_bytes(monotonic_ns(), &bytes));
            })
            .await
            .map_err(|e| zerr("subscribing to the peer's data", e))?;
        let ct = self.ctrl.clone();
        let ctrl = session
            .declare_subscriber(self.ctrl_key.clone())
            .callback(move |s| {
                let _ = ct.try_send(CtrlMsg::Packet(s.payload().to_bytes().into_owned()));
            })
            .await
            .map_err(|e| zerr("subscribing to ctrl", e))?;
        let token = session
            .liveliness()
            .declare_token(self.token_key.clone())
            .await
            .map_err(|e| zerr("declaring the liveliness token", e))?;
        let ct = self.ctrl.clone();
        let alive = session
            .liveliness()
            .declare_subscriber(self.alive_key.clone())
            .history(true)
            .callback(move |s| {
                let alive = s.kind() == zenoh::sample::SampleKind::Put;
                let _ = ct.try_send(CtrlMsg::PeerAlive(alive));
            })
            .await
            .map_err(|e| zerr("subscribing to the peer's liveliness", e))?;
        Ok(Declared {
            _data: data,
            _ctrl: ctrl,
            _token: token,
            _alive: alive,
        })
    }
}

/// How a site opens its Zenoh session and declares what it publishes and
/// subscribes to: at start, and again when the session is reopened.
#[derive(Clone)]
struct Binding {
    zenoh: ZenohSection,
    cell: String,
    data_key: String,
    ctrl_key: String,
    state_key: String,
    interest: Interest,
}

/// One open session and everything declared on it, but the data publisher
/// (the send thread holds that).
struct Bound {
    session: zenoh::Session,
    ctrl_pub: zenoh::pubsub::Publisher<'static>,
    state_pub: zenoh::pubsub::Publisher<'static>,
    _declared: Declared,
    _link_events: zenoh::session::LinkEventsListener<()>,
}

impl Binding {
    /// Opens the session (the connect plan: the reliable link first) and
    /// declares everything; link events arrive tagged with `generation`.
    async fn bind(
        &self,
        generation: u64,
    ) -> Result<(Bound, zenoh::pubsub::Publisher<'static>), ShellError> {
        let session = self.zenoh.open_site(&self.cell).await?;
        let data_pub = session
            .declare_publisher(self.data_key.clone())
            .congestion_control(CongestionControl::Drop)
            .priority(Priority::RealTime)
            .express(true)
            .reliability(Reliability::BestEffort)
            .await
            .map_err(|e| zerr("declaring the data publisher", e))?;
        let ctrl_pub = session
            .declare_publisher(self.ctrl_key.clone())
            .congestion_control(CongestionControl::Block)
            .priority(Priority::InteractiveHigh)
            .reliability(Reliability::Reliable)
            .await
            .map_err(|e| zerr("declaring the ctrl publisher", e))?;
        let state_pub = session
            .declare_publisher(self.state_key.clone())
            .congestion_control(CongestionControl::Drop)
            .priority(Priority::Data)
            .reliability(Reliability::BestEffort)
            .await
            .map_err(|e| zerr("declaring the state publisher", e))?;
        let declared = self.interest.declare(&session).await?;
        let ct = self.interest.ctrl.clone();
        let link_events = session
            .info()
            .link_events_listener()
            .history(true)
            .callback(move |e| {
                let reliable = e.link().reliability() != Some(Reliability::BestEffort);
                let added = e.kind() == zenoh::sample::SampleKind::Put;
                let _ = ct.try_send(CtrlMsg::Link {
                    generation,
                    zid: *e.link().zid(),
                    reliable,
                    added,
                });
            })
            .await
            .map_err(|e| zerr("listening for link events", e))?;
        Ok((
            Bound {
                session,
                ctrl_pub,
                state_pub,
                _declared: declared,
                _link_events: link_events,
            },
            data_pub,
        ))
    }
}

/// The links of one peer's transport, as the link events tell them.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
struct TransportLinks {
    reliable: u32,
    best_effort: u32,
    /// The transport's first link was a best-effort one and no reliable link
    /// has joined it since: what was declared on it may have been lost.
    opened_best_effort: bool,
}

impl TransportLinks {
    /// Applies one link event; true when a reliable link has just joined a
    /// transport that opened on a best-effort one. A transport whose last link
    /// goes is forgotten (`None`).
    fn apply(mut self, reliable: bool, added: bool) -> (Option<Self>, bool) {
        let fresh = self.reliable + self.best_effort == 0;
        let count = if reliable {
            &mut self.reliable
        } else {
            &mut self.best_effort
        };
        if added {
            *count += 1;
        } else {
            *count = count.saturating_sub(1);
        }
        let mut joined = false;
        if added && fresh {
            self.opened_best_effort = !reliable;
        } else if added && reliable && self.opened_best_effort {
            self.opened_best_effort = false;
            joined = true;
        }
        let left = (self.reliable + self.best_effort > 0).then_some(self);
        (left, joined)
    }
}

/// Runs a site until `duration`, SIGINT/SIGTERM or a fatal error. Must run inside a
/// multi-threaded tokio runtime (Zenoh panics in a current-thread one).
pub async fn run_site<C: SiteController>(
    spec: SiteSpec,
    ctrl: C,
) -> Result<SiteReport, ShellError> {
    let role = spec.role;
    let pose_of = ctrl.pose_of();
    let keys = CellKeys::new(&spec.cell);
    // Bind the metrics port first: a port in use is a start-up error.
    let metrics_listener = match spec.metrics {
        Some(a) => Some(crate::metrics::bind(a).await?),
        None => None,
    };
    let mut series = match &spec.series {
        Some(p) => Some(
            SeriesWriter::create(p)
                .map_err(|e| ShellError::io(format!("cannot create series {}", p.display()), e))?,
        ),
        None => None,
    };
    let recorder = match &spec.record.path {
        Some(_) => {
            let info = crate::record::SessionInfo {
                role: role.as_str().into(),
                cell: spec.cell.clone(),
                version: env!("CARGO_PKG_VERSION").into(),
                config_file: spec.config_file.display().to_string(),
                config: spec.config_text.clone(),
                overrides: spec.overrides.clone(),
                hello: crate::record::HelloInfo::new(&spec.hello, &spec.scheme_name),
                rate_hz: spec.loop_cfg.rate_hz,
                torque_limits: ctrl.torque_limits(),
                wall_offset_ns: crate::record::wall_offset_ns(),
                file_index: 0,
                boot_id: crate::record::boot_id(),
                host: crate::record::host_name(),
                driver_clamp: true,
            };
            let r = crate::record::Recorder::start(&spec.record, info)
                .map_err(|e| ShellError::Record(e.to_string()))?;
            for (from, to) in &r.set_aside {
                tracing::info!(site = role.as_str(), from = %from.display(), to = %to.display(), "an earlier session's recording was at record.path: kept, moved aside");
            }
            Some(r)
        }
        None => None,
    };
    let mut rec_events: Vec<(u64, &'static str, String)> = Vec::new();
    spec.zenoh.warn_at_start();
    let (own_key, peer_key, state_key) = match role {
        Role::Master => (&keys.m2s, &keys.s2m, &keys.state_master),
        Role::Slave => (&keys.s2m, &keys.m2s, &keys.state),
    };
    let (rx_prod, rx_cons) = crate::queue::prefaulted(1024, Datagram::from_bytes(0, &[]));
    let rx_prod = Arc::new(SharedProducer::new(rx_prod));
    let (ctrl_tx, mut ctrl_rx) = tokio::sync::mpsc::channel::<CtrlMsg>(256);
    let binding = Binding {
        zenoh: spec.zenoh.clone(),
        cell: spec.cell.clone(),
        data_key: own_key.clone(),
        ctrl_key: keys.ctrl.clone(),
        state_key: state_key.clone(),
        interest: Interest {
            data_key: peer_key.clone(),
            ctrl_key: keys.ctrl.clone(),
            token_key: format!("{}/{}", keys.alive, role.as_str()),
            alive_key: format!("{}/{}", keys.alive, role.peer().as_str()),
            rx: rx_prod.clone(),
            ctrl: ctrl_tx.clone(),
        },
    };
    // The session is opened again when its last reliable link goes, if this
    // site dials a best-effort link beside it (docs/links.md, "When the whole
    // path goes"): Zenoh would dial both at once, and a transport that opens on
    // the UDP link loses what is declared on it.
    let reopens = spec
        .zenoh
        .connect_plan()
        .map(|p| p.background && spec.zenoh.mode == "peer")
        .unwrap_or(false);
    let mut generation = 0u64;
    let (first, data_pub) = binding.bind(generation).await?;
    tracing::info!(
        site = role.as_str(),
        cell = spec.cell.as_str(),
        zid = %first.session.zid(),
        listen = ?spec.zenoh.listen,
        connect = ?spec.zenoh.connect,
        metrics = ?spec.metrics,
        rate_hz = spec.loop_cfg.rate_hz,
        "Zenoh session open"
    );
    let mut bound = Some(first);
    let mut reopening: Option<tokio::task::JoinHandle<(Bound, zenoh::pubsub::Publisher<'static>)>> =
        None;
    // The data publisher travels to the send thread (`None`: no session now).
    let (mut pub_prod, mut pub_cons) =
        RingBuffer::<Option<zenoh::pubsub::Publisher<'static>>>::new(4);
    let _ = pub_prod.push(Some(data_pub));
    let mut transports: std::collections::HashMap<zenoh::session::ZenohId, TransportLinks> =
        Default::default();

    // Queues and the loop.
    let shared = Arc::new(Shared::default());
    let (tx_prod, mut tx_cons) = crate::queue::prefaulted(1024, Datagram::from_bytes(0, &[]));
    let (snap_prod, mut snap_cons) = crate::queue::prefaulted(8192, Snapshot::default());
    let (rec_prod, mut rec_cons) = match recorder {
        Some(_) => {
            let (p, c) = crate::queue::prefaulted(8192, RecDatagram::default());
            (Some(p), Some(c))
        }
        None => (None, None),
    };
    let (mut ep_prod, ep_cons) = RingBuffer::<Box<Endpoints>>::new(4);
    let (ep_ret_prod, mut ep_ret_cons) = RingBuffer::<Box<Endpoints>>::new(8);
    let pump_stop = Arc::new(AtomicBool::new(false));
    let ps = pump_stop.clone();
    let needs_link = spec.zenoh.requires_best_effort_link();
    // A UDP link missing beside the reliable one is said once it has been
    // missing for two of Zenoh's handshake timeouts, at least 1 s: over a long
    // path (a satellite's 600 ms round trip) its handshake alone takes longer
    // than 1 s.
    let link_warn_after =
        Duration::from_millis(spec.zenoh.open_timeout_ms.saturating_mul(2).max(1000));
    shared.data_link_up.store(!needs_link, Ordering::Relaxed);
    let psh = shared.clone();
    let send_rt = crate::rt::LoopConfig {
        // Just below the loop, so the woken sender is not queued behind ordinary
        // threads (nothing when the loop runs on the normal scheduler).
        fifo_priority: (spec.loop_cfg.fifo_priority - 1).max(0),
        lock_memory: false,
        cpu: None,
        cpu_latency_us: -1, // the loop thread holds the process's request
        ..spec.loop_cfg.clone()
    };
    let period_ns = spec.loop_cfg.period_ns();
    let send_spin_ns = spec.loop_cfg.send_spin_us as u64 * 1000;
    let pump = std::thread::Builder::new()
        .name(format!("teleop-{}-send", role.as_str()))
        .spawn(move || {
            let _ = crate::rt::apply_realtime(&send_rt);
            // Spin for the next datagram only where the loop spins too (FIFO, or
            // `sleep-spin` asked for): a spinning thread on the normal scheduler
            // is preempted mid-spin.
            let spin = if send_rt.effective_wait(crate::rt::on_fifo())
                == crate::rt::WaitStrategy::SleepSpin
            {
                send_spin_ns
            } else {
                0
            };
            let mut sender = Anticipation::new(period_ns, spin);
            let mut data_pub: Option<zenoh::pubsub::Publisher<'static>> = None;
            while !ps.load(Ordering::Relaxed) {
                // A reopened session's publisher (`None` while there is none).
                while let Ok(p) = pub_cons.pop() {
                    data_pub = p;
                }
                while let Ok(d) = tx_cons.pop() {
                    sender.made(d.at_ns);
                    if let (true, Some(p)) = (psh.data_link_up.load(Ordering::Relaxed), &data_pub) {
                        let _ = p.put(d.as_slice().to_vec()).wait();
                    } else {
                        psh.held_back.fetch_add(1, Ordering::Relaxed);
                    }
                }
                match sender.next(monotonic_ns()) {
                    Next::Park(d) => std::thread::park_timeout(d),
                    Next::SpinUntil(end) => {
                        while tx_cons.is_empty() && monotonic_ns() < end {
                            std::hint::spin_loop();
                        }
                        if tx_cons.is_empty() {
                            sender.missed();
                        }
                    }
                }
            }
        })
        .map_err(|e| ShellError::Loop(format!("cannot start the send thread: {e}")))?;
    let (watchdog, degraded) = (spec.watchdog_us, spec.degraded_us);
    let mut my_session = 0u64;
    if role == Role::Master {
        my_session = random_session();
        let ep = Endpoints::new(my_session, &spec.ours, &spec.theirs).map_err(ShellError::Loop)?;
        let _ = ep_prod.push(Box::new(ep));
    }
    let state = LoopState {
        ctrl,
        link: LinkSupervisor::new(watchdog, degraded),
        ep: None,
        rx: rx_cons,
        tx: tx_prod,
        snaps: snap_prod,
        ep_in: ep_cons,
        ep_out: ep_ret_prod,
        shared: shared.clone(),
        sender: pump.thread().clone(),
        wake_sender: false,
        clears_seen: 0,
        was_lost: false,
        rtt_us: 0,
        last_echo: 0,
        sent: 0,
        first_index: 0,
        watchdog_us: watchdog,
        degraded_us: degraded,
        rec: rec_prod,
    };
    let stop = shared.stop.clone();
    // The releases' phase by role unless configured: a quarter period for the
    // operator's site, three quarters for the robot's. Two sites on one host
    // then never spin at once, and neither releases on the kernel's scheduler
    // tick, which falls on whole milliseconds of the monotonic clock (HZ 100,
    // 250 or 1000).
    let mut loop_cfg = spec.loop_cfg.clone();
    if loop_cfg.phase_us < 0 {
        let by_role = match role {
            Role::Master => loop_cfg.period_ns() / 4,
            Role::Slave => loop_cfg.period_ns() * 3 / 4,
        };
        loop_cfg.phase_us = (by_role / 1000) as i64;
    }
    let (handle, rt_warnings) = crate::rt::spawn_loop(
        &format!("teleop-{}-loop", role.as_str()),
        loop_cfg,
        stop.clone(),
        state,
    )
    .map_err(|e| ShellError::Loop(format!("cannot start the loop thread: {e}")))?;
    for w in &rt_warnings {
        tracing::warn!(site = role.as_str(), "{w}");
    }

    let mut metrics = SiteMetrics::new(&spec.cell, role);
    let registry = Arc::new(metrics.registry.clone());
    let metrics_task = metrics_listener.map(|l| tokio::spawn(crate::metrics::serve(l, registry)));

    use tokio::signal::unix::{SignalKind, signal};
    let sig = |k| signal(k).map_err(|e| ShellError::io("installing a signal handler", e));
    let mut sigint = sig(SignalKind::interrupt())?;
    let mut sigterm = sig(SignalKind::terminate())?;
    let mut sigusr1 = sig(SignalKind::user_defined1())?;
    let mut sigusr2 = sig(SignalKind::user_defined2())?;

    let mut drain = tokio::time::interval(Duration::from_millis(10));
    drain.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut hello_timer = tokio::time::interval(Duration::from_millis(250));
    let state_every = Duration::from_secs_f64(1.0 / spec.state_hz.clamp(1.0, 1000.0));
    let mut state_timer = tokio::time::interval(state_every);
    state_timer.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut progress_timer = tokio::time::interval(Duration::from_secs(1));
    let mut link_timer = tokio::time::interval(Duration::from_millis(100));
    // Since when the data wait for their link, and when that was last said.
    let mut link_wait: Option<(tokio::time::Instant, Option<tokio::time::Instant>)> = None;
    link_timer.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let deadline = spec.duration.map(|d| tokio::time::Instant::now() + d);
    let sleep_end = async move {
        match deadline {
            Some(d) => tokio::time::sleep_until(d).await,
            None => std::future::pending().await,
        }
    };
    tokio::pin!(sleep_end);
    let mut last = Snapshot::default();
    // The state stream carries each tick once: a state period that finds no
    // tick newer than the one last published waits for the next drain.
    let mut state_tick: Option<u64> = None;
    let mut state_due = false;
    let mut snapshots = 0u64;
    let mut ctrl_index = 0u64;
    let mut peer_session: u64 = 0; // slave: the session it engaged
    // Sessions whose hello was refused and logged, each once. Bounded, as is
    // the logging: anyone who may publish on the control key can send hellos
    // with ever new session ids.
    let mut refused_sessions: std::collections::HashSet<u64> = Default::default();
    let mut refusals_unlogged = 0u64;
    let mut refusal_logged_at: Option<std::time::Instant> = None;
    let mut first_hello_logged = false;
    let mut logged_link = LinkState::Connecting;
    let mut logged_losses = 0u64;
    let mut logged_mode = Mode::WaitingForStart;
    // The robot's contact-force guard, followed snapshot by snapshot.
    let mut trips = crate::snapshot::TripWatch::default();
    // The operator's site: a robot that waits for a start-up while this site
    // follows (its contact-force guard tripped, or it missed the start-up).
    let robot_waiting_said_after =
        (crate::snapshot::PEER_WAITING_WARN_S * spec.loop_cfg.rate_hz) as u64;
    let mut robot_waiting_said = false;
    let mut estop_logged = false;
    // Who is connected, by certificate: what a site can see of access control
    // (Zenoh drops a denied node's messages without a word).
    let access = spec.zenoh.access.as_ref().map(|a| a.for_cell(&spec.cell));
    let mesh_routers: Vec<String> = spec
        .zenoh
        .access
        .as_ref()
        .map(|a| a.routers.clone())
        .unwrap_or_default();
    if let Some(t) = &spec.zenoh.tls
        && let Ok(c) = t.check()
    {
        metrics.cert_expiry.set(c.cert.not_after as f64);
    }
    let mut identity_timer = tokio::time::interval(Duration::from_secs(1));
    identity_timer.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut known_transports: std::collections::HashSet<zenoh::session::ZenohId> =
        Default::default();
    let mut peer_seen_since: Option<tokio::time::Instant> = None;
    let mut never_engaged_said = false;
    let result: Result<(), ShellError> = loop {
        tokio::select! {
            _ = &mut sleep_end => break Ok(()),
            _ = sigint.recv() => { tracing::info!(site = role.as_str(), "SIGINT: stopping"); break Ok(()) }
            r = async { reopening.as_mut().expect("guarded").await }, if reopening.is_some() => {
                reopening = None;
                match r {
                    Ok((b, p)) => {
                        tracing::info!(site = role.as_str(), zid = %b.session.zid(), "Zenoh session open again");
                        rec_events.push((monotonic_ns(), "session_reopened", b.session.zid().to_string()));
                        bound = Some(b);
                        let _ = pub_prod.push(Some(p));
                    }
                    Err(e) => break Err(ShellError::Zenoh(format!("reopening the session: {e}"))),
                }
            }
            _ = sigterm.recv() => { tracing::info!(site = role.as_str(), "SIGTERM: stopping"); break Ok(()) }
            _ = sigusr1.recv() => {
                tracing::warn!(site = role.as_str(), "local e-stop (SIGUSR1): latched until cleared here (SIGUSR2)");
                rec_events.push((monotonic_ns(), "estop_request", "SIGUSR1".into()));
                shared.local_estop.store(true, Ordering::Relaxed);
            }
            _ = sigusr2.recv() => {
                tracing::warn!(site = role.as_str(), "local e-stop clear (SIGUSR2): restarting through start-up");
                rec_events.push((monotonic_ns(), "clear_request", "SIGUSR2".into()));
                // The peer's e-stop masked, the latches released, then the
                // clear counted: the loop restarts on the count; an EStop
                // packet from the peer in between does not latch again, and a
                // press after this line does, whatever the loop has seen.
                shared.peer_estop_masked.store(true, Ordering::Release);
                shared.remote_estop.store(false, Ordering::Release);
                shared.local_estop.store(false, Ordering::Release);
                shared.clears.fetch_add(1, Ordering::AcqRel);
                estop_logged = false;
            }
            msg = ctrl_rx.recv() => {
                let Some(msg) = msg else { continue };
                match msg {
                    CtrlMsg::Link { generation: g, zid, reliable, added } => {
                        if g != generation { continue; }
                        let (left, joined) =
                            transports.get(&zid).copied().unwrap_or_default().apply(reliable, added);
                        match left {
                            Some(t) => { transports.insert(zid, t); }
                            None => { transports.remove(&zid); }
                        }
                        // The last best-effort link went: Zenoh now sends the data on
                        // whatever link is left (TCP). Held back at once, not at the
                        // next poll of the links, 100 ms of samples later.
                        if needs_link && !reliable && !added
                            && !transports.values().any(|t| t.best_effort > 0)
                            && shared.data_link_up.swap(false, Ordering::Relaxed)
                        {
                            tracing::info!(site = role.as_str(), "the best-effort (UDP) link to the peer closed: the data are held back until it is up again");
                        }
                        if joined {
                            metrics.opened_best_effort.inc();
                            rec_events.push((monotonic_ns(), "opened_best_effort", zid.to_string()));
                            tracing::warn!(site = role.as_str(), peer = %zid, "the transport to a peer opened on its best-effort (UDP) link: what was declared before the reliable link joined may be lost (the peer's liveliness, its subscriptions); the site that dials both links reopens its session when the reliable one goes, so it comes back first");
                        }
                        let reliable_left = transports.values().any(|t| t.reliable > 0);
                        if reopens && reliable && !added && !reliable_left && reopening.is_none()
                            && let Some(old) = bound.take()
                        {
                            generation += 1;
                            transports.clear();
                            let _ = pub_prod.push(None);
                            shared.data_link_up.store(!needs_link, Ordering::Relaxed);
                            // The closed session's subscribers say nothing more: the
                            // peer is gone for this site until the new one sees it.
                            let _ = ctrl_tx.try_send(CtrlMsg::PeerAlive(false));
                            metrics.reopened.inc();
                            rec_events.push((monotonic_ns(), "session_reopening", String::new()));
                            tracing::warn!(site = role.as_str(), "the reliable link is gone: closing the Zenoh session and opening it again, the reliable link first (Zenoh would dial every link at once)");
                            let b = binding.clone();
                            let g = generation;
                            let site = role.as_str();
                            reopening = Some(tokio::spawn(async move {
                                let since = tokio::time::Instant::now();
                                let _ = old.session.close().await;
                                drop(old);
                                let mut attempt = 0u64;
                                loop {
                                    attempt += 1;
                                    match b.bind(g).await {
                                        Ok(x) => break x,
                                        Err(e) => {
                                            let waited_s = since.elapsed().as_secs();
                                            tracing::warn!(site, attempt, waited_s, "reopening the Zenoh session: {e}; trying again");
                                            tokio::time::sleep(Duration::from_millis(500)).await;
                                        }
                                    }
                                }
                            }));
                        }
                    }
                    CtrlMsg::PeerAlive(alive) => {
                        let was = shared.peer_alive.swap(alive, Ordering::Relaxed);
                        if was != alive {
                            tracing::info!(site = role.as_str(), peer = role.peer().as_str(), alive, "peer liveliness");
                            rec_events.push((monotonic_ns(), "peer_alive", alive.to_string()));
                        }
                        if !alive {
                            shared.hello_ok.store(false, Ordering::Release);
                            if role == Role::Master {
                                // A new session when the slave comes back: its indices restart.
                                // Only once the loop has its endpoints: a session
                                // id with none would refuse every packet.
                                let next = random_session();
                                if let Ok(ep) = Endpoints::new(next, &spec.ours, &spec.theirs)
                                    && ep_prod.push(Box::new(ep)).is_ok()
                                {
                                    my_session = next;
                                }
                            }
                        }
                    }
                    CtrlMsg::Packet(bytes) => {
                        let Ok(p) = wire::decode(&bytes) else {
                            metrics.ctrl_refused.inc();
                            continue;
                        };
                        match p.payload {
                            Payload::Hello(_) => {
                                // Our own Hellos come back on the same key: only the peer's matter.
                                let from_peer = match role {
                                    Role::Master => p.header.index & 1 == 0,
                                    Role::Slave => p.header.index & 1 == 1,
                                };
                                if !from_peer { continue; }
                                match wire::check_hello(&spec.hello, spec.ours_dof(), &p) {
                                    Ok(()) => match role {
                                        Role::Master => {
                                            if p.header.session == my_session && !shared.hello_ok.load(Ordering::Relaxed) {
                                                tracing::info!(site = "master", session = format!("{my_session:016x}"), "slave's hello accepted: engaging");
                                                rec_events.push((monotonic_ns(), "hello_accepted", format!("{my_session:016x}")));
                                                shared.hello_ok.store(true, Ordering::Release);
                                            } else if p.header.session != my_session {
                                                metrics.hello_refused.with_label_values(&["other_session"]).inc();
                                            }
                                        }
                                        Role::Slave => {
                                            let s = p.header.session;
                                            if s != peer_session {
                                                match Endpoints::new(s, &spec.ours, &spec.theirs) {
                                                    Ok(ep) => {
                                                        if ep_prod.push(Box::new(ep)).is_ok() {
                                                            tracing::info!(site = "slave", session = format!("{s:016x}"), "master's hello accepted: engaging");
                                                            rec_events.push((monotonic_ns(), "hello_accepted", format!("{s:016x}")));
                                                            peer_session = s;
                                                            shared.hello_ok.store(true, Ordering::Release);
                                                        }
                                                    }
                                                    Err(e) => tracing::error!(site = "slave", "cannot build endpoints: {e}"),
                                                }
                                            }
                                            ctrl_index += 2;
                                            let reply = ctrl_packet(s, ctrl_index, Payload::Hello(spec.hello));
                                            if let Some(b) = &bound { let _ = b.ctrl_pub.put(reply).await; }
                                        }
                                    },
                                    Err(m) => {
                                        metrics.hello_refused.with_label_values(&["mismatch"]).inc();
                                        if refused_sessions.len() >= MAX_REFUSED_SESSIONS {
                                            refused_sessions.clear();
                                        }
                                        if refused_sessions.insert(p.header.session) {
                                            let quiet = refusal_logged_at.is_some_and(|t| t.elapsed() < Duration::from_secs(1));
                                            if quiet {
                                                refusals_unlogged += 1;
                                            } else {
                                                let more = std::mem::take(&mut refusals_unlogged);
                                                refusal_logged_at = Some(std::time::Instant::now());
                                                tracing::error!(site = role.as_str(), session = format!("{:016x}", p.header.session), unlogged_since = more, "refusing the {}'s hello: {m}", role.peer().as_str());
                                                rec_events.push((monotonic_ns(), "hello_refused", format!("{:016x}: {m} ({more} more sessions refused before, not logged)", p.header.session)));
                                            }
                                        }
                                        if role == Role::Slave {
                                            ctrl_index += 2;
                                            let reply = ctrl_packet(p.header.session, ctrl_index, Payload::Hello(spec.hello));
                                            if let Some(b) = &bound { let _ = b.ctrl_pub.put(reply).await; }
                                        }
                                    }
                                }
                            }
                            Payload::EStop(reason) => {
                                let current = shared.session.load(Ordering::Relaxed);
                                if p.header.session == current && current != 0 {
                                    let from_peer = match role {
                                        Role::Master => p.header.index & 1 == 0,
                                        Role::Slave => p.header.index & 1 == 1,
                                    };
                                    if from_peer
                                        && !shared.peer_estop_masked.load(Ordering::Relaxed)
                                        && !shared.remote_estop.swap(true, Ordering::Relaxed)
                                    {
                                        tracing::warn!(site = role.as_str(), reason = reason.0, "e-stop from the {}: latched until cleared here", role.peer().as_str());
                                        rec_events.push((monotonic_ns(), "estop_from_peer", format!("reason {}", reason.0)));
                                    }
                                } else {
                                    metrics.ctrl_refused.inc();
                                }
                            }
                            _ => metrics.ctrl_refused.inc(),
                        }
                    }
                }
            }
            _ = hello_timer.tick() => {
                if role == Role::Master {
                    // Until engaged every 250 ms, then every second.
                    let engaged = shared.hello_ok.load(Ordering::Relaxed);
                    if !engaged || ctrl_index.is_multiple_of(8) {
                        if !first_hello_logged {
                            tracing::info!(site = "master", session = format!("{my_session:016x}"), "sending hello");
                            first_hello_logged = true;
                        }
                        let pkt = ctrl_packet(my_session, ctrl_index * 2 + 1, Payload::Hello(spec.hello));
                        if let Some(b) = &bound { let _ = b.ctrl_pub.put(pkt).await; }
                    }
                    ctrl_index += 1;
                }
                if shared.estopped.load(Ordering::Relaxed) && shared.local_estop.load(Ordering::Relaxed) {
                    let s = shared.session.load(Ordering::Relaxed);
                    let idx = match role { Role::Master => ctrl_index * 2 + 1, Role::Slave => { ctrl_index += 2; ctrl_index } };
                    let pkt = ctrl_packet(s, idx, Payload::EStop(EStopReason::OPERATOR));
                    if let Some(b) = &bound { let _ = b.ctrl_pub.put(pkt).await; }
                }
            }
            _ = drain.tick() => {
                while let Ok(old) = ep_ret_cons.pop() { drop(old); }
                let mut batch = crate::record::Batch::default();
                while let Ok(s) = snap_cons.pop() {
                    let s = with_pose(&pose_of, s);
                    metrics.observe(&s);
                    if let Some(w) = series.as_mut() && w.row(&s).is_err() {
                        tracing::error!(site = role.as_str(), "cannot write the series file; series stopped");
                        series = None;
                    }
                    if recorder.is_some() {
                        batch.snaps.push(s);
                    }
                    if s.peer_waiting_ticks == 0 {
                        robot_waiting_said = false;
                    } else if s.peer_waiting_ticks >= robot_waiting_said_after && !robot_waiting_said {
                        tracing::warn!(site = role.as_str(), "the robot has not followed for 2 s while this site follows (its own safety stopped it, e.g. its contact-force guard): press and release the button to start up again");
                        rec_events.push((monotonic_ns(), "peer_not_following", "2 s".into()));
                        robot_waiting_said = true;
                    }
                    match trips.observe(&s) {
                        Some(Trip::Started { force_n }) => {
                            tracing::warn!(site = role.as_str(), force_n = format!("{force_n:.1}"), "contact force over supervisor.contact_force_max_n: the arm yields, then holds; it follows again after the operator's start-up (press and release the button)");
                        }
                        Some(Trip::Ended { peak_n, ticks, to }) => {
                            let ms = ticks as f64 * 1e3 / spec.loop_cfg.rate_hz;
                            tracing::info!(site = role.as_str(), peak_force_n = format!("{peak_n:.1}"), yielded_ms = format!("{ms:.0}"), to = mode_name(to), "contact-force guard: the yield ended");
                            rec_events.push((monotonic_ns(), "force_limit_end", format!("peak {peak_n:.1} N, {ms:.0} ms, to {}", mode_name(to))));
                        }
                        None => {}
                    }
                    last = s;
                    snapshots += 1;
                }
                if recorder.is_none() {
                    // Kept only for a recording.
                    rec_events.clear();
                }
                if let Some(r) = recorder.as_ref() {
                    if let Some(c) = rec_cons.as_mut() {
                        while let Ok(d) = c.pop() { batch.datagrams.push(d); }
                    }
                    batch.events = std::mem::take(&mut rec_events);
                    batch.snapshots_dropped = shared.snap_drops.get();
                    batch.datagrams_dropped = shared.rec_drops.get();
                    r.send(batch);
                    metrics.observe_recorder(&r.counters, shared.snap_drops.get(), shared.rec_drops.get());
                }
                metrics.set_latest(&last);
                if state_due && snapshots > 0 && state_tick != Some(last.tick) {
                    state_due = false;
                    state_tick = Some(last.tick);
                    let doc = state_json(role, &spec.cell, &last);
                    if let Some(b) = &bound { let _ = b.state_pub.put(doc.to_string()).encoding(zenoh::bytes::Encoding::APPLICATION_JSON).await; }
                }
                metrics.rx_queue_drops.set(rx_prod.drops.get() as i64);
                metrics.snapshot_drops.set(shared.snap_drops.get() as i64);
                metrics.data_link_up.set(shared.data_link_up.load(Ordering::Relaxed) as i64);
                metrics.held_back.set(shared.held_back.load(Ordering::Relaxed) as i64);
                // Engaged ⇄ degraded flips are frequent on a jittery path: counted in the
                // metrics, not logged. Losses are counted on the loop, so a short one
                // between two drains is still logged.
                if last.link_losses > logged_losses {
                    tracing::warn!(site = role.as_str(), losses = last.link_losses, "link lost (no valid packet within the watchdog): holding, start-up needed");
                    logged_losses = last.link_losses;
                }
                let up = |l: LinkState| matches!(l, LinkState::Engaged | LinkState::Degraded);
                if up(last.link) != up(logged_link) {
                    tracing::info!(site = role.as_str(), from = logged_link.as_str(), to = last.link.as_str(), "link state");
                    logged_link = last.link;
                }
                if last.mode != logged_mode {
                    tracing::info!(site = role.as_str(), from = mode_name(logged_mode), to = mode_name(last.mode), "mode");
                    logged_mode = last.mode;
                }
                if last.estop && !estop_logged {
                    tracing::warn!(site = role.as_str(), "e-stop latched");
                    estop_logged = true;
                }
            }
            _ = link_timer.tick(), if needs_link => {
                // (a link to any peer, a best-effort one among them)
                let (linked, up) = match &bound {
                    Some(b) => b.session.info().links().await.fold((false, false), |(_, be), l| {
                        (true, be || l.reliability() == Some(Reliability::BestEffort))
                    }),
                    None => (false, false),
                };
                let was = shared.data_link_up.swap(up, Ordering::Relaxed);
                if up && !was {
                    tracing::info!(site = role.as_str(), "a best-effort (UDP) link to the peer is up: the data flow");
                }
                if up || !linked {
                    // With no link to a peer at all there is no UDP link to miss:
                    // the link state (connecting, lost) and the reopening say so.
                    link_wait = None;
                } else {
                    // A reliable link and no best-effort one beside it: said once the
                    // wait has lasted `link_warn_after`, then every 10 s while it lasts.
                    let now = tokio::time::Instant::now();
                    let (since, logged) = link_wait.get_or_insert((now, None));
                    if now - *since >= link_warn_after
                        && logged.is_none_or(|t: tokio::time::Instant| now - t >= Duration::from_secs(10))
                    {
                        *logged = Some(now);
                        let waited_s = (now - *since).as_secs();
                        tracing::warn!(site = role.as_str(), waited_s, "a reliable link to the peer and no best-effort (UDP) link beside it yet: the data are held back rather than sent on the reliable link (a UDP endpoint tagged ?prio=1-1;rel=0 carries them; zenoh.data_link = \"any\" sends them on whatever link exists)");
                    }
                }
            }
            _ = identity_timer.tick() => {
                let mut counts = [0i64; crate::security::PeerIdentity::ALL.len()];
                let mut now_transports = std::collections::HashSet::new();
                let mut peer_connected = false;
                let links: Vec<zenoh::session::Link> = match &bound {
                    Some(b) => b.session.info().links().await.collect(),
                    None => Vec::new(),
                };
                for l in links {
                    let cn = l.auth_identifier();
                    let id = match &access {
                        Some(a) => a.classify(cn, &mesh_routers),
                        None if cn.is_none() => crate::security::PeerIdentity::None,
                        // Without [zenoh.access] any certificate of our CA is let in.
                        None => crate::security::PeerIdentity::Unknown,
                    };
                    counts[crate::security::PeerIdentity::ALL.iter().position(|p| *p == id).unwrap_or(0)] += 1;
                    let zid = *l.zid();
                    let paired = matches!(
                        (role, id),
                        (Role::Master, crate::security::PeerIdentity::Slave)
                            | (Role::Slave, crate::security::PeerIdentity::Master)
                            | (_, crate::security::PeerIdentity::Router)
                    ) || (access.is_none() && spec.zenoh.mode == "client");
                    peer_connected |= paired;
                    if now_transports.insert(zid)
                        && !known_transports.contains(&zid)
                        && access.is_some()
                        && id == crate::security::PeerIdentity::Unknown
                    {
                        metrics.unknown_identity.inc();
                        tracing::warn!(site = role.as_str(), zid = %zid, cn = cn.unwrap_or(""), "a node with a certificate this cell does not name connected: access control drops its messages");
                    }
                }
                known_transports = now_transports;
                for (reason, n) in crate::logging::handshake_failures() {
                    metrics.failed_handshakes.with_label_values(&[reason]).set(n as i64);
                }
                for (p, n) in crate::security::PeerIdentity::ALL.iter().zip(counts) {
                    metrics.peer_links.with_label_values(&[p.as_str()]).set(n);
                }
                let engaged = shared.hello_ok.load(Ordering::Relaxed);
                if peer_connected && !engaged {
                    let now = tokio::time::Instant::now();
                    let since = *peer_seen_since.get_or_insert(now);
                    if now - since >= Duration::from_secs(10) && !never_engaged_said {
                        never_engaged_said = true;
                        metrics.never_engaged.inc();
                        tracing::warn!(site = role.as_str(), "connected to the {}'s side for 10 s without engaging: check that both sites name each other in [zenoh.access] (Zenoh's access control drops denied messages silently) and that their configurations match", role.peer().as_str());
                    }
                } else {
                    peer_seen_since = None;
                    if engaged {
                        never_engaged_said = false;
                    }
                }
            }
            _ = state_timer.tick() => {
                if snapshots > 0 && state_tick != Some(last.tick) {
                    state_due = false;
                    state_tick = Some(last.tick);
                    let doc = state_json(role, &spec.cell, &last);
                    if let Some(b) = &bound { let _ = b.state_pub.put(doc.to_string()).encoding(zenoh::bytes::Encoding::APPLICATION_JSON).await; }
                } else {
                    state_due = true;
                }
            }
            _ = progress_timer.tick(), if spec.progress => {
                let l = &last;
                let loss = if l.rx.accepted + l.lost > 0 { 100.0 * l.lost as f64 / (l.rx.accepted + l.lost) as f64 } else { 0.0 };
                eprintln!("{}: t {:.1} s  link {}  mode {}  rtt {:.1} ms  loss {:.1} %  fill {:.2}  err {:.2} cm  force {:.2} N  E {:.4} J",
                    role.as_str(), l.tick as f64 / spec.loop_cfg.rate_hz, l.link.as_str(), mode_name(l.mode), l.rtt_us as f64 / 1000.0, loss, l.buffer_fill,
                    norm3(&l.tracking_error), norm3(&l.force), l.port_energy_j);
            }
        }
    };
    stop.store(true, Ordering::Relaxed);
    let timing = handle.join().unwrap_or_default();
    pump_stop.store(true, Ordering::Relaxed);
    pump.thread().unpark();
    let _ = pump.join();
    let mut batch = crate::record::Batch::default();
    while let Ok(s) = snap_cons.pop() {
        let s = with_pose(&pose_of, s);
        metrics.observe(&s);
        if let Some(w) = series.as_mut() {
            let _ = w.row(&s);
        }
        if recorder.is_some() {
            batch.snaps.push(s);
        }
        last = s;
        snapshots += 1;
    }
    let mut recorded = Vec::new();
    if let Some(r) = recorder {
        if let Some(c) = rec_cons.as_mut() {
            while let Ok(d) = c.pop() {
                batch.datagrams.push(d);
            }
        }
        batch.events = std::mem::take(&mut rec_events);
        batch.snapshots_dropped = shared.snap_drops.get();
        batch.datagrams_dropped = shared.rec_drops.get();
        match r.finish_with(batch) {
            Ok(files) => {
                for f in &files {
                    tracing::info!(site = role.as_str(), file = %f.display(), "recording written");
                }
                recorded = files;
            }
            Err(e) => tracing::error!(site = role.as_str(), "the recording is incomplete: {e}"),
        }
    }
    if let Some(w) = series.as_mut() {
        w.flush()
            .map_err(|e| ShellError::io("flushing the series file", e))?;
    }
    if let Some(t) = metrics_task {
        t.abort();
    }
    if let Some(t) = reopening.take() {
        t.abort();
    }
    if let Some(b) = bound.take() {
        let _ = b.session.close().await;
    }
    result?;
    Ok(SiteReport {
        last,
        timing,
        snapshots,
        rt_warnings,
        recorded,
    })
}

impl SiteSpec {
    fn ours_dof(&self) -> u8 {
        teleop_net::endpoint::ENDPOINT_DOF
    }
}

fn norm3(v: &[f64; 6]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// The state document published on `teleop/<cell>/state` (slave) and
/// `teleop/<cell>/state/master` (master); the README documents every field.
pub fn state_json(role: Role, cell: &str, s: &Snapshot) -> serde_json::Value {
    let loss = if s.rx.accepted + s.lost > 0 {
        s.lost as f64 / (s.rx.accepted + s.lost) as f64
    } else {
        0.0
    };
    let finite = |x: f64| {
        if x.is_finite() {
            json!(x)
        } else {
            serde_json::Value::Null
        }
    };
    json!({
        "site": role.as_str(),
        "cell": cell,
        "tick": s.tick,
        "t_ns": s.t_ns,
        "mode": mode_name(s.mode),
        "link": s.link.as_str(),
        "session": format!("{:016x}", s.session),
        "estop": s.estop,
        "rtt_ms": s.rtt_us as f64 / 1000.0,
        "since_packet_ms": if s.since_packet_us == u64::MAX { serde_json::Value::Null } else { json!(s.since_packet_us as f64 / 1000.0) },
        "packets": {
            "sent": s.sent,
            "received": s.rx.datagrams,
            "accepted": s.rx.accepted,
            "lost": s.lost,
            "refused": s.rx.refused(),
        },
        "loss": loss,
        "buffer_fill": s.buffer_fill,
        "port_energy_j": s.port_energy_j,
        "passivity_margin_j": finite(s.margin_j),
        "pose": s.pose,
        "force": s.force,
        "tracking_error": s.tracking_error,
        "contact": s.contact,
        "deadline_misses": s.deadline_misses,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const US: u64 = 1_000;

    #[test]
    fn the_send_thread_spins_only_around_the_next_datagram_once_they_flow() {
        let mut a = Anticipation::new(MS, 50 * US);
        // Nothing sent yet: woken by the tick.
        assert_eq!(a.next(0), Next::Park(Duration::from_millis(5)));
        a.made(10 * MS);
        // Due at 11 ms: park until 50 µs before it, then spin until 50 µs after.
        assert_eq!(
            a.next(10 * MS + 20 * US),
            Next::Park(Duration::from_micros(930))
        );
        assert_eq!(
            a.next(11 * MS - 50 * US),
            Next::SpinUntil(11 * MS + 50 * US)
        );
        assert_eq!(
            a.next(11 * MS - 10 * US),
            Next::SpinUntil(11 * MS + 50 * US)
        );
        // It came (made a little late): the next is due a period after it.
        a.made(11 * MS + 7 * US);
        assert_eq!(
            a.next(11 * MS + 8 * US),
            Next::Park(Duration::from_micros(949))
        );
        // It did not come: back to being woken, until one comes again.
        a.missed();
        assert_eq!(
            a.next(12 * MS + 60 * US),
            Next::Park(Duration::from_millis(5))
        );
        a.made(15 * MS);
        assert_eq!(a.next(16 * MS - 1), Next::SpinUntil(16 * MS + 50 * US));
    }

    #[test]
    fn without_a_spin_the_send_thread_is_only_woken() {
        let mut a = Anticipation::new(MS, 0);
        a.made(10 * MS);
        assert_eq!(
            a.next(11 * MS - 10 * US),
            Next::Park(Duration::from_millis(5))
        );
        // A spin is kept to a quarter period each side of the due time: a
        // 10 kHz loop asking for 500 µs spins from 25 µs before to 25 µs after,
        // half of each period.
        let mut a = Anticipation::new(100 * US, 500 * US);
        a.made(0);
        assert_eq!(a.next(40 * US), Next::Park(Duration::from_micros(35)));
        assert_eq!(a.next(75 * US), Next::SpinUntil(125 * US));
    }

    #[test]
    fn a_transport_that_opens_on_the_best_effort_link_is_told_when_a_reliable_one_joins() {
        let t = TransportLinks::default();
        // Opened on TCP, then UDP joins: nothing to say.
        let (t1, j) = t.apply(true, true);
        assert!(!j);
        let (t1, j) = t1.unwrap().apply(false, true);
        assert!(!j && !t1.unwrap().opened_best_effort);
        // Opened on UDP: TCP joining is the moment to say so, once.
        let (u, j) = t.apply(false, true);
        assert!(!j && u.unwrap().opened_best_effort);
        let (u, j) = u.unwrap().apply(true, true);
        assert!(j);
        let (u, j) = u.unwrap().apply(true, false);
        assert!(!j);
        let (u, j) = u.unwrap().apply(true, true);
        assert!(!j, "said once per transport");
        // The last link going forgets the transport; the next one starts afresh.
        let (u, _) = u.unwrap().apply(true, false);
        let (u, _) = u.unwrap().apply(false, false);
        assert_eq!(u, None);
        let (again, _) = TransportLinks::default().apply(false, true);
        assert!(again.unwrap().opened_best_effort);
        // A removal never underflows.
        let (x, _) = TransportLinks::default().apply(true, false);
        assert_eq!(x, None);
    }
}
