//! The systemd units in `deploy/systemd` pass `systemd-analyze verify` with no
//! warning (an unknown or misspelt directive is a warning there, so it fails
//! here), with the binary path pointed at the one under test, and carry the
//! hardening and restart policy the README promises. Skipped where
//! `systemd-analyze` is missing, a failure with `CI=true`.

mod common;
use common::*;
use std::path::Path;
use std::process::Command;

#[test]
fn the_units_verify_cleanly_and_are_hardened() {
    if Command::new("systemd-analyze")
        .arg("--version")
        .output()
        .is_err()
    {
        let msg = "systemd-analyze is not installed";
        assert!(
            std::env::var("CI").as_deref() != Ok("true"),
            "{msg} (CI=true)"
        );
        eprintln!("systemd_units skipped: {msg}");
        return;
    }
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/systemd");
    let dir = tempdir("units");
    let mut names = Vec::new();
    for role in ["slave", "master", "router"] {
        let name = format!("teleop-{role}.service");
        let text = std::fs::read_to_string(src.join(&name)).unwrap();
        assert!(
            text.contains(&format!(
                "ExecStart=/usr/local/bin/teleop {role} --config /etc/teleop/{role}.toml"
            )),
            "{name}"
        );
        for d in [
            "NoNewPrivileges=yes",
            "ProtectSystem=strict",
            "ProtectHome=yes",
            "PrivateTmp=yes",
            "DynamicUser=yes",
            "KillSignal=SIGINT",
            "SystemCallFilter=@system-service",
        ] {
            assert!(text.contains(d), "{name} lacks {d}");
        }
        assert!(
            text.contains("Restart=on-failure") || text.contains("Restart=always"),
            "{name}: no restart policy"
        );
        if role == "router" {
            assert!(
                text.contains("CapabilityBoundingSet=\n"),
                "the router needs no capability"
            );
        } else {
            // Exactly what the real-time loop needs: SCHED_FIFO and mlockall.
            assert!(
                text.contains("CapabilityBoundingSet=CAP_SYS_NICE CAP_IPC_LOCK\n"),
                "{name}"
            );
            assert!(
                text.contains("AmbientCapabilities=CAP_SYS_NICE CAP_IPC_LOCK\n"),
                "{name}"
            );
            assert!(
                text.contains("LimitRTPRIO=") && text.contains("LimitMEMLOCK="),
                "{name}"
            );
        }
        std::fs::write(
            dir.join(&name),
            text.replace("/usr/local/bin/teleop", TELEOP),
        )
        .unwrap();
        names.push(dir.join(&name).display().to_string());
    }
    let out = Command::new("systemd-analyze")
        .arg("verify")
        .arg("--man=no")
        .args(&names)
        .output()
        .expect("run systemd-analyze");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "systemd-analyze verify failed:\n{err}"
    );
    let warnings: Vec<&str> = err.lines().filter(|l| l.contains("teleop-")).collect();
    assert!(warnings.is_empty(), "systemd-analyze warned:\n{err}");
    // The check can fail: a misspelt directive is reported.
    let bad = dir.join("teleop-bad.service");
    let text = std::fs::read_to_string(&names[0]).unwrap();
    std::fs::write(
        &bad,
        text.replace("NoNewPrivileges=yes", "NoNewPrivilegez=yes"),
    )
    .unwrap();
    let out = Command::new("systemd-analyze")
        .args(["verify", "--man=no", bad.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("NoNewPrivilegez"));
}
