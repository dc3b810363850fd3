//! Free loopback ports for the processes a demo, a bench or a test starts.

/// The low end of the kernel's ephemeral port range (`ip_local_port_range`),
/// from which it gives every socket bound to port 0 and every outgoing
/// connection its port.
fn ephemeral_low() -> Option<u16> {
    std::fs::read_to_string("/proc/sys/net/ipv4/ip_local_port_range")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// A loopback port free now for UDP (`udp`) or TCP, not in `taken`, which it
/// joins. It is drawn at random below the ephemeral range where there is room:
/// a port the OS handed out from that range can be given again to any socket
/// that binds port 0 or connects out before the process meant to listen on it
/// starts (a demo's relay once failed so: "Address already in use"). Otherwise,
/// or after 200 ports found busy, one from the OS.
pub fn free_loopback_port(udp: bool, taken: &mut Vec<u16>) -> std::io::Result<u16> {
    use std::sync::atomic::{AtomicU64, Ordering};
    static SEQ: AtomicU64 = AtomicU64::new(0);
    let bindable = |port: u16| {
        if udp {
            std::net::UdpSocket::bind(("127.0.0.1", port)).is_ok()
        } else {
            std::net::TcpListener::bind(("127.0.0.1", port)).is_ok()
        }
    };
    const FLOOR: u16 = 10_000;
    if let Some(lo) = ephemeral_low()
        && lo > FLOOR + 1000
    {
        let mut x = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(1, |d| d.as_nanos() as u64)
            ^ ((std::process::id() as u64) << 32)
            ^ SEQ.fetch_add(0x9E37_79B9, Ordering::Relaxed)
            | 1;
        for _ in 0..200 {
            // xorshift64
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let port = FLOOR + (x % (lo - FLOOR) as u64) as u16;
            if !taken.contains(&port) && bindable(port) {
                taken.push(port);
                return Ok(port);
            }
        }
    }
    let port = if udp {
        std::net::UdpSocket::bind("127.0.0.1:0")?
            .local_addr()?
            .port()
    } else {
        std::net::TcpListener::bind("127.0.0.1:0")?
            .local_addr()?
            .port()
    };
    taken.push(port);
    Ok(port)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ports_are_distinct_bindable_and_below_the_ephemeral_range() {
        let mut taken = Vec::new();
        for i in 0..40 {
            let udp = i % 2 == 0;
            let p = free_loopback_port(udp, &mut taken).unwrap();
            assert!(p > 0);
            if let Some(lo) = ephemeral_low().filter(|&lo| lo > 11_000) {
                assert!(p < lo, "port {p} inside the ephemeral range from {lo}");
            }
            // Free when handed out (nothing else binds loopback ports below
            // the ephemeral range here between the two calls).
            let bound = if udp {
                std::net::UdpSocket::bind(("127.0.0.1", p)).map(|_| ())
            } else {
                std::net::TcpListener::bind(("127.0.0.1", p)).map(|_| ())
            };
            assert!(bound.is_ok(), "port {p} was not free: {bound:?}");
        }
        let mut sorted = taken.clone();
        sorted.sort_unstable();
        sorted.dedup();
        assert_eq!(sorted.len(), taken.len(), "a port was handed out twice");
    }
}
