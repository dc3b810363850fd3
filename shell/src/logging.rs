//! `tracing` set-up for the CLI's long-running commands: human-readable or JSON
//! lines on stderr, filtered by `RUST_LOG` (default `info`, Zenoh's own logs at
//! `warn`, except its peer router's start-up note that gossip is off, which is
//! how the sites run: explicit endpoints, two peers). Nothing logs per tick.

/// Installs the global subscriber once; later calls do nothing.
pub fn init(json: bool) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| {
        EnvFilter::new(
            "info,zenoh=warn,zenoh_transport=warn,zenoh_link_udp=warn,zenoh::net::routing::hat::peer=error",
        )
    });
    let b = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr);
    let _ = if json {
        b.json().try_init()
    } else {
        b.try_init()
    };
}
