//! The Markdown table comparing runs: one row per scenario, grouped by experiment.

use super::summary::Summary;
use std::fmt::Write;

/// The table as Markdown (header, then rows in the order given).
pub fn markdown(summaries: &[Summary]) -> String {
    let mut s = String::new();
    s.push_str("| experiment | scenario | scheme | channel | link | RMSE ctrl (cm) | RMSE FK (cm) | max F (N) | force RMSE (N) | chatter x/y/z (N) | min E (J) | oscillating | stable | felt k / theory (N/m) |\n");
    s.push_str("|---|---|---|---|---|---:|---:|---:|---:|---:|---:|---|---|---|\n");
    for m in summaries {
        let felt =
            m.felt_stiffness
                .map_or("—".to_string(), |f| match f.theory_with_servo_n_per_m {
                    Some(ws) => format!(
                        "{:.0} / {:.0} (servo in series: {:.0})",
                        f.measured_n_per_m, f.theory_n_per_m, ws
                    ),
                    None => format!("{:.0} / {:.0}", f.measured_n_per_m, f.theory_n_per_m),
                });
        let felt = match &m.felt_stiffness_staircase {
            Some(st) => format!(
                "{felt}; holds {:.0} / model {:.0} ({:+.1} %{})",
                st.fit_n_per_m,
                st.model.n_per_m,
                st.fit_error * 100.0,
                if st.model_claims_to_hold {
                    ""
                } else {
                    ", not claimed"
                }
            ),
            None => felt,
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {:.3} | {:.3} | {:.2} | {:.2} | {:.2}/{:.2}/{:.2} | {:.3e} | {} | {} | {} |",
            if m.experiment.is_empty() {
                "—"
            } else {
                &m.experiment
            },
            m.scenario,
            m.scheme,
            m.channel,
            m.link,
            m.rmse_controller.position_norm(),
            m.rmse_fk.position_norm(),
            m.max_contact_force_n,
            m.force_rmse_n,
            m.display_chatter.x_n,
            m.display_chatter.y_n,
            m.display_chatter.z_n,
            m.min_channel_energy_j,
            if m.oscillating { "**yes**" } else { "no" },
            if m.stable { "yes" } else { "**no**" },
            felt,
        );
    }
    s.push_str("\nRMSE columns are the norms of the per-axis x y z RMSE (summary.json has every axis, cm and rad). Chatter: RMS of the displayed force (÷ force scale) minus its 50 ms centred moving average, per axis, over the following ticks. min E < 0: the channel generated energy at some tick. Felt k: measured / 1/(1/k + T_d/b) (ideal velocity-controlled slave) (with the slave servo K_i in series: 1/(1/k + 1/K_i + T_d/b)); for a press-and-hold staircase, the holds' fit / the quasi-static model of docs/felt-stiffness.md (relative error; not claimed: summary.json's `why_not` says why the model does not claim to hold). Stable: finite, within the bounds, not growing (a sustained limit cycle is bounded, so stable, and shows as oscillating).\n");
    s
}
