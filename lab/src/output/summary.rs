//! `summary.json`: the judged figures of one run.

use crate::error::LabError;
use crate::metrics::{
    self, Chatter, FeltStiffness, Oscillation, PerAxis, detect_oscillation,
    detect_oscillation_masked, felt_stiffness_fit, oscillation_signals, wave_felt_stiffness,
};
use crate::record::Recording;
use crate::scenario::Scenario;
use crate::stiffness::{self, Staircase};
use serde::Serialize;
use std::path::Path;

/// Facts about the composed run that the summary needs beside the recording.
#[derive(Debug, Clone, Default)]
pub struct RunInfo {
    /// Scheme name as the table shows it (`kfb`, `peb`, `wave`, `tdpa`, …).
    pub scheme: String,
    /// Link description (`constant 50 ms`, `emulator transatlantic`, …).
    pub link: String,
    /// Nominal one-way delay (s).
    pub delay_s: f64,
    /// Force scaling of the scheme (displayed = scale × environment); 1 without.
    pub force_scale: f64,
    /// Wave impedance b on the contact axis (N·s/m) for wave schemes.
    pub wave_impedance_n_s_per_m: Option<f64>,
    /// Stiffness of the environment along its normal (N/m), where it is a spring.
    pub environment_stiffness_n_per_m: Option<f64>,
    /// Stiffness of the slave's own servo along the normal (N/m): the integral
    /// gain K_i of its velocity PI (4.3), a spring in series with the environment.
    pub servo_stiffness_n_per_m: Option<f64>,
    /// The contact normal axis (0 = x, 1 = y, 2 = z).
    pub normal_axis: usize,
    /// Link statistics (for emulated links).
    pub link_stats: Option<LinkSummary>,
}

/// What the emulated link did (both directions added).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct LinkSummary {
    /// Datagrams sent.
    pub sent: u64,
    /// Datagrams delivered.
    pub delivered: u64,
    /// Datagrams lost (all causes).
    pub lost: u64,
    /// Datagrams delivered twice.
    pub duplicated: u64,
    /// Datagrams delivered out of order.
    pub reordered: u64,
    /// Copies the link corrupted (one bit flipped), whether delivered by the end of
    /// the run or still in flight.
    pub corrupted: u64,
    /// Delivered datagrams the receiving endpoints accepted and fed to their block.
    pub accepted: u64,
    /// Delivered datagrams refused for a bad CRC-32C.
    pub crc_rejected: u64,
    /// Delivered datagrams refused by another decode check (length, magic,
    /// version, kind, DOF, flags, echo, NaN/∞; a bit flip in the first 8 bytes
    /// reads as one of these, since decoding checks them before the CRC).
    pub malformed: u64,
    /// Valid packets of another session.
    pub wrong_session: u64,
    /// Valid packets of a kind the channel does not carry.
    pub unexpected_kind: u64,
    /// Packets whose index had already been received (the link's duplicates).
    pub duplicates: u64,
    /// Packets that arrived after a newer one had been accepted (reordered, late).
    pub stale: u64,
    /// Packets the receiving block refused (a wave-integral energy total decreased).
    pub refused_by_block: u64,
}

/// The judged figures of one run (written as `summary.json`).
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Scenario name.
    pub scenario: String,
    /// Thesis experiment or label.
    pub experiment: String,
    /// Scheme.
    pub scheme: String,
    /// Channel kind.
    pub channel: String,
    /// Link description.
    pub link: String,
    /// Seed used.
    pub seed: u64,
    /// Simulated duration (s).
    pub duration_s: f64,
    /// Fast-loop rate (Hz).
    pub rate_hz: f64,
    /// Ticks run.
    pub ticks: u64,
    /// RMSE of the controller's own error per axis (cm, rad), over following ticks.
    pub rmse_controller: PerAxis,
    /// RMSE of the forward-kinematics error per axis (cm, rad), over following rows.
    pub rmse_fk: PerAxis,
    /// Largest contact force magnitude at any tick (N).
    pub max_contact_force_n: f64,
    /// RMSE of |F_display/scale − F_env| over contact ticks (N); 0 without contact.
    pub force_rmse_n: f64,
    /// The displayed force's chatter per axis (N, N·m RMS of F_display/scale minus
    /// its 50 ms centred moving average, following ticks; [`metrics::chatter`]).
    pub display_chatter: Chatter,
    /// Time in contact (s).
    pub contact_time_s: f64,
    /// Smallest channel energy E(k) at any tick (J); < 0 means the channel generated energy.
    pub min_channel_energy_j: f64,
    /// When the minimum was reached (s).
    pub min_channel_energy_t_s: f64,
    /// Channel energy at the end (J).
    pub final_channel_energy_j: f64,
    /// A sustained oscillation or growth in the contact force or position error.
    pub oscillating: bool,
    /// The detector on the contact force magnitude (N).
    pub oscillation_force: Oscillation,
    /// The detector on the worst linear axis of the FK position error (cm).
    pub oscillation_error: Oscillation,
    /// Finite, within the bounds, not growing.
    pub stable: bool,
    /// Why not stable, when it is not.
    pub instability: Option<String>,
    /// Felt stiffness against the wave theory, where it applies.
    pub felt_stiffness: Option<FeltStiffness>,
    /// The felt stiffness measured from the holds of a press-and-hold staircase
    /// (per hold level and a fit) beside the quasi-static model of
    /// [`crate::stiffness`], with their relative error; for runs whose operator
    /// script presses and holds at least three times on a spring surface.
    pub felt_stiffness_staircase: Option<Staircase>,
    /// Link statistics, for emulated links.
    pub link_stats: Option<LinkSummary>,
}

/// Judges a recording.
pub fn summarize(s: &Scenario, info: &RunInfo, rec: &Recording) -> Summary {
    let rate_rows = s.output.decimate_hz;
    let start = (s.analysis.start_s * rate_rows).round() as usize;
    let (force, err) = oscillation_signals(&rec.rows);
    let contact: Vec<bool> = rec.rows.iter().map(|r| r.contact).collect();
    let oscillation_force = detect_oscillation_masked(
        &force,
        Some(&contact),
        rate_rows,
        start,
        &s.analysis,
        s.analysis.force_amplitude_n,
    );
    let oscillation_error = err
        .iter()
        .map(|e| {
            detect_oscillation(
                e,
                rate_rows,
                start,
                &s.analysis,
                s.analysis.error_amplitude_cm,
            )
        })
        .max_by(|a, b| {
            (a.oscillating(), a.max_amplitude)
                .partial_cmp(&(b.oscillating(), b.max_amplitude))
                .unwrap_or(std::cmp::Ordering::Equal)
        })
        .unwrap_or_default();
    let oscillating = oscillation_force.oscillating() || oscillation_error.oscillating();
    let rmse_fk = metrics::rmse_fk(&rec.rows);
    let max_err = rec
        .rows
        .iter()
        .map(|r| (r.err_fk[0].powi(2) + r.err_fk[1].powi(2) + r.err_fk[2].powi(2)).sqrt())
        .fold(0.0, f64::max);
    let instability = if let Some(k) = rec.first_non_finite {
        Some(format!("non-finite signal at tick {k}"))
    } else if rec.max_contact_force_n > s.analysis.force_bound_n {
        Some(format!(
            "contact force {:.1} N above the bound {} N",
            rec.max_contact_force_n, s.analysis.force_bound_n
        ))
    } else if max_err > s.analysis.error_bound_cm {
        Some(format!(
            "position error {max_err:.1} cm above the bound {} cm",
            s.analysis.error_bound_cm
        ))
    } else if oscillation_force.growing || oscillation_error.growing {
        Some(format!(
            "growing oscillation (force ×{:.1}, error ×{:.1} from first to last quarter)",
            oscillation_force.growth, oscillation_error.growth
        ))
    } else {
        None
    };
    let felt_stiffness = match (
        info.wave_impedance_n_s_per_m,
        info.environment_stiffness_n_per_m,
    ) {
        (Some(b), Some(k)) => {
            felt_stiffness_fit(&rec.rows, info.normal_axis).map(|(m, n)| FeltStiffness {
                measured_n_per_m: m / info.force_scale,
                environment_n_per_m: k,
                theory_n_per_m: wave_felt_stiffness(k, info.delay_s, b),
                servo_n_per_m: info.servo_stiffness_n_per_m,
                theory_with_servo_n_per_m: info
                    .servo_stiffness_n_per_m
                    .map(|ks| wave_felt_stiffness(1.0 / (1.0 / k + 1.0 / ks), info.delay_s, b)),
                rows: n,
            })
        }
        _ => None,
    };
    let dt = 1.0 / s.rate_hz;
    Summary {
        scenario: s.name.clone(),
        experiment: s.experiment.clone(),
        scheme: info.scheme.clone(),
        channel: s.channel.kind.as_str().to_string(),
        link: info.link.clone(),
        seed: s.seed,
        duration_s: s.duration_s,
        rate_hz: s.rate_hz,
        ticks: rec.ticks,
        rmse_controller: metrics::rmse_controller(rec),
        rmse_fk,
        max_contact_force_n: rec.max_contact_force_n,
        force_rmse_n: if rec.contact_ticks > 0 {
            (rec.force_err_sq / rec.contact_ticks as f64).sqrt()
        } else {
            0.0
        },
        display_chatter: metrics::chatter(rec),
        contact_time_s: rec.contact_ticks as f64 * dt,
        min_channel_energy_j: rec.min_energy_j,
        min_channel_energy_t_s: rec.min_energy_t,
        final_channel_energy_j: rec.rows.last().map_or(0.0, |r| r.energy_j),
        oscillating,
        oscillation_force,
        oscillation_error,
        stable: instability.is_none(),
        instability,
        felt_stiffness,
        felt_stiffness_staircase: stiffness::staircase(s, &rec.rows, oscillating),
        link_stats: info.link_stats,
    }
}

/// Writes `summary.json` (pretty, fields in declaration order; non-finite numbers,
/// which the recording never holds, would be written as null).
pub fn write_file(path: &Path, summary: &Summary) -> Result<(), LabError> {
    let mut text = serde_json::to_string_pretty(summary).map_err(|e| LabError::Write {
        path: path.to_path_buf(),
        source: std::io::Error::other(e),
    })?;
    text.push('\n');
    std::fs::write(path, text).map_err(|source| LabError::Write {
        path: path.to_path_buf(),
        source,
    })
}
