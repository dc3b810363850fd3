//! Test 7 of the lab: bad scenario files give an error naming the file, the line
//! and the key, and nothing runs half-configured.

use std::path::{Path, PathBuf};
use teleop_lab::{LabError, LabRequest, LoadedScenario};

const GOOD: &str = r#"
name = "good"
duration_s = 2.0

[scheme]
kind = "kfb"

[link]
delay_ms = 50
"#;

fn load(text: &str) -> Result<LoadedScenario, LabError> {
    LoadedScenario::from_source(Path::new("scenarios/bad.toml"), text.to_string())
}

fn located(text: &str) -> (teleop_lab::Location, String) {
    let err = load(text).expect_err("the file must be refused");
    let loc = err
        .location()
        .expect("a scenario error has a location")
        .clone();
    (loc, err.to_string())
}

#[test]
fn a_good_file_loads() {
    let l = load(GOOD).expect("valid");
    assert_eq!(l.scenario.name, "good");
    assert_eq!(l.scenario.delay_ticks(), 50);
}

#[test]
fn unknown_key_is_refused_with_file_line_and_key() {
    let text = GOOD.replace("delay_ms = 50", "delay_ms = 50\ndelay_mss = 3");
    let (loc, msg) = located(&text);
    assert_eq!(loc.file, PathBuf::from("scenarios/bad.toml"));
    assert_eq!(loc.line, 10, "{msg}");
    assert_eq!(loc.key, "link.delay_mss", "{msg}");
    assert!(msg.contains("scenarios/bad.toml:10:"), "{msg}");
    assert!(msg.contains("delay_mss"), "{msg}");
}

#[test]
fn unknown_top_level_key_is_refused() {
    let text = GOOD.replace("duration_s = 2.0", "duration_s = 2.0\ngian = 2");
    let (loc, msg) = located(&text);
    assert_eq!(loc.line, 4, "{msg}");
    assert_eq!(loc.key, "gian", "{msg}");
}

#[test]
fn wrong_type_is_refused_with_line_and_key() {
    let text = GOOD.replace("duration_s = 2.0", "duration_s = \"ten\"");
    let (loc, msg) = located(&text);
    assert_eq!(loc.line, 3, "{msg}");
    assert_eq!(loc.key, "duration_s", "{msg}");
}

#[test]
fn impossible_values_are_refused_naming_the_key_and_value() {
    let (loc, msg) = located(&GOOD.replace("delay_ms = 50", "delay_ms = -5"));
    assert_eq!((loc.line, loc.key.as_str()), (9, "link.delay_ms"), "{msg}");
    assert!(msg.contains("-5"), "{msg}");
    let (loc, msg) = located(&GOOD.replace("duration_s = 2.0", "duration_s = 0.0"));
    assert_eq!((loc.line, loc.key.as_str()), (3, "duration_s"), "{msg}");
    let (loc, msg) = located(&format!("{GOOD}\n[output]\ndecimate_hz = 300\n"));
    assert_eq!(loc.key, "output.decimate_hz", "{msg}");
    assert_eq!(loc.line, 12, "{msg}");
    let (loc, msg) = located(&GOOD.replace("name = \"good\"", "name = \"../escape\""));
    assert_eq!((loc.line, loc.key.as_str()), (2, "name"), "{msg}");
}

#[test]
fn broken_toml_is_refused_with_a_line() {
    let (loc, msg) = located(&GOOD.replace("[link]", "[link"));
    assert_eq!(loc.line, 8, "{msg}");
}

#[test]
fn nothing_runs_when_one_file_of_a_request_is_bad() {
    let dir = std::env::temp_dir().join(format!("teleop-lab-bad-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let good = dir.join("good.toml");
    let bad = dir.join("bad.toml");
    std::fs::write(&good, GOOD).unwrap();
    std::fs::write(
        &bad,
        GOOD.replace("name = \"good\"", "name = \"bad\"")
            .replace("delay_ms = 50", "delay_ms = \"x\""),
    )
    .unwrap();
    let out = dir.join("out");
    let err = teleop_lab::run(&LabRequest {
        scenarios: vec![good, bad.clone()],
        out: out.clone(),
        seed: None,
        progress: false,
    })
    .expect_err("a bad file refuses the whole request");
    assert_eq!(err.location().map(|l| l.file.clone()), Some(bad));
    assert!(
        !out.exists(),
        "nothing may be written before every file is valid"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn errors_inside_the_pieces_sections_name_their_keys() {
    // Unknown key inside an embedded, tagged section.
    let (loc, msg) = located(&GOOD.replace("kind = \"kfb\"", "kind = \"kfb\"\nkpp = [1.0]"));
    assert!(loc.key.starts_with("scheme"), "{msg}");
    assert!(loc.line >= 5, "{msg}");
    assert!(msg.contains("kpp"), "{msg}");
    // Wrong type inside a piece's section.
    let text =
        format!("{GOOD}\n[environment]\nkind = \"stiff_surface\"\nstiffness_n_per_m = \"hard\"\n");
    let (loc, msg) = located(&text);
    assert!(loc.key.starts_with("environment"), "{msg}");
    assert!(loc.line >= 11, "{msg}");
    // An impossible value the piece's own validate() refuses: named by its key path.
    let text = GOOD.replace(
        "kind = \"kfb\"",
        "kind = \"kfb\"\nkp = [1.0, 1.0, -3.0, 1.0, 1.0, 1.0]",
    );
    let (loc, msg) = located(&text);
    assert_eq!((loc.key.as_str(), loc.line), ("scheme.kp", 7), "{msg}");
    assert!(msg.contains("-3"), "{msg}");
    // A channel that cannot carry the scheme's samples.
    let (loc, msg) = located(&format!("{GOOD}\n[channel]\nkind = \"csm\"\n"));
    assert_eq!(loc.key, "channel.kind", "{msg}");
    // An unknown emulator profile.
    let (loc, msg) = located(&GOOD.replace("delay_ms = 50", "profile = \"moon\""));
    assert_eq!((loc.key.as_str(), loc.line), ("link.profile", 9), "{msg}");
}

#[test]
fn a_field_missing_from_the_top_level_is_named_as_such_with_no_false_place() {
    let (loc, text) = located(&GOOD.replace("name = \"good\"\n", ""));
    assert_eq!(loc.line, 0, "{text}");
    assert_eq!(
        text, "scenarios/bad.toml: missing field `name` (top level)",
        "{text}"
    );
    // Unknown at the top level: its line and key.
    let (loc, text) = located(&GOOD.replace("duration_s = 2.0", "duration_s = 2.0\ndurations = 1"));
    assert_eq!(loc.line, 4, "{text}");
    assert!(
        text.starts_with("scenarios/bad.toml:4:1: key `durations`: unknown field"),
        "{text}"
    );
}
