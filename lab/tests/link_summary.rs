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
