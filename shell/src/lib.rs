//! The I/O shell both teleop sites share, in the way quinn is a shell around
//! quinn-proto: everything here is I/O (clocks, threads, Zenoh, HTTP, files); the
//! controllers, channels and safety rules are `teleop-core`'s and `teleop-net`'s,
//! called unchanged.
//!
//! What it is for:
//! - [`rt`]: the real-time loop thread (deadline-driven on the monotonic clock,
//!   sleep or sleep-then-spin, SCHED_FIFO / mlockall / CPU affinity when allowed);
//! - [`queue`]: the bounded lock-free queues between that thread and the async side
//!   (datagram slots, per-tick snapshots); a full queue drops and counts;
//! - [`link`]: the link state machine (connecting, engaged, degraded, lost), pure;
//! - [`net`]: the Zenoh session, its keys and the publishers and subscribers of
//!   the data, control and state streams;
//! - [`metrics`]: the Prometheus registry of a site and its HTTP endpoint;
//! - [`config`]: the TOML sections every site shares and errors that name file,
//!   line and key;
//! - [`relay`]: `teleop netem`, the link emulator on real time between two hosts;
//! - [`series`]: the per-tick series a site writes for `teleop demo`'s plots.
//!
//! What it is not for: control laws, safety decisions or channel algorithms (those
//! live in the pure crates, so the lab runs exactly what the sites run).

pub mod clock;
pub mod config;
pub mod link;
pub mod logging;
pub mod metrics;
pub mod net;
pub mod ports;
pub mod queue;
pub mod record;
pub mod relay;
pub mod rt;
pub mod sections;
pub mod security;
pub mod series;
pub mod session;
pub mod site;
pub mod snapshot;

/// The one error type of the shell.
#[derive(Debug, thiserror::Error)]
pub enum ShellError {
    /// A configuration file or value is wrong.
    #[error(transparent)]
    Config(#[from] config::ConfigError),
    /// Zenoh refused to open the session or declare an entity.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A socket or file operation failed.
    #[error("{what}: {source}")]
    Io {
        /// What was being done.
        what: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The peer could not be reached or refused the session within the timeout.
    #[error("{0}")]
    Unreachable(String),
    /// The loop thread could not be started.
    #[error("real-time loop: {0}")]
    Loop(String),
    /// The recording could not be started.
    #[error("recording: {0}")]
    Record(String),
}

impl ShellError {
    /// An I/O error with what was being done.
    pub fn io(what: impl Into<String>, source: std::io::Error) -> Self {
        ShellError::Io {
            what: what.into(),
            source,
        }
    }
}
