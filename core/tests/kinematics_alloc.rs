//! The kinematics allocate nothing: FK, FK+Jacobian and IK (all solutions) of the
//! CRS A465, checked with a counting global allocator.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};
use teleop_core::kinematics::crs::Crs;

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // Only allocations of the thread under test count: the test harness's own
    // threads allocate at times of their choosing.
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.with(Cell::get) {
            ALLOCS.fetch_add(1, Ordering::SeqCst);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn crs_fk_jacobian_and_ik_allocate_nothing() {
    let crs = Crs::default();
    let q = [0.3, 0.4, -0.2, 0.5, 0.7, -0.6];
    let target = crs.fk(&q);
    COUNTING.with(|c| c.set(true));
    let before = ALLOCS.load(Ordering::SeqCst);
    let mut acc = 0.0;
    for k in 0..1000 {
        let mut qq = q;
        qq[0] += k as f64 * 1e-4;
        let (p, j) = crs.fk_jacobian(&qq);
        acc += p.translation.vector.x + j[(0, 0)];
        let sols = crs.ik(&target, Some(&qq)).unwrap();
        acc += sols.as_slice()[0].q[0];
        acc += crs.ik_least_motion(&target, &qq).unwrap()[1];
    }
    let after = ALLOCS.load(Ordering::SeqCst);
    // The counter does see this thread's allocations.
    let probe = std::hint::black_box(vec![1u8; 16]);
    let probed = ALLOCS.load(Ordering::SeqCst);
    COUNTING.with(|c| c.set(false));
    assert_eq!(probe.len(), 16);
    assert!(
        probed > after,
        "the counting allocator missed an allocation"
    );
    assert!(acc.is_finite());
    assert_eq!(
        after - before,
        0,
        "kinematics allocated {} times",
        after - before
    );
}
