//! SVG plots of one run, like the thesis's figures 5.3–5.25: master vs slave pose
//! per axis, the two position errors of figure 5.2, environment vs displayed force,
//! and the channel energy. Drawn with `plotters`' SVG backend and its built-in
//! text layout (no system font library needed). Long series are drawn through
//! their min/max envelope at finer than pixel resolution ([`envelope`]): the
//! plot looks the same with far fewer points to write.

use crate::error::LabError;
use crate::record::Row;
use plotters::prelude::*;
use std::path::Path;

/// Most points drawn per series: longer series are reduced to their min/max
/// envelope over [`MAX_POINTS`] / 2 equal runs of consecutive rows (see
/// [`envelope`]), more runs than a panel has pixel columns.
pub const MAX_POINTS: usize = 1200;

/// One line of a panel.
pub(crate) struct Series {
    /// Legend text.
    pub label: String,
    /// Line colour.
    pub color: RGBColor,
    /// (x, y) points, drawn in order.
    pub points: Vec<(f64, f64)>,
    /// Mark every point with a dot (few points: sweeps).
    pub markers: bool,
}

/// One chart of a figure.
pub(crate) struct Panel {
    /// Caption.
    pub title: String,
    /// Label of the x axis.
    pub x_desc: String,
    /// The lines.
    pub series: Vec<Series>,
}

const BLUE_M: RGBColor = RGBColor(31, 119, 180);
const ORANGE_S: RGBColor = RGBColor(255, 127, 14);
const GREEN: RGBColor = RGBColor(44, 160, 44);

/// Line colours for figures of many lines (matplotlib's tab10), used in turn.
pub(crate) const PALETTE: [RGBColor; 10] = [
    BLUE_M,
    ORANGE_S,
    GREEN,
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

fn series(rows: &[Row], label: &'static str, color: RGBColor, f: impl Fn(&Row) -> f64) -> Series {
    Series {
        label: label.to_string(),
        color,
        points: envelope(rows, MAX_POINTS, |r| (r.t, f(r))),
        markers: false,
    }
}

/// [`series`] of values computed beforehand, one per row.
fn series_of(rows: &[Row], label: &'static str, color: RGBColor, values: &[f64]) -> Series {
    let points: Vec<(f64, f64)> = rows.iter().zip(values).map(|(r, &y)| (r.t, y)).collect();
    Series {
        label: label.to_string(),
        color,
        points: envelope(&points, MAX_POINTS, |&p| p),
        markers: false,
    }
}

/// The points of a series to draw, at most `max` of them: all of them when there
/// are few enough; otherwise the rows are cut into `max / 2` runs of consecutive
/// rows (equal lengths up to one row, fixed by the row count alone) and each run
/// gives its lowest and its highest finite value, in time order (one point when
/// they coincide). A run is narrower than a pixel column of the plot, so the line
/// drawn through the points covers, in every column, the range the full series
/// covers there: peaks and chatter keep their height, as in the full plot.
/// Non-finite values are left out, as the plot leaves them out.
pub fn envelope<T>(items: &[T], max: usize, f: impl Fn(&T) -> (f64, f64)) -> Vec<(f64, f64)> {
    let n = items.len();
    if n <= max {
        return items.iter().map(f).filter(|p| p.1.is_finite()).collect();
    }
    let runs = (max / 2).max(1);
    let mut points = Vec::with_capacity(2 * runs);
    for k in 0..runs {
        let (a, b) = (k * n / runs, (k + 1) * n / runs);
        let mut lo: Option<(usize, (f64, f64))> = None;
        let mut hi: Option<(usize, (f64, f64))> = None;
        for (i, item) in items[a..b].iter().enumerate() {
            let p = f(item);
            if !p.1.is_finite() {
                continue;
            }
            if lo.is_none_or(|(_, q)| p.1 < q.1) {
                lo = Some((i, p));
            }
            if hi.is_none_or(|(_, q)| p.1 > q.1) {
                hi = Some((i, p));
            }
        }
        match (lo, hi) {
            (Some((i, p)), Some((j, _))) if i == j => points.push(p),
            (Some((i, p)), Some((j, q))) if i < j => points.extend([p, q]),
            (Some((_, p)), Some((_, q))) => points.extend([q, p]),
            _ => {}
        }
    }
    points
}

/// Draws `panels` on a `grid` (rows, columns) under `title` into the SVG file `path`.
pub(crate) fn draw(
    path: &Path,
    title: &str,
    grid: (usize, usize),
    panels: &[Panel],
) -> Result<(), LabError> {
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
            .x_desc(p.x_desc.as_str())
            .x_labels(6)
            .y_labels(5)
            .draw()
            .map_err(|e| err(&e))?;
        for s in &p.series {
            let color = s.color;
            chart
                .draw_series(LineSeries::new(
                    s.points.iter().copied(),
                    color.stroke_width(1),
                ))
                .map_err(|e| err(&e))?
                .label(s.label.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
            if s.markers {
                chart
                    .draw_series(
                        s.points
                            .iter()
                            .filter(|p| p.1.is_finite())
                            .map(|&p| Circle::new(p, 3, color.filled())),
                    )
                    .map_err(|e| err(&e))?;
            }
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

/// The master's and the slave's angle `a` (3..6) of each row as drawn: the
/// master's unwrapped (a step of more than π between rows is a turn through ±π,
/// not a jump), the slave's on the branch nearest the master's at the same row.
/// An orientation near ±π (the roll of a tool pointing down) then draws as the
/// small motion it is instead of lines across the plot. Non-finite values stay
/// non-finite and do not move the branch.
pub fn unwrapped_angles(rows: &[Row], a: usize) -> (Vec<f64>, Vec<f64>) {
    use teleop_core::kinematics::wrap_angle;
    let mut prev: Option<f64> = None;
    let mut m = Vec::with_capacity(rows.len());
    let mut s = Vec::with_capacity(rows.len());
    for r in rows {
        let x = r.master[a];
        let mu = match prev {
            Some(p) if x.is_finite() => p + wrap_angle(x - p),
            _ => x,
        };
        if mu.is_finite() {
            prev = Some(mu);
        }
        m.push(mu);
        let y = r.slave[a];
        s.push(match prev {
            Some(p) if y.is_finite() => p + wrap_angle(y - p),
            _ => y,
        });
    }
    (m, s)
}

const AXIS_TITLES: [&str; 6] = [
    "x (cm)",
    "y (cm)",
    "z (cm)",
    "φ yaw (rad)",
    "θ pitch (rad)",
    "ψ roll (rad)",
];
const T_DESC: &str = "t (s)";
const FORCE_TITLES: [&str; 3] = ["Fx (N)", "Fy (N)", "Fz (N)"];

/// Writes `positions.svg`, `errors.svg`, `forces.svg` and `energy.svg` into `dir`.
/// The displayed force is drawn divided by the scheme's `force_scale`, on the
/// environment's scale.
pub fn write_all(dir: &Path, name: &str, rows: &[Row], force_scale: f64) -> Result<(), LabError> {
    let positions: Vec<Panel> = (0..6)
        .map(|a| Panel {
            title: AXIS_TITLES[a].to_string(),
            x_desc: T_DESC.to_string(),
            series: if a < 3 {
                vec![
                    series(rows, "master", BLUE_M, |r| r.master[a]),
                    series(rows, "slave", ORANGE_S, |r| r.slave[a]),
                ]
            } else {
                let (m, s) = unwrapped_angles(rows, a);
                vec![
                    series_of(rows, "master", BLUE_M, &m),
                    series_of(rows, "slave", ORANGE_S, &s),
                ]
            },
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
            x_desc: T_DESC.to_string(),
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
            x_desc: T_DESC.to_string(),
            series: vec![
                series(rows, "environment", ORANGE_S, |r| r.f_env[a]),
                series(rows, "displayed ÷ force scale", BLUE_M, |r| {
                    // Nothing displayed at scale 0 (as the metrics count it).
                    if force_scale > 0.0 {
                        r.f_display[a] / force_scale
                    } else {
                        0.0
                    }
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
        x_desc: T_DESC.to_string(),
        series: vec![series(rows, "channel energy", GREEN, |r| r.energy_j)],
    }];
    draw(
        &dir.join("energy.svg"),
        &format!("{name}: channel energy (≥ 0 ⇔ passive)"),
        (1, 1),
        &energy,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_near_pi_draw_as_the_small_motion_they_are() {
        use std::f64::consts::PI;
        // The master's roll creeps through +π into −π; the slave sits just
        // across the cut from it.
        let rows: Vec<Row> = (0..40)
            .map(|i| {
                let mut r = Row {
                    t: i as f64 * 0.01,
                    ..Row::default()
                };
                let m = PI - 0.02 + 0.001 * i as f64; // crosses π at i = 20
                r.master[5] = teleop_core::kinematics::wrap_angle(m);
                r.slave[5] =
                    teleop_core::kinematics::wrap_angle(m + if i % 2 == 0 { 0.01 } else { -0.01 });
                r
            })
            .collect();
        assert!(rows.iter().any(|r| r.master[5] < 0.0), "the raw roll wraps");
        let (m, s) = unwrapped_angles(&rows, 5);
        for i in 0..40 {
            let want = PI - 0.02 + 0.001 * i as f64;
            assert!(
                (m[i] - want).abs() < 1e-9,
                "master {i}: {} against {want}",
                m[i]
            );
            assert!(
                (s[i] - m[i]).abs() < 0.0100001,
                "slave {i}: {} against {}",
                s[i],
                m[i]
            );
        }
        // A lost value stays lost and does not move the branch.
        let mut rows = rows;
        rows[10].master[5] = f64::NAN;
        let (m2, _) = unwrapped_angles(&rows, 5);
        assert!(m2[10].is_nan());
        assert!((m2[39] - m[39]).abs() < 1e-12);
    }

    #[test]
    fn envelope_keeps_every_run_extreme_in_time_order_and_at_most_max_points() {
        // A slow sine with one-sample spikes: the envelope keeps each spike.
        let n = 12_000;
        let ys: Vec<(f64, f64)> = (0..n)
            .map(|i| {
                let t = i as f64 * 0.005;
                let spike = if i % 997 == 500 { 10.0 } else { 0.0 };
                (t, (t * 0.7).sin() + spike)
            })
            .collect();
        let e = envelope(&ys, 1200, |&p| p);
        assert!(e.len() <= 1200 && e.len() > 600, "{}", e.len());
        assert!(e.windows(2).all(|w| w[0].0 < w[1].0), "time order");
        let spikes = ys.iter().filter(|p| p.1 > 5.0).count();
        assert_eq!(e.iter().filter(|p| p.1 > 5.0).count(), spikes);
        let (lo, hi) = ys
            .iter()
            .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.1), a.1.max(p.1)));
        let (elo, ehi) = e
            .iter()
            .fold((f64::MAX, f64::MIN), |a, p| (a.0.min(p.1), a.1.max(p.1)));
        assert_eq!((lo, hi), (elo, ehi));
        // Every point drawn is a point of the series.
        assert!(e.iter().all(|p| ys.contains(p)));
    }

    #[test]
    fn envelope_draws_short_series_whole_and_drops_non_finite_values() {
        let ys = [(0.0, 1.0), (1.0, f64::NAN), (2.0, 3.0)];
        assert_eq!(envelope(&ys, 1200, |&p| p), vec![(0.0, 1.0), (2.0, 3.0)]);
    }
}
