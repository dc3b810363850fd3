//! The operator: a hand impedance holding the master's handle and tracking a
//! scripted motion (the chapter-5 experiments: approach, press, hold, glide,
//! release, sinusoids), with a scripted button for start-up and clutching, and a
//! multisine for frequency responses.
//!
//! # Hand model
//! The hand is a spring–damper between a moving set-point x_d(t) and the handle:
//! F = sat(K (x_d − x)) + B (ẋ_d − ẋ) for the translation (K 100–500 N/m, B 5–20
//! N·s/m; positions are cm, so K·e uses e·0.01 m), and likewise a rotational
//! spring–damper holding the orientation the hand grasped. The spring's deflection
//! is what the operator *feels*: when it would exceed the current push limit the
//! hand stops pushing harder, i.e. the spring force is saturated at that limit
//! (5.1.1: the operator, aware of the force, limits it to ≈ 7 N). A press segment
//! sets the limit; hold and glide keep it; release lifts it back to the hand's
//! maximum [`HandParams::max_force_n`].
//!
//! # Script
//! A list of [`Segment`]s played one after another from the moment the hand grasps
//! the handle (the first call of [`Operator::wrench`]); set-points are relative to
//! the grasp point except [`Segment::Approach`]'s absolute target. Moves follow a
//! minimum-jerk profile. After the last segment the set-point holds. The button is
//! a list of time intervals (s) during which it is held.

use super::{SimError, check_range, finite_or_zero};
use crate::kinematics::Pose;
use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// Hand impedance parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HandParams {
    /// Translational stiffness K (N/m, 100–500 N/m: 1–5 N/cm). Default 300.
    pub stiffness_n_per_m: f64,
    /// Translational damping B (N·s/m, 5–20). Default 10.
    pub damping_ns_per_m: f64,
    /// Rotational stiffness (N·m/rad). Default 0.5.
    pub rot_stiffness_nm_per_rad: f64,
    /// Rotational damping (N·m·s/rad). Default 0.02.
    pub rot_damping_nms_per_rad: f64,
    /// The most the hand ever pushes (N) outside press segments. Default 15.
    pub max_force_n: f64,
    /// The most torque the hand applies (N·m). Default 0.3.
    pub max_torque_nm: f64,
}

impl Default for HandParams {
    fn default() -> Self {
        HandParams {
            stiffness_n_per_m: 300.0,
            damping_ns_per_m: 10.0,
            rot_stiffness_nm_per_rad: 0.5,
            rot_damping_nms_per_rad: 0.02,
            max_force_n: 15.0,
            max_torque_nm: 0.3,
        }
    }
}

impl HandParams {
    /// Checks the values; the error names the field.
    pub fn validate(&self) -> Result<(), SimError> {
        check_range(
            "stiffness_n_per_m",
            self.stiffness_n_per_m,
            0.0,
            1e5,
            "a stiffness is finite and ≥ 0",
        )?;
        check_range(
            "damping_ns_per_m",
            self.damping_ns_per_m,
            0.0,
            1e4,
            "a damping is finite and ≥ 0",
        )?;
        check_range(
            "rot_stiffness_nm_per_rad",
            self.rot_stiffness_nm_per_rad,
            0.0,
            1e3,
            "a stiffness is finite and ≥ 0",
        )?;
        check_range(
            "rot_damping_nms_per_rad",
            self.rot_damping_nms_per_rad,
            0.0,
            1e3,
            "a damping is finite and ≥ 0",
        )?;
        check_range(
            "max_force_n",
            self.max_force_n,
            0.0,
            1e3,
            "a force limit is finite and ≥ 0",
        )?;
        check_range(
            "max_torque_nm",
            self.max_torque_nm,
            0.0,
            1e2,
            "a torque limit is finite and ≥ 0",
        )
    }
}

/// One piece of the scripted motion (serde, tagged by `kind`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Segment {
    /// Move the set-point to an absolute position (cm, base frame).
    Approach {
        /// Duration (s).
        duration_s: f64,
        /// Target (cm).
        target_cm: [f64; 3],
    },
    /// Press: move the set-point `depth_cm` along `direction` (normalized) while the
    /// push is limited to `max_force_n` — pressing "to a force or a depth",
    /// whichever comes first.
    Press {
        /// Duration (s).
        duration_s: f64,
        /// Direction of the press (normalized on use). Usually (0, 0, −1).
        direction: [f64; 3],
        /// Set-point travel (cm).
        depth_cm: f64,
        /// Push limit (N) from now until a release.
        max_force_n: f64,
    },
    /// Hold the set-point (the push limit stays).
    Hold {
        /// Duration (s).
        duration_s: f64,
    },
    /// Glide: move the set-point by `delta_cm` (along the surface) keeping the push
    /// limit.
    Glide {
        /// Duration (s).
        duration_s: f64,
        /// Displacement (cm).
        delta_cm: [f64; 3],
    },
    /// Release: move the set-point by `delta_cm` (away from the surface); the push
    /// limit returns to the hand's maximum.
    Release {
        /// Duration (s).
        duration_s: f64,
        /// Displacement (cm).
        delta_cm: [f64; 3],
    },
    /// Sinusoid about the current set-point: x_d = x₀ + A sin(2π f t).
    Sinusoid {
        /// Duration (s).
        duration_s: f64,
        /// Amplitude per axis (cm).
        amplitude_cm: [f64; 3],
        /// Frequency (Hz).
        frequency_hz: f64,
    },
    /// Multisine about the current set-point, a frequency-response excitation
    /// (position drive through the hand): with lines fᵢ = nᵢ f₀ (i = 1…N),
    /// x_d = x₀ + d̂ w(τ) A Σᵢ sin(2π fᵢ τ + φᵢ), Schroeder phases
    /// φᵢ = −π i(i−1)/N (a low crest factor), and a minimum-jerk fade-in w over
    /// `ramp_s` (w = 1 after it). The signal is periodic with period 1/f₀.
    Multisine {
        /// Duration (s).
        duration_s: f64,
        /// Direction (normalized on use).
        direction: [f64; 3],
        /// Amplitude of each line (cm).
        amplitude_cm: f64,
        /// Base frequency f₀ (Hz): the period of the signal is 1/f₀.
        base_frequency_hz: f64,
        /// Harmonic numbers nᵢ ≥ 1 of the lines (distinct).
        harmonics: Vec<u32>,
        /// Fade-in time (s), ≥ 0.
        ramp_s: f64,
    },
}

/// Schroeder phase of line `i` (0-based) of `n` lines (rad): −π i(i+1)/n, the
/// formula φₖ = −π k(k−1)/N with k = i + 1.
pub fn schroeder_phase(i: usize, n: usize) -> f64 {
    -std::f64::consts::PI * (i * (i + 1)) as f64 / n.max(1) as f64
}

/// The multisine of [`Segment::Multisine`] without its fade-in: Σᵢ A sin(2π nᵢ f₀ τ
/// + φᵢ) and its time derivative (cm, cm/s).
pub fn multisine(
    amplitude_cm: f64,
    base_frequency_hz: f64,
    harmonics: &[u32],
    tau: f64,
) -> (f64, f64) {
    let n = harmonics.len();
    let (mut x, mut v) = (0.0, 0.0);
    for (i, &h) in harmonics.iter().enumerate() {
        let w = TAU * base_frequency_hz * f64::from(h);
        let arg = w * tau + schroeder_phase(i, n);
        x += amplitude_cm * arg.sin();
        v += amplitude_cm * w * arg.cos();
    }
    (x, v)
}

impl Segment {
    /// Duration (s).
    pub fn duration_s(&self) -> f64 {
        match *self {
            Segment::Approach { duration_s, .. }
            | Segment::Press { duration_s, .. }
            | Segment::Hold { duration_s }
            | Segment::Glide { duration_s, .. }
            | Segment::Release { duration_s, .. }
            | Segment::Sinusoid { duration_s, .. }
            | Segment::Multisine { duration_s, .. } => duration_s,
        }
    }

    fn validate(&self, i: usize) -> Result<(), SimError> {
        let f = |name: &str| format!("segments[{i}].{name}");
        check_range(
            &f("duration_s"),
            self.duration_s(),
            1e-6,
            1e6,
            "a duration is positive and finite",
        )?;
        let vec3 = |name: &str, v: &[f64; 3]| -> Result<(), SimError> {
            for (k, &x) in v.iter().enumerate() {
                check_range(
                    &format!("segments[{i}].{name}[{k}]"),
                    x,
                    -1e4,
                    1e4,
                    "a coordinate is finite (cm)",
                )?;
            }
            Ok(())
        };
        match self {
            Segment::Approach { target_cm, .. } => vec3("target_cm", target_cm),
            Segment::Press {
                direction,
                depth_cm,
                max_force_n,
                ..
            } => {
                vec3("direction", direction)?;
                check_range(
                    &f("direction"),
                    Vector3::from(*direction).norm(),
                    1e-9,
                    f64::INFINITY,
                    "the press direction must not be zero",
                )?;
                check_range(
                    &f("depth_cm"),
                    *depth_cm,
                    0.0,
                    1e3,
                    "a depth is finite and ≥ 0",
                )?;
                check_range(
                    &f("max_force_n"),
                    *max_force_n,
                    0.0,
                    1e3,
                    "a force limit is finite and ≥ 0",
                )
            }
            Segment::Hold { .. } => Ok(()),
            Segment::Glide { delta_cm, .. } | Segment::Release { delta_cm, .. } => {
                vec3("delta_cm", delta_cm)
            }
            Segment::Sinusoid {
                amplitude_cm,
                frequency_hz,
                ..
            } => {
                vec3("amplitude_cm", amplitude_cm)?;
                check_range(
                    &f("frequency_hz"),
                    *frequency_hz,
                    0.0,
                    1e3,
                    "a frequency is finite and ≥ 0",
                )
            }
            Segment::Multisine {
                direction,
                amplitude_cm,
                base_frequency_hz,
                harmonics,
                ramp_s,
                ..
            } => {
                vec3("direction", direction)?;
                check_range(
                    &f("direction"),
                    Vector3::from(*direction).norm(),
                    1e-9,
                    f64::INFINITY,
                    "the direction must not be zero",
                )?;
                check_range(
                    &f("amplitude_cm"),
                    *amplitude_cm,
                    0.0,
                    1e2,
                    "an amplitude is finite and in [0, 100] cm",
                )?;
                check_range(
                    &f("base_frequency_hz"),
                    *base_frequency_hz,
                    1e-3,
                    1e3,
                    "a frequency is in [0.001, 1000] Hz",
                )?;
                check_range(
                    &f("harmonics"),
                    harmonics.len() as f64,
                    1.0,
                    1000.0,
                    "a multisine has 1 to 1000 lines",
                )?;
                for (k, &h) in harmonics.iter().enumerate() {
                    let dup = harmonics[..k].contains(&h);
                    check_range(
                        &format!("segments[{i}].harmonics[{k}]"),
                        if dup { 0.0 } else { f64::from(h) },
                        1.0,
                        1e6,
                        "harmonic numbers are distinct and ≥ 1",
                    )?;
                }
                check_range(
                    &f("ramp_s"),
                    *ramp_s,
                    0.0,
                    1e6,
                    "a fade-in time is finite and ≥ 0",
                )
            }
        }
    }
}

/// The operator's script: motion segments and button intervals (serde).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OperatorScript {
    /// The motion, played in order from the grasp.
    pub segments: Vec<Segment>,
    /// Time intervals [start, end) (s) during which the button is held.
    pub button_held_s: Vec<[f64; 2]>,
}

impl OperatorScript {
    /// Checks every segment and button interval; the error names the entry.
    pub fn validate(&self) -> Result<(), SimError> {
        for (i, s) in self.segments.iter().enumerate() {
            s.validate(i)?;
        }
        for (i, iv) in self.button_held_s.iter().enumerate() {
            check_range(
                &format!("button_held_s[{i}][0]"),
                iv[0],
                0.0,
                1e7,
                "a time is finite and ≥ 0",
            )?;
            check_range(
                &format!("button_held_s[{i}][1]"),
                iv[1],
                iv[0],
                1e7,
                "an interval ends after it starts",
            )?;
        }
        Ok(())
    }

    /// Total duration of the motion (s).
    pub fn duration_s(&self) -> f64 {
        self.segments.iter().map(Segment::duration_s).sum()
    }

    /// Start-up as 5.6 item 3: the button is held from t = 0 while the hand brings
    /// the handle `lift_cm` (cm, relative) into the workspace over 1 s, released at
    /// 1.5 s; then 0.5 s still. Returns the segments (2 s in all) and the interval.
    fn startup(lift_cm: [f64; 3]) -> (Vec<Segment>, Vec<[f64; 2]>) {
        (
            vec![
                Segment::Glide {
                    duration_s: 1.0,
                    delta_cm: lift_cm,
                },
                Segment::Hold { duration_s: 1.0 },
            ],
            vec![[0.0, 1.5]],
        )
    }

    /// Experiment 5.1/5.4, the compliant box lid: after start-up, press down at three
    /// places (the centre, 6 cm and 12 cm towards an edge along +x) with a 7 N push
    /// limit (5.1.1), holding each press for 2 s. `depth_cm` is the set-point travel
    /// of each press (the hand pushes to 7 N or this depth). 24.5 s.
    pub fn compliant_press(depth_cm: f64) -> Self {
        let (mut segments, button_held_s) = Self::startup([0.0, 0.0, 0.0]);
        for k in 0..3 {
            if k > 0 {
                segments.push(Segment::Glide {
                    duration_s: 1.5,
                    delta_cm: [6.0, 0.0, 0.0],
                });
            }
            segments.push(Segment::Press {
                duration_s: 2.0,
                direction: [0.0, 0.0, -1.0],
                depth_cm,
                max_force_n: 7.0,
            });
            segments.push(Segment::Hold { duration_s: 2.0 });
            segments.push(Segment::Release {
                duration_s: 1.5,
                delta_cm: [0.0, 0.0, depth_cm],
            });
            segments.push(Segment::Hold { duration_s: 1.0 });
        }
        OperatorScript {
            segments,
            button_held_s,
        }
    }

    /// Experiment 5.2/5.5, the stiff surface: after start-up, press down `depth_cm`
    /// with a 10 N push limit and hold 3 s, then release. 10 s.
    pub fn stiff_press(depth_cm: f64) -> Self {
        let (mut segments, button_held_s) = Self::startup([0.0, 0.0, 0.0]);
        segments.extend([
            Segment::Press {
                duration_s: 2.0,
                direction: [0.0, 0.0, -1.0],
                depth_cm,
                max_force_n: 10.0,
            },
            Segment::Hold { duration_s: 3.0 },
            Segment::Release {
                duration_s: 1.5,
                delta_cm: [0.0, 0.0, depth_cm],
            },
            Segment::Hold { duration_s: 1.5 },
        ]);
        OperatorScript {
            segments,
            button_held_s,
        }
    }

    /// Experiment 5.2/5.5 as described ("maintain a certain pressure and glide along
    /// that surface, similarly to writing"): press `depth_cm` with a 10 N limit, glide
    /// 8 cm along +x and back along a 3 cm y-offset, release. 16 s.
    pub fn press_and_glide(depth_cm: f64) -> Self {
        let (mut segments, button_held_s) = Self::startup([0.0, 0.0, 0.0]);
        segments.extend([
            Segment::Press {
                duration_s: 2.0,
                direction: [0.0, 0.0, -1.0],
                depth_cm,
                max_force_n: 10.0,
            },
            Segment::Hold { duration_s: 1.0 },
            Segment::Glide {
                duration_s: 3.0,
                delta_cm: [8.0, 0.0, 0.0],
            },
            Segment::Glide {
                duration_s: 1.0,
                delta_cm: [0.0, 3.0, 0.0],
            },
            Segment::Glide {
                duration_s: 3.0,
                delta_cm: [-8.0, 0.0, 0.0],
            },
            Segment::Hold { duration_s: 1.0 },
            Segment::Release {
                duration_s: 1.5,
                delta_cm: [0.0, 0.0, depth_cm],
            },
            Segment::Hold { duration_s: 1.5 },
        ]);
        OperatorScript {
            segments,
            button_held_s,
        }
    }

    /// Experiment 5.3, free motion: after start-up, 10 s of a sinusoid of
    /// `amplitude_cm` along x at 0.5 Hz, then 2 s still, with a clutch press (button
    /// held 12.5–13 s) while still, to exercise re-anchoring. 14 s.
    pub fn free_sinusoid(amplitude_cm: f64) -> Self {
        let (mut segments, mut button_held_s) = Self::startup([0.0, 0.0, 0.0]);
        segments.push(Segment::Sinusoid {
            duration_s: 10.0,
            amplitude_cm: [amplitude_cm, 0.0, 0.0],
            frequency_hz: 0.5,
        });
        segments.push(Segment::Hold { duration_s: 2.0 });
        button_held_s.push([12.5, 13.0]);
        OperatorScript {
            segments,
            button_held_s,
        }
    }
}

/// Offset of a [`Segment::Multisine`] set-point from its start and its velocity at
/// `tau` (s into the segment), fade-in included (cm, cm/s); zero for other segments.
fn multisine_offset(seg: &Segment, tau: f64) -> (Vector3<f64>, Vector3<f64>) {
    let Segment::Multisine {
        direction,
        amplitude_cm,
        base_frequency_hz,
        harmonics,
        ramp_s,
        ..
    } = seg
    else {
        return (Vector3::zeros(), Vector3::zeros());
    };
    let d = Vector3::from(*direction);
    let d = d / d.norm();
    let (x, v) = multisine(*amplitude_cm, *base_frequency_hz, harmonics, tau);
    let (w, dw) = if *ramp_s > 0.0 && tau < *ramp_s {
        let (p, dp) = min_jerk(tau / ramp_s);
        (p, dp / ramp_s)
    } else {
        (1.0, 0.0)
    };
    (d * (w * x), d * (dw * x + w * v))
}

/// Precomputed start point of each segment, filled when the hand grasps.
#[derive(Debug, Clone, Copy)]
struct Plan {
    t0: f64,
    start: Vector3<f64>,
    end: Vector3<f64>,
    /// Push limit in force during the segment (N).
    limit: f64,
}

/// The operator: a hand impedance playing an [`OperatorScript`].
#[derive(Debug, Clone)]
pub struct Operator {
    script: OperatorScript,
    params: HandParams,
    plan: Vec<Plan>,
    grasp: Option<(f64, Vector3<f64>, Rotation3<f64>)>,
    cursor: usize,
    /// Last set-point (cm) and whether the push was saturated at the last call.
    setpoint: Vector3<f64>,
    saturated: bool,
}

fn min_jerk(s: f64) -> (f64, f64) {
    let s = s.clamp(0.0, 1.0);
    let p = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
    let dp = 30.0 * s * s * (1.0 - s) * (1.0 - s);
    (p, dp)
}

impl Operator {
    /// An operator playing `script` with hand `params`. Invalid input is replaced by
    /// an empty script / default hand; use [`Operator::try_new`] to get the error.
    pub fn new(script: OperatorScript, params: HandParams) -> Self {
        let script = if script.validate().is_ok() {
            script
        } else {
            OperatorScript::default()
        };
        let params = if params.validate().is_ok() {
            params
        } else {
            HandParams::default()
        };
        let n = script.segments.len();
        Operator {
            script,
            params,
            plan: Vec::with_capacity(n),
            grasp: None,
            cursor: 0,
            setpoint: Vector3::zeros(),
            saturated: false,
        }
    }

    /// An operator, or the first configuration error.
    pub fn try_new(script: OperatorScript, params: HandParams) -> Result<Self, SimError> {
        script.validate()?;
        params.validate()?;
        Ok(Self::new(script, params))
    }

    /// The script.
    pub fn script(&self) -> &OperatorScript {
        &self.script
    }

    /// The scripted button at time `t` (s): held inside one of the intervals.
    pub fn button(&self, t: f64) -> bool {
        self.script
            .button_held_s
            .iter()
            .any(|iv| t >= iv[0] && t < iv[1])
    }

    /// The set-point (cm) at the last call of [`Operator::wrench`].
    pub fn setpoint_cm(&self) -> [f64; 3] {
        self.setpoint.into()
    }

    /// True if the last call saturated the push at the current limit.
    pub fn push_saturated(&self) -> bool {
        self.saturated
    }

    fn make_plan(&mut self, t0: f64, p0: Vector3<f64>) {
        self.plan.clear();
        let mut t = t0;
        let mut x = p0;
        let mut limit = self.params.max_force_n;
        for s in &self.script.segments {
            let end = match s {
                Segment::Approach { target_cm, .. } => Vector3::from(*target_cm),
                Segment::Press {
                    direction,
                    depth_cm,
                    max_force_n,
                    ..
                } => {
                    limit = max_force_n.min(self.params.max_force_n);
                    let d = Vector3::from(*direction);
                    x + d / d.norm() * *depth_cm
                }
                Segment::Hold { .. } => x,
                Segment::Glide { delta_cm, .. } => x + Vector3::from(*delta_cm),
                Segment::Release { delta_cm, .. } => {
                    limit = self.params.max_force_n;
                    x + Vector3::from(*delta_cm)
                }
                Segment::Sinusoid {
                    duration_s,
                    amplitude_cm,
                    frequency_hz,
                } => x + Vector3::from(*amplitude_cm) * (TAU * frequency_hz * duration_s).sin(),
                Segment::Multisine { duration_s, .. } => x + multisine_offset(s, *duration_s).0,
            };
            self.plan.push(Plan {
                t0: t,
                start: x,
                end,
                limit,
            });
            t += s.duration_s();
            x = end;
        }
    }

    /// Set-point (cm), its velocity (cm/s) and the push limit (N) at time `t`.
    fn reference(&mut self, t: f64, p0: Vector3<f64>) -> (Vector3<f64>, Vector3<f64>, f64) {
        if self.plan.is_empty() {
            return (p0, Vector3::zeros(), self.params.max_force_n);
        }
        // Advance (or rewind) the cursor: O(1) per tick for monotone time.
        while self.cursor + 1 < self.plan.len() && t >= self.plan[self.cursor + 1].t0 {
            self.cursor += 1;
        }
        while self.cursor > 0 && t < self.plan[self.cursor].t0 {
            self.cursor -= 1;
        }
        let pl = self.plan[self.cursor];
        let seg = &self.script.segments[self.cursor];
        let d = seg.duration_s();
        let tau = (t - pl.t0).max(0.0);
        if tau >= d {
            // Past the end of the last segment: hold.
            return (pl.end, Vector3::zeros(), pl.limit);
        }
        match seg {
            Segment::Sinusoid {
                amplitude_cm,
                frequency_hz,
                ..
            } => {
                let a = Vector3::from(*amplitude_cm);
                let w = TAU * frequency_hz;
                (
                    pl.start + a * (w * tau).sin(),
                    a * (w * (w * tau).cos()),
                    pl.limit,
                )
            }
            Segment::Multisine { .. } => {
                let (dx, dv) = multisine_offset(seg, tau);
                (pl.start + dx, dv, pl.limit)
            }
            _ => {
                let (s, ds) = min_jerk(tau / d);
                let delta = pl.end - pl.start;
                (pl.start + delta * s, delta * (ds / d), pl.limit)
            }
        }
    }

    /// The wrench (N, N·m, base frame) the hand applies to the handle at time `t` (s)
    /// with the handle at `handle_pose` (cm) moving at `handle_twist` (cm/s, rad/s).
    /// The first call grasps: the script starts there and then.
    pub fn wrench(&mut self, t: f64, handle_pose: &Pose, handle_twist: &[f64; 6]) -> [f64; 6] {
        let t = finite_or_zero(t);
        let x = handle_pose.translation.vector;
        if !x.iter().all(|c| c.is_finite()) {
            return [0.0; 6];
        }
        let v = Vector3::new(
            finite_or_zero(handle_twist[0]),
            finite_or_zero(handle_twist[1]),
            finite_or_zero(handle_twist[2]),
        );
        let w = Vector3::new(
            finite_or_zero(handle_twist[3]),
            finite_or_zero(handle_twist[4]),
            finite_or_zero(handle_twist[5]),
        );
        let (t0, p0, r0) = match self.grasp {
            Some(g) => g,
            None => {
                let g = (t, x, handle_pose.rotation);
                self.grasp = Some(g);
                self.make_plan(t, x);
                g
            }
        };
        let _ = t0;
        let (xd, vd, limit) = self.reference(t, p0);
        self.setpoint = xd;
        let p = &self.params;
        // cm → m in the impedance: K (N/m) · e (cm) · 0.01.
        let mut spring = (xd - x) * (p.stiffness_n_per_m * 0.01);
        let mag = spring.norm();
        self.saturated = mag > limit;
        if self.saturated {
            spring *= limit / mag;
        }
        let f = spring + (vd - v) * (p.damping_ns_per_m * 0.01);
        // Orientation: hold the grasped orientation.
        let re = r0 * handle_pose.rotation.inverse();
        let e = re.scaled_axis();
        let mut tq = e * p.rot_stiffness_nm_per_rad - w * p.rot_damping_nms_per_rad;
        let tm = tq.norm();
        if tm > p.max_torque_nm {
            tq *= p.max_torque_nm / tm;
        }
        let out = [f.x, f.y, f.z, tq.x, tq.y, tq.z];
        if out.iter().all(|c| c.is_finite()) {
            out
        } else {
            [0.0; 6]
        }
    }
}

/// A scripted motion shipped with the operator, by name (`preset = "…"` in the
/// lab's scenarios and the operator site's configuration).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OperatorPreset {
    /// 5.1/5.4: press the box lid at three places with a 7 N push limit (28 s).
    CompliantPress,
    /// 5.2/5.5: press a stiff surface with a 10 N push limit and hold (10 s).
    StiffPress,
    /// 5.2/5.5: press, glide along the surface like writing, release (16 s).
    PressAndGlide,
    /// 5.3: free sinusoidal motion along x, then a clutch (14 s).
    FreeSinusoid,
    /// Hold still after start-up.
    Idle,
}

impl OperatorPreset {
    /// The script: presses of `depth_cm`, a sinusoid of `amplitude_cm`.
    pub fn script(self, depth_cm: f64, amplitude_cm: f64) -> OperatorScript {
        match self {
            OperatorPreset::CompliantPress => OperatorScript::compliant_press(depth_cm),
            OperatorPreset::StiffPress => OperatorScript::stiff_press(depth_cm),
            OperatorPreset::PressAndGlide => OperatorScript::press_and_glide(depth_cm),
            OperatorPreset::FreeSinusoid => OperatorScript::free_sinusoid(amplitude_cm),
            OperatorPreset::Idle => {
                let mut s = OperatorScript::free_sinusoid(0.0);
                s.button_held_s.truncate(1);
                s
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Translation3;

    #[test]
    fn multisine_set_point_is_periodic_after_its_fade_in_and_its_velocity_is_the_derivative() {
        let seg = Segment::Multisine {
            duration_s: 10.0,
            direction: [0.0, 0.0, -2.0],
            amplitude_cm: 0.1,
            base_frequency_hz: 0.5,
            harmonics: vec![1, 2, 5, 9],
            ramp_s: 2.0,
        };
        let script = OperatorScript {
            segments: vec![seg],
            button_held_s: vec![],
        };
        script.validate().unwrap();
        let mut op = Operator::try_new(script, HandParams::default()).unwrap();
        let pose = Pose::from_parts(Translation3::new(1.0, 2.0, 3.0), Rotation3::identity());
        let p0 = Vector3::new(1.0, 2.0, 3.0);
        op.wrench(0.0, &pose, &[0.0; 6]);
        let (x_a, _, _) = op.reference(2.3, p0);
        let (x_b, _, _) = op.reference(4.3, p0);
        assert!((x_a - x_b).norm() < 1e-12, "{x_a} {x_b}");
        assert!(x_a.x == 1.0 && x_a.y == 2.0);
        let h = 1e-6;
        for t in [0.7, 3.1] {
            let (xm, _, _) = op.reference(t - h, p0);
            let (xp, _, _) = op.reference(t + h, p0);
            let (_, v, _) = op.reference(t, p0);
            let fd = (xp - xm) / (2.0 * h);
            assert!((fd - v).norm() < 1e-5, "{fd} {v}");
        }
    }

    #[test]
    fn multisine_refuses_repeated_or_zero_harmonics() {
        let mk = |h: Vec<u32>| OperatorScript {
            segments: vec![Segment::Multisine {
                duration_s: 1.0,
                direction: [0.0, 0.0, 1.0],
                amplitude_cm: 0.1,
                base_frequency_hz: 1.0,
                harmonics: h,
                ramp_s: 0.0,
            }],
            button_held_s: vec![],
        };
        assert!(mk(vec![1, 2, 3]).validate().is_ok());
        assert!(mk(vec![1, 2, 2]).validate().is_err());
        assert!(mk(vec![0, 2]).validate().is_err());
        assert!(mk(vec![]).validate().is_err());
    }
}
