//! The send and receive endpoints: what they deliver, and that every refused
//! datagram is counted under its cause — above all that corrupted packets are
//! refused (by the CRC, or by a structural check that decoding makes first) and
//! never reach the scheme.

use proptest::prelude::*;
use std::time::Duration;
use teleop_core::channel::{Flags, Sample};
use teleop_net::csm::{CsmConfig, CsmMode};
use teleop_net::emulator::{
    Chance, DelayConfig, DelayDistribution, DeliveryOrder, LinkConfig, LinkEmulator, LossConfig,
    ReorderConfig,
};
use teleop_net::endpoint::{
    EndpointConfig, PlainPayload, ReceiveEndpoint, Received, SendEndpoint, Transmission,
};
use teleop_net::wave_integral::WaveIntegralConfig;
use teleop_net::wire::{self, Echo, Kind, MAX_PACKET_LEN, WireError};

const T: f64 = 1e-3;
const SESSION: u64 = 0x5EED_0001;

fn all_transmissions() -> Vec<Transmission> {
    let mut v: Vec<Transmission> = [
        PlainPayload::Pose,
        PlainPayload::Velocity,
        PlainPayload::Force,
        PlainPayload::Wave,
        PlainPayload::Tdpa,
    ]
    .into_iter()
    .map(Transmission::Plain)
    .collect();
    v.push(Transmission::PlainHold(PlainPayload::Wave));
    v.push(Transmission::Csm(CsmConfig {
        sample_period: T,
        ..CsmConfig::default()
    }));
    v.push(Transmission::WaveIntegral(WaveIntegralConfig {
        sample_period: T,
        ..WaveIntegralConfig::default()
    }));
    v
}

fn pair(t: Transmission) -> (SendEndpoint, ReceiveEndpoint) {
    let cfg = EndpointConfig {
        session: SESSION,
        transmission: t,
    };
    (
        SendEndpoint::new(&cfg).expect("valid"),
        ReceiveEndpoint::new(&cfg).expect("valid"),
    )
}

/// A distinct sample per tick: value 0 is the tick / 1000, so a delivered sample
/// names the tick it must equal; small enough for the wave-integral sums (|u| ≤ 20
/// over 20 000 ticks keeps each packet's dE far inside the exact range).
fn sample_of(tick: u64) -> Sample {
    Sample {
        value: core::array::from_fn(|d| {
            if d == 0 {
                tick as f64 * 1e-3
            } else {
                ((tick as f64) * 0.37 + d as f64).sin()
            }
        }),
        energy: 0.5 * tick as f64,
        flags: Flags {
            clutch: tick.is_multiple_of(3),
            button: tick.is_multiple_of(5),
            estop: false,
        },
    }
}

/// What decoding must say about `good` (a valid packet) with bit `bit` flipped,
/// from the order of the checks in `wire::decode`: magic (bytes 0–3), version
/// (byte 4), kind (byte 5) and DOF (byte 7) come before the CRC, and a kind or DOF
/// that changes the packet's length is a length error; anything else (flags, byte
/// 6, is checked after the CRC) is a bad CRC, which catches every single-bit error.
fn expected_after_flip(good: &[u8], bit: usize) -> &'static str {
    let byte = bit / 8;
    let flipped = good[byte] ^ (1 << (bit % 8));
    let len = good.len();
    match byte {
        0..=3 => "malformed",
        4 => "malformed",
        5 => match Kind::from_code(flipped) {
            Some(k) if k.encoded_len(good[7] as usize) == len => "crc",
            _ => "malformed",
        },
        7 => {
            let dof = flipped as usize;
            let kind = Kind::from_code(good[5]).expect("valid kind");
            if (1..=wire::MAX_DOF).contains(&dof) && kind.encoded_len(dof) == len {
                "crc"
            } else {
                "malformed"
            }
        }
        _ => "crc",
    }
}

#[test]
fn every_single_bit_flip_is_refused_as_crc_or_malformed_exactly() {
    for t in all_transmissions() {
        let (mut tx, mut rx) = pair(t);
        let mut good = [0u8; MAX_PACKET_LEN];
        // A few ticks in, so that the CSM and wave-integral sums are not zero.
        let mut n = 0;
        for k in 0..5 {
            n = tx
                .encode(k, k * 1000, &sample_of(k), None, &mut good)
                .expect("fits");
        }
        let good = &good[..n];
        let (mut crc, mut malformed) = (0u64, 0u64);
        for bit in 0..n * 8 {
            let mut bad = good.to_vec();
            bad[bit / 8] ^= 1 << (bit % 8);
            let outcome = rx.on_datagram(0, &bad);
            let want = expected_after_flip(good, bit);
            match (want, outcome) {
                ("crc", Received::CrcRejected(WireError::BadCrc { .. })) => crc += 1,
                ("malformed", Received::Malformed(_)) => malformed += 1,
                _ => panic!(
                    "{t:?}: bit {bit} (byte {}): expected {want}, got {outcome:?}",
                    bit / 8
                ),
            }
        }
        let s = rx.stats();
        assert_eq!(s.datagrams, (n * 8) as u64, "{t:?}");
        assert_eq!(s.accepted, 0, "{t:?}: a corrupted packet was accepted");
        assert_eq!(s.crc_rejected, crc, "{t:?}");
        assert_eq!(s.malformed.total(), malformed, "{t:?}");
        assert_eq!(
            s.crc_rejected + s.malformed.total(),
            (n * 8) as u64,
            "{t:?}"
        );
        // 32 magic bits, 8 version bits, and some kind/DOF bits.
        assert!(
            s.malformed.bad_magic == 32 && s.malformed.unsupported_version == 8,
            "{t:?}"
        );
        assert!(s.is_consistent(), "{t:?}");
        // The intact packet is still accepted afterwards: nothing was learned from
        // the corrupted ones.
        assert_eq!(rx.on_datagram(0, good), Received::Accepted, "{t:?}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// CRC-32C has Hamming distance 6 at these lengths (≤ 1152 bits; it stays 6 up
    /// to 5243 data bits, Koopman's tables), so up to 5 flipped bits anywhere past
    /// the structural bytes (magic, version, kind, DOF) are always caught by the CRC.
    #[test]
    fn up_to_five_bit_flips_past_the_structural_bytes_are_all_crc_rejected(
        which in 0usize..8,
        tick in 0u64..1000,
        flips in prop::collection::vec(any::<prop::sample::Index>(), 1..=5),
    ) {
        let t = all_transmissions()[which];
        let (mut tx, mut rx) = pair(t);
        let mut buf = [0u8; MAX_PACKET_LEN];
        let mut n = 0;
        for k in 0..=tick % 7 {
            n = tx.encode(tick + k, 0, &sample_of(tick + k), None, &mut buf).expect("fits");
        }
        let good = buf[..n].to_vec();
        // Bits of byte 6 (flags) and bytes 8.. ; distinct positions.
        let mut eligible: Vec<usize> = (6 * 8..7 * 8).chain(8 * 8..n * 8).collect();
        let mut bad = good.clone();
        for f in &flips {
            let bit = eligible.remove(f.index(eligible.len()));
            bad[bit / 8] ^= 1 << (bit % 8);
        }
        let outcome = rx.on_datagram(0, &bad);
        prop_assert!(matches!(outcome, Received::CrcRejected(_)), "{:?}", outcome);
        prop_assert_eq!(rx.stats().crc_rejected, 1);
        prop_assert_eq!(rx.stats().accepted, 0);
    }

    /// Any byte string is counted under exactly one outcome, and never panics.
    #[test]
    fn the_receiver_counts_every_datagram_once_whatever_the_bytes(
        datagrams in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..200), 1..20),
        which in 0usize..8,
    ) {
        let (_, mut rx) = pair(all_transmissions()[which]);
        for (k, d) in datagrams.iter().enumerate() {
            rx.on_datagram(k as u64, d);
            let out = rx.tick(k as u64);
            if let Some(s) = out {
                prop_assert!(s.value.iter().all(|v| v.is_finite()));
            }
        }
        prop_assert_eq!(rx.stats().datagrams, datagrams.len() as u64);
        prop_assert!(rx.stats().is_consistent());
    }
}

#[test]
fn plain_stream_over_a_direct_link_delivers_every_sample_unchanged() {
    for p in [
        PlainPayload::Pose,
        PlainPayload::Velocity,
        PlainPayload::Force,
        PlainPayload::Wave,
        PlainPayload::Tdpa,
    ] {
        let (mut tx, mut rx) = pair(Transmission::Plain(p));
        let mut buf = [0u8; MAX_PACKET_LEN];
        for k in 0..200u64 {
            let s = sample_of(k);
            let n = tx.encode(k, k * 1000, &s, None, &mut buf).expect("fits");
            assert_eq!(n, p.kind().encoded_len(6));
            assert_eq!(rx.on_datagram(k * 1000, &buf[..n]), Received::Accepted);
            let got = rx.tick(k).expect("delivered");
            let want = Sample {
                energy: if p == PlainPayload::Tdpa {
                    s.energy
                } else {
                    0.0
                },
                ..s
            };
            assert_eq!(got, want, "{p:?} tick {k}");
            assert_eq!(rx.last_index(), k + 1);
            // Nothing arrived since: the plain stream gives nothing.
            assert_eq!(rx.tick(k), None);
        }
        assert_eq!(rx.stats().accepted, 200);
        assert_eq!(tx.stats().packets, 200);
    }
}

#[test]
fn duplicates_late_packets_and_foreign_packets_are_counted_apart_and_never_delivered() {
    let (mut tx, mut rx) = pair(Transmission::Plain(PlainPayload::Wave));
    let packets: Vec<Vec<u8>> = (0..100u64)
        .map(|k| {
            let mut b = [0u8; MAX_PACKET_LEN];
            let n = tx.encode(k, 0, &sample_of(k), None, &mut b).unwrap();
            b[..n].to_vec()
        })
        .collect();
    // Index i is packets[i - 1].
    let mut feed = |i: usize| rx.on_datagram(0, &packets[i - 1]);
    assert_eq!(feed(1), Received::Accepted);
    assert_eq!(feed(2), Received::Accepted);
    assert_eq!(feed(2), Received::Duplicate { index: 2 });
    assert_eq!(feed(5), Received::Accepted);
    assert_eq!(feed(4), Received::Stale { index: 4, last: 5 });
    assert_eq!(feed(4), Received::Duplicate { index: 4 });
    assert_eq!(feed(1), Received::Duplicate { index: 1 });
    assert_eq!(feed(90), Received::Accepted);
    // 90 − 3 ≥ 64: beyond the window a first copy and a repeat both read as stale.
    assert_eq!(feed(3), Received::Stale { index: 3, last: 90 });
    assert_eq!(feed(3), Received::Stale { index: 3, last: 90 });
    assert_eq!(
        feed(27),
        Received::Stale {
            index: 27,
            last: 90
        }
    );
    assert_eq!(feed(27), Received::Duplicate { index: 27 });
    // Another session, and a packet of another kind of this session.
    let (mut other, _) = pair(Transmission::Plain(PlainPayload::Wave));
    let mut b = [0u8; MAX_PACKET_LEN];
    let n = other.encode(200, 0, &sample_of(200), None, &mut b).unwrap();
    let mut foreign = b[..n].to_vec();
    foreign[8] ^= 0xFF; // session field; recompute the CRC so only the session differs
    let crc = wire::crc32c::checksum(&foreign[..n - 4]);
    foreign[n - 4..].copy_from_slice(&crc.to_le_bytes());
    assert_eq!(
        rx.on_datagram(0, &foreign),
        Received::WrongSession {
            session: SESSION ^ 0xFF
        }
    );
    let (mut force_tx, _) = pair(Transmission::Plain(PlainPayload::Force));
    let n = force_tx
        .encode(300, 0, &sample_of(300), None, &mut b)
        .unwrap();
    assert_eq!(
        rx.on_datagram(0, &b[..n]),
        Received::UnexpectedKind(Kind::SampleForce)
    );
    let s = *rx.stats();
    assert_eq!(
        (
            s.accepted,
            s.duplicates,
            s.stale,
            s.wrong_session,
            s.unexpected_kind
        ),
        (4, 4, 4, 1, 1)
    );
    assert!(s.is_consistent());
    // Only the newest accepted sample comes out: index 90, i.e. tick 89.
    assert_eq!(
        rx.tick(0),
        Some(sample_of(89)).map(|s| Sample { energy: 0.0, ..s })
    );
}

#[test]
fn wave_integral_endpoints_over_a_direct_link_output_their_input() {
    let (mut tx, mut rx) = pair(Transmission::WaveIntegral(WaveIntegralConfig {
        sample_period: T,
        ..WaveIntegralConfig::default()
    }));
    let mut buf = [0u8; MAX_PACKET_LEN];
    for k in 0..2000u64 {
        let s = Sample {
            value: core::array::from_fn(|d| ((k as f64) * 0.01 + d as f64).sin()),
            ..Sample::default()
        };
        let n = tx.encode(k, 0, &s, None, &mut buf).unwrap();
        assert_eq!(rx.on_datagram(0, &buf[..n]), Received::Accepted);
        let out = rx.tick(k).expect("every tick");
        for d in 0..6 {
            assert!((out.value[d] - s.value[d]).abs() < 1e-9, "tick {k} dof {d}");
        }
    }
}

#[test]
fn csm_endpoints_over_a_direct_link_keep_the_integral() {
    let (mut tx, mut rx) = pair(Transmission::Csm(CsmConfig {
        sample_period: T,
        mode: CsmMode::Fifo,
        ..CsmConfig::default()
    }));
    let mut buf = [0u8; MAX_PACKET_LEN];
    let (mut sent, mut got) = (0.0, 0.0);
    for k in 0..3000u64 {
        let u = if k < 2000 {
            (k as f64 * 0.1).sin()
        } else {
            0.0
        };
        sent += u;
        let s = Sample {
            value: [u; 6],
            ..Sample::default()
        };
        let n = tx.encode(k, 0, &s, None, &mut buf).unwrap();
        rx.on_datagram(0, &buf[..n]);
        got += rx.tick(k).expect("every tick").value[3];
    }
    // Each sample is rounded once to 2⁻³² at the sender (≤ 2⁻³³ each); beyond
    // that nothing is lost: the receiver's integral error is 0.
    assert!(
        (sent - got).abs() <= 2000.0 * 2f64.powi(-33),
        "sent {sent} got {got}"
    );
    assert!(rx.csm().expect("csm").report().drift[3].abs() < 1e-9);
}

#[test]
fn echo_names_the_newest_accepted_index_and_how_long_it_was_held() {
    let (mut a_tx, mut a_rx) = pair(Transmission::Plain(PlainPayload::Wave));
    let mut buf = [0u8; MAX_PACKET_LEN];
    assert_eq!(a_rx.echo(0), None);
    let n = a_tx
        .encode(41, 1_000, &sample_of(1), None, &mut buf)
        .unwrap();
    a_rx.on_datagram(5_000, &buf[..n]);
    let echo = a_rx.echo(5_750).expect("one packet accepted");
    assert_eq!(
        echo,
        Echo {
            index: 42,
            held_us: 750
        }
    );
    // Sent back in the reverse direction, the echo comes out intact.
    let n = a_tx
        .encode(43, 6_000, &sample_of(2), Some(echo), &mut buf)
        .unwrap();
    let (_, mut b_rx) = pair(Transmission::Plain(PlainPayload::Wave));
    assert_eq!(b_rx.on_datagram(0, &buf[..n]), Received::Accepted);
    assert_eq!(b_rx.peer_echo(), Some(echo));
    // RTT at the original sender: now − sent − held.
    assert_eq!(echo.rtt_us(9_000, 1_000), Some(7_250));
}

#[test]
fn non_finite_samples_go_out_as_zero_and_are_counted() {
    let (mut tx, mut rx) = pair(Transmission::Plain(PlainPayload::Tdpa));
    let mut buf = [0u8; MAX_PACKET_LEN];
    let s = Sample {
        value: [f64::NAN, 1.0, f64::INFINITY, 2.0, f64::NEG_INFINITY, 3.0],
        energy: f64::NAN,
        flags: Flags::default(),
    };
    let n = tx.encode(0, 0, &s, None, &mut buf).unwrap();
    assert_eq!(tx.stats().sanitized, 1);
    rx.on_datagram(0, &buf[..n]);
    let got = rx.tick(0).unwrap();
    assert_eq!(got.value, [0.0, 1.0, 0.0, 2.0, 0.0, 3.0]);
    assert_eq!(got.energy, 0.0);
}

#[test]
fn a_short_buffer_is_refused_and_leaves_the_sums_unchanged() {
    let t = Transmission::Csm(CsmConfig {
        sample_period: T,
        mode: CsmMode::Fifo,
        ..CsmConfig::default()
    });
    let (mut a, _) = pair(t);
    let (mut b, _) = pair(t);
    let mut small = [0u8; 20];
    let s = sample_of(3);
    assert!(matches!(
        a.encode(0, 0, &s, None, &mut small),
        Err(WireError::BufferTooSmall { need: 96, got: 20 })
    ));
    assert_eq!(a.stats().failed, 1);
    let (mut x, mut y) = ([0u8; MAX_PACKET_LEN], [0u8; MAX_PACKET_LEN]);
    let n = a.encode(1, 0, &s, None, &mut x).unwrap();
    let m = b.encode(1, 0, &s, None, &mut y).unwrap();
    assert_eq!(
        x[..n],
        y[..m],
        "the failed call must not have added to the sums"
    );
}

/// A lossy, jittery, duplicating, reordering link that corrupts 5 % of the copies.
fn corrupting_link() -> LinkConfig {
    LinkConfig {
        delay: DelayConfig {
            mean_ms: 30.0,
            jitter_ms: 10.0,
            correlation: 0.0,
            distribution: DelayDistribution::Normal,
            order: DeliveryOrder::Jitter,
        },
        loss: LossConfig::Bernoulli {
            p: 0.05,
            correlation: 0.0,
        },
        duplicate: Chance {
            probability: 0.02,
            correlation: 0.0,
        },
        corrupt: Chance {
            probability: 0.05,
            correlation: 0.0,
        },
        reorder: ReorderConfig {
            probability: 0.02,
            correlation: 0.0,
            gap: 1,
        },
        ..LinkConfig::default()
    }
}

#[test]
fn over_a_corrupting_link_every_corrupted_packet_is_counted_and_none_reaches_the_scheme() {
    for (seed, t) in [
        (1u64, Transmission::Plain(PlainPayload::Tdpa)),
        (2, Transmission::Plain(PlainPayload::Wave)),
        (3, Transmission::PlainHold(PlainPayload::Pose)),
        (
            4,
            Transmission::Csm(CsmConfig {
                sample_period: T,
                ..CsmConfig::default()
            }),
        ),
        (
            5,
            Transmission::WaveIntegral(WaveIntegralConfig {
                sample_period: T,
                ..WaveIntegralConfig::default()
            }),
        ),
    ] {
        let (mut tx, mut rx) = pair(t);
        let mut emu = LinkEmulator::new(corrupting_link(), seed).unwrap();
        let mut txb = [0u8; MAX_PACKET_LEN];
        let mut rxb = [0u8; 1500];
        let sent: Vec<Sample> = (0..20_000).map(sample_of).collect();
        let plain = matches!(t, Transmission::Plain(_) | Transmission::PlainHold(_));
        // Send for 20 000 ticks, then only listen until the link is empty, so that
        // every corrupted copy has been delivered.
        let mut k = 0u64;
        while k < 20_000 || emu.in_flight() > 0 {
            let now = Duration::from_millis(k);
            if k < 20_000 {
                let n = tx
                    .encode(k, k * 1000, &sent[k as usize], None, &mut txb)
                    .unwrap();
                emu.send(now, &txb[..n]);
            }
            while let Some(n) = emu.poll(now, &mut rxb) {
                rx.on_datagram(k * 1000, &rxb[..n]);
            }
            let out = rx.tick(k);
            if plain && let Some(s) = out {
                // The delivered sample is exactly one that was sent (value 0 names
                // its tick): not one bit of a corrupted packet came through.
                let j = (s.value[0] * 1e3).round() as usize;
                let want = Sample {
                    energy: if t == Transmission::Plain(PlainPayload::Tdpa) {
                        sent[j].energy
                    } else {
                        0.0
                    },
                    ..sent[j]
                };
                assert_eq!(s, want, "{t:?} tick {k}");
            }
            k += 1;
        }
        let link = emu.stats();
        let r = rx.stats();
        assert!(link.corrupted > 0, "{t:?}");
        assert_eq!(
            r.crc_rejected + r.malformed.total(),
            link.corrupted,
            "{t:?}: every corrupted copy delivered is refused by the CRC or a structural check"
        );
        assert!(r.crc_rejected > r.malformed.total(), "{t:?}");
        assert_eq!(r.datagrams, link.delivered, "{t:?}");
        assert!(r.is_consistent(), "{t:?}");
        // The link's duplicates and reorderings show up as such, not as corruption.
        assert!(r.duplicates > 0 && r.stale > 0, "{t:?}: {r:?}");
        assert_eq!(
            (r.wrong_session, r.unexpected_kind, r.refused_by_block),
            (0, 0, 0),
            "{t:?}"
        );
        // Each intact copy is accepted, a duplicate or stale: no intact packet is
        // mistaken for corruption.
        assert_eq!(
            r.accepted + r.duplicates + r.stale,
            link.delivered - link.corrupted,
            "{t:?}"
        );
    }
}
