//! Test-only support for the emulator tests: datagrams that carry their index,
//! and a driver that sends them at a fixed spacing and polls every delivery at
//! exactly its due time.
#![allow(dead_code)]

use proptest::prelude::*;
use std::time::Duration;
use teleop_net::emulator::{DelayDistribution, LinkEmulator};

/// One delivery: index written in the first 8 bytes, delivery time, payload.
#[derive(Debug, Clone, PartialEq)]
pub struct Delivery {
    pub index: u64,
    pub at: Duration,
    pub bytes: Vec<u8>,
}

pub fn payload(i: u64, len: usize) -> Vec<u8> {
    let mut p = vec![0u8; len.max(8)];
    p[..8].copy_from_slice(&i.to_le_bytes());
    for (k, b) in p.iter_mut().enumerate().skip(8) {
        *b = k as u8;
    }
    p
}

pub fn drain_until(link: &mut LinkEmulator, until: Option<Duration>, out: &mut Vec<Delivery>) {
    let mut buf = [0u8; 1500];
    while let Some(e) = link.next_event(Duration::ZERO) {
        if until.is_some_and(|u| e > u) {
            break;
        }
        let n = link
            .poll(e, &mut buf)
            .expect("next_event promised a datagram");
        out.push(Delivery {
            index: u64::from_le_bytes(buf[..8].try_into().unwrap()),
            at: e,
            bytes: buf[..n].to_vec(),
        });
    }
}

/// Sends `n` datagrams of `len` bytes, datagram i at `i·dt`, polling every delivery
/// at exactly its due time; returns all deliveries in delivery order.
pub fn run(link: &mut LinkEmulator, n: u64, dt: Duration, len: usize) -> Vec<Delivery> {
    let mut out = Vec::new();
    for i in 0..n {
        let t = dt * i as u32;
        drain_until(link, Some(t), &mut out);
        link.send(t, &payload(i, len));
    }
    drain_until(link, None, &mut out);
    out
}

/// Any of the jittered delay laws.
pub fn distribution() -> impl Strategy<Value = DelayDistribution> {
    prop_oneof![
        Just(DelayDistribution::Uniform),
        Just(DelayDistribution::Normal),
        Just(DelayDistribution::Pareto),
        Just(DelayDistribution::ParetoNormal),
    ]
}
