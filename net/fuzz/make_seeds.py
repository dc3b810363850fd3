#!/usr/bin/env python3
"""Writes net/fuzz/seeds: one valid packet per kind, from the layout table in
net/src/wire/mod.rs alone (not from the Rust codec), so that the test
`fuzz_seeds_written_from_the_table_alone_decode` checks the table and the code agree.

Run from anywhere: `python3 net/fuzz/make_seeds.py`. Standard library only; the
CRC-32C is computed bit by bit from its definition (reflected 0x82F63B78, initial
and final XOR 0xFFFFFFFF).
"""
import os
import struct

WIRE_VERSION = 2
FLAG_CLUTCH, FLAG_BUTTON, FLAG_ESTOP, FLAG_ECHO = 1, 2, 4, 8
SESSION, INDEX, SENT_US = 7, 1000, 123_456
ECHO_INDEX, ECHO_HELD_US = 999, 150


def crc32c(data: bytes) -> int:
    crc = 0xFFFF_FFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ 0x82F6_3B78 if crc & 1 else crc >> 1
    return crc ^ 0xFFFF_FFFF


def packet(kind: int, dof: int, payload: bytes, flags: int = FLAG_CLUTCH | FLAG_ECHO) -> bytes:
    echo = (ECHO_INDEX, ECHO_HELD_US) if flags & FLAG_ECHO else (0, 0)
    head = b"TLOP" + struct.pack("<BBBBQQQQI", WIRE_VERSION, kind, flags, dof,
                                 SESSION, INDEX, SENT_US, *echo)
    assert len(head) == 44
    body = head + payload
    return body + struct.pack("<I", crc32c(body))


def f64s(*v: float) -> bytes:
    return struct.pack("<%dd" % len(v), *v)


def i64s(*v: int) -> bytes:
    return struct.pack("<%dq" % len(v), *v)


SEEDS = {
    "sample_pose_6": packet(0x01, 6, f64s(1.0, 2.0, 3.0, 0.1, 0.2, 0.3)),
    "sample_force_3": packet(0x03, 3, f64s(-1.5, 0.0, 2.5)),
    "wave_6": packet(0x04, 6, f64s(*[0.5] * 6)),
    # Σu = 256.0 (256·2³² counts of 2⁻³²), −5, 0, 7, 8, 9 counts.
    "csm_sums_6": packet(0x05, 6, i64s(256 << 32, -5, 0, 7, 8, 9)),
    # U = 0..5 counts, then E = 6..11 counts.
    "wave_integral_6": packet(0x06, 6, i64s(*range(12))),
    # Tdpa (version 2): n values, then the port's one cumulative input energy.
    "tdpa_2": packet(0x07, 2, f64s(0.1, 0.2) + f64s(3.5)),
    "heartbeat_1": packet(0x08, 1, b"", flags=0),
    "estop_6": packet(0x09, 6, struct.pack("<H", 2), flags=FLAG_ESTOP | FLAG_ECHO),
    # scheme 3, protocol 1, parameter hash 0xABCDEF.
    "hello_6": packet(0x0A, 6, struct.pack("<BHQ", 3, 1, 0xAB_CDEF)),
}

if __name__ == "__main__":
    assert crc32c(b"123456789") == 0xE306_9283
    out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "seeds")
    os.makedirs(out, exist_ok=True)
    for name, data in SEEDS.items():
        with open(os.path.join(out, name), "wb") as f:
            f.write(data)
        print(f"{name}: {len(data)} bytes")
