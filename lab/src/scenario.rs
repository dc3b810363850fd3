//! Scenario files: the TOML schema, loading with located errors, and validation.
//!
//! The schema is documented in the crate docs and in `scenarios/README.md`. Every
//! table refuses unknown keys. [`Scenario::from_toml`] maps the parser's byte spans
//! to line:column and to the dotted key path; [`Scenario::validate`] checks every
//! value before anything runs and names the key path (and, where the file gives it,
//! the line) of the first impossible value.

use crate::error::{LabError, Location};
use crate::pieces;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use toml::de::{DeTable, DeValue};

/// Highest sample rate accepted (Hz): the controllers must run at 1–10 kHz.
pub const MAX_RATE_HZ: f64 = 20_000.0;
/// Lowest sample rate accepted (Hz).
pub const MIN_RATE_HZ: f64 = 100.0;
/// Longest scenario accepted (s of simulated time).
pub const MAX_DURATION_S: f64 = 3_600.0;
/// Longest constant one-way delay accepted (ms).
pub const MAX_DELAY_MS: f64 = 10_000.0;

/// One lab scenario: what runs, against what, for how long, and what is written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name of the run; also its output folder, so `[A-Za-z0-9._-]+`.
    pub name: String,
    /// Free text shown in the table.
    #[serde(default)]
    pub description: String,
    /// The thesis experiment this scenario reproduces (`"5.1"` … `"5.5"`) or a
    /// label of its own (`"internet"`); groups rows in the comparison table.
    #[serde(default)]
    pub experiment: String,
    /// Seed of every random source of the run (sensor noise, operator, link).
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Simulated duration (s), in (0, 3600].
    pub duration_s: f64,
    /// Fast-loop rate (Hz), in [100, 20 000]; default 1000 (thesis 4.1.1).
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// The control scheme and its parameters (teleop-core's scheme configuration).
    pub scheme: pieces::SchemeSection,
    /// What runs around every scheme: start-up, clutch, scaling, safety limits.
    #[serde(default)]
    pub supervisor: pieces::SupervisorSection,
    /// The simulated devices.
    #[serde(default)]
    pub devices: Devices,
    /// What the slave's tool touches.
    #[serde(default)]
    pub environment: pieces::EnvironmentSection,
    /// The scripted operator (hand impedance and motion).
    #[serde(default)]
    pub operator: pieces::OperatorSection,
    /// What carries the samples between the two sides.
    #[serde(default)]
    pub channel: ChannelSection,
    /// The link under the channel: delay, loss, jitter.
    #[serde(default)]
    pub link: LinkSection,
    /// How the run is judged (oscillation and stability thresholds).
    #[serde(default)]
    pub analysis: AnalysisSection,
    /// What the run writes.
    #[serde(default)]
    pub output: OutputSection,
    /// A frequency-response experiment ([`crate::frequency`]): the operator plays a
    /// multisine and the run also writes `frequency.{csv,json,svg}`.
    #[serde(default)]
    pub frequency_response: Option<crate::frequency::FrequencySection>,
    /// A Z-width sweep ([`crate::zwidth`]) of this scenario over delay, environment
    /// stiffness and damping; the run also writes `zwidth.{csv,md,svg}`.
    #[serde(default)]
    pub zwidth: Option<crate::zwidth::ZWidthSection>,
}

fn default_seed() -> u64 {
    1
}
fn default_rate() -> f64 {
    1000.0
}

/// The simulated devices at both sites.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Devices {
    /// The CRS A465 slave arm (teleop-core's arm parameters and start pose).
    #[serde(default)]
    pub arm: pieces::ArmSection,
    /// The twin-pantograph master (teleop-core's master parameters).
    #[serde(default)]
    pub master: pieces::MasterSection,
    /// The force/torque sensor at the slave's tool.
    #[serde(default)]
    pub sensor: pieces::SensorSection,
}

/// Which channel carries the samples (both directions alike).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ChannelKind {
    /// The plain stream: every sample as it is, delayed (and lost) by the link.
    #[default]
    Plain,
    /// The plain stream, but a tick without a new packet repeats the last one: the
    /// naive loss handling, kept as the negative control (passivity notes §1:
    /// holding delivers the same energy twice).
    PlainHold,
    /// Communication Signal Management (thesis fig. 1.9) on the waves; wave schemes only.
    Csm,
    /// Wave integrals with the energy filter (thesis fig. 1.8b); wave schemes only.
    WaveIntegral,
}

impl ChannelKind {
    /// Name as written in scenario files.
    pub fn as_str(self) -> &'static str {
        match self {
            ChannelKind::Plain => "plain",
            ChannelKind::PlainHold => "plain-hold",
            ChannelKind::Csm => "csm",
            ChannelKind::WaveIntegral => "wave-integral",
        }
    }
}

/// `[channel]`: what carries the samples.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelSection {
    /// `plain` (default), `plain-hold`, `csm` or `wave-integral`.
    #[serde(default)]
    pub kind: ChannelKind,
    /// Parameters of the CSM (teleop-net's CSM configuration); only with `kind = "csm"`.
    #[serde(default)]
    pub csm: Option<pieces::CsmSection>,
    /// Parameters of the wave-integral energy filter; only with `kind = "wave-integral"`.
    #[serde(default)]
    pub wave_integral: Option<pieces::WaveIntegralSection>,
}

/// `[link]`: the network under the channel, the same model in both directions
/// (each direction gets its own random stream) unless `emulator_back` gives the
/// way back its own.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinkSection {
    /// Constant one-way delay (ms), lossless and in order: the thesis's Simulink
    /// *Transport Delay*. Rounded to whole ticks. Default 0 (with one tick of
    /// latency on the way back, see the runner). Not with `profile`/`emulator`.
    #[serde(default)]
    pub delay_ms: f64,
    /// An emulator profile by name (teleop-net's link emulator).
    #[serde(default)]
    pub profile: Option<String>,
    /// Emulator parameters (teleop-net's link emulator configuration).
    #[serde(default)]
    pub emulator: Option<pieces::EmulatorSection>,
    /// The slave-to-master direction's own emulator, when it differs from
    /// `emulator` (a recorded link, `teleop record trace`); needs `emulator`.
    #[serde(default)]
    pub emulator_back: Option<pieces::EmulatorSection>,
}

/// `[analysis]`: how a run is judged. Defaults suit the chapter 5 set.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AnalysisSection {
    /// Start of the analysed part (s): oscillation detection ignores the transient
    /// before it. Default 1 s.
    pub start_s: f64,
    /// Window of the oscillation detector (s). Default 0.5 s.
    pub window_s: f64,
    /// Slowest oscillation counted (Hz): a window oscillates when its detrended
    /// signal crosses zero at least 2·f·window times. Default 2 Hz; scripted
    /// motion is slower than this.
    pub min_frequency_hz: f64,
    /// Smallest RMS amplitude of the detrended contact force counted as an
    /// oscillation (N). Default 0.5 N.
    pub force_amplitude_n: f64,
    /// Smallest RMS amplitude of the detrended position error counted (cm). Default 0.2 cm.
    pub error_amplitude_cm: f64,
    /// Fraction of analysed windows that must oscillate for a *sustained*
    /// oscillation. Default 0.5.
    pub sustained_fraction: f64,
    /// A contact force above this (N) means the run diverged. Default 1000 N.
    pub force_bound_n: f64,
    /// A forward-kinematics position error above this (cm) means the run diverged.
    /// Default 60 cm (about the arm's reach).
    pub error_bound_cm: f64,
}

impl Default for AnalysisSection {
    fn default() -> Self {
        AnalysisSection {
            start_s: 1.0,
            window_s: 0.5,
            min_frequency_hz: 2.0,
            force_amplitude_n: 0.5,
            error_amplitude_cm: 0.2,
            sustained_fraction: 0.5,
            force_bound_n: 1000.0,
            error_bound_cm: 60.0,
        }
    }
}

/// `[output]`: what a run writes into its folder.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    /// Rate of the CSV rows and of the plotted and analysed series (Hz); must divide
    /// the fast-loop rate into whole ticks. Default 200 Hz.
    pub decimate_hz: f64,
    /// Write `series.csv`. Default true.
    pub csv: bool,
    /// Write the SVG plots. Default true.
    pub plots: bool,
}

impl Default for OutputSection {
    fn default() -> Self {
        OutputSection {
            decimate_hz: 200.0,
            csv: true,
            plots: true,
        }
    }
}

/// A scenario as loaded: the file it came from, its text (to locate validation
/// errors) and the parsed value.
#[derive(Debug, Clone)]
pub struct LoadedScenario {
    /// The file.
    pub file: PathBuf,
    /// The file's text.
    pub source: String,
    /// The scenario.
    pub scenario: Scenario,
}

impl LoadedScenario {
    /// Reads, parses and validates `file`. Nothing is built from a scenario that
    /// does not pass.
    pub fn load(file: &Path) -> Result<Self, LabError> {
        let source = std::fs::read_to_string(file).map_err(|source| LabError::Read {
            file: file.to_path_buf(),
            source,
        })?;
        Self::from_source(file, source)
    }

    /// Parses and validates `source` as if read from `file`.
    pub fn from_source(file: &Path, source: String) -> Result<Self, LabError> {
        let scenario = Scenario::from_toml(file, &source)?;
        scenario.validate(file, &source)?;
        Ok(LoadedScenario {
            file: file.to_path_buf(),
            source,
            scenario,
        })
    }
}

impl Scenario {
    /// Parses TOML text; errors carry `file`, line:column and the key path.
    pub fn from_toml(file: &Path, source: &str) -> Result<Scenario, LabError> {
        toml::from_str::<Scenario>(source).map_err(|e| {
            let span = e.span();
            let (line, column) = span
                .as_ref()
                .map(|s| line_column(source, s.start))
                .unwrap_or((0, 0));
            let key = span
                .map(|s| key_path_at(source, s.start))
                .unwrap_or_default();
            if key == "scheme"
                && let Some(inner) = scheme_error(file, source)
            {
                return inner;
            }
            let mut message = e.message().lines().next().unwrap_or("").trim().to_string();
            // A field missing from the top level comes with an empty span at
            // the start of the file, which is no place in it.
            let (line, column, key) = match e.span() {
                Some(s) if s.is_empty() && s.start == 0 && message.starts_with("missing field") => {
                    message = format!("{message} (top level)");
                    (0, 0, String::new())
                }
                _ => (line, column, key),
            };
            LabError::Parse {
                location: Location {
                    file: file.to_path_buf(),
                    line,
                    column,
                    key,
                },
                message,
            }
        })
    }

    /// Checks every value of the scenario (ranges, consistency of sections, and
    /// the pieces' own `validate()`); the first failure names its key path and,
    /// where the file spells the key, its line.
    pub fn validate(&self, file: &Path, source: &str) -> Result<(), LabError> {
        let fail = |key: &str, message: String| LabError::Invalid {
            location: locate_key(file, source, key),
            message,
        };
        let ok_name = !self.name.is_empty()
            && self.name.len() <= 100
            && self
                .name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
            && !self.name.starts_with('.');
        if !ok_name {
            return Err(fail(
                "name",
                format!(
                    "name must be 1-100 characters of [A-Za-z0-9._-] not starting with '.', got {:?}",
                    self.name
                ),
            ));
        }
        if !(self.duration_s.is_finite()
            && self.duration_s > 0.0
            && self.duration_s <= MAX_DURATION_S)
        {
            return Err(fail(
                "duration_s",
                format!(
                    "duration_s must be in (0, {MAX_DURATION_S}] s, got {}",
                    self.duration_s
                ),
            ));
        }
        if !(self.rate_hz.is_finite() && (MIN_RATE_HZ..=MAX_RATE_HZ).contains(&self.rate_hz)) {
            return Err(fail(
                "rate_hz",
                format!(
                    "rate_hz must be in [{MIN_RATE_HZ}, {MAX_RATE_HZ}] Hz, got {}",
                    self.rate_hz
                ),
            ));
        }
        let o = &self.output;
        if !(o.decimate_hz.is_finite() && o.decimate_hz > 0.0 && o.decimate_hz <= self.rate_hz) {
            return Err(fail(
                "output.decimate_hz",
                format!(
                    "output.decimate_hz must be in (0, rate_hz = {}] Hz, got {}",
                    self.rate_hz, o.decimate_hz
                ),
            ));
        }
        let ratio = self.rate_hz / o.decimate_hz;
        if (ratio - ratio.round()).abs() > 1e-9 {
            return Err(fail(
                "output.decimate_hz",
                format!(
                    "output.decimate_hz = {} must divide rate_hz = {} into whole ticks",
                    o.decimate_hz, self.rate_hz
                ),
            ));
        }
        let a = &self.analysis;
        let positive = [
            ("analysis.window_s", a.window_s),
            ("analysis.min_frequency_hz", a.min_frequency_hz),
            ("analysis.force_amplitude_n", a.force_amplitude_n),
            ("analysis.error_amplitude_cm", a.error_amplitude_cm),
            ("analysis.force_bound_n", a.force_bound_n),
            ("analysis.error_bound_cm", a.error_bound_cm),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(fail(key, format!("{key} must be finite and > 0, got {v}")));
            }
        }
        if !(a.start_s.is_finite() && a.start_s >= 0.0 && a.start_s < self.duration_s) {
            return Err(fail(
                "analysis.start_s",
                format!(
                    "analysis.start_s must be in [0, duration_s = {}) s, got {}",
                    self.duration_s, a.start_s
                ),
            ));
        }
        if !(a.sustained_fraction.is_finite()
            && a.sustained_fraction > 0.0
            && a.sustained_fraction <= 1.0)
        {
            return Err(fail(
                "analysis.sustained_fraction",
                format!(
                    "analysis.sustained_fraction must be in (0, 1], got {}",
                    a.sustained_fraction
                ),
            ));
        }
        if a.window_s * o.decimate_hz < 4.0 {
            return Err(fail(
                "analysis.window_s",
                format!(
                    "analysis.window_s = {} s holds fewer than 4 rows at output.decimate_hz = {} Hz",
                    a.window_s, o.decimate_hz
                ),
            ));
        }
        let l = &self.link;
        if !(l.delay_ms.is_finite() && (0.0..=MAX_DELAY_MS).contains(&l.delay_ms)) {
            return Err(fail(
                "link.delay_ms",
                format!(
                    "link.delay_ms must be in [0, {MAX_DELAY_MS}] ms, got {}",
                    l.delay_ms
                ),
            ));
        }
        let emulated = l.profile.is_some() || l.emulator.is_some();
        if emulated && l.delay_ms != 0.0 {
            return Err(fail(
                "link.delay_ms",
                format!(
                    "link.delay_ms = {} is a constant-delay link; with link.profile or link.emulator give the delay there",
                    l.delay_ms
                ),
            ));
        }
        if l.profile.is_some() && l.emulator.is_some() {
            return Err(fail(
                "link.emulator",
                "give either link.profile or link.emulator, not both".to_string(),
            ));
        }
        let c = &self.channel;
        if c.csm.is_some() && c.kind != ChannelKind::Csm {
            return Err(fail(
                "channel.csm",
                format!(
                    "channel.csm is given but channel.kind = {:?}",
                    c.kind.as_str()
                ),
            ));
        }
        if c.wave_integral.is_some() && c.kind != ChannelKind::WaveIntegral {
            return Err(fail(
                "channel.wave_integral",
                format!(
                    "channel.wave_integral is given but channel.kind = {:?}",
                    c.kind.as_str()
                ),
            ));
        }
        pieces::validate(self).map_err(|(key, message)| fail(&key, message))?;
        crate::frequency::validate(self).map_err(|(key, message)| fail(&key, message))?;
        crate::zwidth::validate(self).map_err(|(key, message)| fail(&key, message))?;
        Ok(())
    }

    /// Fast-loop period T (s).
    pub fn period(&self) -> f64 {
        1.0 / self.rate_hz
    }

    /// Number of fast-loop ticks of the run.
    pub fn ticks(&self) -> u64 {
        (self.duration_s * self.rate_hz).round() as u64
    }

    /// Fast-loop ticks per recorded row.
    pub fn ticks_per_row(&self) -> u64 {
        ((self.rate_hz / self.output.decimate_hz).round() as u64).max(1)
    }

    /// The constant one-way delay in whole ticks.
    pub fn delay_ticks(&self) -> usize {
        (self.link.delay_ms * 1e-3 * self.rate_hz).round() as usize
    }
}

/// `[scheme]` is an internally tagged enum (`kind` beside the scheme's fields), so
/// the parser reports errors inside it at the table, without the field. This
/// re-reads the table's entries but `kind` as the named scheme's configuration, in
/// a copy of `source` where everything else is blanked (byte offsets kept), so the
/// error gets the field's line, column and key (`scheme.drift_gain`).
fn scheme_error(file: &Path, source: &str) -> Option<LabError> {
    use teleop_core::scheme::{kfb, peb, tdpa, wave};
    fn probe<T: serde::de::DeserializeOwned>(text: &str) -> Option<toml::de::Error> {
        toml::from_str::<T>(text).err()
    }
    let doc = DeTable::parse(source).ok()?;
    let (_, table) = doc
        .get_ref()
        .iter()
        .find(|(k, _)| k.get_ref() == "scheme")?;
    let table = table.get_ref().as_table()?;
    let mut kind = None;
    let mut text: Vec<u8> = source
        .bytes()
        .map(|b| if b == b'\n' { b } else { b' ' })
        .collect();
    for (k, v) in table.iter() {
        if k.get_ref() == "kind" {
            kind = v.get_ref().as_str().map(str::to_string);
            continue;
        }
        let range = k.span().start..v.span().end;
        let original = source.as_bytes().get(range.clone())?;
        text.get_mut(range)?.copy_from_slice(original);
    }
    let text = String::from_utf8(text).ok()?;
    let e = match kind.as_deref()? {
        "kfb" => probe::<kfb::KfbConfig>(&text),
        "peb" => probe::<peb::PebConfig>(&text),
        "wave" => probe::<wave::WaveConfig>(&text),
        "wave_matrix" => probe::<wave::WaveMatrixConfig>(&text),
        "tdpa" => probe::<tdpa::TdpaConfig>(&text),
        _ => None,
    }?;
    let span = e.span()?;
    let (line, column) = line_column(source, span.start);
    let inner = key_path_at(&text, span.start);
    let key = if inner.is_empty() {
        "scheme".to_string()
    } else {
        format!("scheme.{inner}")
    };
    Some(LabError::Parse {
        location: Location {
            file: file.to_path_buf(),
            line,
            column,
            key,
        },
        message: e.message().lines().next().unwrap_or("").trim().to_string(),
    })
}

/// 1-based line and column (in characters) of byte offset `at` in `source`.
pub fn line_column(source: &str, at: usize) -> (usize, usize) {
    let at = at.min(source.len());
    let before = &source.as_bytes()[..at];
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let line_start = before
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |p| p + 1);
    let column = source
        .get(line_start..at)
        .map_or(at - line_start, |s| s.chars().count())
        + 1;
    (line, column)
}

/// The dotted key path whose key or value spans byte offset `at` (the deepest one),
/// or "" when `at` lies outside every key.
pub fn key_path_at(source: &str, at: usize) -> String {
    let Ok(doc) = DeTable::parse(source) else {
        return String::new();
    };
    let mut path = Vec::new();
    find_in_table(doc.get_ref(), at, &mut path);
    path.join(".")
}

fn find_in_table(table: &DeTable<'_>, at: usize, path: &mut Vec<String>) -> bool {
    for (k, v) in table.iter() {
        path.push(k.get_ref().to_string());
        if k.span().contains(&at) {
            return true;
        }
        // A table's own span may cover only its header, so look inside regardless.
        if find_in_value(v.get_ref(), at, path) {
            return true;
        }
        let sp = v.span();
        if sp.contains(&at) || (sp.end == at && at > sp.start) {
            return true;
        }
        path.pop();
    }
    false
}

fn find_in_value(value: &DeValue<'_>, at: usize, path: &mut Vec<String>) -> bool {
    match value {
        DeValue::Table(t) => find_in_table(t, at, path),
        DeValue::Array(a) => {
            for (i, item) in a.iter().enumerate() {
                path.push(i.to_string());
                if find_in_value(item.get_ref(), at, path) || item.span().contains(&at) {
                    return true;
                }
                path.pop();
            }
            false
        }
        _ => false,
    }
}

/// The location of dotted key `key` in `source`: its line and column when the file
/// spells it (or the nearest enclosing table it spells), else line 0.
pub fn locate_key(file: &Path, source: &str, key: &str) -> Location {
    let mut line = 0;
    let mut column = 0;
    if let Ok(doc) = DeTable::parse(source) {
        let mut table: Option<&DeTable<'_>> = Some(doc.get_ref());
        for part in key.split('.') {
            let Some(t) = table else { break };
            let Some((k, v)) = t.iter().find(|(k, _)| k.get_ref() == part) else {
                break;
            };
            let span = k.span();
            if span.end > span.start || span.start > 0 {
                (line, column) = line_column(source, span.start);
            }
            table = v.get_ref().as_table();
        }
    }
    Location {
        file: file.to_path_buf(),
        line,
        column,
        key: key.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_column_counts_from_one_in_characters() {
        let s = "a = 1\nbé = 2\n";
        assert_eq!(line_column(s, 0), (1, 1));
        assert_eq!(line_column(s, 6), (2, 1));
        let at = s.find('=').unwrap();
        assert_eq!(line_column(s, at), (1, 3));
        let at2 = s.rfind('=').unwrap();
        assert_eq!(line_column(s, at2), (2, 4));
    }

    #[test]
    fn key_path_at_finds_nested_keys() {
        let s = "name = \"x\"\n[link]\ndelay_ms = 5\n[output]\ncsv = true\n";
        let at = s.find("delay_ms").unwrap();
        assert_eq!(key_path_at(s, at), "link.delay_ms");
        let at = s.find("true").unwrap();
        assert_eq!(key_path_at(s, at), "output.csv");
    }

    #[test]
    fn locate_key_gives_the_line_of_a_spelled_key() {
        let s = "name = \"x\"\n\n[link]\ndelay_ms = 5\n";
        let l = locate_key(Path::new("f.toml"), s, "link.delay_ms");
        assert_eq!((l.line, l.column), (4, 1));
        let l = locate_key(Path::new("f.toml"), s, "output.decimate_hz");
        assert_eq!(l.line, 0);
    }

    const TDPA: &str = "name = \"t\"\nduration_s = 2.0\n\n[scheme]\nkind = \"tdpa\"\ndrift_gain = 3.0\ndrift_fraction = 0.1\nrotation_first = true\nvelocity_tau_s = 0.2\n";

    fn tdpa_error(text: &str) -> (Location, String) {
        let file = Path::new("scenarios/t.toml");
        let e = Scenario::from_toml(file, text)
            .and_then(|s| s.validate(file, text).map(|()| s))
            .expect_err("refused");
        (e.location().expect("located").clone(), e.to_string())
    }

    #[test]
    fn tdpa_drift_keys_are_accepted() {
        let file = Path::new("scenarios/t.toml");
        let s = Scenario::from_toml(file, TDPA).expect("parses");
        s.validate(file, TDPA).expect("valid");
        match &s.scheme {
            teleop_core::scheme::SchemeConfig::Tdpa(c) => {
                assert_eq!(
                    (c.drift_gain, c.drift_fraction, c.rotation_first),
                    (3.0, 0.1, true)
                );
            }
            other => panic!("not tdpa: {other:?}"),
        }
    }

    #[test]
    fn tdpa_drift_keys_refuse_impossible_value_wrong_type_and_typo_with_line_and_key() {
        let (loc, msg) = tdpa_error(&TDPA.replace("drift_fraction = 0.1", "drift_fraction = 1.5"));
        assert_eq!(
            (loc.line, loc.key.as_str()),
            (7, "scheme.drift_fraction"),
            "{msg}"
        );
        assert!(
            msg.contains("scenarios/t.toml:7:") && msg.contains("1.5"),
            "{msg}"
        );
        let (loc, msg) = tdpa_error(&TDPA.replace("drift_gain = 3.0", "drift_gain = -1.0"));
        assert_eq!(
            (loc.line, loc.key.as_str()),
            (6, "scheme.drift_gain"),
            "{msg}"
        );
        let (loc, msg) = tdpa_error(&TDPA.replace("drift_gain = 3.0", "drift_gain = \"fast\""));
        assert_eq!(
            (loc.line, loc.key.as_str()),
            (6, "scheme.drift_gain"),
            "{msg}"
        );
        assert!(
            msg.contains("scenarios/t.toml:6:") && msg.contains("fast"),
            "{msg}"
        );
        let (loc, msg) = tdpa_error(&TDPA.replace("rotation_first = true", "rotation_first = 1"));
        assert_eq!(
            (loc.line, loc.key.as_str()),
            (8, "scheme.rotation_first"),
            "{msg}"
        );
        let (loc, msg) = tdpa_error(&TDPA.replace("velocity_tau_s = 0.2", "velocity_tau_s = 5.0"));
        assert_eq!(
            (loc.line, loc.key.as_str()),
            (9, "scheme.velocity_tau_s"),
            "{msg}"
        );
        let (loc, msg) = tdpa_error(&TDPA.replace("drift_gain = 3.0", "drift_gian = 3.0"));
        assert_eq!(
            (loc.line, loc.key.as_str()),
            (6, "scheme.drift_gian"),
            "{msg}"
        );
        assert!(msg.contains("drift_gian"), "{msg}");
    }
}
