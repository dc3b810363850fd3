//! `teleop record info|repair|trace`: what a session recording holds, a killed
//! site's file made whole again, and a recorded link turned into an emulator trace.

use anyhow::{Context, bail};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use teleop_shell::record::{self, DatagramRec, Recording, Select};

/// `teleop record …`.
#[derive(clap::Subcommand, Debug)]
pub enum RecordWhat {
    /// Topics, message counts, duration, drops and the session of a recording.
    Info {
        /// The MCAP file.
        file: PathBuf,
    },
    /// Copies every complete chunk of a file a killed site left behind into a new
    /// file with its summary section written (in place with `--in-place`).
    Repair {
        /// The MCAP file.
        file: PathBuf,
        /// Output file [FILE with `.repaired.mcap`].
        #[arg(long, conflicts_with = "in_place")]
        out: Option<PathBuf>,
        /// Replace FILE.
        #[arg(long)]
        in_place: bool,
    },
    /// The link as the two sites saw it (per datagram: delay or lost), as the
    /// per-packet CSV traces the emulator replays (`[link.emulator.trace]`), one
    /// per direction.
    Trace {
        /// The operator site's recording.
        master: PathBuf,
        /// The robot site's recording.
        slave: PathBuf,
        /// Output folder (`m2s.csv`, `s2m.csv`).
        #[arg(long, default_value = "trace-out")]
        out: PathBuf,
    },
}

/// Runs `teleop record …`.
pub fn run(what: RecordWhat) -> anyhow::Result<()> {
    match what {
        RecordWhat::Info { file } => {
            let rec = record::read(&file, Select::default())?;
            out!("{}", info(&file, &rec));
            Ok(())
        }
        RecordWhat::Repair {
            file,
            out,
            in_place,
        } => {
            let out = if in_place {
                file.clone()
            } else {
                out.unwrap_or_else(|| file.with_extension("repaired.mcap"))
            };
            let r = record::repair(&file, &out)?;
            match &r.truncated {
                Some(why) => outln!(
                    "{}: {} messages copied to {}; the rest was cut off ({why})",
                    file.display(),
                    r.messages,
                    r.out.display()
                ),
                None => outln!(
                    "{}: complete; {} messages copied to {}",
                    file.display(),
                    r.messages,
                    r.out.display()
                ),
            }
            Ok(())
        }
        RecordWhat::Trace { master, slave, out } => trace(&master, &slave, &out),
    }
}

fn info(file: &Path, rec: &Recording) -> String {
    let mut s = String::new();
    let sess = &rec.sessions[0];
    let _ = writeln!(
        s,
        "{}: the {} site of cell {:?}, scheme {}, {} Hz, teleop {}",
        file.display(),
        sess.role,
        sess.cell,
        sess.hello.scheme,
        sess.rate_hz,
        sess.version
    );
    if let (Some(a), Some(b)) = (rec.io.first(), rec.io.last()) {
        let _ = writeln!(
            s,
            "ticks {}..={} ({:.1} s)",
            a.tick,
            b.tick,
            b.t_ns.saturating_sub(a.t_ns) as f64 * 1e-9
        );
    }
    for (topic, n) in &rec.counts {
        let _ = writeln!(s, "  {topic:<22} {n:>9} messages");
    }
    if let Some(r) = rec.recorder.last() {
        let _ = writeln!(
            s,
            "drops: {} snapshots, {} datagrams (loop queues full), {} ticks, {} datagrams, {} events (recorder behind); {}",
            r.snapshots_dropped,
            r.datagrams_dropped,
            r.batch_ticks_dropped,
            r.batch_datagrams_dropped,
            r.batch_events_dropped,
            if r.last {
                "its site closed it"
            } else {
                "its site did not close it (killed?)"
            }
        );
    }
    if record::being_written(file) {
        let _ = writeln!(
            s,
            "being written: a running site records into it; this is what it held so far"
        );
    } else if let Some(t) = &rec.truncated {
        let _ = writeln!(
            s,
            "cut off: {t} (`teleop record repair` writes the summary back)"
        );
    }
    s
}

/// Per-packet rows (`delay_ms,lost`) for the datagrams `sent` (sender's
/// recording) as `received` (receiver's recording) saw them; `offset_us`: the
/// receiver's clock minus the sender's.
fn direction(sent: &[DatagramRec], received: &[DatagramRec], offset_us: f64) -> Vec<(f64, bool)> {
    let mut arrivals: std::collections::HashMap<(String, u64), f64> = Default::default();
    for d in received {
        if let Some(h) = &d.header {
            arrivals
                .entry((h.session.clone(), h.index))
                .or_insert(d.at_ns as f64 / 1000.0);
        }
    }
    sent.iter()
        .filter_map(|d| d.header.as_ref())
        .map(|h| match arrivals.get(&(h.session.clone(), h.index)) {
            Some(&at_us) => (
                ((at_us - offset_us) - h.sent_us as f64).max(0.0) / 1000.0,
                false,
            ),
            None => (0.0, true),
        })
        .collect()
}

fn trace(master: &Path, slave: &Path, out: &Path) -> anyhow::Result<()> {
    let sel = Select {
        state: false,
        datagrams: true,
    };
    let m = record::read(master, sel)?;
    let s = record::read(slave, sel)?;
    trace_files(master, &m, slave, &s, out)
}

/// Writes `m2s.csv` and `s2m.csv` into `out` from the two sites' recordings
/// (read with their datagrams).
pub fn trace_files(
    master: &Path,
    m: &Recording,
    slave: &Path,
    s: &Recording,
    out: &Path,
) -> anyhow::Result<()> {
    let (mi, si) = (&m.sessions[0], &s.sessions[0]);
    if mi.role != "master" || si.role != "slave" {
        bail!(
            "give the master's recording first and the slave's second (got a {} and a {})",
            mi.role,
            si.role
        );
    }
    // The sites' clocks: the same monotonic clock on one host (same boot id);
    // otherwise the offset that makes the smallest delays of the two directions
    // equal (the symmetric-path assumption of NTP).
    let same_host = !mi.boot_id.is_empty() && mi.boot_id == si.boot_id;
    let offset_us = if same_host {
        0.0
    } else {
        // Raw delays with offset 0 are clamped at 0: use signed ones.
        let signed_min = |sent: &[DatagramRec], recv: &[DatagramRec]| {
            let mut at: std::collections::HashMap<(String, u64), f64> = Default::default();
            for d in recv {
                if let Some(h) = &d.header {
                    at.entry((h.session.clone(), h.index))
                        .or_insert(d.at_ns as f64 / 1000.0);
                }
            }
            sent.iter()
                .filter_map(|d| d.header.as_ref())
                .filter_map(|h| {
                    at.get(&(h.session.clone(), h.index))
                        .map(|a| a - h.sent_us as f64)
                })
                .fold(f64::INFINITY, f64::min)
        };
        let a = signed_min(&m.tx, &s.rx); // slave clock − master clock + min delay m→s
        let b = signed_min(&s.tx, &m.rx); // master clock − slave clock + min delay s→m
        if !(a.is_finite() && b.is_finite()) {
            bail!("the recordings share no delivered datagram in one of the directions");
        }
        (a - b) / 2.0
    };
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    for (name, sent, recv, off) in [
        ("m2s", &m.tx, &s.rx, offset_us),
        ("s2m", &s.tx, &m.rx, -offset_us),
    ] {
        let rows = direction(sent, recv, off);
        let lost = rows.iter().filter(|r| r.1).count();
        let mut csv = format!(
            "# teleop record trace: {name}, {} datagrams sent, {} lost, from {} and {}\n# clock offset {:.1} µs ({})\ndelay_ms,lost\n",
            rows.len(),
            lost,
            master.display(),
            slave.display(),
            off,
            if same_host {
                "one host: one clock"
            } else {
                "estimated: equal smallest delays both ways"
            }
        );
        for (d, l) in &rows {
            let _ = writeln!(csv, "{d:.3},{}", u8::from(*l));
        }
        let p = out.join(format!("{name}.csv"));
        std::fs::write(&p, csv).with_context(|| format!("cannot write {}", p.display()))?;
        let delays: Vec<f64> = rows.iter().filter(|r| !r.1).map(|r| r.0).collect();
        let mean = delays.iter().sum::<f64>() / delays.len().max(1) as f64;
        outln!(
            "{}: {} datagrams, {:.1} % lost, mean delay {:.2} ms",
            p.display(),
            rows.len(),
            100.0 * lost as f64 / rows.len().max(1) as f64,
            mean
        );
    }
    Ok(())
}
