//! `teleop kin`: the kinematics of both manipulators over JSON lines.
//!
//! One output line per input line; a bad line gets `{"error": "..."}` naming what
//! was wrong and processing continues. The formats are documented in the README
//! and are kept stable: other tools and tests rely on them.

use anyhow::Context;
use clap::ValueEnum;
use serde_json::{Value, json};
use std::io::{BufRead, Write};
use teleop_core::kinematics::crs::Crs;
use teleop_core::kinematics::pantograph::Pantograph;
use teleop_core::kinematics::{Pose, pose_from_rows, pose_to_rows};

/// Which manipulator.
#[derive(Clone, Copy, ValueEnum)]
pub enum Device {
    /// The CRS A465 slave arm (6 joints).
    Crs,
    /// The twin-pantograph haptic master (7 active joints).
    Pantograph,
}

/// Which computation.
#[derive(Clone, Copy, ValueEnum)]
pub enum Op {
    /// Forward kinematics (and Jacobian).
    Fk,
    /// Inverse kinematics.
    Ik,
}

/// Reads stdin line by line until EOF, answering each line on stdout.
pub fn run(device: Device, op: Op) -> anyhow::Result<()> {
    let crs = Crs::default();
    let panto = Pantograph::default();
    let stdin = std::io::stdin();
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    for (n, line) in stdin.lock().lines().enumerate() {
        let line = line.with_context(|| format!("cannot read line {} of stdin", n + 1))?;
        if line.trim().is_empty() {
            continue;
        }
        let reply = match answer(&crs, &panto, device, op, &line) {
            Ok(v) => v,
            Err(msg) => json!({ "error": msg }),
        };
        serde_json::to_writer(&mut out, &reply).context("cannot write to stdout")?;
        out.write_all(b"\n").context("cannot write to stdout")?;
        out.flush().context("cannot write to stdout")?;
    }
    Ok(())
}

/// Answers one input line, or says what was wrong with it.
pub fn answer(
    crs: &Crs,
    panto: &Pantograph,
    device: Device,
    op: Op,
    line: &str,
) -> Result<Value, String> {
    let input: Value = match serde_json::from_str(line) {
        Ok(v) => v,
        // JSON has no NaN or infinity, but common writers emit `NaN`, `Infinity`
        // (Python's json.dumps) or literals beyond f64 (`1e400`): read those as
        // strings so the error can name the entry that is not finite.
        Err(e) => non_finite_as_strings(line)
            .and_then(|l| serde_json::from_str(&l).ok())
            .ok_or_else(|| format!("not JSON: {e}"))?,
    };
    let obj = input.as_object().ok_or("expected a JSON object")?;
    match (device, op) {
        (Device::Crs, Op::Fk) => {
            only_keys(obj, &["q"])?;
            let q: [f64; 6] = numbers(obj.get("q"), "q")?;
            let pose = crs.try_fk(&q).map_err(|e| e.to_string())?;
            let j = crs.jacobian(&q);
            Ok(json!({ "T": pose_to_rows(&pose), "J": rows_of(&j) }))
        }
        (Device::Crs, Op::Ik) => {
            only_keys(obj, &["T", "q_current"])?;
            let pose = pose_arg(obj.get("T"))?;
            let cur: Option<[f64; 6]> = match obj.get("q_current") {
                None | Some(Value::Null) => None,
                v => Some(numbers(v, "q_current")?),
            };
            let sols = crs.ik(&pose, cur.as_ref()).map_err(|e| e.to_string())?;
            let list: Vec<Value> = sols
                .as_slice()
                .iter()
                .map(|s| {
                    let mut v = json!({
                        "q": s.q,
                        "waist": s.waist.as_str(),
                        "elbow": s.elbow.as_str(),
                        "wrist": s.wrist.as_str(),
                        "feasible": s.feasible(),
                    });
                    if let Some(viol) = s.violation {
                        v["violation"] = json!(format!(
                            "joint {} at {:.4} rad outside [{:.4}, {:.4}]",
                            viol.joint, viol.angle, viol.lower, viol.upper
                        ));
                    }
                    v
                })
                .collect();
            Ok(json!({ "solutions": list, "best": sols.best }))
        }
        (Device::Pantograph, Op::Fk) => {
            only_keys(obj, &["q"])?;
            let q: [f64; 7] = numbers(obj.get("q"), "q")?;
            let st = panto.fk_jacobian(&q).map_err(|e| e.to_string())?;
            Ok(json!({
                "T": pose_to_rows(&st.pose),
                "JT": rows_of(&st.jt),
                "dexterous": st.dexterous,
            }))
        }
        (Device::Pantograph, Op::Ik) => {
            only_keys(obj, &["T"])?;
            let pose = pose_arg(obj.get("T"))?;
            let q = panto.ik(&pose).map_err(|e| e.to_string())?;
            Ok(json!({ "q": q }))
        }
    }
}

fn only_keys(obj: &serde_json::Map<String, Value>, allowed: &[&str]) -> Result<(), String> {
    for k in obj.keys() {
        if !allowed.contains(&k.as_str()) {
            return Err(format!(
                "unknown key `{k}` (expected {})",
                allowed.join(", ")
            ));
        }
    }
    Ok(())
}

fn numbers<const N: usize>(v: Option<&Value>, name: &str) -> Result<[f64; N], String> {
    let v = v.ok_or_else(|| format!("missing key `{name}`"))?;
    let arr = v
        .as_array()
        .ok_or_else(|| format!("`{name}` must be an array of {N} numbers"))?;
    if arr.len() != N {
        return Err(format!("`{name}` must have {N} numbers, got {}", arr.len()));
    }
    let mut out = [0.0; N];
    for (i, x) in arr.iter().enumerate() {
        if let Some(token) = x.as_str().filter(|t| is_non_finite_token(t)) {
            return Err(format!("`{name}[{i}]` is not finite: {token}"));
        }
        let f = x
            .as_f64()
            .ok_or_else(|| format!("`{name}[{i}]` is not a number: {x}"))?;
        if !f.is_finite() {
            return Err(format!("`{name}[{i}]` is not finite: {f}"));
        }
        out[i] = f;
    }
    Ok(out)
}

/// A bare token that names a non-finite number: `NaN`, `Infinity`, `-Infinity`,
/// `inf`, or a decimal literal whose value overflows f64 (`1e400`).
fn is_non_finite_token(t: &str) -> bool {
    t.parse::<f64>().is_ok_and(|f| !f.is_finite())
}

/// The line with every bare non-finite token outside strings (see
/// [`is_non_finite_token`]) quoted, or `None` if there was none.
fn non_finite_as_strings(line: &str) -> Option<String> {
    let bytes = line.as_bytes();
    let mut out = String::with_capacity(line.len() + 8);
    let (mut i, mut changed, mut in_string) = (0, false, false);
    while i < bytes.len() {
        let b = bytes[i];
        if in_string {
            let len = if b == b'\\' { 2 } else { 1 };
            in_string = b != b'"';
            let end = (i + len).min(bytes.len());
            out.push_str(&line[i..end]);
            i = end;
        } else if b == b'"' {
            in_string = true;
            out.push('"');
            i += 1;
        } else if b.is_ascii_alphanumeric() || b == b'-' || b == b'+' || b == b'.' {
            let start = i;
            while i < bytes.len()
                && (bytes[i].is_ascii_alphanumeric() || b"+-.".contains(&bytes[i]))
            {
                i += 1;
            }
            let token = &line[start..i];
            if is_non_finite_token(token) {
                out.push('"');
                out.push_str(token);
                out.push('"');
                changed = true;
            } else {
                out.push_str(token);
            }
        } else {
            // Multi-byte UTF-8 outside strings is invalid JSON anyway; copy it whole.
            let len = line[i..].chars().next().map_or(1, char::len_utf8);
            out.push_str(&line[i..i + len]);
            i += len;
        }
    }
    changed.then_some(out)
}

fn pose_arg(v: Option<&Value>) -> Result<Pose, String> {
    let v = v.ok_or("missing key `T`")?;
    let rows = v.as_array().ok_or("`T` must be a 4×4 array of rows")?;
    if rows.len() != 4 {
        return Err(format!("`T` must have 4 rows, got {}", rows.len()));
    }
    let mut t = [[0.0; 4]; 4];
    for (i, r) in rows.iter().enumerate() {
        t[i] = numbers::<4>(Some(r), &format!("T[{i}]"))?;
    }
    pose_from_rows(&t).map_err(|e| e.to_string())
}

fn rows_of<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Vec<[f64; C]> {
    (0..R)
        .map(|i| {
            let mut r = [0.0; C];
            for (j, x) in r.iter_mut().enumerate() {
                *x = m[(i, j)];
            }
            r
        })
        .collect()
}
