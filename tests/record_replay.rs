//! Session recording and replay, end to end with real sites over Zenoh:
//!
//! - both sites record; the files' topics and counts match what the sites
//!   reported (metrics during the run, the final counters at exit); the
//!   standard Python MCAP reader checks them (schemas, encodings, summary);
//!   `teleop replay` reproduces every tick bit for bit, and a one-ulp change of
//!   one recorded input is reported as a divergence;
//! - a site killed with SIGKILL mid-run leaves a file the Python reader reads up
//!   to its last complete chunk; `teleop record repair` writes the summary back;
//!   the repaired file replays bit-identically;
//! - rotation by time gives a series of files that replays as one;
//! - a what-if of a stiff-contact KFB session under waves: the oscillation goes;
//! - Ctrl-C stops `teleop demo` cleanly: no child left, both recordings closed,
//!   the summary of what ran, exit status 130.

mod common;
use common::*;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};
use teleop_shell::record::{self, Recording, Select};

fn teleop(args: &[&str]) -> (bool, String) {
    let out = Command::new(TELEOP)
        .args(args)
        .env("NO_COLOR", "1")
        .output()
        .expect("run teleop");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr),
    )
}

fn read_all(p: &Path) -> Recording {
    record::read(
        p,
        Select {
            state: true,
            datagrams: true,
        },
    )
    .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `key=N` of the site's "site stopped" log line.
fn stopped_field(log: &str, key: &str) -> u64 {
    let line = log
        .lines()
        .find(|l| l.contains("site stopped"))
        .unwrap_or_else(|| panic!("no 'site stopped' line in\n{log}"));
    let at = line
        .find(&format!("{key}="))
        .unwrap_or_else(|| panic!("no {key}= in {line}"));
    line[at + key.len() + 1..]
        .chars()
        .take_while(|c| c.is_ascii_digit())
        .collect::<String>()
        .parse()
        .unwrap()
}

fn wait_following(port: u16, secs: u64) -> bool {
    wait_metrics(port, Duration::from_secs(secs), |m| {
        metric(m, "teleop_link_state", "") == 1.0 && metric(m, "teleop_mode", "") == 1.0
    })
}

fn python_check(py: &str, file: &Path, rec: &Recording, cut: bool) -> String {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/check_mcap.py");
    let expected = serde_json::to_string(&rec.counts).unwrap();
    let mut cmd = Command::new(py);
    cmd.arg(&script).arg(file).arg(&expected);
    if cut {
        cmd.arg("--cut");
    }
    let out = cmd.output().expect("run python");
    let text =
        String::from_utf8_lossy(&out.stdout).to_string() + &String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "the Python MCAP reader refused {}:\n{text}",
        file.display()
    );
    text
}

#[test]
fn both_sites_record_counts_match_the_sites_replay_is_bit_identical_and_python_reads_it() {
    let py = python("record_replay");
    let _serial = serial();
    let p = pair("rec", "wave", "press-and-glide", "");
    let (mf, sf) = (p.dir.join("master.mcap"), p.dir.join("slave.mcap"));
    let slave = Proc::spawn(
        &p.dir,
        "slave",
        &[
            "slave",
            "--config",
            p.slave_cfg.to_str().unwrap(),
            "--record",
            sf.to_str().unwrap(),
        ],
    );
    let master = Proc::spawn(
        &p.dir,
        "master",
        &[
            "master",
            "--config",
            p.master_cfg.to_str().unwrap(),
            "--record",
            mf.to_str().unwrap(),
        ],
    );
    assert!(
        wait_following(p.slave_metrics, 40),
        "the slave never followed:\n{}",
        slave.log_text()
    );
    std::thread::sleep(Duration::from_secs(3));
    // During the run, the recording keeps pace with the metrics: datagrams sent
    // and received, ticks (one /teleop/io per loop period observed).
    let m = scrape(p.slave_metrics).expect("slave metrics");
    let rec_tx = metric(
        &m,
        "teleop_record_messages_total",
        "topic=\"/teleop/datagram/tx\"",
    );
    let sent = metric(&m, "teleop_packets_sent_total", "");
    let rec_io = metric(&m, "teleop_record_messages_total", "topic=\"/teleop/io\"");
    let ticks = metric(&m, "teleop_loop_period_seconds_count", "");
    assert!(sent > 2000.0, "sent {sent}");
    assert!(
        (rec_tx - sent).abs() <= 100.0,
        "recorded {rec_tx} datagrams sent, the metrics say {sent}"
    );
    assert!(
        (rec_io - ticks).abs() <= 100.0,
        "recorded {rec_io} ticks, the loop-period histogram counted {ticks}"
    );
    assert_eq!(
        metric(&m, "teleop_record_dropped_total", ""),
        0.0,
        "the recording dropped items"
    );
    let mlog = master.stop();
    let slog = slave.stop();

    for (f, log, role) in [(&mf, &mlog, "master"), (&sf, &slog, "slave")] {
        let rec = read_all(f);
        assert!(rec.truncated.is_none(), "{role}: {:?}", rec.truncated);
        assert_eq!(rec.sessions.len(), 1);
        assert_eq!(rec.sessions[0].role, role);
        assert!(rec.sessions[0].config.contains("[scheme]"));
        // Every topic present; every tick from 0 on; the final report's counts are
        // the file's.
        for t in record::TOPICS {
            assert!(
                rec.counts.get(t).copied().unwrap_or(0) > 0,
                "{role}: no {t}"
            );
        }
        let ticks = stopped_field(log, "ticks");
        assert_eq!(
            rec.io.len() as u64,
            ticks,
            "{role}: /teleop/io against the loop's ticks"
        );
        assert!(rec.io.iter().enumerate().all(|(i, r)| r.tick == i as u64));
        let last = rec.recorder.last().unwrap();
        assert!(last.last, "{role}: the last report is not the closing one");
        assert_eq!(
            last.messages, rec.counts,
            "{role}: the recorder's own counts"
        );
        assert_eq!(
            (
                last.snapshots_dropped,
                last.datagrams_dropped,
                last.batch_ticks_dropped
            ),
            (0, 0, 0)
        );
        // Datagrams against the site's own final counters.
        assert_eq!(
            rec.tx.len() as u64,
            stopped_field(log, "sent"),
            "{role}: sent"
        );
        let accepted = rec.rx.iter().filter(|d| d.verdict == "accepted").count() as u64;
        let in_session = rec.rx.iter().filter(|d| d.verdict != "no_session").count() as u64;
        assert_eq!(accepted, stopped_field(log, "accepted"), "{role}: accepted");
        assert_eq!(
            in_session,
            stopped_field(log, "received"),
            "{role}: received"
        );
        // Every sent datagram decodes, and its index is the tick + 1.
        assert!(
            rec.tx
                .iter()
                .all(|d| d.header.as_ref().is_some_and(|h| h.index == d.tick + 1)),
            "{role}: a sent datagram without its tick's index"
        );
        // Events: the link came up and the side followed.
        assert!(
            rec.events
                .iter()
                .any(|e| e.kind == "mode" && e.detail.ends_with("following")),
            "{role}: no mode event to following: {:?}",
            rec.events
        );
        if let Some(py) = &py {
            let out = python_check(py, f, &rec, false);
            assert!(out.contains(&format!("\"role\": \"{role}\"")), "{out}");
        }
    }

    let (ok, out) = teleop(&["replay", mf.to_str().unwrap(), sf.to_str().unwrap()]);
    assert!(ok, "replay failed:\n{out}");
    assert_eq!(out.matches("bit-identical").count(), 2, "{out}");
    // The check can fail: one recorded angle changed by one ulp mid-run.
    let k = (read_all(&sf).io.len() / 2).to_string();
    let (ok, out) = teleop(&["replay", sf.to_str().unwrap(), "--perturb-tick", &k]);
    assert!(!ok, "a perturbed replay passed:\n{out}");
    let at: u64 = out
        .split("diverges at tick ")
        .nth(1)
        .and_then(|r| r.split(':').next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no divergence reported:\n{out}"));
    assert!(at >= k.parse::<u64>().unwrap(), "{out}");
}

#[test]
fn a_killed_site_leaves_a_readable_file_that_repair_completes_and_replay_reproduces() {
    let py = python("record_replay");
    let _serial = serial();
    let p = pair(
        "reckill",
        "kfb",
        "press-and-glide",
        "[record]\nchunk_kb = 256\n",
    );
    let sf = p.dir.join("slave.mcap");
    let mut slave = Proc::spawn(
        &p.dir,
        "slave",
        &[
            "slave",
            "--config",
            p.slave_cfg.to_str().unwrap(),
            "--record",
            sf.to_str().unwrap(),
        ],
    );
    let master = Proc::spawn(
        &p.dir,
        "master",
        &["master", "--config", p.master_cfg.to_str().unwrap()],
    );
    assert!(
        wait_following(p.slave_metrics, 40),
        "the slave never followed:\n{}",
        slave.log_text()
    );
    std::thread::sleep(Duration::from_secs(3));
    // What the recorder had taken just before the kill, and its bytes per tick
    // before compression: a chunk (256 KiB) holds about this many ticks.
    let m = scrape(p.slave_metrics).expect("slave metrics");
    let io_written = metric(&m, "teleop_record_messages_total", "topic=\"/teleop/io\"");
    let per_tick = metric(&m, "teleop_record_bytes_total", "") / io_written;
    slave.signal(libc::SIGKILL);
    let _ = slave.child.wait();
    drop(master);
    let cut = read_all(&sf);
    assert!(
        cut.recorder.last().is_none_or(|r| !r.last),
        "a killed site's file has a closing report"
    );
    // All but the last chunk: what is lost is at most the chunk being filled
    // (about 256 KiB / per_tick ticks) and the ticks since the scrape are extra.
    let chunk_ticks = 256.0 * 1024.0 / per_tick;
    assert!(
        cut.io.len() as f64 >= io_written - chunk_ticks - 20.0,
        "{} ticks survived of {io_written} taken before the kill; a chunk holds {chunk_ticks:.0}",
        cut.io.len()
    );
    assert!(cut.io.len() > 2000, "only {} ticks survived", cut.io.len());
    let (ok, info) = teleop(&["record", "info", sf.to_str().unwrap()]);
    assert!(ok && info.contains("did not close it"), "{info}");
    if let Some(py) = &py {
        // The standard reader reads exactly what we read: every complete chunk.
        python_check(py, &sf, &cut, true);
    }
    let fixed = p.dir.join("repaired.mcap");
    let (ok, out) = teleop(&[
        "record",
        "repair",
        sf.to_str().unwrap(),
        "--out",
        fixed.to_str().unwrap(),
    ]);
    assert!(ok, "{out}");
    let rep = read_all(&fixed);
    assert!(rep.truncated.is_none());
    assert_eq!(rep.counts, cut.counts, "repair changed the messages");
    if let Some(py) = &py {
        python_check(py, &fixed, &rep, false);
    }
    let (ok, out) = teleop(&["replay", fixed.to_str().unwrap()]);
    assert!(ok && out.contains("bit-identical"), "{out}");
}

#[test]
fn rotation_by_time_gives_a_series_that_replays_as_one() {
    let _serial = serial();
    let p = pair(
        "recrot",
        "wave",
        "press-and-glide",
        "[record]\nrotate_s = 2\n",
    );
    let sf = p.dir.join("slave.mcap");
    let slave = Proc::spawn(
        &p.dir,
        "slave",
        &[
            "slave",
            "--config",
            p.slave_cfg.to_str().unwrap(),
            "--record",
            sf.to_str().unwrap(),
        ],
    );
    let master = Proc::spawn(
        &p.dir,
        "master",
        &["master", "--config", p.master_cfg.to_str().unwrap()],
    );
    assert!(wait_following(p.slave_metrics, 40), "{}", slave.log_text());
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs(5));
    let slog = slave.stop();
    drop(master);
    let files: Vec<_> = (0..100)
        .map(|i| record::rotated_path(&sf, i))
        .take_while(|f| f.exists())
        .collect();
    assert!(
        files.len() >= 3,
        "{} files after {:?} at rotate_s = 2",
        files.len(),
        t0.elapsed()
    );
    let mut total: BTreeMap<String, u64> = BTreeMap::new();
    for (i, f) in files.iter().enumerate() {
        let r = read_all(f);
        assert_eq!(r.sessions[0].file_index, i as u32);
        assert!(
            r.recorder.last().is_some_and(|x| x.last),
            "{} not closed",
            f.display()
        );
        for (k, v) in &r.counts {
            *total.entry(k.clone()).or_default() += v;
        }
    }
    assert_eq!(total["/teleop/io"], stopped_field(&slog, "ticks"));
    // Any order on the command line: the replay orders the series itself.
    let mut args: Vec<&str> = vec!["replay"];
    args.extend(files.iter().rev().map(|f| f.to_str().unwrap()));
    let (ok, out) = teleop(&args);
    assert!(ok && out.contains("bit-identical"), "{out}");
    // A later file alone cannot be replayed from its start: said so.
    let (ok, out) = teleop(&["replay", files[1].to_str().unwrap()]);
    assert!(!ok && out.contains("not 0"), "{out}");
}

#[test]
fn a_demo_recording_replays_and_its_what_if_under_waves_has_no_oscillation() {
    let _serial = serial();
    let (dir, summary, _) = demo(
        "whatif",
        // The force reflected unscaled to a light grip, with which KFB over
        // the 40 ms link bounces on the stiff surface (the session itself is
        // active and rings; the lab's 5.2 KFB scenario says why). The robot's
        // contact-force guard is off: it would stop the ringing session this
        // test replays under waves.
        &[
            "--contact-force-max",
            "off",
            "--scheme",
            "kfb",
            "--channel",
            "plain",
            "--duration",
            "20",
            "--force-scale",
            "1",
            "--hand",
            "100,5",
        ],
    );
    assert!(
        summary["following_s"].as_f64().unwrap_or(0.0) > 10.0,
        "{summary}"
    );
    // The demo's own recordings replay bit for bit.
    let (ok, text) = teleop(&[
        "replay",
        dir.join("master.mcap").to_str().unwrap(),
        dir.join("slave.mcap").to_str().unwrap(),
    ]);
    assert!(ok && text.matches("bit-identical").count() == 2, "{text}");
    // Under waves over the jitter buffer, and over the wave-integral channel.
    for channel in ["csm", "wave-integral"] {
        what_if_under_waves(&dir, channel);
    }
}

fn what_if_under_waves(dir: &Path, channel: &str) {
    let out = dir.join(format!("whatif-{channel}"));
    let (ok, text) = teleop(&[
        "replay",
        dir.join("master.mcap").to_str().unwrap(),
        dir.join("slave.mcap").to_str().unwrap(),
        "--scheme",
        "wave",
        "--channel",
        channel,
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{text}");
    println!("{text}");
    let w: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("whatif.json")).unwrap()).unwrap();
    let frac = |k: &str| {
        w[k]["force_windows_oscillating"].as_f64().unwrap()
            / w[k]["force_windows"].as_f64().unwrap().max(1.0)
    };
    // KFB over the recorded 40 ms link at the stiff surface oscillates, in the
    // real session and in its lab rerun alike (one run: 9 of 9 and 7 of 7
    // contact-force windows ringing, up to 50 N, S down to −4.4 J); waves over
    // the same link stay passive whatever the channel.
    assert_eq!(w["what_if"]["channel"], channel, "{w}");
    assert_eq!(w["recorded"]["oscillating"], true, "{w}");
    assert_eq!(w["as_recorded"]["oscillating"], true, "{w}");
    assert!(frac("recorded") >= 0.5, "{w}");
    assert!(frac("as_recorded") >= 0.5, "{w}");
    assert!(
        w["recorded"]["min_channel_energy_j"].as_f64().unwrap() < -0.1,
        "{w}"
    );
    assert!(
        w["what_if"]["min_channel_energy_j"].as_f64().unwrap() >= -1e-9,
        "{w}"
    );
    // Waves over the same link do not oscillate. Over CSM hardly a window
    // rings (0-2 of 15-16 in recordings; over 100 lab links like this one at
    // most 1 of 14); over the wave integral a contact's onset rings (2.3 N RMS,
    // 1-3 of 16 windows in recordings, at most 6 of 19 over the 100 links).
    // Before the master paid back what its clipped moments credit the channel
    // (core's scheme::wave, "Saturation"), one CI recording rang over the wave
    // integral in 7 of 24 windows up to 185 N; over the 100 links it now peaks
    // at 9.8 N, where it peaked at 44 and 124 N in two (README, "Recording and
    // replay").
    let bound = if channel == "csm" { 0.2 } else { 0.4 };
    assert!(frac("what_if") <= bound, "{w}");
    assert!(frac("what_if") <= 0.5 * frac("as_recorded"), "{w}");
    assert_eq!(w["what_if"]["oscillating"], false, "{w}");
    assert_eq!(w["what_if"]["stable"], true, "{w}");
    assert!(
        w["what_if"]["max_contact_force_n"].as_f64().unwrap() < 20.0,
        "{w}"
    );
    // The rerun as recorded matches the session itself.
    let (r, a) = (&w["recorded"], &w["as_recorded"]);
    let close = |k: &str, tol: f64| {
        let (x, y) = (r[k].as_f64().unwrap(), a[k].as_f64().unwrap());
        assert!(
            (x - y).abs() <= tol * x.abs().max(1e-3),
            "{k}: recorded {x}, lab {y}\n{w}"
        );
    };
    close("rmse_fk_cm", 0.25);
    // The recorded KFB session rings, and the peak of a ringing contact depends
    // on the phase its cycles build up in, which the rerun (the recorded link
    // replayed on the tick grid) does not keep: one CI run gave 44.0 N in the
    // session and 59.0 N in the lab, both with 9-11 of 10-11 windows ringing.
    close("max_contact_force_n", 0.5);
    for f in [
        "whatif.md",
        "link/m2s.csv",
        "link/s2m.csv",
        "what-if/forces.svg",
        "recorded-as-run/forces.svg",
    ] {
        assert!(out.join(f).exists(), "no {f}");
    }
}

/// The default demo's robot site compensates its arm's gear friction
/// (`[supervisor.slave_friction]` in its own file only): the replay's lab runs
/// carry it, so the rerun as recorded still matches the session (one run: FK
/// RMSE 1.23 / 1.23 cm, peak 6.11 / 6.16 N; without the compensation the lab
/// gives 1.69 cm on this task).
#[test]
fn a_wave_demo_whose_robot_compensates_friction_replays_as_recorded() {
    let _serial = serial();
    let (dir, summary, _) = demo("friction", &["--duration", "20"]);
    let slave = std::fs::read_to_string(dir.join("slave.toml")).unwrap();
    assert!(slave.contains("[supervisor.slave_friction]"), "{slave}");
    assert!(
        summary["following_s"].as_f64().unwrap_or(0.0) > 10.0,
        "{summary}"
    );
    let out = dir.join("whatif");
    let (ok, text) = teleop(&[
        "replay",
        dir.join("master.mcap").to_str().unwrap(),
        dir.join("slave.mcap").to_str().unwrap(),
        "--channel",
        "wave-integral",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{text}");
    for s in ["recorded-as-run", "what-if"] {
        let sc = std::fs::read_to_string(out.join(format!("scenarios/{s}.toml"))).unwrap();
        assert!(sc.contains("[supervisor.slave_friction]"), "{s}: {sc}");
    }
    let w: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("whatif.json")).unwrap()).unwrap();
    let (r, a) = (&w["recorded"], &w["as_recorded"]);
    for (k, tol) in [("rmse_fk_cm", 0.15), ("max_contact_force_n", 0.15)] {
        let (x, y) = (r[k].as_f64().unwrap(), a[k].as_f64().unwrap());
        assert!(
            (x - y).abs() <= tol * x.abs().max(1e-3),
            "{k}: recorded {x}, lab {y}\n{w}"
        );
    }
    for k in ["recorded", "as_recorded", "what_if"] {
        assert_eq!(w[k]["oscillating"], false, "{k}: {w}");
    }
}

/// A process's parent and start time (clock ticks since boot), from
/// /proc/PID/stat; `None` once it is gone.
fn parent_and_start(pid: u32) -> Option<(u32, u64)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // pid (comm) state ppid … starttime (field 22): comm may hold spaces, so
    // count after the last ')', where field 3 is the first.
    let rest: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    Some((rest.get(1)?.parse().ok()?, rest.get(19)?.parse().ok()?))
}

/// The children of process `pid`, each with its start time (so a pid the
/// kernel gives to another process later is not taken for it).
fn children_of(pid: u32) -> Vec<(u32, u64)> {
    let mut v = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(p) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        if let Some((ppid, start)) = parent_and_start(p)
            && ppid == pid
        {
            v.push((p, start));
        }
    }
    v
}

/// Ctrl-C (SIGINT) in the middle of `teleop demo`: the sites and the relay
/// stop, none is left running, both recordings are closed (complete, nothing
/// to repair) and replay bit for bit, the summary of what ran is written and
/// says it was interrupted, and the demo exits with 130.
#[test]
fn ctrl_c_stops_the_demo_cleanly_and_keeps_what_it_recorded() {
    let _serial = serial();
    let dir = tempdir("democtrlc");
    let mut demo = Command::new(TELEOP)
        .args(["demo", "--duration", "60", "--out"])
        .arg(dir.path())
        .args(["--cell", &format!("ctrlc{}", std::process::id())])
        .env("NO_COLOR", "1")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run teleop demo");
    let pid = demo.id();
    // A failed assertion still stops the demo (and it its children).
    // (`None` once the demo is reaped: its pid may then be another's.)
    struct Interrupt(Option<u32>);
    impl Drop for Interrupt {
        fn drop(&mut self) {
            if let Some(pid) = self.0 {
                // SAFETY: a signal to the child this test started and has not
                // reaped (so the pid is still its).
                unsafe { libc::kill(pid as i32, libc::SIGINT) };
            }
        }
    }
    let mut interrupt = Interrupt(Some(pid));
    // The progress lines, until three seconds after the sites engaged.
    let stdout = demo.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let lines = std::thread::spawn(move || {
        use std::io::BufRead;
        let mut seen = Vec::new();
        for l in std::io::BufReader::new(stdout)
            .lines()
            .map_while(Result::ok)
        {
            if l.starts_with("t   3.") {
                let _ = tx.send(());
            }
            seen.push(l);
        }
        seen
    });
    let engaged = rx.recv_timeout(Duration::from_secs(60)).is_ok();
    let kids = children_of(pid);
    if !engaged {
        // SIGINT: the demo stops its children too.
        // SAFETY: a signal to the child this test started and has not reaped.
        unsafe { libc::kill(pid as i32, libc::SIGINT) };
        let _ = demo.wait();
        interrupt.0 = None;
        panic!(
            "the demo never engaged:\n{}",
            lines.join().unwrap().join("\n")
        );
    }
    assert_eq!(kids.len(), 3, "the demo's children: {kids:?}");
    // SAFETY: a signal to the child this test started.
    unsafe { libc::kill(pid as i32, libc::SIGINT) };
    let t_int = Instant::now();
    let status = loop {
        if let Some(st) = demo.try_wait().unwrap() {
            interrupt.0 = None;
            break Some(st);
        }
        if t_int.elapsed() > Duration::from_secs(30) {
            let _ = demo.kill();
            break None;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut err = String::new();
    use std::io::Read;
    let _ = demo.stderr.take().unwrap().read_to_string(&mut err);
    let out = lines.join().unwrap().join("\n");
    let status = status
        .unwrap_or_else(|| panic!("the demo did not stop within 30 s of Ctrl-C\n{out}\n{err}"));
    for (k, start) in &kids {
        // The same process (same start time), still there after the demo.
        let left = parent_and_start(*k).is_some_and(|(_, s)| s == *start);
        if left {
            // SAFETY: a process this test's child started, identified by its
            // start time.
            unsafe { libc::kill(*k as i32, libc::SIGKILL) };
        }
        assert!(!left, "child {k} still running after the demo exited");
    }
    assert_eq!(status.code(), Some(130), "{out}\n{err}");
    assert!(
        out.contains("interrupted: stopping the sites and the relay"),
        "{out}"
    );
    assert!(
        err.contains("interrupted") && err.contains("after the sites engaged"),
        "{err}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let after = summary["interrupted_after_s"]
        .as_f64()
        .expect("interrupted_after_s");
    assert!((2.0..30.0).contains(&after), "interrupted after {after} s");
    let md = std::fs::read_to_string(dir.join("summary.md")).unwrap();
    assert!(md.contains("| run | interrupted (Ctrl-C)"), "{md}");
    for site in ["master", "slave"] {
        let rec = read_all(&dir.join(format!("{site}.mcap")));
        assert!(rec.truncated.is_none(), "{site}: {:?}", rec.truncated);
        assert!(
            rec.recorder.last().is_some_and(|r| r.last),
            "{site}'s recording has no closing report"
        );
        assert!(
            rec.io.len() > 2000,
            "{site}: {} ticks recorded",
            rec.io.len()
        );
        let (ok, text) = teleop(&["replay", dir.join(format!("{site}.mcap")).to_str().unwrap()]);
        assert!(ok && text.contains("bit-identical"), "{site}: {text}");
    }
}
