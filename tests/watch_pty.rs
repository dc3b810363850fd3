//! `teleop watch` against real sites: under a real pseudo-terminal (the watcher's
//! stdin, stdout and stderr on the pty's slave side, its controlling terminal, the
//! test reading the master side) it draws both sites engaged with plausible
//! figures, quits on `q` and on Ctrl-C with the terminal restored; `--once` prints
//! one plain line in a pipe; and bad input or a cell with nothing running fails
//! with a message naming it.

mod common;
use common::*;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::os::unix::process::CommandExt;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const COLS: u16 = 120;
const ROWS: u16 = 50;

/// Both sides of a pseudo-terminal.
struct Pty {
    master: OwnedFd,
    slave: OwnedFd,
}

fn openpty() -> Pty {
    let (mut m, mut s): (RawFd, RawFd) = (-1, -1);
    let ws = libc::winsize {
        ws_row: ROWS,
        ws_col: COLS,
        ws_xpixel: 0,
        ws_ypixel: 0,
    };
    // SAFETY: openpty writes two fds; default termios, our window size.
    let r = unsafe { libc::openpty(&mut m, &mut s, std::ptr::null_mut(), std::ptr::null(), &ws) };
    assert_eq!(r, 0, "openpty: {}", std::io::Error::last_os_error());
    for fd in [m, s] {
        // SAFETY: fcntl on fds we own: not inherited by the children as such.
        unsafe { libc::fcntl(fd, libc::F_SETFD, libc::FD_CLOEXEC) };
    }
    // SAFETY: both fds are fresh and ours.
    unsafe {
        Pty {
            master: OwnedFd::from_raw_fd(m),
            slave: OwnedFd::from_raw_fd(s),
        }
    }
}

/// `teleop ARGS` with the pty as its terminal (a new session, the pty as its
/// controlling terminal, so Ctrl-C typed there is a SIGINT). Killed on drop.
fn spawn_on_pty(pty: &Pty, dir: &std::path::Path, args: &[&str]) -> Proc {
    let io = || Stdio::from(pty.slave.try_clone().unwrap());
    let mut cmd = Command::new(TELEOP);
    cmd.args(args)
        .stdin(io())
        .stdout(io())
        .stderr(io())
        .env("NO_COLOR", "1");
    // SAFETY: only async-signal-safe calls between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            if libc::setsid() < 0 || libc::ioctl(0, libc::TIOCSCTTY, 0) < 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    Proc {
        child: cmd.spawn().expect("spawn teleop watch"),
        log: dir.join("watch-on-pty.log"),
    }
}

/// Reads what the pty's master side has into `buf` until `done(buf)` or `timeout`.
fn read_until(
    pty: &Pty,
    buf: &mut Vec<u8>,
    timeout: Duration,
    done: impl Fn(&[u8]) -> bool,
) -> bool {
    let t0 = Instant::now();
    loop {
        if done(buf) {
            return true;
        }
        if t0.elapsed() > timeout {
            return false;
        }
        let mut pfd = libc::pollfd {
            fd: pty.master.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: poll and read on our fd, into our buffer.
        unsafe {
            if libc::poll(&mut pfd, 1, 50) > 0 && pfd.revents & libc::POLLIN != 0 {
                let mut chunk = [0u8; 8192];
                let n = libc::read(
                    pty.master.as_raw_fd(),
                    chunk.as_mut_ptr().cast(),
                    chunk.len(),
                );
                if n > 0 {
                    buf.extend_from_slice(&chunk[..n as usize]);
                }
            }
        }
    }
}

fn type_keys(pty: &Pty, keys: &[u8]) {
    // SAFETY: write of our bytes to our fd.
    let n = unsafe { libc::write(pty.master.as_raw_fd(), keys.as_ptr().cast(), keys.len()) };
    assert_eq!(n, keys.len() as isize, "write to the pty");
}

/// The newest complete frame in the output (frames start with cursor home and
/// end with clear-to-end-of-screen), as lines without escape sequences.
fn last_frame(out: &[u8]) -> Option<Vec<String>> {
    let text = String::from_utf8_lossy(out);
    let frame = text.rsplit("\x1b[H").find(|f| f.contains("\x1b[J"))?;
    let frame = frame.split("\x1b[J").next()?;
    Some(
        frame
            .replace("\x1b[K", "")
            .replace('\r', "")
            .lines()
            .map(str::to_string)
            .collect(),
    )
}

/// The master's and the slave's column of the row labelled `label` (the frame's
/// layout: an 18-character label, then a 26-character column per site).
fn columns(frame: &[String], label: &str) -> Option<(String, String)> {
    let l = frame
        .iter()
        .find(|l| l.len() > 18 && l[..18].trim_end() == label)?;
    let m = l.get(18..44).unwrap_or("").trim().to_string();
    let s = l.get(44..).unwrap_or("").trim().to_string();
    Some((m, s))
}

fn number(cell: &str, unit: &str) -> Option<f64> {
    cell.strip_suffix(unit)?.trim().parse().ok()
}

/// Everything a good frame of cell `cell` shows: both sites alive, engaged and
/// following, a round trip in milliseconds, packets flowing, fresh samples, the
/// jitter buffer's fill, port energies, passivity margin, tracking error and
/// force, and the channel energy S as the master's port energy minus the slave's.
fn frame_problems(frame: &[String], cell: &str) -> Vec<String> {
    let mut bad = Vec::new();
    if !frame
        .first()
        .is_some_and(|h| h.contains(&format!("cell {cell}")))
    {
        bad.push("header without the cell".into());
    }
    let want =
        |bad: &mut Vec<String>, label: &str, ok: &dyn Fn(&str) -> bool| match columns(frame, label)
        {
            Some((m, s)) if ok(&m) && ok(&s) => {}
            other => bad.push(format!("{label}: {other:?}")),
        };
    want(&mut bad, "liveliness", &|v| v == "alive");
    want(&mut bad, "link", &|v| v == "engaged");
    want(&mut bad, "rtt", &|v| {
        number(v, "ms").is_some_and(|x| x > 0.0 && x < 500.0)
    });
    want(&mut bad, "last state", &|v| {
        number(v, "ms").is_some_and(|x| x < 1000.0)
    });
    want(&mut bad, "packets sent", &|v| {
        v.parse::<u64>().is_ok_and(|n| n > 0)
    });
    want(&mut bad, "        accepted", &|v| {
        v.parse::<u64>().is_ok_and(|n| n > 0)
    });
    want(&mut bad, "loss", &|v| {
        number(v, "%").is_some_and(|x| (0.0..=100.0).contains(&x))
    });
    want(&mut bad, "e-stop", &|v| v == "no");
    want(&mut bad, "mode", &|v| v == "following");
    want(&mut bad, "jitter buffer", &|v| {
        v.parse::<f64>().is_ok_and(|x| (0.0..=1.0).contains(&x))
    });
    want(&mut bad, "port energy", &|v| {
        number(v, "J").is_some_and(f64::is_finite)
    });
    want(&mut bad, "passivity margin", &|v| {
        v == "-" || number(v, "J").is_some_and(f64::is_finite)
    });
    let pair_of = |v: &str, a: &str, b: &str| -> Option<(f64, f64)> {
        let (x, y) = v.split_once(", ")?;
        Some((number(x, a)?, number(y, b)?))
    };
    want(&mut bad, "tracking error", &|v| {
        pair_of(v, "cm", "rad").is_some_and(|(x, y)| x >= 0.0 && y >= 0.0)
    });
    want(&mut bad, "force", &|v| {
        pair_of(v, "N", "Nm").is_some_and(|(x, y)| x >= 0.0 && y >= 0.0)
    });
    let s = frame
        .iter()
        .find(|l| l.starts_with("channel energy S"))
        .and_then(|l| number(l.get(18..)?.trim(), "J"));
    let ports =
        columns(frame, "port energy").and_then(|(m, s)| Some(number(&m, "J")? - number(&s, "J")?));
    match (s, ports) {
        // Both shown to 4 decimals: the difference rounds by at most 1.5e-4.
        (Some(s), Some(d)) if (s - d).abs() <= 1.5e-4 => {}
        other => bad.push(format!("channel energy S against the ports: {other:?}")),
    }
    want(&mut bad, "session", &|v| {
        v.len() == 16 && v.chars().all(|c| c.is_ascii_hexdigit())
    });
    bad
}

/// Waits up to `timeout` for `proc` to exit, draining the pty meanwhile.
fn wait_exit(
    p: &mut Proc,
    pty: &Pty,
    buf: &mut Vec<u8>,
    timeout: Duration,
) -> Option<std::process::ExitStatus> {
    let t0 = Instant::now();
    while t0.elapsed() < timeout {
        if let Ok(Some(s)) = p.child.try_wait() {
            return Some(s);
        }
        read_until(pty, buf, Duration::from_millis(50), |_| false);
    }
    None
}

/// Whether the pty's line discipline is canonical, and whether it echoes.
fn line_mode(pty: &Pty) -> (bool, bool) {
    // SAFETY: tcgetattr into a termios we own.
    unsafe {
        let mut t: libc::termios = std::mem::zeroed();
        assert_eq!(libc::tcgetattr(pty.slave.as_raw_fd(), &mut t), 0);
        (t.c_lflag & libc::ICANON != 0, t.c_lflag & libc::ECHO != 0)
    }
}

fn run(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(TELEOP)
        .args(args)
        .env("NO_COLOR", "1")
        .stdin(Stdio::null())
        .output()
        .expect("run teleop watch");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn watch_on_a_pty_shows_both_sites_engaged_and_quits_on_q_and_ctrl_c() {
    let _serial = serial();
    let p = pair("watch", "wave", "free-sinusoid", "");
    let cell = format!("watch{}", std::process::id());
    let slave = Proc::spawn(
        &p.dir,
        "slave",
        &["slave", "--config", p.slave_cfg.to_str().unwrap()],
    );
    let master = Proc::spawn(
        &p.dir,
        "master",
        &["master", "--config", p.master_cfg.to_str().unwrap()],
    );
    let logs = || {
        format!(
            "--- slave\n{}\n--- master\n{}",
            slave.log_text(),
            master.log_text()
        )
    };
    let endpoint = format!("tcp/127.0.0.1:{}", p.slave_tcp);
    let watch_args = ["watch", "--cell", &cell, "--connect", &endpoint];

    // Live, on a terminal, until `q`.
    let pty = openpty();
    let mut watch = spawn_on_pty(&pty, &p.dir, &watch_args);
    let mut out = Vec::new();
    let engaged = read_until(&pty, &mut out, Duration::from_secs(40), |o| {
        last_frame(o).is_some_and(|f| frame_problems(&f, &cell).is_empty())
    });
    let frame = last_frame(&out).unwrap_or_default();
    assert!(
        engaged,
        "no frame showed both sites engaged: {:?}\n{}\n{}",
        frame_problems(&frame, &cell),
        frame.join("\n"),
        logs()
    );
    assert!(
        String::from_utf8_lossy(&out).starts_with("\x1b[?25l\x1b[2J"),
        "no screen set-up"
    );
    // While it watches, the terminal reads single keys without echo.
    assert_eq!(
        line_mode(&pty),
        (false, false),
        "while watching: (canonical, echo)"
    );
    let before_q = out.len();
    type_keys(&pty, b"q");
    let t_q = Instant::now();
    let status = wait_exit(&mut watch, &pty, &mut out, Duration::from_secs(5));
    let quit_s = t_q.elapsed().as_secs_f64();
    let tail = String::from_utf8_lossy(&out[before_q..]).into_owned();
    assert!(
        status.is_some_and(|s| s.success()),
        "after q: {status:?} in {quit_s:.1} s\n{tail}"
    );
    assert!(quit_s < 3.0, "q took {quit_s:.1} s");
    assert!(
        tail.contains("\x1b[?25h"),
        "the cursor was not shown again: {tail:?}"
    );
    assert_eq!(line_mode(&pty), (true, true), "after q: (canonical, echo)");
    println!("frame before q:\n{}", frame.join("\n"));

    // Again, until Ctrl-C typed on the terminal (a SIGINT from its line discipline).
    let pty = openpty();
    let mut watch = spawn_on_pty(&pty, &p.dir, &watch_args);
    let mut out = Vec::new();
    assert!(
        read_until(&pty, &mut out, Duration::from_secs(20), |o| last_frame(o)
            .is_some()),
        "no frame\n{}",
        String::from_utf8_lossy(&out)
    );
    type_keys(&pty, b"\x03");
    let status = wait_exit(&mut watch, &pty, &mut out, Duration::from_secs(5));
    assert!(
        status.is_some_and(|s| s.success()),
        "after Ctrl-C: {status:?}"
    );
    assert_eq!(
        line_mode(&pty),
        (true, true),
        "after Ctrl-C: (canonical, echo)"
    );

    // --once in a pipe: one plain line, no escape sequences.
    let (ok, stdout, stderr) = run(&[&watch_args[..], &["--once"]].concat());
    assert!(ok, "--once failed: {stderr}");
    assert_eq!(stdout.lines().count(), 1, "{stdout}");
    assert!(
        !stdout.contains('\x1b'),
        "escape sequences in a pipe: {stdout:?}"
    );
    assert!(stdout.starts_with(&format!("cell={cell} ")), "{stdout}");
    for want in [
        "| master alive=alive",
        "| slave alive=alive",
        "rtt=",
        "sent=",
        "channel_energy=",
        "energy=",
        "margin=",
        "fill=",
        "error=",
        "force=",
    ] {
        assert!(stdout.contains(want), "no {want:?} in {stdout}");
    }
    println!("--once: {stdout}");

    // --config of the slave: its cell, and connecting where it listens.
    let (ok, stdout, stderr) = run(&[
        "watch",
        "--config",
        p.slave_cfg.to_str().unwrap(),
        "--once",
        "--plain",
    ]);
    assert!(
        ok && stdout.starts_with(&format!("cell={cell} ")),
        "--config: {stdout}{stderr}"
    );

    // A cell nobody runs, on a session that works: a clear error naming it.
    let other = format!("nobody{}", std::process::id());
    let t0 = Instant::now();
    let (ok, _, stderr) = run(&[
        "watch",
        "--cell",
        &other,
        "--connect",
        &endpoint,
        "--once",
        "--timeout",
        "1",
    ]);
    assert!(!ok, "--once on an empty cell succeeded");
    assert!(
        stderr.contains(&format!("cell {other}")) && stderr.contains("no state"),
        "{stderr}"
    );
    assert!(
        t0.elapsed() < Duration::from_secs(10),
        "the timeout was not kept"
    );
    println!("empty cell: {stderr}");
    drop(watch);
    let _ = master.stop();
    let _ = slave.stop();
}

#[test]
fn watch_once_without_a_running_cell_and_bad_input_fail_with_clear_messages() {
    let _serial = serial();
    let cell = format!("empty{}", std::process::id());
    // Nothing listens on the endpoint.
    let refused = format!("tcp/127.0.0.1:{}", free_tcp());
    let (ok, _, stderr) = run(&[
        "watch",
        "--cell",
        &cell,
        "--connect",
        &refused,
        "--once",
        "--timeout",
        "1",
    ]);
    assert!(!ok, "succeeded with nothing running");
    assert!(
        stderr.contains(&format!("cell {cell}")) && stderr.contains(&refused),
        "{stderr}"
    );
    println!("nothing listening: {stderr}");
    // A session of its own (peer, listening), and nobody there.
    let listen = format!("tcp/127.0.0.1:{}", free_tcp());
    let (ok, _, stderr) = run(&[
        "watch",
        "--cell",
        &cell,
        "--listen",
        &listen,
        "--once",
        "--timeout",
        "1",
    ]);
    assert!(!ok, "succeeded with nothing running");
    assert!(
        stderr.contains(&format!("cell {cell}"))
            && stderr.contains("no state")
            && stderr.contains("within 1 s"),
        "{stderr}"
    );
    println!("nobody there: {stderr}");
    // Bad input.
    let (ok, _, stderr) = run(&["watch", "--cell", "a/b", "--once"]);
    assert!(
        !ok && stderr.contains("invalid cell name \"a/b\""),
        "{stderr}"
    );
    let (ok, _, stderr) = run(&["watch", "--cell", &cell, "--connect", "nonsense", "--once"]);
    assert!(
        !ok && stderr.contains("--connect")
            && stderr.contains("\"nonsense\" is not a Zenoh endpoint"),
        "{stderr}"
    );
    let (ok, _, stderr) = run(&["watch", "--once"]);
    assert!(!ok && stderr.contains("--cell"), "{stderr}");
    let dir = tempdir("watch-bad");
    let cfg = dir.join("site.toml");
    std::fs::write(
        &cfg,
        "[site]\ncell = \"c\"\n\n[zenoh]\nconect = [\"tcp/127.0.0.1:1\"]\n",
    )
    .unwrap();
    let (ok, _, stderr) = run(&["watch", "--config", cfg.to_str().unwrap(), "--once"]);
    assert!(
        !ok && stderr.contains("site.toml:5:") && stderr.contains("conect"),
        "{stderr}"
    );
}
