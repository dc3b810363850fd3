//! Site configuration files: TOML, unknown keys refused, every error naming the
//! file, the line and the key, like the lab's scenario errors.

use serde::de::DeserializeOwned;
use std::path::{Path, PathBuf};

/// The longest `duration_s` a site, the relay or a router takes (s): 10⁷ s,
/// about 116 days. Leave the duration out to run until stopped; a larger one
/// would overflow the clock's deadline arithmetic.
pub const MAX_DURATION_S: f64 = 1e7;

/// `Ok` for a duration in (0, [`MAX_DURATION_S`]] s, else the message naming
/// `what` and the value.
pub fn check_duration(what: &str, d: f64) -> Result<(), String> {
    if d.is_finite() && d > 0.0 && d <= MAX_DURATION_S {
        Ok(())
    } else {
        Err(format!(
            "{what} must be in (0, {MAX_DURATION_S:e}] s (leave it out to run until stopped), got {d}"
        ))
    }
}

/// A configuration error, located.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config {file}: {source}")]
    Read {
        /// The file.
        file: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not TOML, an unknown key, or a value of the wrong type.
    #[error("{}", located(.file, *.line, *.column, .key, .message))]
    Parse {
        /// The file.
        file: PathBuf,
        /// 1-based line (0 unknown).
        line: usize,
        /// 1-based column (0 unknown).
        column: usize,
        /// Dotted key path.
        key: String,
        /// The parser's message.
        message: String,
    },
    /// A value out of range or inconsistent with another.
    #[error("{}", located(.file, *.line, 0, .key, &format!("invalid value: {}", .message)))]
    Invalid {
        /// The file.
        file: PathBuf,
        /// 1-based line where the key is written (0 if the key is a default).
        line: usize,
        /// Dotted key path.
        key: String,
        /// Why.
        message: String,
    },
    /// A value a command-line flag set (over the file's), out of range.
    #[error(
        "command line: {flag} sets `{set}` (over {file}): key `{key}`: invalid value: {message}"
    )]
    Flag {
        /// The flag, `--duration`, or "a flag" for a key no flag is known for.
        flag: String,
        /// The file the flag overrides.
        file: PathBuf,
        /// The override as `KEY = value`.
        set: String,
        /// Dotted key path.
        key: String,
        /// Why.
        message: String,
    },
}

/// `FILE:LINE:COLUMN: key `KEY`: MESSAGE`, without the place or the key where
/// there is none.
fn located(file: &Path, line: usize, column: usize, key: &str, message: &str) -> String {
    let place = match (line, column) {
        (0, _) => String::new(),
        (l, 0) => format!(":{l}"),
        (l, c) => format!(":{l}:{c}"),
    };
    let key = if key.is_empty() {
        String::new()
    } else {
        format!("key `{key}`: ")
    };
    format!("{}{place}: {key}{message}", file.display())
}

/// Reads and parses `file`; returns the value and the source text (for
/// [`invalid`]).
pub fn load<T: DeserializeOwned>(file: &Path) -> Result<(T, String), ConfigError> {
    let source = std::fs::read_to_string(file).map_err(|source| ConfigError::Read {
        file: file.to_path_buf(),
        source,
    })?;
    let v = parse(file, &source)?;
    Ok((v, source))
}

/// Parses TOML `source` read from `file`.
pub fn parse<T: DeserializeOwned>(file: &Path, source: &str) -> Result<T, ConfigError> {
    toml::from_str::<T>(source).map_err(|e| {
        let (line, column) = e
            .span()
            .map(|s| line_column(source, s.start))
            .unwrap_or((0, 0));
        let key = e
            .span()
            .map(|s| key_path_at(source, s.start))
            .unwrap_or_default();
        let mut message = e.message().lines().next().unwrap_or("").trim().to_string();
        // serde names an unknown field without saying which table it sits in.
        if message.starts_with("unknown field") && key.is_empty() {
            message = format!("{message} (top level)");
        }
        // A field missing from the top level comes with an empty span at the
        // start: not the first key's place (a missing table's field carries
        // the table's header as its span).
        let (line, column, key) = match e.span() {
            Some(s) if s.is_empty() && s.start == 0 && message.starts_with("missing field") => {
                message = format!("{message} (top level)");
                (0, 0, String::new())
            }
            _ => (line, column, key),
        };
        ConfigError::Parse {
            file: file.to_path_buf(),
            line,
            column,
            key,
            message,
        }
    })
}

/// As [`invalid`], but a key that a command-line flag set (a `KEY = value` line
/// of `overrides`) is named as the flag's, not as the file's.
pub fn invalid_or_flag(
    file: &Path,
    source: &str,
    overrides: &str,
    key: &str,
    message: String,
) -> ConfigError {
    let set = overrides
        .lines()
        .find(|l| l.split_once('=').is_some_and(|(k, _)| k.trim() == key));
    match set {
        Some(set) => ConfigError::Flag {
            flag: flag_of(key).map_or("a flag".into(), |f| format!("`{f}`")),
            file: file.to_path_buf(),
            set: set.trim().to_string(),
            key: key.to_string(),
            message,
        },
        None => invalid(file, source, key, message),
    }
}

/// The command-line flag of `teleop master`, `slave` or `router` that sets the
/// dotted `key` over the file.
pub fn flag_of(key: &str) -> Option<&'static str> {
    Some(match key {
        "site.cell" => "--cell",
        "site.metrics" | "router.metrics" => "--metrics",
        "site.series" => "--series",
        "site.duration_s" | "router.duration_s" => "--duration",
        "site.progress" => "--progress",
        "zenoh.listen" => "--listen",
        "zenoh.connect" => "--connect",
        "record.path" => "--record",
        _ => return None,
    })
}

/// An error for the dotted `key`, located at the line of `source` where it is set,
/// else where its nearest enclosing table or inline table is (0 if the file
/// spells none of them).
pub fn invalid(file: &Path, source: &str, key: &str, message: String) -> ConfigError {
    ConfigError::Invalid {
        file: file.to_path_buf(),
        line: key_line(source, key),
        key: key.to_string(),
        message,
    }
}

/// 1-based line of `source` where the dotted `key` is set, else where its
/// nearest enclosing table or inline table is; 0 if the file spells none.
pub fn key_line(source: &str, key: &str) -> usize {
    let mut line = find_key_line(source, key);
    let mut at = key;
    while line == 0
        && let Some((parent, _)) = at.rsplit_once('.')
    {
        line = find_key_line(source, parent);
        at = parent;
    }
    line
}

/// 1-based line and column of byte `at`.
fn line_column(source: &str, at: usize) -> (usize, usize) {
    let at = at.min(source.len());
    let before = &source[..at];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// The dotted key path at byte `at`: the innermost `[table]` header above it and
/// the key written at the start of its line.
fn key_path_at(source: &str, at: usize) -> String {
    let at = at.min(source.len());
    let mut table = String::new();
    let mut key = String::new();
    let mut offset = 0;
    for line in source.split_inclusive('\n') {
        let start = offset;
        offset += line.len();
        let t = line.trim();
        if t.starts_with('[') {
            if start <= at {
                table = t.trim_matches(|c| c == '[' || c == ']').trim().to_string();
                key.clear();
            }
        } else if start <= at
            && let Some((k, _)) = t.split_once('=')
        {
            key = k.trim().to_string();
        }
        if offset > at {
            break;
        }
    }
    match (table.is_empty(), key.is_empty()) {
        (true, _) => key,
        (false, true) => table,
        (false, false) => format!("{table}.{key}"),
    }
}

/// 1-based line where dotted `key` is set, 0 if nowhere.
fn find_key_line(source: &str, key: &str) -> usize {
    let (table, leaf) = key.rsplit_once('.').unwrap_or(("", key));
    let mut current = String::new();
    for (i, line) in source.lines().enumerate() {
        let t = line.trim();
        if t.starts_with('[') {
            current = t.trim_matches(|c| c == '[' || c == ']').trim().to_string();
            if current == key {
                return i + 1;
            }
            continue;
        }
        if let Some((k, _)) = t.split_once('=')
            && k.trim() == leaf
            && current == table
        {
            return i + 1;
        }
    }
    0
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Doc {
        site: Site,
    }
    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Site {
        cell: String,
        rate: f64,
    }

    #[test]
    fn unknown_key_is_named_with_file_and_line() {
        let src = "[site]\ncell = \"a\"\ngian = 3\nrate = 1.0\n";
        let e = parse::<Doc>(Path::new("robot.toml"), src).unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("robot.toml:3:"), "{msg}");
        assert!(msg.contains("gian"), "{msg}");
        assert!(msg.contains("site"), "{msg}");
    }

    #[test]
    fn a_missing_table_is_named_at_the_top_level_and_a_missing_key_at_its_table() {
        #[derive(Debug, Deserialize)]
        #[allow(dead_code)]
        struct Loose {
            site: Site,
        }
        // `[site]` missing: no line, no key of another table.
        for src in ["[zenoh]\nmode = \"peer\"\n", "# nothing\n", ""] {
            let e = parse::<Loose>(Path::new("op.toml"), src).unwrap_err();
            assert_eq!(
                e.to_string(),
                "op.toml: missing field `site` (top level)",
                "{src:?}"
            );
        }
        // `rate` missing from `[site]`, itself after another table.
        let src = "[other]\nx = 1\n\n[site]\ncell = \"a\"\n";
        let e = parse::<Loose>(Path::new("op.toml"), src).unwrap_err();
        assert_eq!(
            e.to_string(),
            "op.toml:4:1: key `site`: missing field `rate`"
        );
    }

    #[test]
    fn invalid_value_points_at_its_line() {
        let src = "[site]\ncell = \"a\"\nrate = 1.0\n";
        let e = invalid(Path::new("x.toml"), src, "site.rate", "too slow".into());
        assert_eq!(
            e.to_string(),
            "x.toml:3: key `site.rate`: invalid value: too slow"
        );
        // Not in the file (a default): no line.
        let e = invalid(Path::new("x.toml"), src, "loop.rate_hz", "m".into());
        assert_eq!(
            e.to_string(),
            "x.toml: key `loop.rate_hz`: invalid value: m"
        );
        // A key inside an inline table: the line of the table.
        let src = "[supervisor]\nslave_friction = { coulomb_nm = [1, -1] }\n";
        let e = invalid(
            Path::new("x.toml"),
            src,
            "supervisor.slave_friction.coulomb_nm",
            "m".into(),
        );
        assert_eq!(
            e.to_string(),
            "x.toml:2: key `supervisor.slave_friction.coulomb_nm`: invalid value: m"
        );
    }

    #[test]
    fn a_value_a_flag_set_is_named_as_the_flags() {
        let src = "[site]\ncell = \"a\"\nduration_s = 5\n";
        let over = "site.cell = \"b\"\nsite.duration_s = 1e30\n";
        let e = invalid_or_flag(
            Path::new("x.toml"),
            src,
            over,
            "site.duration_s",
            "m".into(),
        );
        assert_eq!(
            e.to_string(),
            "command line: `--duration` sets `site.duration_s = 1e30` (over x.toml): key `site.duration_s`: invalid value: m"
        );
        // A key no flag set stays the file's.
        let e = invalid_or_flag(
            Path::new("x.toml"),
            src,
            "site.cell = \"b\"\n",
            "site.duration_s",
            "m".into(),
        );
        assert_eq!(
            e.to_string(),
            "x.toml:3: key `site.duration_s`: invalid value: m"
        );
    }

    #[test]
    fn durations_are_bounded_so_no_deadline_overflows() {
        for ok in [1e-3, 20.0, MAX_DURATION_S] {
            assert!(check_duration("d", ok).is_ok(), "{ok}");
        }
        for bad in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e19, 1e30] {
            let m = check_duration("site.duration_s", bad).unwrap_err();
            assert!(
                m.starts_with("site.duration_s must be in (0, 1e7] s"),
                "{m}"
            );
        }
        // The bound itself makes a deadline the clocks can hold.
        let _ = std::time::Instant::now() + std::time::Duration::from_secs_f64(MAX_DURATION_S);
    }
}
