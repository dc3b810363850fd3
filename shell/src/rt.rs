//! The real-time loop: one OS thread per site, released every period on the
//! monotonic clock, running the site's tick body.
//!
//! Timing: tick k is released at t₀ + k·T (absolute deadlines, no drift). The
//! wait strategy ([`WaitStrategy`]) is configuration:
//! - `sleep`: `clock_nanosleep(TIMER_ABSTIME)` to the release time;
//! - `sleep-spin`: sleep to `spin_us` before the release, then spin on the clock;
//! - `auto` (the default): `sleep-spin` under SCHED_FIFO, `sleep` otherwise.
//!
//! The loop and send threads run with a timer slack of 1 ns (`timer_slack_ns`):
//! Linux's default 50 µs slack on ordinary threads shows directly as jitter.
//!
//! A tick whose body ends after the next release is a **deadline miss**; a tick
//! released more than one whole period late is an **overrun**, and the schedule is
//! re-anchored at the last release time of its phase before now (ticks are never
//! run in a burst to catch up: the controllers assume one period per tick). Both are counted in [`LoopTiming`] and reach the
//! metrics through the tick snapshots.
//!
//! Privileges: SCHED_FIFO, `mlockall` and CPU affinity are applied on the loop
//! thread when configured and when the process may; each failure becomes one
//! warning (returned to the caller to log once), never an error: the loop then
//! runs as an ordinary thread. The default is SCHED_FIFO priority 10 with a
//! 50 µs spin before each release: on this project's 2-core machine, with both
//! sites and the relay running, that gave the lowest jitter and compute tails,
//! and an ordinary thread's wake-ups were no later than with the plain `sleep`
//! (BENCHMARKS.md, "Sites"); a spin is bounded to `spin_us` per period, so a
//! FIFO loop uses at most 5 % of a core at 1 kHz and cannot starve the machine.
//!
//! The loop itself allocates nothing, takes no lock and logs nothing.

use crate::clock::{monotonic_ns, sleep_until_ns};
use serde::Deserialize;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// How the loop waits for its next release.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum WaitStrategy {
    /// `sleep-spin` when the loop got SCHED_FIFO, else `sleep`: a spinning
    /// thread on the normal scheduler is preempted mid-spin and does worse than
    /// sleeping (BENCHMARKS.md, "Sites").
    #[default]
    Auto,
    /// Sleep to the release time (absolute `clock_nanosleep`).
    Sleep,
    /// Sleep to `spin_us` before the release, then spin.
    SleepSpin,
}

/// `[loop]`: the real-time loop's settings. Defaults in brackets.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoopConfig {
    /// Fast-loop rate (Hz), 100 ..= 10 000 [1000].
    pub rate_hz: f64,
    /// Wait strategy: `auto`, `sleep` or `sleep-spin` [`auto`].
    pub wait: WaitStrategy,
    /// Spin time before each release for `sleep-spin` (µs), 0 ..= 500 [50].
    pub spin_us: u32,
    /// SCHED_FIFO priority 1 ..= 99, or 0 for the normal scheduler; without the
    /// privilege the loop warns once and runs on the normal scheduler [10].
    pub fifo_priority: i32,
    /// Lock the process's memory (`mlockall`) [false].
    pub lock_memory: bool,
    /// Pin the loop thread to this CPU [none].
    pub cpu: Option<usize>,
    /// The loop and send threads' timer slack (ns), 1 ..= 1 000 000: how late
    /// the kernel may wake a sleep to batch timers. Linux gives ordinary threads
    /// 50 000 (50 µs), which shows directly as loop jitter [1].
    pub timer_slack_ns: u64,
    /// The send thread's spin (µs), 0 ..= 500: once the datagrams flow, the send
    /// thread wakes this long before the next one is due and spins until the
    /// tick hands it over, instead of being woken by the tick (a woken thread on
    /// an idle virtual CPU starts tens of µs later); 0: woken only. Only when the
    /// loop waits with `sleep-spin`; at most a quarter period each side of the
    /// due time [20].
    pub send_spin_us: u32,
    /// In the spin before each release (`sleep-spin` only), run the next tick's
    /// slow-rate work (the 200 Hz Jacobians) once on the last reading and
    /// discard it, so the tick finds that code and data in the caches
    /// ([`LoopBody::warm`]); only when the thread wakes at least 15 µs before
    /// the release, so never with `spin_us` below 15 [true].
    pub warm: bool,
    /// CPU latency QoS request held while the loop runs (µs), -1 ..= 100 000:
    /// the longest wake-up from an idle state the kernel may then use on any
    /// CPU (`/dev/cpu_dma_latency`, as `cyclictest` holds it). 0 keeps idle CPUs
    /// polling instead of halting, so a sleeping loop wakes without leaving a
    /// halted (virtual) CPU first; the price is idle CPUs busy-waiting while the
    /// site runs. -1: no request. Needs root (the device is 0600); without, one
    /// warning [0].
    pub cpu_latency_us: i32,
    /// Where in the period the releases fall (µs on the monotonic clock, the
    /// releases at k·T + phase), 0 ..< the period, or -1: by the site's role,
    /// a quarter period for the operator's site and three quarters for the
    /// robot's. Two sites on one host then never spin for their releases at the
    /// same time while `spin_us` is at most half a period (on a 2-CPU machine
    /// overlapping spins left one loop waiting for a CPU whenever the other CPU
    /// was in kernel code), and neither releases on the kernel's scheduler
    /// tick, which falls on whole milliseconds (BENCHMARKS.md, "Two loops out
    /// of phase") [-1].
    pub phase_us: i64,
}

impl Default for LoopConfig {
    fn default() -> Self {
        LoopConfig {
            rate_hz: 1000.0,
            wait: WaitStrategy::Auto,
            spin_us: 50,
            fifo_priority: 10,
            lock_memory: false,
            cpu: None,
            timer_slack_ns: 1,
            send_spin_us: 20,
            warm: true,
            cpu_latency_us: 0,
            phase_us: -1,
        }
    }
}

impl LoopConfig {
    /// Checks ranges; `Err((key, message))` names the key under `[loop]`.
    pub fn validate(&self) -> Result<(), (String, String)> {
        if !(self.rate_hz.is_finite() && (100.0..=10_000.0).contains(&self.rate_hz)) {
            return Err((
                "loop.rate_hz".into(),
                format!(
                    "loop.rate_hz must be in [100, 10000] Hz, got {}",
                    self.rate_hz
                ),
            ));
        }
        if self.spin_us > 500 {
            return Err((
                "loop.spin_us".into(),
                format!("loop.spin_us must be in [0, 500] µs, got {}", self.spin_us),
            ));
        }
        if self.send_spin_us > 500 {
            return Err((
                "loop.send_spin_us".into(),
                format!(
                    "loop.send_spin_us must be in [0, 500] µs, got {}",
                    self.send_spin_us
                ),
            ));
        }
        if let Some(cpu) = self.cpu
            && cpu >= libc::CPU_SETSIZE as usize
        {
            return Err((
                "loop.cpu".into(),
                format!(
                    "loop.cpu must be a CPU number below {}, got {cpu}",
                    libc::CPU_SETSIZE
                ),
            ));
        }
        if !(0..=99).contains(&self.fifo_priority) {
            return Err((
                "loop.fifo_priority".into(),
                format!(
                    "loop.fifo_priority must be 0 (off) or 1..=99, got {}",
                    self.fifo_priority
                ),
            ));
        }
        if !(-1..=100_000).contains(&self.cpu_latency_us) {
            return Err((
                "loop.cpu_latency_us".into(),
                format!(
                    "loop.cpu_latency_us must be -1 (no request) or in [0, 100000] µs, got {}",
                    self.cpu_latency_us
                ),
            ));
        }
        let period_us = 1e6 / self.rate_hz;
        if self.phase_us != -1 && !(self.phase_us >= 0 && (self.phase_us as f64) < period_us) {
            return Err((
                "loop.phase_us".into(),
                format!(
                    "loop.phase_us must be -1 (by role) or in [0, {}) µs (one period), got {}",
                    period_us.ceil(),
                    self.phase_us
                ),
            ));
        }
        if !(1..=1_000_000).contains(&self.timer_slack_ns) {
            return Err((
                "loop.timer_slack_ns".into(),
                format!(
                    "loop.timer_slack_ns must be in [1, 1000000] ns, got {}",
                    self.timer_slack_ns
                ),
            ));
        }
        Ok(())
    }

    /// The period in nanoseconds.
    pub fn period_ns(&self) -> u64 {
        (1e9 / self.rate_hz).round() as u64
    }

    /// The releases' phase in the period (ns), `by_role_ns` where `phase_us`
    /// is -1.
    pub fn phase_ns(&self, by_role_ns: u64) -> u64 {
        let p = if self.phase_us < 0 {
            by_role_ns
        } else {
            (self.phase_us as u64).saturating_mul(1000)
        };
        p % self.period_ns().max(1)
    }

    /// The wait strategy the loop thread uses once its real-time settings are
    /// applied (`auto` resolved with `fifo`: the thread got SCHED_FIFO).
    pub fn effective_wait(&self, fifo: bool) -> WaitStrategy {
        match self.wait {
            WaitStrategy::Auto if fifo => WaitStrategy::SleepSpin,
            WaitStrategy::Auto => WaitStrategy::Sleep,
            w => w,
        }
    }
}

/// Timing of one tick, given to the body.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TickTiming {
    /// Tick index (0, 1, …): ticks actually run.
    pub tick: u64,
    /// Release time of this tick (ns, monotonic); after an overrun, the last
    /// release time of the phase before the tick started (up to a period
    /// before `start_ns`).
    pub release_ns: u64,
    /// When the body started (ns, monotonic).
    pub start_ns: u64,
    /// Time since the previous tick's start (ns); 0 on the first tick.
    pub period_ns: u64,
}

/// Counters of the loop's timing, kept on the loop thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LoopTiming {
    /// Ticks run.
    pub ticks: u64,
    /// Ticks whose body ended after the next release.
    pub deadline_misses: u64,
    /// Releases more than a period late (schedule re-anchored).
    pub overruns: u64,
}

/// What the body tells the loop after a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Flow {
    /// Run the next tick.
    Continue,
    /// Stop the loop.
    Stop,
}

/// What the loop runs: the tick, and an optional warm-up in the spin before it.
/// Any `FnMut(&TickTiming, &LoopTiming) -> Flow` is a body without a warm-up.
pub trait LoopBody {
    /// One tick.
    fn tick(&mut self, t: &TickTiming, timing: &LoopTiming) -> Flow;
    /// Called once per period with `sleep-spin`, when the thread wakes for its
    /// spin, before it spins to the release: work that changes nothing but
    /// brings the tick's code and data into the caches (the CPU would only
    /// spin otherwise). Must take a few µs at most, well inside `spin_us`.
    fn warm(&mut self) {}
}

impl<F: FnMut(&TickTiming, &LoopTiming) -> Flow> LoopBody for F {
    fn tick(&mut self, t: &TickTiming, timing: &LoopTiming) -> Flow {
        self(t, timing)
    }
}

/// A CPU latency QoS request, in force while this value lives (the kernel drops
/// it when the file closes).
#[derive(Debug)]
pub struct CpuLatencyRequest {
    _file: std::fs::File,
}

/// Asks the kernel to keep every CPU's wake-up latency at or below `us` µs
/// (`/dev/cpu_dma_latency`, Linux's PM QoS interface) for as long as the result
/// lives.
pub fn request_cpu_latency(us: u32) -> std::io::Result<CpuLatencyRequest> {
    use std::io::Write;
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/cpu_dma_latency")?;
    // The device takes the request as one binary 32-bit value.
    file.write_all(&(us.min(i32::MAX as u32) as i32).to_ne_bytes())?;
    Ok(CpuLatencyRequest { _file: file })
}

/// Real-time settings that last as long as this value: the CPU latency request.
#[derive(Debug, Default)]
pub struct RealtimeHold {
    /// The held CPU latency request, if one was configured and granted.
    pub cpu_latency: Option<CpuLatencyRequest>,
}

/// Applies the configured real-time settings to the calling thread; returns one
/// warning per setting that could not be applied, and what must be kept alive
/// for the rest to stay in force (the CPU latency request).
pub fn apply_realtime(cfg: &LoopConfig) -> (Vec<String>, RealtimeHold) {
    let mut warnings = Vec::new();
    let mut hold = RealtimeHold::default();
    if cfg.cpu_latency_us >= 0 {
        match request_cpu_latency(cfg.cpu_latency_us as u32) {
            Ok(r) => hold.cpu_latency = Some(r),
            Err(e) => warnings.push(format!(
                "cannot hold a CPU latency request of {} µs on /dev/cpu_dma_latency ({e}); idle CPUs may sleep deeply and the loop wake tens of µs late (run as root, or set loop.cpu_latency_us = -1)",
                cfg.cpu_latency_us
            )),
        }
    }
    if let Err(e) = set_timer_slack(cfg.timer_slack_ns) {
        warnings.push(format!(
            "cannot set the loop thread's timer slack to {} ns ({e}); wake-ups may be up to 50 µs late",
            cfg.timer_slack_ns
        ));
    }
    if cfg.lock_memory {
        // SAFETY: plain syscall with constant flags.
        let r = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if r != 0 {
            warnings.push(format!(
                "mlockall failed ({}): memory may be paged out; run with CAP_IPC_LOCK or set loop.lock_memory = false",
                std::io::Error::last_os_error()
            ));
        }
    }
    if let Some(cpu) = cfg.cpu {
        // SAFETY: cpu_set_t is plain data, zeroed is a valid empty set.
        let r = unsafe {
            let mut set: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if r != 0 {
            warnings.push(format!(
                "cannot pin the loop thread to CPU {cpu} ({}); it runs unpinned",
                std::io::Error::last_os_error()
            ));
        }
    }
    if cfg.fifo_priority > 0 {
        let param = libc::sched_param {
            sched_priority: cfg.fifo_priority,
        };
        // SAFETY: valid param for the calling thread.
        let r =
            unsafe { libc::pthread_setschedparam(libc::pthread_self(), libc::SCHED_FIFO, &param) };
        if r != 0 {
            warnings.push(format!(
                "cannot use SCHED_FIFO priority {} ({}); the loop runs on the normal scheduler (grant CAP_SYS_NICE or an rtprio limit)",
                cfg.fifo_priority,
                std::io::Error::from_raw_os_error(r)
            ));
        }
    }
    (warnings, hold)
}

/// The calling thread runs under SCHED_FIFO.
pub fn on_fifo() -> bool {
    // SAFETY: plain query of the calling thread's policy.
    unsafe { libc::sched_getscheduler(0) == libc::SCHED_FIFO }
}

/// Sets the calling thread's timer slack (`prctl(PR_SET_TIMERSLACK)`), in ns.
pub fn set_timer_slack(ns: u64) -> std::io::Result<()> {
    // SAFETY: prctl with PR_SET_TIMERSLACK takes one integer argument.
    let r = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) };
    if r != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// The warm-up runs only if the spin wakes at least this long before the
/// release (ns): a cold 200 Hz Jacobian step takes a few µs (BENCHMARKS.md).
const WARM_MARGIN_NS: u64 = 15_000;

/// The first time ≥ `t` that is `phase` past a multiple of `period` (ns).
fn aligned_at_or_after(t: u64, period: u64, phase: u64) -> u64 {
    let r = t.saturating_sub(phase) % period;
    if r == 0 && t >= phase {
        t
    } else if t < phase {
        phase
    } else {
        t - r + period
    }
}

/// Runs the loop on the calling thread until `body` returns [`Flow::Stop`] or
/// `stop` is set. Returns the timing counters.
pub fn run_loop(cfg: &LoopConfig, stop: &AtomicBool, mut body: impl LoopBody) -> LoopTiming {
    let period = cfg.period_ns();
    let spin = cfg.spin_us as u64 * 1000;
    let phase = cfg.phase_ns(0);
    let mut timing = LoopTiming::default();
    // The first release at the phase, between one and two periods from now.
    let mut release = aligned_at_or_after(monotonic_ns() + period, period, phase);
    let mut last_start = 0u64;
    let mut tick = 0u64;
    let wait = cfg.effective_wait(on_fifo());
    while !stop.load(Ordering::Relaxed) {
        match wait {
            WaitStrategy::Auto | WaitStrategy::Sleep => sleep_until_ns(release),
            WaitStrategy::SleepSpin => {
                sleep_until_ns(release.saturating_sub(spin));
                // Only with time left before the release: a late wake-up goes
                // straight to the tick.
                if cfg.warm && monotonic_ns() + WARM_MARGIN_NS < release {
                    body.warm();
                }
                while monotonic_ns() < release {
                    std::hint::spin_loop();
                }
            }
        }
        let start = monotonic_ns();
        if start > release + period {
            timing.overruns += 1;
            // Re-anchored at the last release time of the phase, at most a
            // period ago: the next one keeps the phase.
            release = aligned_at_or_after(start + 1, period, phase).saturating_sub(period);
        }
        let t = TickTiming {
            tick,
            release_ns: release,
            start_ns: start,
            period_ns: if tick == 0 { 0 } else { start - last_start },
        };
        last_start = start;
        let flow = body.tick(&t, &timing);
        timing.ticks += 1;
        tick += 1;
        release += period;
        if monotonic_ns() > release {
            timing.deadline_misses += 1;
        }
        if flow == Flow::Stop {
            break;
        }
    }
    timing
}

/// Starts the loop on its own named OS thread, applying the real-time settings
/// there first; returns the handle and the warnings of [`apply_realtime`].
pub fn spawn_loop<B>(
    name: &str,
    cfg: LoopConfig,
    stop: Arc<AtomicBool>,
    body: B,
) -> std::io::Result<(std::thread::JoinHandle<LoopTiming>, Vec<String>)>
where
    B: LoopBody + Send + 'static,
{
    let (wtx, wrx) = std::sync::mpsc::channel();
    let handle = std::thread::Builder::new()
        .name(name.to_string())
        .spawn(move || {
            let (warnings, hold) = apply_realtime(&cfg);
            let _ = wtx.send(warnings);
            let timing = run_loop(&cfg, &stop, body);
            drop(hold);
            timing
        })?;
    let warnings = wrx.recv().unwrap_or_default();
    Ok((handle, warnings))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loop_runs_at_its_rate_with_absolute_deadlines() {
        let cfg = LoopConfig {
            rate_hz: 1000.0,
            ..LoopConfig::default()
        };
        let stop = AtomicBool::new(false);
        let mut releases = Vec::with_capacity(200);
        let t0 = monotonic_ns();
        let timing = run_loop(&cfg, &stop, |t: &TickTiming, _: &LoopTiming| {
            releases.push(t.release_ns);
            if t.tick + 1 == 200 {
                Flow::Stop
            } else {
                Flow::Continue
            }
        });
        let elapsed = monotonic_ns() - t0;
        assert_eq!(timing.ticks, 200);
        // At the phase (0 here: on whole milliseconds of the monotonic clock).
        assert!(releases.iter().all(|r| r % 1_000_000 == 0), "{releases:?}");
        // Absolute deadlines: consecutive releases are exactly one period apart
        // unless an overrun re-anchored the schedule.
        let exact = releases
            .windows(2)
            .filter(|w| w[1] - w[0] == 1_000_000)
            .count();
        assert_eq!(exact as u64, 199 - timing.overruns);
        // 200 ticks of 1 ms cannot take less than 199 ms.
        assert!(elapsed >= 199_000_000, "elapsed {elapsed} ns");
    }

    /// A body that counts its ticks and warm-ups.
    struct Counting<'a> {
        ticks: &'a std::cell::Cell<u64>,
        warms: &'a std::cell::Cell<u64>,
    }

    impl LoopBody for Counting<'_> {
        fn tick(&mut self, t: &TickTiming, _: &LoopTiming) -> Flow {
            self.ticks.set(self.ticks.get() + 1);
            if t.tick + 1 == 100 {
                Flow::Stop
            } else {
                Flow::Continue
            }
        }
        fn warm(&mut self) {
            self.warms.set(self.warms.get() + 1);
        }
    }

    #[test]
    fn the_warm_up_runs_in_the_spin_and_only_when_configured() {
        for (wait, warm) in [
            (WaitStrategy::SleepSpin, true),
            (WaitStrategy::SleepSpin, false),
            (WaitStrategy::Sleep, true),
        ] {
            let cfg = LoopConfig {
                wait,
                warm,
                // The longest spin, so that even a late wake-up on a loaded
                // machine leaves the warm-up its margin.
                spin_us: 500,
                fifo_priority: 0,
                ..LoopConfig::default()
            };
            let (ticks, warms) = (std::cell::Cell::new(0), std::cell::Cell::new(0));
            let stop = AtomicBool::new(false);
            run_loop(
                &cfg,
                &stop,
                Counting {
                    ticks: &ticks,
                    warms: &warms,
                },
            );
            assert_eq!(ticks.get(), 100);
            let w = warms.get();
            if wait == WaitStrategy::SleepSpin && warm {
                // One per period at most (the first period has one too).
                assert!((50..=100).contains(&w), "{w} warm-ups in 100 ticks");
            } else {
                assert_eq!(w, 0, "{wait:?}, warm = {warm}");
            }
        }
    }

    #[test]
    fn a_cpu_latency_request_is_in_force_while_it_is_held() {
        // /dev/cpu_dma_latency reads back the strictest request in force.
        let read = || -> Option<i32> {
            let b = std::fs::read("/dev/cpu_dma_latency").ok()?;
            Some(i32::from_ne_bytes(b.get(..4)?.try_into().ok()?))
        };
        match request_cpu_latency(7) {
            Ok(held) => {
                let v = read().expect("the device was opened but cannot be read");
                // Another process may hold a stricter one (a site under test).
                assert!(v <= 7, "a request of 7 µs held, the kernel reads {v}");
                drop(held);
            }
            // A kernel or container without the device: nothing to test.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                eprintln!("skipped: no /dev/cpu_dma_latency ({e})")
            }
            Err(e) if std::env::var_os("CI").is_some() && unsafe { libc::geteuid() } == 0 => {
                panic!("root cannot open /dev/cpu_dma_latency: {e}")
            }
            Err(e) => eprintln!("skipped: cannot open /dev/cpu_dma_latency ({e})"),
        }
        let c = LoopConfig {
            cpu_latency_us: -2,
            ..LoopConfig::default()
        };
        let (key, msg) = c.validate().unwrap_err();
        assert_eq!(key, "loop.cpu_latency_us");
        assert!(msg.contains("-2"), "{msg}");
    }

    #[test]
    fn releases_fall_at_the_configured_phase_and_a_phase_beyond_the_period_is_refused() {
        for (t, phase, want) in [
            (0, 0, 0),
            (1, 0, 1000),
            (999, 250, 1250),
            (1250, 250, 1250),
            (1251, 250, 2250),
            (100, 250, 250),
        ] {
            assert_eq!(
                aligned_at_or_after(t, 1000, phase),
                want,
                "t {t} phase {phase}"
            );
        }
        let cfg = LoopConfig {
            phase_us: 300,
            fifo_priority: 0,
            ..LoopConfig::default()
        };
        let stop = AtomicBool::new(false);
        let mut releases = Vec::with_capacity(20);
        run_loop(&cfg, &stop, |t: &TickTiming, _: &LoopTiming| {
            releases.push(t.release_ns);
            if t.tick + 1 == 20 {
                Flow::Stop
            } else {
                Flow::Continue
            }
        });
        assert!(
            releases.iter().all(|r| r % 1_000_000 == 300_000),
            "{releases:?}"
        );
        // By role: the site passes its role's phase.
        let by_role = LoopConfig::default();
        assert_eq!(by_role.phase_ns(750_000), 750_000);
        assert_eq!(cfg.phase_ns(500_000), 300_000);
        for bad in [1000, -2, 5000] {
            let c = LoopConfig {
                phase_us: bad,
                ..LoopConfig::default()
            };
            let (key, msg) = c.validate().unwrap_err();
            assert_eq!(key, "loop.phase_us");
            assert!(msg.contains(&bad.to_string()), "{msg}");
        }
    }

    #[test]
    fn loop_config_refuses_rates_outside_100_to_10k() {
        for bad in [50.0, 20_000.0, f64::NAN] {
            let c = LoopConfig {
                rate_hz: bad,
                ..LoopConfig::default()
            };
            let (key, msg) = c.validate().unwrap_err();
            assert_eq!(key, "loop.rate_hz");
            assert!(msg.contains("rate_hz"), "{msg}");
        }
        assert!(LoopConfig::default().validate().is_ok());
    }

    #[test]
    fn a_cpu_beyond_what_an_affinity_mask_holds_is_refused_by_name() {
        let c = LoopConfig {
            cpu: Some(5000),
            ..LoopConfig::default()
        };
        let (key, msg) = c.validate().unwrap_err();
        assert_eq!(key, "loop.cpu");
        assert!(msg.contains("5000"), "{msg}");
        let ok = LoopConfig {
            cpu: Some(1),
            ..LoopConfig::default()
        };
        assert!(ok.validate().is_ok());
    }
}
