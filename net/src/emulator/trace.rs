//! Replay of a recorded delay/loss trace from CSV.
//!
//! # Format
//! UTF-8 text, one record per line, fields separated by commas (spaces around a
//! field are ignored). Blank lines and lines starting with `#` are skipped. The
//! first other line is the header, which picks one of two kinds:
//!
//! - **per-packet** — header `delay_ms,lost`: row k (0-based) applies to the k-th
//!   call to `send`.
//! - **time-indexed** — header `t_s,delay_ms,lost`: a row applies to datagrams sent
//!   at times `t` (s since the epoch) with `t_s(row) ≤ t < t_s(next row)`; `t_s`
//!   must strictly increase; datagrams sent before the first row use the first row.
//!
//! Columns: `t_s` (s, finite, ≥ 0), `delay_ms` (one-way delay, ms, finite, ≥ 0),
//! `lost` (loss probability in [0, 1]: `0`/`1` — or `false`/`true` — replay a
//! recorded outcome exactly, fractions draw a Bernoulli loss).
//!
//! # End of the trace
//! [`TraceEnd::Loop`] (default) starts again from the first row: per-packet traces
//! use row `k mod n`; time-indexed traces repeat with period `t_last + (t_last −
//! t_prev)` (the last row lasts as long as the one before it; a one-row trace is
//! constant). [`TraceEnd::Hold`] keeps the last row forever.
//!
//! # Errors
//! A [`TraceError`] names the 1-based line and column (field number and name) and
//! the offending text.

use std::path::PathBuf;

use serde::Deserialize;
use thiserror::Error;

use super::delay::ns_f64_to_u64;

/// What happens after the last row of a trace.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum TraceEnd {
    /// Start again from the first row.
    #[default]
    Loop,
    /// Keep applying the last row.
    Hold,
}

/// Where the trace comes from. Exactly one of `path` and `csv` is given.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct TraceConfig {
    /// A CSV file, read once when the emulator is built.
    #[serde(default)]
    pub path: Option<PathBuf>,
    /// The CSV text itself.
    #[serde(default)]
    pub csv: Option<String>,
    /// Behaviour after the last row.
    #[serde(default)]
    pub end: TraceEnd,
}

impl TraceConfig {
    /// A trace given as CSV text.
    pub fn inline(csv: impl Into<String>, end: TraceEnd) -> Self {
        TraceConfig {
            path: None,
            csv: Some(csv.into()),
            end,
        }
    }
}

/// A malformed trace: where and what.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("trace line {line}, column {column} ({name}): {message}")]
pub struct TraceError {
    /// 1-based line number.
    pub line: usize,
    /// 1-based field number (0 for the whole line or file).
    pub column: usize,
    /// Column name, or `-`.
    pub name: &'static str,
    /// What was wrong, quoting the text.
    pub message: String,
}

/// One row, in ns.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Row {
    t_ns: u64,
    delay_ns: u64,
    loss: f64,
}

/// Whether rows are indexed by packet number or by send time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TraceKind {
    /// Row k for the k-th `send`.
    PerPacket,
    /// Row by send time.
    TimeIndexed,
}

/// A parsed trace.
#[derive(Debug, Clone, PartialEq)]
pub struct Trace {
    kind: TraceKind,
    rows: Vec<Row>,
    end: TraceEnd,
    /// Loop period for time-indexed traces (ns); 0 means hold.
    period_ns: u64,
}

impl Trace {
    /// Parses CSV text in the format of the module docs.
    pub fn parse(csv: &str, end: TraceEnd) -> Result<Trace, TraceError> {
        let mut kind = None;
        let mut rows: Vec<Row> = Vec::new();
        for (i, raw) in csv.lines().enumerate() {
            let line = i + 1;
            let text = raw.trim();
            if text.is_empty() || text.starts_with('#') {
                continue;
            }
            let Some(k) = kind else {
                let header: Vec<&str> = text.split(',').map(str::trim).collect();
                kind = Some(match header.as_slice() {
                    ["delay_ms", "lost"] => TraceKind::PerPacket,
                    ["t_s", "delay_ms", "lost"] => TraceKind::TimeIndexed,
                    _ => {
                        return Err(TraceError {
                            line,
                            column: 0,
                            name: "-",
                            message: format!(
                                "header `{text}` is neither `delay_ms,lost` nor `t_s,delay_ms,lost`"
                            ),
                        });
                    }
                });
                continue;
            };
            let names: &[&'static str] = match k {
                TraceKind::PerPacket => &["delay_ms", "lost"],
                TraceKind::TimeIndexed => &["t_s", "delay_ms", "lost"],
            };
            let fields: Vec<&str> = text.split(',').map(str::trim).collect();
            if fields.len() != names.len() {
                return Err(TraceError {
                    line,
                    column: 0,
                    name: "-",
                    message: format!(
                        "{} fields, expected {}: `{text}`",
                        fields.len(),
                        names.len()
                    ),
                });
            }
            let mut values = [0.0f64; 3];
            for (c, (&field, &name)) in fields.iter().zip(names).enumerate() {
                let err = |message: String| TraceError {
                    line,
                    column: c + 1,
                    name,
                    message,
                };
                let v = match (name, field) {
                    ("lost", "true") => 1.0,
                    ("lost", "false") => 0.0,
                    _ => field
                        .parse::<f64>()
                        .map_err(|_| err(format!("cannot read `{field}` as a number")))?,
                };
                let ok = match name {
                    "lost" => (0.0..=1.0).contains(&v),
                    _ => v.is_finite() && v >= 0.0,
                };
                if !ok {
                    let range = if name == "lost" {
                        "in [0, 1]"
                    } else {
                        "finite and ≥ 0"
                    };
                    return Err(err(format!("`{field}` must be {range}")));
                }
                values[c] = v;
            }
            let row = match k {
                TraceKind::PerPacket => Row {
                    t_ns: 0,
                    delay_ns: ns_f64_to_u64(values[0] * 1e6),
                    loss: values[1],
                },
                TraceKind::TimeIndexed => Row {
                    t_ns: ns_f64_to_u64(values[0] * 1e9),
                    delay_ns: ns_f64_to_u64(values[1] * 1e6),
                    loss: values[2],
                },
            };
            if k == TraceKind::TimeIndexed
                && let Some(prev) = rows.last()
                && row.t_ns <= prev.t_ns
            {
                return Err(TraceError {
                    line,
                    column: 1,
                    name: "t_s",
                    message: format!("`{}` does not increase on the previous row", fields[0]),
                });
            }
            rows.push(row);
        }
        let Some(kind) = kind else {
            return Err(TraceError {
                line: 0,
                column: 0,
                name: "-",
                message: "no header".into(),
            });
        };
        if rows.is_empty() {
            return Err(TraceError {
                line: 0,
                column: 0,
                name: "-",
                message: "no data rows".into(),
            });
        }
        let period_ns = match (kind, end, rows.len()) {
            (TraceKind::TimeIndexed, TraceEnd::Loop, n) if n >= 2 => {
                let last = rows[n - 1].t_ns;
                last.saturating_add(last - rows[n - 2].t_ns)
            }
            _ => 0,
        };
        Ok(Trace {
            kind,
            rows,
            end,
            period_ns,
        })
    }

    /// Per-packet or time-indexed.
    pub fn kind(&self) -> TraceKind {
        self.kind
    }

    /// Number of data rows (≥ 1).
    pub fn len(&self) -> usize {
        self.rows.len()
    }

    /// Always false: a parsed trace has at least one row.
    pub fn is_empty(&self) -> bool {
        self.rows.is_empty()
    }

    /// Delay (ns) and loss probability for the datagram of sequence number `seq` sent
    /// at `t_ns`.
    pub(crate) fn lookup(&self, seq: u64, t_ns: u64) -> (u64, f64) {
        let n = self.rows.len();
        let row = match self.kind {
            TraceKind::PerPacket => {
                let i = match self.end {
                    TraceEnd::Loop => (seq % n as u64) as usize,
                    TraceEnd::Hold => (seq.min(n as u64 - 1)) as usize,
                };
                self.rows[i]
            }
            TraceKind::TimeIndexed => {
                let t = if self.period_ns > 0 {
                    t_ns % self.period_ns
                } else {
                    t_ns
                };
                let i = self.rows.partition_point(|r| r.t_ns <= t);
                self.rows[i.saturating_sub(1)]
            }
        };
        (row.delay_ns, row.loss)
    }
}

/// Loads the trace a [`TraceConfig`] names.
pub(crate) fn load(config: &TraceConfig) -> Result<Trace, super::EmulatorError> {
    use super::EmulatorError;
    match (&config.path, &config.csv) {
        (Some(path), None) => {
            let text = std::fs::read_to_string(path).map_err(|e| EmulatorError::TraceIo {
                path: path.display().to_string(),
                message: e.to_string(),
            })?;
            Trace::parse(&text, config.end).map_err(|e| EmulatorError::Trace {
                source_name: path.display().to_string(),
                error: e,
            })
        }
        (None, Some(csv)) => Trace::parse(csv, config.end).map_err(|e| EmulatorError::Trace {
            source_name: "inline csv".into(),
            error: e,
        }),
        _ => Err(EmulatorError::InvalidField {
            field: "trace".into(),
            value: format!(
                "path {:?}, csv given: {}",
                config.path,
                config.csv.is_some()
            ),
            reason: "give exactly one of `path` and `csv`",
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_errors_name_line_and_column() {
        let e = Trace::parse(
            "# c\n\nt_s,delay_ms,lost\n0,10,0\n1,abc,0\n",
            TraceEnd::Loop,
        )
        .unwrap_err();
        assert_eq!((e.line, e.column, e.name), (5, 2, "delay_ms"));
        assert!(e.to_string().contains("abc"), "{e}");
        let e = Trace::parse("delay_ms,lost\n1,2\n", TraceEnd::Loop).unwrap_err();
        assert_eq!((e.line, e.column, e.name), (2, 2, "lost"));
        let e = Trace::parse("t_s,delay_ms,lost\n1,1,0\n1,1,0\n", TraceEnd::Loop).unwrap_err();
        assert_eq!((e.line, e.column), (3, 1));
        let e = Trace::parse("a,b\n", TraceEnd::Loop).unwrap_err();
        assert_eq!(e.line, 1);
        assert!(Trace::parse("delay_ms,lost\n", TraceEnd::Loop).is_err());
        assert!(Trace::parse("delay_ms,lost\n-1,0\n", TraceEnd::Loop).is_err());
        assert!(Trace::parse("delay_ms,lost\nNaN,0\n", TraceEnd::Loop).is_err());
        assert!(Trace::parse("delay_ms,lost\n1,0,3\n", TraceEnd::Loop).is_err());
    }

    #[test]
    fn time_indexed_trace_loops_with_the_last_spacing_or_holds() {
        let csv = "t_s,delay_ms,lost\n0,10,0\n1,20,1\n2,30,0\n";
        let l = Trace::parse(csv, TraceEnd::Loop).unwrap();
        let s = 1_000_000_000;
        assert_eq!(l.lookup(0, 0), (10_000_000, 0.0));
        assert_eq!(l.lookup(0, s + 5), (20_000_000, 1.0));
        assert_eq!(l.lookup(0, 2 * s + 5), (30_000_000, 0.0));
        assert_eq!(l.lookup(0, 3 * s + 5), (10_000_000, 0.0));
        let h = Trace::parse(csv, TraceEnd::Hold).unwrap();
        assert_eq!(h.lookup(0, 30 * s), (30_000_000, 0.0));
    }
}
