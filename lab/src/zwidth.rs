//! The Z-width (Colgate & Brown 1994): the range of environment impedances a
//! scheme renders stably and passively, for each delay.
//!
//! A scenario with `[zwidth]` is run once as it is (its row in the table), then
//! again at every point of the grid delay × stiffness k × damping c: the scenario
//! with `link.delay_ms` and the environment's `stiffness_n_per_m` and
//! `damping_ns_per_m` replaced (a `stiff_surface` or a `spring_damper`; the
//! operator's script is the scenario's own, e.g. the 5.2 press-and-hold). Each
//! point is judged by the lab's own figures ([`crate::output::summary`]):
//!
//! - **unstable**: not `stable` (non-finite, force or error beyond the bounds,
//!   growing oscillation) or `oscillating` (a sustained oscillation of the contact
//!   force or the position error, [`crate::metrics`]);
//! - **active**: stable but the channel generated energy, min E(k) < −tolerance
//!   (`passive_tolerance_j`, default 1 mJ);
//! - **passive**: stable, not oscillating, min E(k) ≥ −tolerance.
//!
//! The Z-width boundary at a damping c is the largest k of the grid such that every
//! k′ ≤ k at that c is passive (and likewise "stable" for stable or active).
//!
//! **What limits it: the scheme or the simulation.** The rig evaluates the
//! environment's wrench once per tick (T = 1/`rate_hz`) and holds it over the
//! arm's step (`teleop_core::sim::arm`, "Integrator"). A held penalty spring k on
//! the tool's effective mass m_z = 1/(J_z M⁻¹ J_zᵀ) along the normal is stable under
//! the arm's semi-implicit Euler only while ω T < 2, that is k < 4 m_z/T²
//! ([`contact_limit_stiffness`]: 3.0·10⁷ N/m at the 5.2 contact point, m_z = 7.45
//! kg, 1 kHz). Beyond it the simulated contact diverges with no scheme in the loop,
//! so every point is also run *bare* ([`bare_contact_bounded`]: the scenario's arm
//! at the contact point, zero motor torque, pressed with a constant 20 N for 2 s)
//! and the boundary says which stopped it: the scheme (the next k of the grid is
//! rejected while the bare contact there is bounded), the simulation (the bare
//! contact diverges there too) or the grid's end. A row where the slave never
//! touches the environment (largest contact force 0 at every k: TDPA at 50 and
//! 200 ms in the 5.2 press) is marked `no contact`: it tests nothing.
//!
//! The points run in parallel on `threads` threads (0: all cores;
//! `std::thread::scope`, each thread taking the next point index); results are
//! stored by index, so the output does not depend on the number of threads.
//!
//! Output in the scenario's folder: `zwidth.csv` (every point), `zwidth.md` (the
//! boundary per delay and damping) and `zwidth.svg` (one panel per delay: the
//! points in the k–c plane and the passive boundary). A request with two or more
//! `[zwidth]` scenarios also writes `zwidth-compare.{md,svg}` in the output folder:
//! every scheme's passive and stable boundaries per delay
//! ([`write_comparison`]).

use crate::error::LabError;
use crate::output::summary::summarize;
use crate::scenario::{LoadedScenario, Scenario};
use crate::{pieces, runner};
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use teleop_core::sim::{Environment, EnvironmentConfig, SlaveArm};

/// `[zwidth]`: the grid and the judgement.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZWidthSection {
    /// One-way constant delays (ms). Default 0, 50, 200.
    pub delays_ms: Vec<f64>,
    /// Environment stiffnesses k (N/m), increasing. Default 10² … 10⁸ in half decades
    /// (13 points; the simulated contact's own limit is near 3·10⁷ N/m).
    pub stiffness_n_per_m: Vec<f64>,
    /// Environment dampings c (N·s/m), increasing. Default 0, 10, 30, 100, 300.
    pub damping_ns_per_m: Vec<f64>,
    /// Most energy the channel may generate and still count as passive (J). Default 10⁻³.
    pub passive_tolerance_j: f64,
    /// Threads (0 = all cores). Default 0.
    pub threads: usize,
}

impl Default for ZWidthSection {
    fn default() -> Self {
        ZWidthSection {
            delays_ms: vec![0.0, 50.0, 200.0],
            stiffness_n_per_m: vec![
                100.0, 300.0, 1e3, 3e3, 1e4, 3e4, 1e5, 3e5, 1e6, 3e6, 1e7, 3e7, 1e8,
            ],
            damping_ns_per_m: vec![0.0, 10.0, 30.0, 100.0, 300.0],
            passive_tolerance_j: 1e-3,
            threads: 0,
        }
    }
}

fn increasing(v: &[f64]) -> bool {
    !v.is_empty()
        && v.iter().all(|x| x.is_finite() && *x >= 0.0)
        && v.windows(2).all(|w| w[0] < w[1])
}

/// Checks `[zwidth]` against the rest of the scenario; the error names the key.
pub fn validate(s: &Scenario) -> Result<(), (String, String)> {
    let Some(z) = &s.zwidth else {
        return Ok(());
    };
    for (key, v) in [
        ("zwidth.delays_ms", &z.delays_ms),
        ("zwidth.stiffness_n_per_m", &z.stiffness_n_per_m),
        ("zwidth.damping_ns_per_m", &z.damping_ns_per_m),
    ] {
        if !increasing(v) {
            return Err((
                key.to_string(),
                format!(
                    "{key} must be a non-empty increasing list of finite values ≥ 0, got {v:?}"
                ),
            ));
        }
    }
    if z.delays_ms
        .iter()
        .any(|&d| d > crate::scenario::MAX_DELAY_MS)
    {
        return Err((
            "zwidth.delays_ms".into(),
            format!("delays must be ≤ {} ms", crate::scenario::MAX_DELAY_MS),
        ));
    }
    if z.stiffness_n_per_m[0] <= 0.0 {
        return Err((
            "zwidth.stiffness_n_per_m".into(),
            "stiffnesses must be > 0 (they are drawn on a log axis)".into(),
        ));
    }
    if !(z.passive_tolerance_j.is_finite() && z.passive_tolerance_j >= 0.0) {
        return Err((
            "zwidth.passive_tolerance_j".into(),
            format!(
                "passive_tolerance_j must be finite and ≥ 0, got {}",
                z.passive_tolerance_j
            ),
        ));
    }
    if !matches!(
        s.environment,
        EnvironmentConfig::StiffSurface(_) | EnvironmentConfig::SpringDamper(_)
    ) {
        return Err((
            "environment.kind".into(),
            "[zwidth] sweeps a stiffness and a damping: environment kind stiff_surface or spring_damper".into(),
        ));
    }
    if s.link.profile.is_some() || s.link.emulator.is_some() {
        return Err((
            "link".into(),
            "[zwidth] sets a constant delay: no link.profile or link.emulator".into(),
        ));
    }
    if s.frequency_response.is_some() {
        return Err((
            "zwidth".into(),
            "give [zwidth] or [frequency_response], not both".into(),
        ));
    }
    Ok(())
}

/// How a point was rendered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Stable, not oscillating, the channel generated no more than the tolerance.
    Passive,
    /// Stable and not oscillating, but the channel generated energy.
    Active,
    /// Diverged or oscillating.
    Unstable,
}

impl Verdict {
    /// Name in the CSV.
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Passive => "passive",
            Verdict::Active => "active",
            Verdict::Unstable => "unstable",
        }
    }
}

/// One grid point's figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Point {
    /// One-way delay (ms).
    pub delay_ms: f64,
    /// Environment stiffness (N/m).
    pub stiffness_n_per_m: f64,
    /// Environment damping (N·s/m).
    pub damping_ns_per_m: f64,
    /// The verdict.
    pub verdict: Verdict,
    /// The summary's `stable`.
    pub stable: bool,
    /// The summary's `oscillating`.
    pub oscillating: bool,
    /// Smallest channel energy (J).
    pub min_channel_energy_j: f64,
    /// Largest contact force (N).
    pub max_contact_force_n: f64,
    /// The bare simulated contact at (k, c) stays bounded ([`bare_contact_bounded`]).
    pub bare_contact_bounded: bool,
}

/// The scenario of one grid point.
pub fn point_scenario(s: &Scenario, delay_ms: f64, k: f64, c: f64) -> Scenario {
    let mut p = s.clone();
    p.zwidth = None;
    p.output.csv = false;
    p.output.plots = false;
    p.link.delay_ms = delay_ms;
    match &mut p.environment {
        EnvironmentConfig::StiffSurface(e) => {
            e.stiffness_n_per_m = k;
            e.damping_ns_per_m = c;
        }
        EnvironmentConfig::SpringDamper(e) => {
            e.stiffness_n_per_m = k;
            e.damping_ns_per_m = c;
        }
        _ => {}
    }
    p
}

/// Runs and judges one point.
pub fn run_point(
    s: &Scenario,
    tolerance_j: f64,
    delay_ms: f64,
    k: f64,
    c: f64,
) -> Result<Point, LabError> {
    let p = point_scenario(s, delay_ms, k, c);
    let (mut rig, mut info) = pieces::build(&p)?;
    let rec = runner::run_rig(&p, rig.as_mut(), info.force_scale, None);
    info.link_stats = rig.link_summary();
    let sum = summarize(&p, &info, &rec);
    let verdict = if !sum.stable || sum.oscillating {
        Verdict::Unstable
    } else if sum.min_channel_energy_j < -tolerance_j {
        Verdict::Active
    } else {
        Verdict::Passive
    };
    Ok(Point {
        delay_ms,
        stiffness_n_per_m: k,
        damping_ns_per_m: c,
        verdict,
        stable: sum.stable,
        oscillating: sum.oscillating,
        min_channel_energy_j: sum.min_channel_energy_j,
        max_contact_force_n: sum.max_contact_force_n,
        bare_contact_bounded: bare_contact_bounded(s, k, c)?,
    })
}

/// The push of the bare-contact run (N).
const BARE_PUSH_N: f64 = 20.0;

/// The scenario's arm (its parameters and start) moved by inverse kinematics, the
/// tool's orientation kept, to the environment's contact point (the surface's
/// `point_cm`, the spring's anchor, else the start), at rest.
pub(crate) fn arm_at_contact(s: &Scenario) -> Result<SlaveArm, LabError> {
    let fail = |message: String| LabError::Build {
        scenario: s.name.clone(),
        what: "arm",
        message,
    };
    let q0 = s.devices.arm.q0.unwrap_or_else(pieces::default_arm_q0);
    let mut arm =
        SlaveArm::try_new(s.devices.arm.params.clone(), q0).map_err(|e| fail(e.to_string()))?;
    let point = match &s.environment {
        EnvironmentConfig::StiffSurface(e) => Some(e.point_cm),
        EnvironmentConfig::SpringDamper(e) => e.anchor_cm,
        _ => None,
    };
    if let Some(p) = point {
        let mut target = arm.tool_pose();
        target.translation.vector = p.into();
        let q = arm
            .kinematics()
            .ik_least_motion(&target, &arm.q())
            .map_err(|e| fail(format!("the contact point {p:?} cm: {e}")))?;
        arm.set_state(q, [0.0; 6]);
    }
    Ok(arm)
}

/// The tool's effective mass along the base z axis at the contact point (kg):
/// m_z = 1/(J_z M⁻¹ J_zᵀ), J_z the linear z row of the geometric Jacobian in metres,
/// M the arm's joint mass matrix (reflected rotor inertia included).
pub fn effective_mass_z(s: &Scenario) -> Result<f64, LabError> {
    let arm = arm_at_contact(s)?;
    let q = arm.q();
    let minv = arm
        .mass_matrix(&q)
        .try_inverse()
        .expect("M(q) is positive definite");
    let j = arm.kinematics().jacobian(&q);
    let jz = nalgebra::Vector6::from_fn(|i, _| 0.01 * j[(2, i)]);
    Ok(1.0 / (jz.transpose() * minv * jz)[(0, 0)])
}

/// The stiffness above which a penalty spring on m_z diverges under semi-implicit
/// Euler at the step the contact integrates at, the scenario's tick T over the
/// arm's sub-steps n (the rig evaluates the contact in each): 4 m_z n²/T² (N/m).
pub fn contact_limit_stiffness(s: &Scenario) -> Result<f64, LabError> {
    let n = s.devices.arm.params.substeps.max(1) as f64;
    Ok(4.0 * effective_mass_z(s)? * (n * s.rate_hz).powi(2))
}

/// An environment pushed on by a constant force along −z (N), for the bare test.
struct Pushed<'a> {
    env: &'a mut teleop_core::sim::EnvironmentKind,
    push_n: f64,
}

impl Environment for Pushed<'_> {
    fn wrench(
        &mut self,
        pose: &teleop_core::kinematics::Pose,
        twist: &[f64; 6],
        dt: f64,
    ) -> [f64; 6] {
        let mut w = self.env.wrench(pose, twist, dt);
        w[2] -= self.push_n;
        w
    }
    fn in_contact(&self) -> bool {
        self.env.in_contact()
    }
}

/// The simulated contact alone at (k, c): the scenario's arm at the contact point
/// (no scheme, no servo, zero motor torque) pressed along −z with a constant 20 N
/// for 2 s at the scenario's tick, the environment's wrench evaluated as in the
/// rig: held over each step, or at each of the arm's sub-steps when it has several.
/// True if the normal force stayed finite and within 100× the push.
pub fn bare_contact_bounded(s: &Scenario, k: f64, c: f64) -> Result<bool, LabError> {
    let mut arm = arm_at_contact(s)?;
    let p = point_scenario(s, 0.0, k, c);
    let mut env = p.environment.build().map_err(|e| LabError::Build {
        scenario: s.name.clone(),
        what: "environment",
        message: e.to_string(),
    })?;
    let dt = 1.0 / s.rate_hz;
    let n = arm.params().substeps.max(1);
    let mut pushed = Pushed {
        env: &mut env,
        push_n: BARE_PUSH_N,
    };
    for _ in 0..(2.0 * s.rate_hz) as usize {
        let w = pushed.wrench(&arm.tool_pose(), &arm.tool_twist(), dt / n as f64);
        let normal = w[2] + BARE_PUSH_N;
        if !normal.is_finite() || normal.abs() > 100.0 * BARE_PUSH_N {
            return Ok(false);
        }
        if n > 1 {
            arm.step_against(dt, &[0.0; 6], &w, &mut pushed);
        } else {
            arm.step(dt, &[0.0; 6], &w);
        }
    }
    Ok(true)
}

/// Runs the whole grid (delay-major, then damping, then stiffness) in parallel and
/// returns the points in grid order.
pub fn sweep(s: &Scenario) -> Result<Vec<Point>, LabError> {
    let Some(z) = &s.zwidth else {
        return Ok(Vec::new());
    };
    let mut grid = Vec::new();
    for &d in &z.delays_ms {
        for &c in &z.damping_ns_per_m {
            for &k in &z.stiffness_n_per_m {
                grid.push((d, k, c));
            }
        }
    }
    let threads = match z.threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    }
    .clamp(1, grid.len().max(1));
    let next = AtomicUsize::new(0);
    let mut done: Vec<(usize, Result<Point, LabError>)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(&(d, k, c)) = grid.get(i) else { break };
                        mine.push((i, run_point(s, z.passive_tolerance_j, d, k, c)));
                    }
                    mine
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().expect("a Z-width worker panicked"))
            .collect()
    });
    done.sort_by_key(|(i, _)| *i);
    done.into_iter().map(|(_, r)| r).collect()
}

/// The largest k of the grid at (delay, c) with every k′ ≤ k accepted by `ok`.
pub fn boundary(
    points: &[Point],
    delay_ms: f64,
    c: f64,
    ok: impl Fn(Verdict) -> bool,
) -> Option<f64> {
    let mut last = None;
    for p in points
        .iter()
        .filter(|p| p.delay_ms == delay_ms && p.damping_ns_per_m == c)
    {
        if !ok(p.verdict) {
            break;
        }
        last = Some(p.stiffness_n_per_m);
    }
    last
}

/// What stops the boundary of [`boundary`] at (delay, c): `"no contact"` (the
/// slave never touched the environment at any k: the row tests nothing), `"grid
/// end"` (every k accepted), `"simulation"` (the first rejected k is one where the
/// bare simulated contact diverges too, [`bare_contact_bounded`]) or `"scheme"`.
pub fn limited_by(
    points: &[Point],
    delay_ms: f64,
    c: f64,
    ok: impl Fn(Verdict) -> bool,
) -> &'static str {
    let mut row = points
        .iter()
        .filter(|p| p.delay_ms == delay_ms && p.damping_ns_per_m == c)
        .peekable();
    if row.peek().is_some()
        && points
            .iter()
            .filter(|p| p.delay_ms == delay_ms && p.damping_ns_per_m == c)
            .all(|p| p.max_contact_force_n == 0.0)
    {
        return "no contact";
    }
    match row.find(|p| !ok(p.verdict)) {
        None => "grid end",
        Some(p) if !p.bare_contact_bounded => "simulation",
        Some(_) => "scheme",
    }
}

/// The boundary with its limit marked: `k` (the scheme), `k sim` (the
/// simulation), `k+` (the grid's end), `no contact`.
fn fmt_bound(points: &[Point], d: f64, c: f64, ok: fn(Verdict) -> bool) -> String {
    let k = fmt_k(boundary(points, d, c, ok));
    match limited_by(points, d, c, ok) {
        "no contact" => "no contact".to_string(),
        "simulation" => format!("{k} sim"),
        "grid end" => format!("{k}+"),
        _ => k,
    }
}

fn passive(v: Verdict) -> bool {
    v == Verdict::Passive
}

fn stable(v: Verdict) -> bool {
    v != Verdict::Unstable
}

fn fmt_k(k: Option<f64>) -> String {
    k.map_or("none".to_string(), |k| format!("{k}"))
}

/// The Markdown table of the boundaries.
pub fn markdown(s: &Scenario, points: &[Point]) -> String {
    let Some(z) = &s.zwidth else {
        return String::new();
    };
    let mut t = format!(
        "# Z-width of {} ({})\n\nLargest environment stiffness k of the grid rendered passively (stable, not oscillating, min E(k) ≥ −{} J) and stably, with every smaller k of the grid too; grid k = {:?} N/m. `sim`: the next k is one where the simulated contact alone (the arm pressed with no scheme) diverges, so the simulation, not the scheme, sets that limit (4 m_z/T² = {:.3e} N/m here); `+`: the grid's end; `no contact`: the slave never touched the environment at any k of the row, which therefore tests nothing.\n\n| delay (ms) | c (N·s/m) | passive up to k (N/m) | stable up to k (N/m) | passive / active / unstable points |\n|---:|---:|---:|---:|:---:|\n",
        s.name,
        s.scheme.name(),
        z.passive_tolerance_j,
        z.stiffness_n_per_m,
        contact_limit_stiffness(s).unwrap_or(f64::NAN)
    );
    for &d in &z.delays_ms {
        for &c in &z.damping_ns_per_m {
            let row: Vec<&Point> = points
                .iter()
                .filter(|p| p.delay_ms == d && p.damping_ns_per_m == c)
                .collect();
            let count = |v: Verdict| row.iter().filter(|p| p.verdict == v).count();
            t.push_str(&format!(
                "| {d} | {c} | {} | {} | {} / {} / {} |\n",
                fmt_bound(points, d, c, passive),
                fmt_bound(points, d, c, stable),
                count(Verdict::Passive),
                count(Verdict::Active),
                count(Verdict::Unstable)
            ));
        }
    }
    t
}

/// The CSV of every point.
pub fn csv(points: &[Point]) -> String {
    let mut t = String::from(
        "delay_ms,stiffness_n_per_m,damping_ns_per_m,verdict,stable,oscillating,min_channel_energy_j,max_contact_force_n,bare_contact_bounded\n",
    );
    for p in points {
        t.push_str(&format!(
            "{},{},{},{},{},{},{:.6e},{:.4},{}\n",
            p.delay_ms,
            p.stiffness_n_per_m,
            p.damping_ns_per_m,
            p.verdict.as_str(),
            p.stable,
            p.oscillating,
            p.min_channel_energy_j,
            p.max_contact_force_n,
            p.bare_contact_bounded
        ));
    }
    t
}

/// Runs the sweep of a `[zwidth]` scenario and writes `zwidth.csv`, `zwidth.md`
/// and (when the scenario plots) `zwidth.svg` into `dir`; returns the points.
pub fn run_and_write(l: &LoadedScenario, dir: &Path) -> Result<Vec<Point>, LabError> {
    let s = &l.scenario;
    let points = sweep(s)?;
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).map_err(|source| LabError::Write { path: p, source })
    };
    write("zwidth.csv", &csv(&points))?;
    write("zwidth.md", &markdown(s, &points))?;
    if s.output.plots {
        plot(&dir.join("zwidth.svg"), s, &points)?;
    }
    Ok(points)
}

/// One delay's panel of a Z-width chart: log stiffness across (N/m), the damping
/// grid's index up (labelled with its values, N·s/m), the mesh drawn.
fn kc_panel<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, plotters::coord::Shift>,
    delay_ms: f64,
    ks: &[f64],
    cs: &[f64],
) -> Result<
    ChartContext<
        'a,
        SVGBackend<'b>,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    Box<dyn std::error::Error + 'a>,
> {
    let x0 = ks[0].log10() - 0.3;
    let x1 = ks[ks.len() - 1].log10() + 0.3;
    let y1 = cs.len() as f64 - 0.5;
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{delay_ms} ms"), ("sans-serif", 14))
        .margin(8)
        .x_label_area_size(32)
        .y_label_area_size(56)
        .build_cartesian_2d(x0..x1, -0.5..y1)?;
    chart
        .configure_mesh()
        .x_desc("k (N/m)")
        .y_desc("c (N·s/m)")
        .x_labels((x1 - x0).ceil() as usize + 1)
        .y_labels(cs.len() * 2 + 1)
        .x_label_formatter(&|v| {
            // Decades only: the half-decade grid would crowd the axis.
            let i = v.round();
            if (v - i).abs() < 1e-6 {
                format!("1e{i}")
            } else {
                String::new()
            }
        })
        .y_label_formatter(&|v| {
            let i = v.round();
            if (v - i).abs() < 1e-6 && i >= 0.0 && (i as usize) < cs.len() {
                format!("{}", cs[i as usize])
            } else {
                String::new()
            }
        })
        .draw()?;
    Ok(chart)
}

/// The smallest k of `points` where the bare simulated contact diverged, if any.
fn simulation_limit(points: &[Point]) -> Option<f64> {
    points
        .iter()
        .filter(|p| !p.bare_contact_bounded)
        .map(|p| p.stiffness_n_per_m)
        .min_by(f64::total_cmp)
}

/// A dashed grey vertical line at the simulation's limit across a k–c panel.
fn draw_simulation_limit<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    k: Option<f64>,
    n_c: usize,
) -> Result<(), String> {
    let Some(k) = k else { return Ok(()) };
    let x = k.log10();
    let grey = RGBColor(120, 120, 120);
    chart
        .draw_series(DashedLineSeries::new(
            vec![(x, -0.5), (x, n_c as f64 - 0.5)],
            6,
            4,
            grey.stroke_width(2),
        ))
        .map_err(|e| e.to_string())?;
    chart
        .draw_series(std::iter::once(Text::new(
            "simulated contact diverges",
            (x, n_c as f64 - 0.6),
            ("sans-serif", 11).into_font().color(&grey),
        )))
        .map_err(|e| e.to_string())?;
    Ok(())
}

fn plot(path: &Path, s: &Scenario, points: &[Point]) -> Result<(), LabError> {
    let Some(z) = &s.zwidth else {
        return Ok(());
    };
    let err = |e: &dyn std::fmt::Display| LabError::Plot {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let n = z.delays_ms.len();
    let root = SVGBackend::new(path, (360 * n as u32 + 40, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let root = root
        .titled(
            &format!(
                "{} ({}): Z-width — green passive, orange active, red unstable; ×: the simulated contact alone diverges; line: passive boundary",
                s.name,
                s.scheme.name()
            ),
            ("sans-serif", 16),
        )
        .map_err(|e| err(&e))?;
    let ks = &z.stiffness_n_per_m;
    let cs = &z.damping_ns_per_m;
    for (area, &d) in root.split_evenly((1, n)).iter().zip(&z.delays_ms) {
        let mut chart = kc_panel(area, d, ks, cs).map_err(|e| err(&e))?;
        for p in points.iter().filter(|p| p.delay_ms == d) {
            let Some(j) = cs.iter().position(|&c| c == p.damping_ns_per_m) else {
                continue;
            };
            let at = (p.stiffness_n_per_m.log10(), j as f64);
            let color = match p.verdict {
                Verdict::Passive => RGBColor(44, 160, 44),
                Verdict::Active => RGBColor(255, 127, 14),
                Verdict::Unstable => RGBColor(214, 39, 40),
            };
            chart
                .draw_series(std::iter::once(Circle::new(at, 6, color.filled())))
                .map_err(|e| err(&e))?;
            if !p.bare_contact_bounded {
                chart
                    .draw_series(std::iter::once(Cross::new(at, 5, BLACK.stroke_width(2))))
                    .map_err(|e| err(&e))?;
            }
        }
        let edge: Vec<(f64, f64)> = cs
            .iter()
            .enumerate()
            .filter_map(|(j, &c)| boundary(points, d, c, passive).map(|k| (k.log10(), j as f64)))
            .collect();
        chart
            .draw_series(LineSeries::new(edge, BLACK.stroke_width(2)))
            .map_err(|e| err(&e))?;
        let here: Vec<Point> = points.iter().filter(|p| p.delay_ms == d).copied().collect();
        draw_simulation_limit(&mut chart, simulation_limit(&here), cs.len())
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// Reads back a `zwidth.csv` written by [`csv`].
pub fn parse_csv(text: &str) -> Option<Vec<Point>> {
    text.lines()
        .skip(1)
        .filter(|l| !l.is_empty())
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            if c.len() != 9 {
                return None;
            }
            Some(Point {
                delay_ms: c[0].parse().ok()?,
                stiffness_n_per_m: c[1].parse().ok()?,
                damping_ns_per_m: c[2].parse().ok()?,
                verdict: match c[3] {
                    "passive" => Verdict::Passive,
                    "active" => Verdict::Active,
                    "unstable" => Verdict::Unstable,
                    _ => return None,
                },
                stable: c[4].parse().ok()?,
                oscillating: c[5].parse().ok()?,
                min_channel_energy_j: c[6].parse().ok()?,
                max_contact_force_n: c[7].parse().ok()?,
                bare_contact_bounded: c[8].parse().ok()?,
            })
        })
        .collect()
}

fn union(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

/// After a request's runs, with two or more `[zwidth]` scenarios among them:
/// `zwidth-compare.md` and `zwidth-compare.svg` in `out`, each scheme's passive and
/// stable boundaries side by side (read back from the runs' `zwidth.csv`).
pub fn write_comparison(loaded: &[LoadedScenario], out: &Path) -> Result<(), LabError> {
    let mut runs: Vec<(String, Vec<Point>)> = Vec::new();
    for l in loaded.iter().filter(|l| l.scenario.zwidth.is_some()) {
        let path = out.join(&l.scenario.name).join("zwidth.csv");
        let text = std::fs::read_to_string(&path).map_err(|source| LabError::Read {
            file: path.clone(),
            source,
        })?;
        let points = parse_csv(&text).ok_or_else(|| LabError::Write {
            path: path.clone(),
            source: std::io::Error::other("zwidth.csv does not parse"),
        })?;
        runs.push((
            format!("{} ({})", l.scenario.name, l.scenario.scheme.name()),
            points,
        ));
    }
    if runs.len() < 2 {
        return Ok(());
    }
    let all =
        |f: fn(&Point) -> f64| union(runs.iter().flat_map(|(_, p)| p.iter().map(f)).collect());
    let delays = all(|p| p.delay_ms);
    let dampings = all(|p| p.damping_ns_per_m);
    let ks = all(|p| p.stiffness_n_per_m);
    let mut md = String::from(
        "# Z-width comparison\n\nPer delay and damping, the largest environment stiffness k (N/m) of each grid rendered passively / stably with every smaller k too (`zwidth.md` of each run says how a point is judged); `sim`: the next k is one where the simulated contact alone diverges (the simulation's limit, not the scheme's); `+`: the grid's end; `no contact`: the slave never touched the environment in that row.\n\n| delay (ms) | c (N·s/m) |",
    );
    for (name, _) in &runs {
        md.push_str(&format!(" {name} |"));
    }
    md.push_str("\n|---:|---:|");
    for _ in &runs {
        md.push_str(":---:|");
    }
    md.push('\n');
    for &d in &delays {
        for &c in &dampings {
            md.push_str(&format!("| {d} | {c} |"));
            for (_, p) in &runs {
                md.push_str(&format!(
                    " {} / {} |",
                    fmt_bound(p, d, c, passive),
                    fmt_bound(p, d, c, stable)
                ));
            }
            md.push('\n');
        }
    }
    let path = out.join("zwidth-compare.md");
    std::fs::write(&path, md).map_err(|source| LabError::Write { path, source })?;
    let path = out.join("zwidth-compare.svg");
    let err = |e: &dyn std::fmt::Display| LabError::Plot {
        path: path.clone(),
        message: e.to_string(),
    };
    const COLORS: [RGBColor; 6] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
    ];
    let root = SVGBackend::new(&path, (380 * delays.len() as u32 + 40, 460)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    // The dashed line's legend only where some panel draws one.
    let any_limit = runs.iter().any(|(_, p)| simulation_limit(p).is_some());
    let title = if any_limit {
        "Z-width: largest k rendered passively (solid) and stably (thin), per scheme; dashed: the simulated contact alone diverges from there"
    } else {
        "Z-width: largest k rendered passively (solid) and stably (thin), per scheme; the simulated contact alone holds at every k"
    };
    let root = root
        .titled(title, ("sans-serif", 16))
        .map_err(|e| err(&e))?;
    for (area, &d) in root.split_evenly((1, delays.len())).iter().zip(&delays) {
        let mut chart = kc_panel(area, d, &ks, &dampings).map_err(|e| err(&e))?;
        let here: Vec<Point> = runs
            .iter()
            .flat_map(|(_, p)| p.iter().filter(|p| p.delay_ms == d).copied())
            .collect();
        draw_simulation_limit(&mut chart, simulation_limit(&here), dampings.len())
            .map_err(|e| err(&e))?;
        for (r, (name, p)) in runs.iter().enumerate() {
            let color = COLORS[r % COLORS.len()];
            // A small offset per scheme keeps coinciding boundaries visible.
            let dy = (r as f64 - (runs.len() as f64 - 1.0) / 2.0) * 0.06;
            let line = |ok: fn(Verdict) -> bool| -> Vec<(f64, f64)> {
                dampings
                    .iter()
                    .enumerate()
                    // A row where the slave never touched tests nothing: not drawn.
                    .filter(|&(_, &c)| limited_by(p, d, c, ok) != "no contact")
                    .filter_map(|(j, &c)| boundary(p, d, c, ok).map(|k| (k.log10(), j as f64 + dy)))
                    .collect()
            };
            let passive_line = line(passive);
            chart
                .draw_series(LineSeries::new(line(stable), color.stroke_width(1)))
                .map_err(|e| err(&e))?;
            chart
                .draw_series(
                    passive_line
                        .iter()
                        .map(|&at| Circle::new(at, 4, color.filled())),
                )
                .map_err(|e| err(&e))?;
            chart
                .draw_series(LineSeries::new(passive_line, color.stroke_width(3)))
                .map_err(|e| err(&e))?
                .label(name.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(3))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 11))
            .draw()
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    Ok(())
}
