//! The frequency-response experiment and the Z-width sweep, end to end.

use std::path::PathBuf;
use teleop_lab::{LabRequest, frequency::FrequencyReport};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn run_frequency(names: &[&str], out: &str) -> Vec<serde_json::Value> {
    let out = std::env::temp_dir().join(out);
    let _ = std::fs::remove_dir_all(&out);
    let req = LabRequest {
        scenarios: names
            .iter()
            .map(|n| root().join("scenarios/frequency").join(format!("{n}.toml")))
            .collect(),
        out: out.clone(),
        seed: None,
        progress: false,
    };
    teleop_lab::run(&req).expect("lab run");
    names
        .iter()
        .map(|n| {
            let text = std::fs::read_to_string(out.join(n).join("frequency.json")).unwrap();
            serde_json::from_str(&text).unwrap()
        })
        .collect()
}

#[test]
fn print_all() {
    let names: Vec<String> = ["kfb", "peb", "wave", "wave-matrix", "tdpa"]
        .iter()
        .flat_map(|s| [0, 50, 200].map(|d| format!("freq-{s}-{d}ms")))
        .collect();
    let refs: Vec<&str> = names.iter().map(|s| s.as_str()).collect();
    let r = run_frequency(&refs, "teleop-freq-print");
    for (n, v) in names.iter().zip(&r) {
        println!(
            "{n}: max model error {} line {} min coh {}",
            v["max_model_error"], v["max_line_model_error"], v["min_coherence"]
        );
        for l in v["lines"].as_array().unwrap() {
            println!(
                "  {:5.2} Hz |Zd| {:8.2} ∠{:7.1} model {:8.2} ∠{:7.1} err {:.3} line {:8.2} ∠{:7.1} err {:.3} coh {:.4} | Ze meas {:8.2} ∠{:6.1} vs {:8.2} ∠{:6.1}",
                l["frequency_hz"].as_f64().unwrap(),
                l["z_display_mag"].as_f64().unwrap(),
                l["z_display_phase_deg"].as_f64().unwrap(),
                l["model_mag"].as_f64().unwrap_or(f64::NAN),
                l["model_phase_deg"].as_f64().unwrap_or(f64::NAN),
                l["model_error"].as_f64().unwrap_or(f64::NAN),
                l["line_model_mag"].as_f64().unwrap_or(f64::NAN),
                l["line_model_phase_deg"].as_f64().unwrap_or(f64::NAN),
                l["line_model_error"].as_f64().unwrap_or(f64::NAN),
                l["z_display_coherence"].as_f64().unwrap(),
                l["z_env_measured_mag"].as_f64().unwrap(),
                l["z_env_measured_phase_deg"].as_f64().unwrap(),
                l["z_env_mag"].as_f64().unwrap(),
                l["z_env_phase_deg"].as_f64().unwrap(),
            );
        }
    }
    let _ = std::mem::size_of::<FrequencyReport>();
}
