//! Properties of the wire codec: exact round trips, totality of decode, CRC
//! rejection of every single-bit flip, truncation, and one crafted input per error.

use proptest::prelude::*;
use teleop_net::fixed::FixedSum;
use teleop_net::wire::crc32c;
use teleop_net::wire::{
    EStopReason, Echo, Flags, HEADER_LEN, Header, Hello, HelloMismatch, Kind, MAX_DOF,
    MAX_PACKET_LEN, MIN_PACKET_LEN, PROTOCOL_VERSION, Packet, Payload, Quantity, WireError,
    check_hello, decode, encode,
};

// ---------------------------------------------------------------- generators

fn finite() -> impl Strategy<Value = f64> {
    use proptest::num::f64;
    f64::NORMAL | f64::SUBNORMAL | f64::ZERO | f64::POSITIVE | f64::NEGATIVE
}

fn f64s() -> impl Strategy<Value = [f64; MAX_DOF]> {
    prop::array::uniform6(finite())
}

fn sums() -> impl Strategy<Value = [FixedSum; MAX_DOF]> {
    prop::array::uniform6(any::<i64>().prop_map(FixedSum))
}

fn payload() -> impl Strategy<Value = Payload> {
    prop_oneof![
        (
            prop_oneof![
                Just(Quantity::Pose),
                Just(Quantity::Velocity),
                Just(Quantity::Force)
            ],
            f64s()
        )
            .prop_map(|(quantity, values)| Payload::Sample { quantity, values }),
        f64s().prop_map(Payload::Wave),
        sums().prop_map(Payload::CsmSums),
        (sums(), sums()).prop_map(|(u, e)| Payload::WaveIntegral { u, e }),
        (f64s(), finite()).prop_map(|(value, energy)| Payload::Tdpa { value, energy }),
        Just(Payload::Heartbeat),
        any::<u16>().prop_map(|r| Payload::EStop(EStopReason(r))),
        (any::<u8>(), any::<u16>(), any::<u64>()).prop_map(|(scheme, protocol, params_hash)| {
            Payload::Hello(Hello {
                scheme,
                protocol,
                params_hash,
            })
        }),
    ]
}

/// Zeroes the per-DOF entries at and beyond `dof`, as decoding leaves them.
fn mask(payload: Payload, dof: usize) -> Payload {
    fn f(mut v: [f64; MAX_DOF], dof: usize) -> [f64; MAX_DOF] {
        v[dof..].iter_mut().for_each(|x| *x = 0.0);
        v
    }
    fn s(mut v: [FixedSum; MAX_DOF], dof: usize) -> [FixedSum; MAX_DOF] {
        v[dof..].iter_mut().for_each(|x| *x = FixedSum(0));
        v
    }
    match payload {
        Payload::Sample { quantity, values } => Payload::Sample {
            quantity,
            values: f(values, dof),
        },
        Payload::Wave(v) => Payload::Wave(f(v, dof)),
        Payload::CsmSums(v) => Payload::CsmSums(s(v, dof)),
        Payload::WaveIntegral { u, e } => Payload::WaveIntegral {
            u: s(u, dof),
            e: s(e, dof),
        },
        Payload::Tdpa { value, energy } => Payload::Tdpa {
            value: f(value, dof),
            energy,
        },
        other => other,
    }
}

fn packet() -> impl Strategy<Value = Packet> {
    (
        1u8..=6,
        any::<(bool, bool, bool)>(),
        any::<(u64, u64, u64)>(),
        proptest::option::of(any::<(u64, u32)>()),
        payload(),
    )
        .prop_map(
            |(dof, (clutch, button, estop), (session, index, sent_us), echo, payload)| Packet {
                header: Header {
                    flags: Flags {
                        clutch,
                        button,
                        estop,
                    },
                    dof,
                    session,
                    index,
                    sent_us,
                    echo: echo.map(|(index, held_us)| Echo { index, held_us }),
                },
                payload: mask(payload, dof as usize),
            },
        )
}

fn encoded(p: &Packet) -> Vec<u8> {
    let mut buf = [0u8; MAX_PACKET_LEN];
    let n = encode(p, &mut buf).expect("valid packet encodes");
    buf[..n].to_vec()
}

/// Recomputes the CRC at the end of `bytes` (to craft packets that pass the CRC).
fn reseal(bytes: &mut [u8]) {
    let at = bytes.len() - 4;
    let crc = crc32c::checksum(&bytes[..at]);
    bytes[at..].copy_from_slice(&crc.to_le_bytes());
}

fn sample_packet(dof: u8, payload: Payload) -> Packet {
    Packet {
        header: Header {
            flags: Flags::default(),
            dof,
            session: 0x1122_3344_5566_7788,
            index: 42,
            sent_us: 1_000_000,
            echo: Some(Echo {
                index: 41,
                held_us: 250,
            }),
        },
        payload,
    }
}

fn wave_packet() -> Packet {
    sample_packet(3, Payload::Wave([1.5, -2.25, 3.0, 0.0, 0.0, 0.0]))
}

// ---------------------------------------------------------------- properties

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn every_kind_round_trips_exactly(p in packet()) {
        let mut buf = [0u8; MAX_PACKET_LEN];
        let n = encode(&p, &mut buf).unwrap();
        prop_assert_eq!(n, p.kind().encoded_len(p.header.dof as usize));
        prop_assert_eq!(n, p.encoded_len());
        let back = decode(&buf[..n]).unwrap();
        prop_assert_eq!(back, p);
        // Bit-exact, including the sign of zero: re-encoding gives the same bytes.
        let mut again = [0u8; MAX_PACKET_LEN];
        let m = encode(&back, &mut again).unwrap();
        prop_assert_eq!(&again[..m], &buf[..n]);
    }

    #[test]
    fn decode_never_panics_on_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 0..200)) {
        if let Ok(p) = decode(&bytes) {
            prop_assert_eq!(encoded(&p), bytes, "decoding is canonical");
        }
    }

    #[test]
    fn decode_is_total_and_canonical_on_resealed_mutations(
        p in packet(),
        edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
    ) {
        // Mutations with a correct CRC reach the checks after the CRC (flags, echo,
        // NaN/∞), which random bytes almost never do.
        let mut bytes = encoded(&p);
        let body = bytes.len() - 4;
        for (at, v) in edits {
            bytes[at.index(body)] = v;
        }
        reseal(&mut bytes);
        match decode(&bytes) {
            Ok(q) => prop_assert_eq!(encoded(&q), bytes),
            Err(e) => prop_assert!(!matches!(e, WireError::BadCrc { .. }), "resealed yet {e:?}"),
        }
    }

    #[test]
    fn every_single_bit_flip_is_rejected(p in packet()) {
        let good = encoded(&p);
        for bit in 0..good.len() * 8 {
            let mut bad = good.clone();
            bad[bit / 8] ^= 1 << (bit % 8);
            let err = decode(&bad);
            prop_assert!(err.is_err(), "flip of bit {bit} accepted");
            let err = err.unwrap_err();
            match bit / 8 {
                0..=3 => prop_assert!(matches!(err, WireError::BadMagic(_)), "{err:?}"),
                4 => prop_assert!(matches!(err, WireError::UnsupportedVersion(_)), "{err:?}"),
                // Kind and DOF fix the length: a flip there may read as a shape error.
                5 | 7 => {}
                // Everywhere else the CRC is what catches it.
                _ => prop_assert!(matches!(err, WireError::BadCrc { .. }), "bit {bit}: {err:?}"),
            }
        }
    }

    #[test]
    fn truncation_at_every_length_is_truncated(p in packet()) {
        let good = encoded(&p);
        for len in 0..good.len() {
            let need = if len < MIN_PACKET_LEN { MIN_PACKET_LEN } else { good.len() };
            prop_assert_eq!(decode(&good[..len]), Err(WireError::Truncated { need, got: len }));
        }
    }

    #[test]
    fn encode_refuses_every_short_buffer(p in packet()) {
        let need = p.encoded_len();
        let mut buf = [0u8; MAX_PACKET_LEN];
        for got in 0..need {
            prop_assert_eq!(encode(&p, &mut buf[..got]), Err(WireError::BufferTooSmall { need, got }));
        }
    }

    #[test]
    fn hardware_and_portable_crc_agree(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        let want = crc32c::checksum_bitwise(&bytes);
        prop_assert_eq!(crc32c::checksum_portable(&bytes), want);
        prop_assert_eq!(crc32c::checksum(&bytes), want);
    }
}

// ---------------------------------------------------------------- layout

#[test]
fn layout_matches_the_documented_table_byte_for_byte() {
    let p = Packet {
        header: Header {
            flags: Flags {
                clutch: true,
                button: false,
                estop: true,
            },
            dof: 2,
            session: 0x0102_0304_0506_0708,
            index: 0x1112_1314_1516_1718,
            sent_us: 0x2122_2324_2526_2728,
            echo: Some(Echo {
                index: 0x3132_3334_3536_3738,
                held_us: 0x4142_4344,
            }),
        },
        payload: Payload::CsmSums([
            FixedSum(0x5152_5354_5556_5758),
            FixedSum(-1),
            FixedSum(0),
            FixedSum(0),
            FixedSum(0),
            FixedSum(0),
        ]),
    };
    let b = encoded(&p);
    let mut want = Vec::new();
    want.extend_from_slice(b"TLOP");
    want.extend_from_slice(&[2, 0x05, 0b1101, 2]);
    want.extend_from_slice(&[8, 7, 6, 5, 4, 3, 2, 1]);
    want.extend_from_slice(&[0x18, 0x17, 0x16, 0x15, 0x14, 0x13, 0x12, 0x11]);
    want.extend_from_slice(&[0x28, 0x27, 0x26, 0x25, 0x24, 0x23, 0x22, 0x21]);
    want.extend_from_slice(&[0x38, 0x37, 0x36, 0x35, 0x34, 0x33, 0x32, 0x31]);
    want.extend_from_slice(&[0x44, 0x43, 0x42, 0x41]);
    assert_eq!(want.len(), HEADER_LEN);
    want.extend_from_slice(&[0x58, 0x57, 0x56, 0x55, 0x54, 0x53, 0x52, 0x51]);
    want.extend_from_slice(&[0xFF; 8]);
    let crc = crc32c::checksum_bitwise(&want);
    want.extend_from_slice(&crc.to_le_bytes());
    assert_eq!(b, want);
}

#[test]
fn encoded_sizes_match_the_documented_table() {
    use Kind::*;
    let table = [
        (SamplePose, 56, 96),
        (SampleVelocity, 56, 96),
        (SampleForce, 56, 96),
        (Wave, 56, 96),
        (CsmSums, 56, 96),
        (WaveIntegral, 64, 144),
        (Tdpa, 64, 104),
        (Heartbeat, 48, 48),
        (EStop, 50, 50),
        (Hello, 59, 59),
    ];
    for (kind, one, six) in table {
        assert_eq!(kind.encoded_len(1), one, "{kind:?}");
        assert_eq!(kind.encoded_len(6), six, "{kind:?}");
        assert_eq!(Kind::from_code(kind.code()), Some(kind));
    }
    assert_eq!(MAX_PACKET_LEN, 144);
    assert_eq!(MIN_PACKET_LEN, 48);
}

// ---------------------------------------------------------------- decode errors

#[test]
fn oversized_datagram_is_rejected() {
    let bytes = [0u8; MAX_PACKET_LEN + 1];
    assert_eq!(
        decode(&bytes),
        Err(WireError::Oversized {
            got: MAX_PACKET_LEN + 1,
            max: MAX_PACKET_LEN
        })
    );
}

#[test]
fn empty_datagram_is_truncated() {
    assert_eq!(
        decode(&[]),
        Err(WireError::Truncated {
            need: MIN_PACKET_LEN,
            got: 0
        })
    );
}

#[test]
fn foreign_magic_is_rejected() {
    let mut b = encoded(&wave_packet());
    b[0..4].copy_from_slice(b"RTP!");
    reseal(&mut b);
    assert_eq!(
        decode(&b),
        Err(WireError::BadMagic(u32::from_le_bytes(*b"RTP!")))
    );
}

#[test]
fn other_wire_version_is_unsupported() {
    // 1 is the previous layout (n energies in Tdpa), refused as such.
    for version in [0u8, 1, 3, 255] {
        let mut b = encoded(&wave_packet());
        b[4] = version;
        reseal(&mut b);
        assert_eq!(decode(&b), Err(WireError::UnsupportedVersion(version)));
    }
}

#[test]
fn undefined_kind_is_unknown() {
    for code in [0u8, 0x0B, 0x7F, 0xFF] {
        let mut b = encoded(&wave_packet());
        b[5] = code;
        reseal(&mut b);
        assert_eq!(decode(&b), Err(WireError::UnknownKind(code)));
    }
}

#[test]
fn dof_outside_one_to_six_is_out_of_range() {
    for dof in [0u8, 7, 255] {
        let mut b = encoded(&wave_packet());
        b[7] = dof;
        reseal(&mut b);
        assert_eq!(decode(&b), Err(WireError::DofOutOfRange(dof)));
    }
}

#[test]
fn trailing_bytes_are_a_bad_length() {
    let mut b = encoded(&wave_packet());
    let expected = b.len();
    b.extend_from_slice(&[0, 0, 0, 0]);
    reseal(&mut b);
    assert_eq!(
        decode(&b),
        Err(WireError::BadLength {
            kind: Kind::Wave,
            expected,
            got: expected + 4
        })
    );
}

#[test]
fn dof_larger_than_the_payload_is_truncated() {
    let mut b = encoded(&wave_packet()); // 3 DOF
    b[7] = 4;
    assert_eq!(
        decode(&b),
        Err(WireError::Truncated {
            need: Kind::Wave.encoded_len(4),
            got: Kind::Wave.encoded_len(3)
        })
    );
}

#[test]
fn corrupted_byte_fails_the_crc() {
    let mut b = encoded(&wave_packet());
    let stored = u32::from_le_bytes(b[b.len() - 4..].try_into().unwrap());
    b[HEADER_LEN] ^= 0x40;
    let computed = crc32c::checksum(&b[..b.len() - 4]);
    assert_ne!(stored, computed);
    assert_eq!(
        decode(&b),
        Err(WireError::BadCrc {
            expected: stored,
            computed
        })
    );
}

#[test]
fn undefined_flag_bits_are_rejected() {
    let mut b = encoded(&wave_packet());
    b[6] |= 0b1010_0000;
    reseal(&mut b);
    assert_eq!(decode(&b), Err(WireError::UnknownFlags(0b1010_0000)));
}

#[test]
fn echo_fields_without_the_echo_flag_are_rejected() {
    let mut p = wave_packet();
    p.header.echo = None;
    let mut b = encoded(&p);
    b[40] = 7; // echo_held_us
    reseal(&mut b);
    assert_eq!(
        decode(&b),
        Err(WireError::StrayEcho {
            index: 0,
            held_us: 7
        })
    );
}

#[test]
fn nan_and_infinity_in_any_f64_field_are_rejected_with_their_place() {
    let bad = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -f64::NAN];
    for x in bad {
        for dof in 0..3usize {
            // field name, payload, byte offset of the poisoned value
            let cases: [(&str, Payload, usize); 3] = [
                (
                    "values",
                    Payload::Sample {
                        quantity: Quantity::Force,
                        values: [0.5; 6],
                    },
                    HEADER_LEN + 8 * dof,
                ),
                ("wave", Payload::Wave([0.5; 6]), HEADER_LEN + 8 * dof),
                (
                    "tdpa value",
                    Payload::Tdpa {
                        value: [0.5; 6],
                        energy: 0.5,
                    },
                    HEADER_LEN + 8 * dof,
                ),
            ];
            for (field, payload, at) in cases {
                let mut b = encoded(&sample_packet(3, payload));
                b[at..at + 8].copy_from_slice(&x.to_le_bytes());
                reseal(&mut b);
                assert_eq!(
                    decode(&b),
                    Err(WireError::NonFinite {
                        field,
                        dof: dof as u8
                    }),
                    "{field} dof {dof} value {x}"
                );
            }
        }
        // The one port energy follows the 3 values; a poisoned value before it is
        // reported first.
        let tdpa = Payload::Tdpa {
            value: [0.5; 6],
            energy: 0.5,
        };
        let mut b = encoded(&sample_packet(3, tdpa));
        b[HEADER_LEN + 24..HEADER_LEN + 32].copy_from_slice(&x.to_le_bytes());
        reseal(&mut b);
        assert_eq!(
            decode(&b),
            Err(WireError::NonFinite {
                field: "tdpa energy",
                dof: 0
            }),
            "tdpa energy value {x}"
        );
        b[HEADER_LEN + 8..HEADER_LEN + 16].copy_from_slice(&x.to_le_bytes());
        reseal(&mut b);
        assert_eq!(
            decode(&b),
            Err(WireError::NonFinite {
                field: "tdpa value",
                dof: 1
            }),
            "tdpa value and energy {x}"
        );
    }
}

// ---------------------------------------------------------------- encode errors

#[test]
fn encode_refuses_non_finite_values_in_use() {
    let mut buf = [0u8; MAX_PACKET_LEN];
    let mut v = [1.0; 6];
    v[2] = f64::NAN;
    let p = sample_packet(3, Payload::Wave(v));
    assert_eq!(
        encode(&p, &mut buf),
        Err(WireError::NonFinite {
            field: "wave",
            dof: 2
        })
    );
    let p = sample_packet(
        3,
        Payload::Tdpa {
            value: [1.0; 6],
            energy: f64::INFINITY,
        },
    );
    assert_eq!(
        encode(&p, &mut buf),
        Err(WireError::NonFinite {
            field: "tdpa energy",
            dof: 0
        })
    );
}

#[test]
fn encode_ignores_entries_beyond_dof() {
    let mut buf = [0u8; MAX_PACKET_LEN];
    let p = sample_packet(2, Payload::Wave([1.0, 2.0, f64::NAN, 9.0, 9.0, 9.0]));
    let n = encode(&p, &mut buf).unwrap();
    assert_eq!(
        decode(&buf[..n]).unwrap().payload,
        Payload::Wave([1.0, 2.0, 0.0, 0.0, 0.0, 0.0])
    );
}

#[test]
fn encode_refuses_dof_out_of_range() {
    let mut buf = [0u8; MAX_PACKET_LEN];
    for dof in [0u8, 7, 200] {
        let p = sample_packet(dof, Payload::Heartbeat);
        assert_eq!(encode(&p, &mut buf), Err(WireError::DofOutOfRange(dof)));
    }
}

// ---------------------------------------------------------------- hello and echo

fn hello(scheme: u8, protocol: u16, params_hash: u64) -> Hello {
    Hello {
        scheme,
        protocol,
        params_hash,
    }
}

#[test]
fn matching_hellos_are_compatible_and_each_difference_is_named() {
    let ours = hello(3, PROTOCOL_VERSION, 0xABCD);
    let received = |h: Hello, dof: u8| decode(&encoded(&sample_packet(dof, Payload::Hello(h))));
    assert_eq!(check_hello(&ours, 6, &received(ours, 6).unwrap()), Ok(()));
    assert_eq!(
        check_hello(
            &ours,
            6,
            &received(hello(4, PROTOCOL_VERSION, 0xABCD), 6).unwrap()
        ),
        Err(HelloMismatch::Scheme { ours: 3, theirs: 4 })
    );
    assert_eq!(
        check_hello(&ours, 6, &received(hello(3, 9, 0xABCD), 6).unwrap()),
        Err(HelloMismatch::Protocol {
            ours: PROTOCOL_VERSION,
            theirs: 9
        })
    );
    assert_eq!(
        check_hello(
            &ours,
            6,
            &received(hello(3, PROTOCOL_VERSION, 1), 6).unwrap()
        ),
        Err(HelloMismatch::Parameters {
            ours: 0xABCD,
            theirs: 1
        })
    );
    assert_eq!(
        check_hello(&ours, 6, &received(ours, 3).unwrap()),
        Err(HelloMismatch::Dof { ours: 6, theirs: 3 })
    );
    assert_eq!(
        check_hello(&ours, 6, &wave_packet()),
        Err(HelloMismatch::NotHello(Kind::Wave))
    );
}

#[test]
fn rtt_subtracts_the_peers_hold_time() {
    let echo = Echo {
        index: 7,
        held_us: 300,
    };
    // We sent packet 7 at 10_000 µs, the peer held it 300 µs, the echo arrived at 12_000.
    assert_eq!(echo.rtt_us(12_000, 10_000), Some(1_700));
    assert_eq!(echo.rtt_us(10_100, 10_000), None);
    assert_eq!(echo.rtt_us(9_000, 10_000), None);
}

#[test]
fn error_messages_name_the_values() {
    let e = WireError::Truncated { need: 96, got: 40 };
    assert_eq!(e.to_string(), "truncated packet: need 96 bytes, got 40");
    let e = WireError::NonFinite {
        field: "wave",
        dof: 2,
    };
    assert_eq!(e.to_string(), "non-finite value in wave of DOF 2");
    assert!(
        WireError::UnsupportedVersion(9)
            .to_string()
            .contains("version 9")
    );
}

#[test]
fn fuzz_seeds_written_from_the_table_alone_decode() {
    // net/fuzz/seeds were produced by a separate script from the layout table, not by
    // this codec: that they decode checks the table and the code agree.
    let seeds: [(&[u8], Kind, u8); 9] = [
        (
            include_bytes!("../fuzz/seeds/sample_pose_6"),
            Kind::SamplePose,
            6,
        ),
        (
            include_bytes!("../fuzz/seeds/sample_force_3"),
            Kind::SampleForce,
            3,
        ),
        (include_bytes!("../fuzz/seeds/wave_6"), Kind::Wave, 6),
        (include_bytes!("../fuzz/seeds/csm_sums_6"), Kind::CsmSums, 6),
        (
            include_bytes!("../fuzz/seeds/wave_integral_6"),
            Kind::WaveIntegral,
            6,
        ),
        (include_bytes!("../fuzz/seeds/tdpa_2"), Kind::Tdpa, 2),
        (
            include_bytes!("../fuzz/seeds/heartbeat_1"),
            Kind::Heartbeat,
            1,
        ),
        (include_bytes!("../fuzz/seeds/estop_6"), Kind::EStop, 6),
        (include_bytes!("../fuzz/seeds/hello_6"), Kind::Hello, 6),
    ];
    for (bytes, kind, dof) in seeds {
        let p = decode(bytes).unwrap_or_else(|e| panic!("{kind:?}: {e}"));
        assert_eq!((p.kind(), p.header.dof), (kind, dof));
        assert_eq!(encoded(&p), bytes);
    }
    let hello = decode(include_bytes!("../fuzz/seeds/hello_6")).unwrap();
    assert_eq!(
        hello.payload,
        Payload::Hello(Hello {
            scheme: 3,
            protocol: 1,
            params_hash: 0xAB_CDEF
        })
    );
    assert_eq!(
        hello.header.echo,
        Some(Echo {
            index: 999,
            held_us: 150
        })
    );
}
