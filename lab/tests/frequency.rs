//! The frequency-response experiment and the Z-width sweep, end to end, on the
//! opt-in scenarios of `scenarios/frequency/` and `scenarios/zwidth/`.

use std::path::{Path, PathBuf};
use teleop_lab::zwidth::{self, Verdict};
use teleop_lab::{LabRequest, LoadedScenario};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// An empty folder `<name>-<pid>` under the system's temp folder, removed at
/// the end of the test (kept, and named, when the test fails).
struct Scratch(PathBuf);

impl Scratch {
    fn new(name: &str) -> Self {
        let d = std::env::temp_dir().join(format!("{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Scratch(d)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept: {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

fn run_frequency(names: &[&str], out: &str) -> Vec<serde_json::Value> {
    run_frequency_edited(names, out, |t| t)
}

/// Runs the shipped `names` with their TOML text passed through `edit` first,
/// in a scratch folder named after `out`.
fn run_frequency_edited(
    names: &[&str],
    out: &str,
    edit: impl Fn(String) -> String,
) -> Vec<serde_json::Value> {
    let scratch = Scratch::new(out);
    run_frequency_in(&scratch.0, names, edit)
}

/// Runs the shipped `names`, edited, with its output in `out`.
fn run_frequency_in(
    out: &Path,
    names: &[&str],
    edit: impl Fn(String) -> String,
) -> Vec<serde_json::Value> {
    let out = out.to_path_buf();
    let src = out.join("scenarios");
    std::fs::create_dir_all(&src).unwrap();
    let scenarios = names
        .iter()
        .map(|n| {
            let file = format!("{n}.toml");
            let text =
                std::fs::read_to_string(root().join("scenarios/frequency").join(&file)).unwrap();
            let path = src.join(file);
            std::fs::write(&path, edit(text)).unwrap();
            path
        })
        .collect();
    let req = LabRequest {
        scenarios,
        out: out.clone(),
        seed: None,
        progress: false,
    };
    teleop_lab::run(&req).expect("lab run");
    names
        .iter()
        .map(|n| {
            let dir = out.join(n);
            for f in ["frequency.csv", "frequency.svg"] {
                assert!(dir.join(f).is_file(), "{n}: no {f}");
            }
            let text = std::fs::read_to_string(dir.join("frequency.json")).unwrap();
            serde_json::from_str(&text).unwrap()
        })
        .collect()
}

fn lines(v: &serde_json::Value) -> &Vec<serde_json::Value> {
    v["lines"].as_array().expect("lines")
}

fn f(l: &serde_json::Value, key: &str) -> f64 {
    l[key].as_f64().unwrap_or_else(|| panic!("{key} missing"))
}

/// The upper end of the band where the wave line's linear model claims to hold:
/// below it the multisine's lines are well above the master's 1000-CPR velocity
/// noise and the arm's and the hand's dynamics are slow against the line.
const WAVE_BAND_HZ: f64 = 3.0;
/// The upper end of that band with the master observer's dead band (the shipped
/// wave runs): from 1 Hz the observer coasting inside the reading's cell lags the
/// estimate more than its linear model says (up to 24 % at 1–2 Hz).
const WAVE_DEAD_BAND_HZ: f64 = 0.75;
/// Tolerance of the wave-line model on the measured slave port, |Z_d − Z|/|Z|.
const WAVE_LINE_TOLERANCE: f64 = 0.2;

const WAVES: [&str; 3] = ["freq-wave-0ms", "freq-wave-50ms", "freq-wave-200ms"];

/// Holds every wave run's measured Z_d to the line model on the measured slave
/// port within `tolerance` up to `band_hz` (and the coherence above 0.99).
fn check_wave_line(what: &str, reports: &[serde_json::Value], band_hz: f64, tolerance: f64) {
    for (n, r) in WAVES.iter().zip(reports) {
        let mut worst: f64 = 0.0;
        for l in lines(r).iter().filter(|l| f(l, "frequency_hz") <= band_hz) {
            let e = f(l, "line_model_error");
            worst = worst.max(e);
            assert!(
                e <= tolerance,
                "{n} ({what}) at {} Hz: |Z_d| {:.2} ∠{:.1}° against the line's {:.2} ∠{:.1}° (error {e:.3})",
                f(l, "frequency_hz"),
                f(l, "z_display_mag"),
                f(l, "z_display_phase_deg"),
                f(l, "line_model_mag"),
                f(l, "line_model_phase_deg"),
            );
            assert!(f(l, "z_display_coherence") > 0.99, "{n}: {l}");
        }
        eprintln!("{n} ({what}): worst wave-line error to {band_hz} Hz {worst:.3}");
    }
}

/// Puts `line` into the scenario's `[supervisor]` section.
fn supervisor_key(line: &'static str) -> impl Fn(String) -> String {
    move |t: String| t.replace("[supervisor]\n", &format!("[supervisor]\n{line}\n"))
}

#[test]
fn wave_displayed_impedance_follows_the_observer_wave_line_on_the_measured_slave_port_within_20_percent_to_0_75_hz()
 {
    let reports = run_frequency(&WAVES, "teleop-freq-wave");
    check_wave_line("observer", &reports, WAVE_DEAD_BAND_HZ, WAVE_LINE_TOLERANCE);
    // The delay shows as it should: the displayed stiffness at the lowest line
    // falls with the round trip (wave theory: b k/(b + k T_d) for a spring).
    let low: Vec<f64> = reports
        .iter()
        .map(|r| f(&lines(r)[0], "z_display_mag"))
        .collect();
    assert!(low[0] > low[1] && low[1] > low[2], "{low:?}");
}

#[test]
fn without_the_observers_dead_band_the_wave_line_holds_within_20_percent_to_3_hz() {
    // The observer told of counts of 2π·10⁻⁹ rad: a dead band of 3·10⁻⁹ rad, i.e.
    // none, on the same 1000-CPR encoder.
    let edit = supervisor_key("master_encoder_counts_per_rev = 1e9");
    let reports = run_frequency_edited(&WAVES, "teleop-freq-wave-nodb", edit);
    check_wave_line("no dead band", &reports, WAVE_BAND_HZ, WAVE_LINE_TOLERANCE);
}

#[test]
fn on_an_unquantized_master_the_observer_wave_line_holds_within_5_percent_to_3_hz() {
    // 10⁷ counts per revolution on the encoder and in the observer: the linear
    // model of the observer and the line, with nothing left out.
    let edit = |t: String| {
        supervisor_key("master_encoder_counts_per_rev = 1e7")(t)
            + "\n[devices.master.params]\nencoder_counts_per_rev = 1e7\n"
    };
    let reports = run_frequency_edited(&WAVES, "teleop-freq-wave-noq", edit);
    check_wave_line("unquantized", &reports, WAVE_BAND_HZ, 0.05);
}

#[test]
fn on_an_unquantized_master_the_observer_damping_wave_line_holds_within_5_percent_to_3_hz() {
    // The observer's velocity in the damping, its position's rate in the wave
    // (`master_velocity = "observer-damping"`), with nothing quantized: the model
    // Z_d = (b H + (Z_w − b) H_p)/(1 + b K + (Z_w − b) K_p).
    let edit = |t: String| {
        supervisor_key(
            "master_velocity = \"observer-damping\"\nmaster_encoder_counts_per_rev = 1e7",
        )(t) + "\n[devices.master.params]\nencoder_counts_per_rev = 1e7\n"
    };
    let reports = run_frequency_edited(&WAVES, "teleop-freq-wave-damping", edit);
    check_wave_line(
        "observer-damping, unquantized",
        &reports,
        WAVE_BAND_HZ,
        0.05,
    );
    for r in &reports {
        assert!(
            r["model"].as_str().unwrap().contains("H_p"),
            "{}",
            r["model"]
        );
    }
}

#[test]
fn with_the_filtered_derivative_the_wave_line_holds_within_20_percent_to_3_hz() {
    let edit = supervisor_key("master_velocity = \"filtered\"");
    let reports = run_frequency_edited(&WAVES, "teleop-freq-wave-filtered", edit);
    check_wave_line("filtered", &reports, WAVE_BAND_HZ, WAVE_LINE_TOLERANCE);
    for r in &reports {
        assert!(
            r["model"].as_str().unwrap().contains("H_v"),
            "{}",
            r["model"]
        );
    }
}

#[test]
fn closed_loop_estimate_of_the_environment_matches_its_configured_impedance_within_3_percent() {
    let names = ["freq-wave-0ms", "freq-peb-0ms"];
    for (n, r) in names.iter().zip(run_frequency(&names, "teleop-freq-env")) {
        for l in lines(&r) {
            let (m, p) = (f(l, "z_env_measured_mag"), f(l, "z_env_measured_phase_deg"));
            let (m0, p0) = (f(l, "z_env_mag"), f(l, "z_env_phase_deg"));
            assert!((m / m0 - 1.0).abs() < 0.03, "{n}: |Z_e| {m} vs {m0} at {l}");
            assert!((p - p0).abs() < 3.0, "{n}: ∠Z_e {p} vs {p0}");
        }
    }
}

#[test]
fn peb_without_delay_follows_its_delayed_model_on_the_measured_slave_port_within_15_percent() {
    let r = &run_frequency(&["freq-peb-0ms"], "teleop-freq-peb")[0];
    for l in lines(r) {
        assert!(f(l, "line_model_error") < 0.15, "{l}");
    }
}

fn zwidth_scenario(scheme: &str, threads: usize) -> LoadedScenario {
    let path = root().join(format!("scenarios/zwidth/zwidth-{scheme}.toml"));
    let mut l = LoadedScenario::load(&path).expect("valid");
    let z = l.scenario.zwidth.as_mut().expect("[zwidth]");
    // A corner of the shipped grid keeps the test short.
    z.delays_ms = vec![0.0, 50.0];
    z.stiffness_n_per_m = vec![1e3, 3e4];
    z.damping_ns_per_m = vec![0.0, 100.0];
    z.threads = threads;
    l
}

#[test]
fn zwidth_finds_peb_unstable_with_delay_and_waves_passive_over_a_wider_region() {
    let peb = zwidth::sweep(&zwidth_scenario("peb", 0).scenario).unwrap();
    let wave = zwidth::sweep(&zwidth_scenario("wave", 0).scenario).unwrap();
    assert_eq!((peb.len(), wave.len()), (8, 8));
    let delayed_peb_unstable = peb
        .iter()
        .filter(|p| p.delay_ms > 0.0 && p.verdict == Verdict::Unstable)
        .count();
    assert!(delayed_peb_unstable > 0, "{peb:#?}");
    let passive =
        |ps: &[zwidth::Point]| ps.iter().filter(|p| p.verdict == Verdict::Passive).count();
    assert!(passive(&wave) > passive(&peb), "{wave:#?}\n{peb:#?}");
    // Waves are passive whatever the delay: S(k) ≥ 0 on every point.
    for p in &wave {
        assert_eq!(p.verdict, Verdict::Passive, "{p:?}");
        assert!(p.min_channel_energy_j >= -1e-9, "{p:?}");
    }
}

#[test]
fn zwidth_of_tdpa_touches_the_surface_at_every_delay() {
    // The shipped TDPA configuration (orientation first, the received velocity
    // low-passed): with TDPA's defaults the delayed rows stopped short of the
    // surface, so they tested nothing.
    let mut l = zwidth_scenario("tdpa", 0);
    let z = l.scenario.zwidth.as_mut().unwrap();
    z.delays_ms = vec![50.0, 200.0];
    z.stiffness_n_per_m = vec![3e4];
    z.damping_ns_per_m = vec![0.0];
    let points = zwidth::sweep(&l.scenario).unwrap();
    assert_eq!(points.len(), 2);
    for p in &points {
        assert!(p.max_contact_force_n > 2.0, "{p:?}");
        assert_eq!(p.verdict, Verdict::Passive, "{p:?}");
    }
}

#[test]
fn zwidth_output_is_the_same_on_one_thread_and_on_many() {
    let (a, b) = (
        Scratch::new("teleop-zwidth-1"),
        Scratch::new("teleop-zwidth-3"),
    );
    zwidth::run_and_write(&zwidth_scenario("peb", 1), &a.0).unwrap();
    zwidth::run_and_write(&zwidth_scenario("peb", 3), &b.0).unwrap();
    for f in ["zwidth.csv", "zwidth.md", "zwidth.svg"] {
        let read = |d: &Path| std::fs::read(d.join(f)).unwrap();
        assert_eq!(read(&a.0), read(&b.0), "{f} differs");
    }
}

#[test]
fn frequency_output_is_byte_identical_run_to_run() {
    let read = |out: &str| {
        let s = Scratch::new(out);
        run_frequency_in(&s.0, &["freq-wave-50ms"], |t| t);
        let d = s.0.join("freq-wave-50ms");
        ["frequency.csv", "frequency.json", "frequency.svg"]
            .map(|f| std::fs::read(d.join(f)).unwrap())
    };
    assert!(read("teleop-freq-det-a") == read("teleop-freq-det-b"));
}

#[test]
fn frequency_and_zwidth_sections_refuse_what_they_cannot_run_naming_the_key() {
    let base =
        std::fs::read_to_string(root().join("scenarios/frequency/freq-wave-0ms.toml")).unwrap();
    let refused = |text: String, key: &str| {
        let e = LoadedScenario::from_source(Path::new("f.toml"), text).expect_err("refused");
        let loc = e.location().expect("located").key.clone();
        assert_eq!(loc, key, "{e}");
    };
    refused(
        base.replace("[link]", "[operator]\npreset = \"stiff-press\"\n\n[link]"),
        "operator",
    );
    refused(
        base.replace("base_frequency_hz = 0.25", "base_frequency_hz = 0.3"),
        "frequency_response.base_frequency_hz",
    );
    refused(
        base.replace("duration_s = 14.0", "duration_s = 10.0"),
        "duration_s",
    );
    refused(
        base.replace(
            "harmonics = [1, 2, 3, 4, 6, 8, 12, 16, 24, 32]",
            "harmonics = [1, 2, 2000]",
        ),
        "frequency_response.harmonics",
    );
    let z = std::fs::read_to_string(root().join("scenarios/zwidth/zwidth-wave.toml")).unwrap();
    refused(
        z.replace("kind = \"stiff_surface\"", "kind = \"box_lid\"")
            .replace(
                "point_cm = [35.0, 0.0, 33.86]\nstiffness_n_per_m = 30000.0\n",
                "",
            ),
        "environment.kind",
    );
    refused(
        z.replace("delays_ms = [0, 50, 200]", "delays_ms = [50, 0]"),
        "zwidth.delays_ms",
    );
}

#[test]
fn a_request_with_several_zwidth_scenarios_writes_the_comparison_from_their_csv() {
    let scratch = Scratch::new("teleop-zwidth-compare");
    let dir = &scratch.0;
    let mut files = Vec::new();
    for s in ["peb", "wave"] {
        let text =
            std::fs::read_to_string(root().join(format!("scenarios/zwidth/zwidth-{s}.toml")))
                .unwrap()
                .replace("delays_ms = [0, 50, 200]", "delays_ms = [50]")
                .replace(
                    "stiffness_n_per_m = [100, 300, 1000, 3000, 10000, 30000, 100000, 300000, 1000000, 3000000, 10000000, 30000000, 100000000]",
                    "stiffness_n_per_m = [1000, 30000]",
                )
                .replace(
                    "damping_ns_per_m = [0, 10, 30, 100, 300]",
                    "damping_ns_per_m = [10]",
                );
        let f = dir.join(format!("{s}.toml"));
        std::fs::write(&f, text).unwrap();
        files.push(f);
    }
    let out = dir.join("out");
    teleop_lab::run(&LabRequest {
        scenarios: files,
        out: out.clone(),
        seed: None,
        progress: false,
    })
    .unwrap();
    let md = std::fs::read_to_string(out.join("zwidth-compare.md")).unwrap();
    assert!(out.join("zwidth-compare.svg").is_file());
    // PEB at 50 ms renders neither k; waves render both passively, to the grid's end.
    assert!(
        md.contains("| 50 | 10 | none / none | 30000+ / 30000+ |"),
        "{md}"
    );
    let csv = std::fs::read_to_string(out.join("zwidth-wave").join("zwidth.csv")).unwrap();
    let points = zwidth::parse_csv(&csv).expect("parses");
    assert_eq!(zwidth::csv(&points), csv);
}

#[test]
fn the_analytic_termination_with_the_arms_mass_and_friction_holds_on_the_shipped_runs() {
    // (run, band's upper end in Hz, tolerance): PEB on every line; TDPA at 0 ms (its
    // controller idle); the wave runs to 0.75 Hz (the observer's dead band, above)
    // and looser to 3 Hz; frictionless runs at 0.25 Hz, where the arm's mass is
    // negligible.
    let cases = [
        ("freq-peb-0ms", 8.0, 0.20),
        ("freq-tdpa-0ms", 8.0, 0.35),
        ("freq-wave-0ms", 0.75, 0.20),
        ("freq-wave-50ms", 0.75, 0.20),
        ("freq-wave-200ms", 0.75, 0.20),
        ("freq-wave-matrix-0ms", 0.75, 0.20),
        ("freq-wave-0ms", 3.0, 0.30),
        ("freq-wave-50ms", 3.0, 0.30),
        ("freq-wave-200ms", 3.0, 0.30),
        ("freq-wave-matrix-0ms", 3.0, 0.30),
        ("freq-peb-0ms-frictionless", 0.25, 0.10),
        ("freq-wave-0ms-frictionless", 0.25, 0.10),
    ];
    let mut names: Vec<&str> = cases.iter().map(|c| c.0).collect();
    names.sort();
    names.dedup();
    let r = run_frequency(&names, "teleop-freq-arm");
    let run = |n: &str| &r[names.iter().position(|m| *m == n).unwrap()];
    for (n, hz, tol) in cases {
        let v = run(n);
        let worst = lines(v)
            .iter()
            .filter(|l| f(l, "frequency_hz") <= hz + 1e-9)
            .map(|l| f(l, "model_error"))
            .fold(0.0, f64::max);
        eprintln!(
            "{n} to {hz} Hz: max model_error {:.1} % (arm {})",
            100.0 * worst,
            v["arm"]
        );
        assert!(worst < tol, "{n} to {hz} Hz: {worst} ≥ {tol}");
    }
    // The friction is the large term: with it the arm's port adds hundreds of N·s/m.
    let b = |n: &str| f(&run(n)["arm"], "coulomb_ns_per_m") + f(&run(n)["arm"], "viscous_ns_per_m");
    assert!(b("freq-peb-0ms") > 100.0 && b("freq-peb-0ms-frictionless") == 0.0);
}

#[test]
fn coulomb_gain_tends_to_the_smoothings_slope_and_to_the_relays_gain() {
    use teleop_lab::frequency::coulomb_gain;
    let (f_c, v_s) = (2.0, 0.02);
    // σ ≪ v_s: the tanh's linear part F_c/v_s.
    let small = coulomb_gain(f_c, v_s, 1e-4);
    assert!((small / (f_c / v_s) - 1.0).abs() < 1e-3, "{small}");
    // σ ≫ v_s: a relay's Gaussian-input gain √(2/π) F_c/σ.
    let sigma = 10.0;
    let big = coulomb_gain(f_c, v_s, sigma);
    let relay = (2.0 / std::f64::consts::PI).sqrt() * f_c / sigma;
    assert!((big / relay - 1.0).abs() < 0.01, "{big} {relay}");
}
