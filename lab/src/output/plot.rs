//! SVG plots of one run, like the thesis's figures 5.3–5.25: master vs slave pose
//! per axis, the two position errors of figure 5.2, environment vs displayed force,
//! and the channel energy. Drawn with `plotters`' SVG backend and its built-in
//! text layout (no system font library needed).

use crate::error::LabError;
use crate::record::Row;
use plotters::prelude::*;
use std::path::Path;

/// Most points drawn per series (longer series are thinned evenly).
pub const MAX_POINTS: usize = 2000;

struct Series {
    label: &'static str,
    color: RGBColor,
    points: Vec<(f64, f64)>,
}

struct Panel {
    title: String,
    series: Vec<Series>,
}

const BLUE_M: RGBColor = RGBColor(31, 119, 180);
const ORANGE_S: RGBColor = RGBColor(255, 127, 14);
const GREEN: RGBColor = RGBColor(44, 160, 44);

fn series(rows: &[Row], label: &'static str, color: RGBColor, f: impl Fn(&Row) -> f64) -> Series {
    let step = rows.len().div_ceil(MAX_POINTS).max(1);
    Series {
        label,
        color,
        points: rows.iter().step_by(step).map(|r| (r.t, f(r))).collect(),
    }
}

fn draw(path: &Path, title: &str, grid: (usize, usize), panels: &[Panel]) -> Result<(), LabError> {
    let err = |e: &dyn std::fmt::Display| LabError::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let height = 260 * grid.0 as u32 + 40;
    let root = SVGBackend::new(path, (1200, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let root = root
        .titled(title, ("sans-serif", 20))
        .map_err(|e| err(&e))?;
    let areas = root.split_evenly(grid);
    for (area, p) in areas.iter().zip(panels) {
        let (mut t0, mut t1) = (f64::MAX, f64::MIN);
        let (mut y0, mut y1) = (f64::MAX, f64::MIN);
        for s in &p.series {
            for &(t, y) in &s.points {
                if t.is_finite() && y.is_finite() {
                    t0 = t0.min(t);
                    t1 = t1.max(t);
                    y0 = y0.min(y);
                    y1 = y1.max(y);
                }
            }
        }
        if t0 > t1 {
            (t0, t1, y0, y1) = (0.0, 1.0, -1.0, 1.0);
        }
        if t1 - t0 < 1e-9 {
            t1 = t0 + 1.0;
        }
        let pad = ((y1 - y0) * 0.05).max(1e-6);
        let (y0, y1) = (y0 - pad, y1 + pad);
        let mut chart = ChartBuilder::on(area)
            .caption(&p.title, ("sans-serif", 14))
            .margin(6)
            .x_label_area_size(28)
            .y_label_area_size(56)
            .build_cartesian_2d(t0..t1, y0..y1)
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .x_desc("t (s)")
            .x_labels(6)
            .y_labels(5)
            .draw()
            .map_err(|e| err(&e))?;
        for s in &p.series {
            let color = s.color;
            chart
                .draw_series(LineSeries::new(
                    s.points.iter().copied().filter(|p| p.1.is_finite()),
                    color.stroke_width(1),
                ))
                .map_err(|e| err(&e))?
                .label(s.label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

const AXIS_TITLES: [&str; 6] = [
    "x (cm)",
    "y (cm)",
    "z (cm)",
    "φ yaw (rad)",
    "θ pitch (rad)",
    "ψ roll (rad)",
];
const FORCE_TITLES: [&str; 3] = ["Fx (N)", "Fy (N)", "Fz (N)"];

/// Writes `positions.svg`, `errors.svg`, `forces.svg` and `energy.svg` into `dir`.
/// The displayed force is drawn divided by the scheme's `force_scale`, on the
/// environment's scale.
pub fn write_all(dir: &Path, name: &str, rows: &[Row], force_scale: f64) -> Result<(), LabError> {
    let positions: Vec<Panel> = (0..6)
        .map(|a| Panel {
            title: AXIS_TITLES[a].to_string(),
            series: vec![
                series(rows, "master", BLUE_M, |r| r.master[a]),
                series(rows, "slave", ORANGE_S, |r| r.slave[a]),
            ],
        })
        .collect();
    draw(
        &dir.join("positions.svg"),
        &format!("{name}: master and slave pose (FK)"),
        (3, 2),
        &positions,
    )?;
    let errors: Vec<Panel> = (0..6)
        .map(|a| Panel {
            title: format!("error {}", AXIS_TITLES[a]),
            series: vec![
                series(rows, "controller", BLUE_M, |r| r.err_ctrl[a]),
                series(rows, "forward kinematics", ORANGE_S, |r| r.err_fk[a]),
            ],
        })
        .collect();
    draw(
        &dir.join("errors.svg"),
        &format!("{name}: position error, controller vs forward kinematics (fig. 5.2)"),
        (3, 2),
        &errors,
    )?;
    let forces: Vec<Panel> = (0..3)
        .map(|a| Panel {
            title: FORCE_TITLES[a].to_string(),
            series: vec![
                series(rows, "environment", ORANGE_S, |r| r.f_env[a]),
                series(rows, "displayed ÷ force scale", BLUE_M, |r| {
                    r.f_display[a] / force_scale
                }),
            ],
        })
        .collect();
    draw(
        &dir.join("forces.svg"),
        &format!("{name}: environment force vs force displayed at the master"),
        (3, 1),
        &forces,
    )?;
    let energy = [Panel {
        title: "E(k) (J)".to_string(),
        series: vec![series(rows, "channel energy", GREEN, |r| r.energy_j)],
    }];
    draw(
        &dir.join("energy.svg"),
        &format!("{name}: channel energy (≥ 0 ⇔ passive)"),
        (1, 1),
        &energy,
    )
}
