//! `tracing` set-up for the CLI's long-running commands: human-readable or JSON
//! lines on stderr, filtered by `RUST_LOG` (default `info`, Zenoh's own logs at
//! `warn`, except its peer router's start-up note that gossip is off, which is
//! how the sites run: explicit endpoints, two peers). Nothing logs per tick.
//!
//! Beside the printing layer, a counting one reads Zenoh's reports of failed TLS
//! handshakes on QUIC links (whatever `RUST_LOG` says), so that a site and the
//! router can count the nodes they refused ([`handshake_failures`]): Zenoh has no
//! API for them.

use std::sync::atomic::{AtomicU64, Ordering};

/// Why a handshake failed, as Zenoh's QUIC acceptor and connector report it.
pub const HANDSHAKE_REASONS: [&str; 4] = ["no_certificate", "unknown_ca", "expired", "other"];

static HANDSHAKE_FAILURES: [AtomicU64; 4] = [const { AtomicU64::new(0) }; 4];

/// Failed TLS handshakes seen so far, by [`HANDSHAKE_REASONS`].
pub fn handshake_failures() -> [(&'static str, u64); 4] {
    std::array::from_fn(|i| {
        (
            HANDSHAKE_REASONS[i],
            HANDSHAKE_FAILURES[i].load(Ordering::Relaxed),
        )
    })
}

/// The reason of a handshake failure from Zenoh's message, or `None` when the
/// message is not one.
pub fn classify_handshake_failure(message: &str) -> Option<usize> {
    let m = message.to_ascii_lowercase();
    if !(m.contains("acceptor failed")
        || m.contains("handshake")
        || m.contains("peer certificate")
        || m.contains("peer sent no certificates"))
    {
        return None;
    }
    Some(
        if m.contains("no certificates") || m.contains("certificate required") {
            0
        } else if m.contains("unknownissuer")
            || m.contains("unknown issuer")
            || m.contains("badsignature")
            || m.contains("unknown ca")
            || m.contains("unknownca")
        {
            1
        } else if m.contains("expired") {
            2
        } else {
            3
        },
    )
}

struct HandshakeCounter;

struct MessageVisitor(String);

impl tracing::field::Visit for MessageVisitor {
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.0 = format!("{value:?}");
        }
    }
    fn record_str(&mut self, field: &tracing::field::Field, value: &str) {
        if field.name() == "message" {
            self.0 = value.to_string();
        }
    }
}

impl<S: tracing::Subscriber> tracing_subscriber::Layer<S> for HandshakeCounter {
    fn on_event(
        &self,
        event: &tracing::Event<'_>,
        _ctx: tracing_subscriber::layer::Context<'_, S>,
    ) {
        let mut v = MessageVisitor(String::new());
        event.record(&mut v);
        if let Some(i) = classify_handshake_failure(&v.0) {
            HANDSHAKE_FAILURES[i].fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// Whether Zenoh's event is one teleop says itself, with Zenoh's text in it:
/// the orchestrator's "Unable to connect to any of …" when a session does not
/// open, which every caller returns as its error (and a site reopening its
/// session logs with the attempt's number), so it is not printed twice.
pub fn said_by_teleop(target: &str, message: &str) -> bool {
    target == "zenoh::net::runtime::orchestrator"
        && message.starts_with("Unable to connect to any of")
}

/// The printer's filter of [`said_by_teleop`] events.
struct NotTwice;

impl<S> tracing_subscriber::layer::Filter<S> for NotTwice {
    fn enabled(
        &self,
        _meta: &tracing::Metadata<'_>,
        _cx: &tracing_subscriber::layer::Context<'_, S>,
    ) -> bool {
        true
    }
    fn event_enabled(
        &self,
        event: &tracing::Event<'_>,
        _cx: &tracing_subscriber::layer::Context<'_, S>,
    ) -> bool {
        let target = event.metadata().target();
        if !target.starts_with("zenoh::net::runtime") {
            return true;
        }
        let mut v = MessageVisitor(String::new());
        event.record(&mut v);
        !said_by_teleop(target, &v.0)
    }
}

/// Installs the global subscriber once; later calls do nothing.
pub fn init(json: bool) {
    use tracing_subscriber::filter::Targets;
    use tracing_subscriber::prelude::*;
    use tracing_subscriber::{EnvFilter, fmt};
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        EnvFilter::new(
            "info,zenoh=warn,zenoh_transport=warn,zenoh_link_udp=warn,zenoh::net::routing::hat::peer=error",
        )
    });
    let counter = HandshakeCounter.with_filter(
        Targets::new()
            .with_target("zenoh_link_commons", tracing::Level::WARN)
            .with_target("zenoh_link_quic", tracing::Level::WARN),
    );
    let printer = if json {
        fmt::layer().json().with_writer(std::io::stderr).boxed()
    } else {
        fmt::layer().with_writer(std::io::stderr).boxed()
    };
    let _ = tracing_subscriber::registry()
        .with(printer.with_filter(filter).with_filter(NotTwice))
        .with(counter)
        .try_init();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_zenohs_failed_open_is_left_to_teleop() {
        let failed = "Unable to connect to any of [Single(tcp/127.0.0.1:26493#exit_on_failure=true)]. Timeout! at orchestrator.rs:388.";
        assert!(said_by_teleop("zenoh::net::runtime::orchestrator", failed));
        assert!(!said_by_teleop(
            "zenoh::net::runtime::orchestrator",
            "Unable to open listener tcp/0.0.0.0:7447"
        ));
        assert!(!said_by_teleop("zenoh::net::runtime", failed));
        assert!(!said_by_teleop("teleop_shell::site", failed));
    }

    #[test]
    fn zenohs_handshake_failures_are_told_apart() {
        for (m, want) in [
            (
                "QUIC acceptor failed: TransportError(Error { code: Code::crypto(74), frame: None, reason: \"peer sent no certificates\" })",
                Some(0),
            ),
            (
                "QUIC acceptor failed: ConnectionClosed(ConnectionClose { error_code: Code::crypto(33), frame_type: None, reason: b\"invalid peer certificate: BadSignature\" })",
                Some(1),
            ),
            (
                "QUIC acceptor failed: TransportError(Error { code: Code::crypto(2d), frame: None, reason: \"invalid peer certificate: certificate expired: verification time 1797564330 (UNIX), but certificate is not valid after 1797478140 (86190 seconds ago)\" })",
                Some(2),
            ),
            ("QUIC acceptor failed: timed out", Some(3)),
            ("Unknown subscriber id=2", None),
        ] {
            assert_eq!(classify_handshake_failure(m), want, "{m}");
        }
    }
}
