//! The summary's link statistics carry the receiving endpoints' counters: over an
//! emulated link that corrupts 5 % of the copies, the corrupted datagrams show up
//! as CRC or structural rejections, and every delivered datagram is counted once.

use std::path::Path;
use teleop_lab::output::summary::{RunInfo, summarize};
use teleop_lab::{LoadedScenario, pieces, runner};

fn corrupting(channel: &str) -> LoadedScenario {
    let text = format!(
        "name = \"corrupt\"\nduration_s = 3.0\n[scheme]\nkind = \"wave\"\n\
         [environment]\nkind = \"stiff_surface\"\npoint_cm = [35.0, 0.0, 33.86]\n\
         [operator]\npreset = \"stiff-press\"\n[channel]\nkind = \"{channel}\"\n\
         [link.emulator]\ndelay = {{ mean_ms = 20.0, jitter_ms = 5.0, distribution = \"normal\" }}\n\
         duplicate = {{ probability = 0.02 }}\ncorrupt = {{ probability = 0.05 }}\n"
    );
    LoadedScenario::from_source(Path::new("corrupt.toml"), text).expect("valid")
}

#[test]
fn summary_link_stats_count_corrupted_datagrams_as_crc_or_malformed() {
    for channel in ["plain", "plain-hold", "csm", "wave-integral"] {
        let l = corrupting(channel);
        let s = &l.scenario;
        let (mut rig, info) = pieces::build(s).expect("builds");
        let rec = runner::run_rig(s, rig.as_mut(), info.force_scale, None);
        let ls = rig.link_summary().expect("emulated link");
        // Corrupted copies still in flight at the end are not delivered, hence ≤.
        let refused_corrupt = ls.crc_rejected + ls.malformed;
        assert!(refused_corrupt > 0, "{channel}: {ls:?}");
        assert!(refused_corrupt <= ls.corrupted, "{channel}: {ls:?}");
        assert!(ls.corrupted - refused_corrupt <= 20, "{channel}: {ls:?}");
        let counted = ls.accepted
            + ls.crc_rejected
            + ls.malformed
            + ls.wrong_session
            + ls.unexpected_kind
            + ls.duplicates
            + ls.stale
            + ls.refused_by_block;
        assert_eq!(counted, ls.delivered, "{channel}: {ls:?}");
        assert!(ls.duplicates > 0, "{channel}: {ls:?}");
        assert_eq!(
            (ls.wrong_session, ls.unexpected_kind, ls.refused_by_block),
            (0, 0, 0),
            "{channel}"
        );
        // And summary.json shows them.
        let info = RunInfo {
            link_stats: Some(ls),
            ..info
        };
        let json = serde_json::to_string(&summarize(s, &info, &rec)).unwrap();
        assert!(
            json.contains(&format!("\"crc_rejected\":{}", ls.crc_rejected)),
            "{json}"
        );
        assert!(json.contains(&format!("\"malformed\":{}", ls.malformed)));
    }
}

/// A recorded link as `teleop record trace` writes it (`delay_ms,lost` per
/// datagram): every datagram takes the row of its index, so a trace losing every
/// tenth datagram loses exactly a tenth each way, and the run's link is named as
/// the trace, not as the emulator's zero default delay.
#[test]
fn a_per_packet_trace_sets_each_datagrams_fate_and_names_the_link() {
    let dir = std::env::temp_dir().join(format!("teleop-lab-trace-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let trace = dir.join("m2s.csv");
    let mut csv = String::from("# teleop record trace: m2s\ndelay_ms,lost\n");
    for k in 0..10 {
        csv += &format!("{:.3},{}\n", 40.0 + k as f64 * 0.5, u8::from(k == 9));
    }
    std::fs::write(&trace, csv).unwrap();
    let text = format!(
        "name = \"traced\"\nduration_s = 3.0\n[scheme]\nkind = \"wave\"\n\
         [environment]\nkind = \"stiff_surface\"\npoint_cm = [35.0, 0.0, 33.86]\n\
         [operator]\npreset = \"stiff-press\"\n\
         [link.emulator.trace]\npath = {:?}\nend = \"loop\"\n\
         [link.emulator_back.trace]\npath = {:?}\nend = \"loop\"\n",
        trace.display().to_string(),
        trace.display().to_string()
    );
    let l = LoadedScenario::from_source(Path::new("traced.toml"), text).expect("valid");
    let s = &l.scenario;
    let (mut rig, info) = pieces::build(s).expect("builds");
    assert_eq!(info.link, "trace m2s.csv");
    runner::run_rig(s, rig.as_mut(), info.force_scale, None);
    let ls = rig.link_summary().expect("emulated link");
    assert!(ls.sent >= 5000, "{ls:?}");
    assert_eq!(ls.lost, ls.sent / 10, "{ls:?}");
    let _ = std::fs::remove_dir_all(&dir);
}
