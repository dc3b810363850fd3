//! `teleop bench host`: how much of each CPU this host takes away from a
//! real-time thread, and when.
//!
//! One thread at a time, pinned to each CPU the process may use, under
//! SCHED_FIFO with the sites' CPU latency request, reads the monotonic clock in
//! a tight loop for `--seconds`; every step longer than `--threshold-us` is time
//! the thread did not get: an interrupt (the kernel's scheduler tick among
//! them), a hypervisor that took the virtual CPU, or another thread of a higher
//! priority. Nothing else of teleop runs meanwhile, so what it finds is the
//! host's, the floor under the loop's jitter. The gaps are binned by where in
//! the millisecond they fall (25 µs bins) and by the millisecond modulo 10: a
//! bin with 100 gaps/s is something that happens every 10 ms at that phase, and
//! a site whose release falls there is late every tenth tick (BENCHMARKS.md,
//! "the host's own rhythm"). One CPU at a time, so the other stays usable.

use anyhow::{Context, bail};
use serde_json::{Value, json};
use std::path::PathBuf;
use teleop_shell::clock::monotonic_ns;

/// Flags of `teleop bench host`.
#[derive(clap::Args, Debug, Clone)]
pub struct HostBenchFlags {
    /// Seconds of spinning on each CPU in each round.
    #[arg(long, default_value_t = 5.0)]
    pub seconds: f64,
    /// Steps of the clock longer than this count as a gap (µs).
    #[arg(long, default_value_t = 10)]
    pub threshold_us: u32,
    /// Rounds over all CPUs (the phases of a host's interference may drift
    /// between rounds).
    #[arg(long, default_value_t = 2)]
    pub rounds: usize,
    /// After the rounds, spin on every CPU at once for this long (s; 0: not)
    /// and report how much of the gaps fall on all CPUs together: a gap that
    /// takes every CPU at once is one no thread on another CPU can cover. Every
    /// CPU is then held by a FIFO thread, so the machine stalls meanwhile.
    #[arg(long, default_value_t = 0.0)]
    pub together_seconds: f64,
    /// Output folder (`host.md`, `host.json`).
    #[arg(long, default_value = "bench-out")]
    pub out: PathBuf,
}

/// Bins of the phase within the millisecond.
pub const PHASE_BINS: usize = 40;
/// Width of a phase bin (ns).
pub const PHASE_BIN_NS: u64 = 1_000_000 / PHASE_BINS as u64;

/// The gaps one spinning thread saw.
#[derive(Debug, Clone, PartialEq)]
pub struct Gaps {
    /// How long it spun (ns).
    pub span_ns: u64,
    /// Gaps counted.
    pub count: u64,
    /// Their total length (ns).
    pub lost_ns: u64,
    /// The longest (ns).
    pub max_ns: u64,
    /// Gaps by the phase of their start within the millisecond.
    pub by_phase: [u64; PHASE_BINS],
    /// Total length of the gaps in each phase bin (ns).
    pub lost_by_phase: [u64; PHASE_BINS],
    /// Gaps by the millisecond of their start, modulo 10.
    pub by_ms_mod10: [u64; 10],
}

impl Default for Gaps {
    fn default() -> Self {
        Gaps {
            span_ns: 0,
            count: 0,
            lost_ns: 0,
            max_ns: 0,
            by_phase: [0; PHASE_BINS],
            lost_by_phase: [0; PHASE_BINS],
            by_ms_mod10: [0; 10],
        }
    }
}

impl Gaps {
    /// A gap of `len_ns` that began at `at_ns` on the monotonic clock.
    pub fn record(&mut self, at_ns: u64, len_ns: u64) {
        self.count += 1;
        self.lost_ns += len_ns;
        self.max_ns = self.max_ns.max(len_ns);
        let bin = ((at_ns % 1_000_000) / PHASE_BIN_NS) as usize;
        self.by_phase[bin] += 1;
        self.lost_by_phase[bin] += len_ns;
        self.by_ms_mod10[((at_ns / 1_000_000) % 10) as usize] += 1;
    }

    /// Gaps per second.
    pub fn rate_hz(&self) -> f64 {
        self.count as f64 / (self.span_ns.max(1) as f64 * 1e-9)
    }

    /// Share of the time lost (%).
    pub fn lost_percent(&self) -> f64 {
        100.0 * self.lost_ns as f64 / self.span_ns.max(1) as f64
    }

    /// The phase bins with at least `min_hz` gaps per second, busiest first:
    /// (bin start µs, gaps per second, mean gap µs).
    pub fn busy_bins(&self, min_hz: f64) -> Vec<(u64, f64, f64)> {
        let secs = self.span_ns.max(1) as f64 * 1e-9;
        let mut v: Vec<(u64, f64, f64)> = (0..PHASE_BINS)
            .filter(|&b| self.by_phase[b] as f64 / secs >= min_hz)
            .map(|b| {
                (
                    b as u64 * PHASE_BIN_NS / 1000,
                    self.by_phase[b] as f64 / secs,
                    self.lost_by_phase[b] as f64 / self.by_phase[b] as f64 / 1000.0,
                )
            })
            .collect();
        v.sort_by(|a, b| b.1.total_cmp(&a.1));
        v
    }
}

/// Spins on the calling thread for `secs`, counting the clock's steps longer
/// than `threshold_ns`.
fn spin(secs: f64, threshold_ns: u64) -> Gaps {
    spin_intervals(monotonic_ns(), (secs * 1e9) as u64, threshold_ns, 0).0
}

/// Spins for `span_ns` from `start_ns` on the monotonic clock (from when it
/// began, if later), counting the clock's steps longer than `threshold_ns`, and
/// keeps each gap's interval (start, end), up to `keep` of them.
fn spin_intervals(
    start_ns: u64,
    span_ns: u64,
    threshold_ns: u64,
    keep: usize,
) -> (Gaps, Vec<(u64, u64)>) {
    let mut g = Gaps::default();
    let mut iv = Vec::with_capacity(keep);
    while monotonic_ns() < start_ns {
        std::hint::spin_loop();
    }
    let mut prev = monotonic_ns();
    let first = prev;
    let end_ns = first + span_ns;
    while prev < end_ns {
        let t = monotonic_ns();
        if t - prev > threshold_ns {
            g.record(prev, t - prev);
            if iv.len() < keep {
                iv.push((prev, t));
            }
        }
        prev = t;
    }
    g.span_ns = prev - first;
    (g, iv)
}

/// How much time every one of the CPUs' gap lists covers at once (ns), and in
/// how many separate stretches. Each list is sorted and non-overlapping.
pub fn all_at_once(lists: &[Vec<(u64, u64)>]) -> (u64, u64) {
    if lists.is_empty() {
        return (0, 0);
    }
    let mut ev: Vec<(u64, i32)> = lists
        .iter()
        .flat_map(|l| l.iter().flat_map(|&(a, b)| [(a, 1), (b, -1)]))
        .collect();
    // Ends before starts at the same instant: touching gaps do not overlap.
    ev.sort_unstable();
    let n = lists.len() as i32;
    let (mut depth, mut since, mut total, mut stretches) = (0, 0u64, 0u64, 0u64);
    for (at, d) in ev {
        if depth == n {
            total += at - since;
        }
        depth += d;
        if depth == n {
            since = at;
            stretches += 1;
        }
    }
    (total, stretches)
}

/// Runs `f` on a new thread pinned to `cpu` under SCHED_FIFO 50 with the
/// sites' CPU latency request; the thread returns `f`'s result, the warnings
/// of what it could not get, and whether it ran on FIFO.
fn on_cpu<T: Send + 'static>(
    name: String,
    cpu: usize,
    f: impl FnOnce() -> T + Send + 'static,
) -> anyhow::Result<std::thread::JoinHandle<(T, Vec<String>, bool)>> {
    std::thread::Builder::new()
        .name(name)
        .spawn(move || {
            let cfg = teleop_shell::rt::LoopConfig {
                fifo_priority: 50,
                cpu: Some(cpu),
                ..Default::default()
            };
            let (warnings, _hold) = teleop_shell::rt::apply_realtime(&cfg);
            let fifo = teleop_shell::rt::on_fifo();
            (f(), warnings, fifo)
        })
        .context("cannot start a spinning thread")
}

/// The CPUs this process may run on.
fn allowed_cpus() -> Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is a valid empty set that sched_getaffinity fills.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: the calling thread, a valid set and its size.
    let r = unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    if r != 0 {
        return vec![0];
    }
    (0..libc::CPU_SETSIZE as usize)
        // SAFETY: c < CPU_SETSIZE, within the set.
        .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
        .collect()
}

pub fn run(f: HostBenchFlags) -> anyhow::Result<()> {
    if !(f.seconds.is_finite() && (0.5..=600.0).contains(&f.seconds)) {
        bail!("--seconds must be in [0.5, 600], got {}", f.seconds);
    }
    if !(1..=10_000).contains(&f.threshold_us) {
        bail!(
            "--threshold-us must be in [1, 10000], got {}",
            f.threshold_us
        );
    }
    if !(1..=20).contains(&f.rounds) {
        bail!("--rounds must be in [1, 20], got {}", f.rounds);
    }
    if !(f.together_seconds.is_finite() && (0.0..=10.0).contains(&f.together_seconds)) {
        bail!(
            "--together-seconds must be in [0, 10] (0: not), got {}",
            f.together_seconds
        );
    }
    std::fs::create_dir_all(&f.out)
        .with_context(|| format!("cannot create {}", f.out.display()))?;
    let cpus = allowed_cpus();
    let threshold_ns = f.threshold_us as u64 * 1000;
    let mut md = String::new();
    let mut figures = Vec::<Value>::new();
    use std::fmt::Write as _;
    let _ = writeln!(
        md,
        "`teleop bench host --seconds {} --threshold-us {} --rounds {}`: one SCHED_FIFO thread at a time per CPU, reading the monotonic clock; a gap is a step longer than {} µs.\n\n| round | CPU | scheduler | gaps per s | time lost | longest | busiest 25 µs phases in the ms (gaps/s, mean) | gaps by ms mod 10 |\n|---|---|---|---|---|---|---|---|",
        f.seconds, f.threshold_us, f.rounds, f.threshold_us
    );
    let mut warned = false;
    for round in 1..=f.rounds {
        for &cpu in &cpus {
            eprintln!(
                "bench host: round {round}/{}: CPU {cpu}, {} s",
                f.rounds, f.seconds
            );
            let secs = f.seconds;
            let (gaps, warnings, fifo) =
                on_cpu(format!("teleop-bench-host-{cpu}"), cpu, move || {
                    spin(secs, threshold_ns)
                })?
                .join()
                .map_err(|_| anyhow::anyhow!("the spinning thread panicked"))?;
            if !warned {
                for w in &warnings {
                    tracing::warn!("bench host: {w}");
                }
                warned = true;
            }
            let busy = gaps.busy_bins(5.0);
            let bins = busy
                .iter()
                .take(4)
                .map(|(at, hz, mean)| format!("{at}–{} µs: {hz:.0}/s, {mean:.1} µs", at + 25))
                .collect::<Vec<_>>()
                .join("; ");
            let sched = if fifo { "FIFO 50" } else { "normal" };
            let mod10 = gaps
                .by_ms_mod10
                .iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(" ");
            let _ = writeln!(
                md,
                "| {round} | {cpu} | {sched} | {:.0} | {:.2} % | {:.0} µs | {} | {mod10} |",
                gaps.rate_hz(),
                gaps.lost_percent(),
                gaps.max_ns as f64 / 1000.0,
                if bins.is_empty() {
                    "none ≥ 5/s".into()
                } else {
                    bins
                }
            );
            let fig = json!({
                "name": format!("host round {round} cpu {cpu}"),
                "fifo": fifo,
                "seconds": gaps.span_ns as f64 * 1e-9,
                "threshold_us": f.threshold_us,
                "gaps": gaps.count,
                "gaps_per_s": (gaps.rate_hz() * 10.0).round() / 10.0,
                "lost_percent": (gaps.lost_percent() * 1000.0).round() / 1000.0,
                "longest_us": gaps.max_ns as f64 / 1000.0,
                "by_phase_25us": gaps.by_phase.to_vec(),
                "by_ms_mod10": gaps.by_ms_mod10.to_vec(),
            });
            outln!("{fig}");
            figures.push(fig);
        }
    }
    if f.together_seconds > 0.0 {
        together(&f, &cpus, threshold_ns, &mut md, &mut figures)?;
    }
    out!("\n{md}");
    std::fs::write(f.out.join("host.md"), &md)
        .with_context(|| format!("cannot write {}", f.out.join("host.md").display()))?;
    std::fs::write(
        f.out.join("host.json"),
        serde_json::to_string_pretty(&figures)?,
    )
    .with_context(|| format!("cannot write {}", f.out.join("host.json").display()))?;
    eprintln!("written to {}", f.out.join("host.md").display());
    Ok(())
}

/// Every CPU spun at once for `--together-seconds`, one FIFO thread each.
fn together(
    f: &HostBenchFlags,
    cpus: &[usize],
    threshold_ns: u64,
    md: &mut String,
    figures: &mut Vec<Value>,
) -> anyhow::Result<()> {
    use std::fmt::Write as _;
    eprintln!(
        "bench host: every CPU at once ({} of them), {} s",
        cpus.len(),
        f.together_seconds
    );
    // Every thread starts on the same instant, once all are pinned.
    let start = monotonic_ns() + 100_000_000;
    let span_ns = (f.together_seconds * 1e9) as u64;
    let keep = (f.together_seconds * 20_000.0) as usize + 1000;
    let handles = cpus
        .iter()
        .map(|&cpu| {
            on_cpu(format!("teleop-bench-host-all-{cpu}"), cpu, move || {
                spin_intervals(start, span_ns, threshold_ns, keep)
            })
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut runs = Vec::new();
    for h in handles {
        runs.push(
            h.join()
                .map_err(|_| anyhow::anyhow!("a spinning thread panicked"))?
                .0,
        );
    }
    let (gaps, lists): (Vec<Gaps>, Vec<Vec<(u64, u64)>>) = runs.into_iter().unzip();
    let (both_ns, stretches) = all_at_once(&lists);
    let span = span_ns as f64;
    let mean_lost = gaps.iter().map(|g| g.lost_ns as f64).sum::<f64>() / gaps.len() as f64;
    let per_cpu = gaps
        .iter()
        .zip(cpus)
        .map(|(g, c)| {
            format!(
                "CPU {c}: {:.0} gaps/s, {:.2} % lost, longest {:.0} µs",
                g.rate_hz(),
                g.lost_percent(),
                g.max_ns as f64 / 1000.0
            )
        })
        .collect::<Vec<_>>()
        .join("; ");
    let _ = writeln!(
        md,
        "\nEvery CPU at once for {} s (one FIFO 50 thread each): {per_cpu}. All {} CPUs in a gap together {:.2} % of the time, in {stretches} stretches: {:.0} % of a CPU's lost time is lost on every CPU at once.",
        f.together_seconds,
        cpus.len(),
        100.0 * both_ns as f64 / span,
        100.0 * both_ns as f64 / mean_lost.max(1.0),
    );
    let fig = json!({
        "name": "host every cpu at once",
        "seconds": f.together_seconds,
        "cpus": cpus,
        "lost_percent": gaps.iter().map(|g| (g.lost_percent() * 1000.0).round() / 1000.0).collect::<Vec<_>>(),
        "longest_us": gaps.iter().map(|g| g.max_ns as f64 / 1000.0).collect::<Vec<_>>(),
        "all_at_once_percent": (100_000.0 * both_ns as f64 / span).round() / 1000.0,
        "all_at_once_stretches": stretches,
        "share_of_lost_time_on_every_cpu_percent": (1000.0 * 100.0 * both_ns as f64 / mean_lost.max(1.0)).round() / 1000.0,
    });
    outln!("{fig}");
    figures.push(fig);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_on_every_cpu_at_once_are_their_intersection() {
        let a = vec![(0, 10), (20, 30), (50, 60)];
        let b = vec![(5, 25), (60, 70)];
        // 5..10 and 20..25; 60 only touches.
        assert_eq!(all_at_once(&[a.clone(), b.clone()]), (10, 2));
        assert_eq!(all_at_once(std::slice::from_ref(&a)), (30, 3));
        let c = vec![(8, 22)];
        // 8..10 and 20..22.
        assert_eq!(all_at_once(&[a, b, c]), (4, 2));
        assert_eq!(all_at_once(&[]), (0, 0));
    }

    #[test]
    fn gaps_are_binned_by_phase_and_by_the_millisecond_mod_10() {
        let mut g = Gaps {
            span_ns: 2_000_000_000,
            ..Gaps::default()
        };
        // Every 10 ms at 440 µs into the millisecond, 25 µs long, for 2 s.
        for k in 0..200u64 {
            g.record(k * 10_000_000 + 3_000_000 + 440_000, 25_000);
        }
        // One long gap at 990 µs of ms 7.
        g.record(7_990_000, 120_000);
        assert_eq!(g.count, 201);
        assert_eq!(g.max_ns, 120_000);
        assert_eq!(g.lost_ns, 200 * 25_000 + 120_000);
        assert_eq!(g.by_phase[440 / 25], 200);
        assert_eq!(g.by_phase[990 / 25], 1);
        assert_eq!(g.by_ms_mod10[3], 200);
        assert_eq!(g.by_ms_mod10[7], 1);
        assert!((g.rate_hz() - 100.5).abs() < 1e-9);
        assert!((g.lost_percent() - 100.0 * 5_120_000.0 / 2e9).abs() < 1e-9);
        let busy = g.busy_bins(5.0);
        assert_eq!(busy.len(), 1, "{busy:?}");
        assert_eq!(busy[0].0, 425);
        assert!((busy[0].1 - 100.0).abs() < 1e-9);
        assert!((busy[0].2 - 25.0).abs() < 1e-9);
    }

    #[test]
    fn a_short_spin_measures_its_own_span() {
        let g = spin(0.05, 10_000_000);
        assert!(g.span_ns >= 50_000_000, "{}", g.span_ns);
        // A 10 ms threshold on an otherwise idle thread: gaps are rare, and
        // every one counted is longer than the threshold.
        assert!(g.count == 0 || g.max_ns > 10_000_000);
    }
}
