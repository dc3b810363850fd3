//! The link emulator allocates nothing at steady state: after construction and a
//! warm-up, send + poll under a fully impaired profile with a rate limit, blackouts,
//! trace replay and queue overflow runs with zero heap allocations.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use teleop_net::emulator::{Blackout, LinkConfig, LinkEmulator, RateConfig, TraceConfig, TraceEnd};

/// Counts allocations and reallocations made by threads that switched counting on
/// (so the test harness's own threads do not disturb the count).
struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn note_allocation() {
    if COUNTING.with(Cell::get) {
        note_allocation();
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note_allocation();
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System` through `alloc`/`realloc` above.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note_allocation();
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn drive(link: &mut LinkEmulator, from: u64, to: u64) -> u64 {
    let packet = [0xa5u8; 100];
    let mut out = [0u8; 1500];
    let mut delivered = 0;
    for i in from..to {
        let t = Duration::from_micros(50) * i as u32;
        link.send(t, &packet);
        while let Some(n) = link.poll(t, &mut out) {
            assert_eq!(n, 100);
            delivered += 1;
        }
    }
    delivered
}

#[test]
fn send_and_poll_allocate_nothing_at_steady_state() {
    let mut impaired = LinkConfig::profile("lossy-ci").unwrap();
    impaired.rate = Some(RateConfig {
        bytes_per_s: 1.5e6,
        queue_bytes: 30_000,
    });
    impaired.blackouts = vec![Blackout {
        start_s: 3.0,
        end_s: 3.5,
    }];
    impaired.queue_capacity = 256;
    let mut traced = LinkConfig::profile("mobile-bad").unwrap();
    traced.trace = Some(TraceConfig::inline(
        "t_s,delay_ms,lost\n0,30,0\n1,80,0.2\n2,40,1\n",
        TraceEnd::Loop,
    ));
    for config in [impaired, traced] {
        let mut link = LinkEmulator::new(config, 99).unwrap();
        let warm = drive(&mut link, 0, 20_000);
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        COUNTING.with(|c| c.set(true));
        let delivered = drive(&mut link, 20_000, 220_000);
        COUNTING.with(|c| c.set(false));
        let after = ALLOCATIONS.load(Ordering::Relaxed);
        assert!(
            warm > 0 && delivered > 5_000,
            "link carried traffic: {warm}, {delivered}"
        );
        assert!(link.stats().lost.queue_overflow > 0 || link.stats().lost.trace > 0);
        assert_eq!(after - before, 0, "allocations during 200 k send+poll");
    }
}
