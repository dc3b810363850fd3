//! What both sites must agree on before they run together, from the sections they
//! share: the `[scheme]`, `[supervisor]` scaling, `[channel]` and the loop rate
//! give each direction's endpoint configuration and the Hello (scheme id,
//! protocol, parameter hash) that [`teleop_net::wire::check_hello`] compares.

use serde::Deserialize;
use teleop_core::scheme::{SchemeConfig, SupervisorConfig};
use teleop_net::csm::CsmConfig;
use teleop_net::endpoint::{EndpointConfig, PlainPayload, Transmission};
use teleop_net::wave_integral::WaveIntegralConfig;
use teleop_net::wire::{Hello, PROTOCOL_VERSION, ParamsHasher};

/// `[channel]`: how the waves (or samples) cross the link.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChannelSection {
    /// `plain`, `csm` or `wave-integral` (the last two for wave schemes only) [`plain`].
    pub kind: ChannelKind,
    /// `[channel.csm]`: CSM parameters (`sample_period` is set from the loop rate).
    pub csm: Option<CsmConfig>,
    /// `[channel.wave_integral]`: wave-integral parameters (`sample_period` likewise).
    pub wave_integral: Option<WaveIntegralConfig>,
}

/// The receiving block of a site channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ChannelKind {
    /// Newest packet only.
    #[default]
    Plain,
    /// Communication Signal Management (thesis fig. 1.9).
    Csm,
    /// Wave integrals with the energy filter (thesis fig. 1.8b, (1.11)).
    WaveIntegral,
}

impl ChannelKind {
    /// The name as written in configs and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            ChannelKind::Plain => "plain",
            ChannelKind::Csm => "csm",
            ChannelKind::WaveIntegral => "wave-integral",
        }
    }
}

/// The scheme's id in the Hello.
pub fn scheme_id(s: &SchemeConfig) -> u8 {
    match s {
        SchemeConfig::Kfb(_) => 1,
        SchemeConfig::Peb(_) => 2,
        SchemeConfig::Wave(_) => 3,
        SchemeConfig::WaveMatrix(_) => 4,
        SchemeConfig::Tdpa(_) => 5,
    }
}

/// What the master sends and what the slave sends, by scheme.
pub fn payloads(s: &SchemeConfig) -> (PlainPayload, PlainPayload) {
    match s {
        SchemeConfig::Kfb(_) => (PlainPayload::Pose, PlainPayload::Force),
        SchemeConfig::Peb(_) => (PlainPayload::Velocity, PlainPayload::Force),
        SchemeConfig::Wave(_) | SchemeConfig::WaveMatrix(_) => {
            (PlainPayload::Wave, PlainPayload::Wave)
        }
        SchemeConfig::Tdpa(_) => (PlainPayload::Tdpa, PlainPayload::Tdpa),
    }
}

/// Checks the channel against the scheme: CSM and wave integral carry waves.
pub fn check_channel(
    scheme: &SchemeConfig,
    ch: &ChannelSection,
    rate_hz: f64,
) -> Result<(), (String, String)> {
    let wave = matches!(scheme, SchemeConfig::Wave(_) | SchemeConfig::WaveMatrix(_));
    if ch.kind != ChannelKind::Plain && !wave {
        return Err((
            "channel.kind".into(),
            format!(
                "channel.kind = {:?} carries waves; scheme {:?} sends no waves (use \"plain\")",
                ch.kind.as_str(),
                scheme.name()
            ),
        ));
    }
    let (m2s, _) = endpoint_configs(scheme, ch, rate_hz);
    match m2s.transmission {
        Transmission::Csm(c) => c
            .validate()
            .map_err(|e| ("channel.csm".to_string(), e.to_string())),
        Transmission::WaveIntegral(c) => c
            .validate()
            .map_err(|e| ("channel.wave_integral".to_string(), e.to_string())),
        _ => Ok(()),
    }
}

/// The endpoint configurations of the master → slave and slave → master
/// directions (session 0: the site sets it per session).
pub fn endpoint_configs(
    scheme: &SchemeConfig,
    ch: &ChannelSection,
    rate_hz: f64,
) -> (EndpointConfig, EndpointConfig) {
    let period = 1.0 / rate_hz;
    let (fwd, back) = payloads(scheme);
    let t = |p: PlainPayload| match ch.kind {
        ChannelKind::Plain => Transmission::Plain(p),
        ChannelKind::Csm => Transmission::Csm(CsmConfig {
            sample_period: period,
            ..ch.csm.unwrap_or_default()
        }),
        ChannelKind::WaveIntegral => Transmission::WaveIntegral(WaveIntegralConfig {
            sample_period: period,
            ..ch.wave_integral.unwrap_or_default()
        }),
    };
    (
        EndpointConfig {
            session: 0,
            transmission: t(fwd),
        },
        EndpointConfig {
            session: 0,
            transmission: t(back),
        },
    )
}

/// The Hello of a site: scheme id, protocol version, and a hash of everything the
/// two sites must share (the scheme's parameters, the channel and its
/// parameters, the loop rate, the motion and force scales), hashed over their
/// canonical JSON (serde field order is fixed by the code, so equal
/// configurations hash equally on every platform).
pub fn hello(
    scheme: &SchemeConfig,
    supervisor: &SupervisorConfig,
    ch: &ChannelSection,
    rate_hz: f64,
) -> Hello {
    let scheme_json = serde_json::to_string(scheme).unwrap_or_default();
    let (m2s, s2m) = endpoint_configs(scheme, ch, rate_hz);
    let h = ParamsHasher::new()
        .bytes(scheme_json.as_bytes())
        .bytes(format!("{:?}|{:?}", m2s.transmission, s2m.transmission).as_bytes())
        .f64(rate_hz)
        .f64(supervisor.motion_scale)
        .f64(supervisor.force_scale);
    Hello {
        scheme: scheme_id(scheme),
        protocol: PROTOCOL_VERSION,
        params_hash: h.finish(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wave() -> SchemeConfig {
        SchemeConfig::Wave(Default::default())
    }

    #[test]
    fn hello_differs_by_scheme_rate_channel_and_scale_and_not_otherwise() {
        let sup = SupervisorConfig::default();
        let ch = ChannelSection::default();
        let base = hello(&wave(), &sup, &ch, 1000.0);
        assert_eq!(base, hello(&wave(), &sup, &ch, 1000.0));
        assert_ne!(
            base.params_hash,
            hello(&wave(), &sup, &ch, 2000.0).params_hash
        );
        let csm = ChannelSection {
            kind: ChannelKind::Csm,
            ..ch
        };
        assert_ne!(
            base.params_hash,
            hello(&wave(), &sup, &csm, 1000.0).params_hash
        );
        let scaled = SupervisorConfig {
            force_scale: 0.5,
            ..sup.clone()
        };
        assert_ne!(
            base.params_hash,
            hello(&wave(), &scaled, &ch, 1000.0).params_hash
        );
        let kfb = SchemeConfig::Kfb(Default::default());
        assert_ne!(base.scheme, hello(&kfb, &sup, &ch, 1000.0).scheme);
    }

    #[test]
    fn csm_on_a_scheme_without_waves_is_refused_by_key() {
        let ch = ChannelSection {
            kind: ChannelKind::Csm,
            ..Default::default()
        };
        let kfb = SchemeConfig::Kfb(Default::default());
        assert_eq!(
            check_channel(&kfb, &ch, 1000.0).unwrap_err().0,
            "channel.kind"
        );
        assert!(check_channel(&wave(), &ch, 1000.0).is_ok());
    }
}
