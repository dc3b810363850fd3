//! Session opening: the compatibility check of two Hellos and the parameter hash.
//!
//! Two sites may only run together with the same control scheme, the same
//! site-to-site protocol version, the same scheme parameters (wave impedance b,
//! sample period T, filter constants, …) and the same number of DOF. Each sends a
//! [`Hello`] first; each checks the peer's with [`check_hello`] and refuses (e-stop
//! with [`super::EStopReason::MISMATCH`]) on a [`HelloMismatch`].

use super::error::HelloMismatch;
use super::packet::{Hello, Packet, Payload};

/// Version of the site-to-site protocol carried in [`Hello::protocol`]. Raised when
/// the behaviour of the state machines changes in a way the peer must share, even if
/// the wire layout ([`super::WIRE_VERSION`]) stays the same.
pub const PROTOCOL_VERSION: u16 = 1;

impl Hello {
    /// `Ok` if a site with this Hello may run with a peer that sent `peer`; the
    /// first field that differs otherwise (scheme, then protocol, then parameters).
    pub fn check(&self, peer: &Hello) -> Result<(), HelloMismatch> {
        if self.scheme != peer.scheme {
            return Err(HelloMismatch::Scheme {
                ours: self.scheme,
                theirs: peer.scheme,
            });
        }
        if self.protocol != peer.protocol {
            return Err(HelloMismatch::Protocol {
                ours: self.protocol,
                theirs: peer.protocol,
            });
        }
        if self.params_hash != peer.params_hash {
            return Err(HelloMismatch::Parameters {
                ours: self.params_hash,
                theirs: peer.params_hash,
            });
        }
        Ok(())
    }
}

/// Checks a received packet against our own Hello and DOF count: it must be a Hello
/// that [`Hello::check`] accepts, from a peer with the same number of DOF.
pub fn check_hello(ours: &Hello, our_dof: u8, received: &Packet) -> Result<(), HelloMismatch> {
    let Payload::Hello(theirs) = &received.payload else {
        return Err(HelloMismatch::NotHello(received.kind()));
    };
    ours.check(theirs)?;
    if our_dof != received.header.dof {
        return Err(HelloMismatch::Dof {
            ours: our_dof,
            theirs: received.header.dof,
        });
    }
    Ok(())
}

/// A stable 64-bit hash of scheme parameters (FNV-1a over their little-endian
/// bytes), the same on every platform, compiler and release, unlike
/// `std::collections::hash_map::DefaultHasher`. Not cryptographic: it catches
/// configuration mistakes, not attackers.
///
/// Feed the parameters in a fixed order; floats are hashed by their bit patterns,
/// with `-0.0` folded to `0.0` so equal values give equal hashes.
#[derive(Debug, Clone, Copy)]
pub struct ParamsHasher(u64);

impl Default for ParamsHasher {
    fn default() -> Self {
        Self::new()
    }
}

impl ParamsHasher {
    const OFFSET: u64 = 0xCBF2_9CE4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01B3;

    /// A hasher in its initial state.
    pub const fn new() -> Self {
        ParamsHasher(Self::OFFSET)
    }

    /// Adds raw bytes (for instance a parameter's name).
    pub fn bytes(mut self, bytes: &[u8]) -> Self {
        for &b in bytes {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(Self::PRIME);
        }
        self
    }

    /// Adds an unsigned integer parameter.
    pub fn u64(self, x: u64) -> Self {
        self.bytes(&x.to_le_bytes())
    }

    /// Adds a real parameter (any unit; the scheme fixes which).
    pub fn f64(self, x: f64) -> Self {
        let x = if x == 0.0 { 0.0 } else { x };
        self.bytes(&x.to_bits().to_le_bytes())
    }

    /// The hash.
    pub const fn finish(self) -> u64 {
        self.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a_matches_published_vectors() {
        assert_eq!(ParamsHasher::new().finish(), 0xCBF2_9CE4_8422_2325);
        assert_eq!(
            ParamsHasher::new().bytes(b"a").finish(),
            0xAF63_DC4C_8601_EC8C
        );
        assert_eq!(
            ParamsHasher::new().bytes(b"foobar").finish(),
            0x8594_4171_F739_67E8
        );
    }

    #[test]
    fn params_hash_separates_values_and_folds_signed_zero() {
        let a = ParamsHasher::new().f64(1.0).f64(0.001).finish();
        let b = ParamsHasher::new().f64(1.0).f64(0.002).finish();
        assert_ne!(a, b);
        assert_eq!(
            ParamsHasher::new().f64(0.0).finish(),
            ParamsHasher::new().f64(-0.0).finish()
        );
    }
}
