//! Running a request's scenarios on all cores, and telling the user how far it got.
//!
//! Every scenario is an independent job: its own rig, seeds and output folder, so a
//! run computes and writes the same bytes whichever thread runs it and whatever
//! else runs beside it. [`try_map`] hands the jobs to `jobs` scoped threads
//! through one shared counter (a work queue over a fixed order: the costliest
//! first, so that no long run starts last) and returns the results in request
//! order; the comparison table is built from them, so its rows are in request
//! order too. Nothing is shared between jobs but the counter and the results.

use std::io::{IsTerminal, Write};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

/// The worker count for `requested` (0: the machine's available parallelism).
pub fn jobs(requested: usize) -> usize {
    if requested > 0 {
        requested
    } else {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    }
}

/// Runs `f(i, &items[i])` for every item on up to `jobs` threads (0: all cores),
/// starting them in the order of `cost` (highest first; ties in request order),
/// and returns the results in request order. The first error (lowest index among
/// the jobs that ran) is returned once the running jobs end; no new job starts
/// after an error.
pub fn try_map<T, R, E, F>(
    items: &[T],
    jobs: usize,
    cost: impl Fn(&T) -> f64,
    f: F,
) -> Result<Vec<R>, E>
where
    T: Sync,
    R: Send,
    E: Send,
    F: Fn(usize, &T) -> Result<R, E> + Sync,
{
    let mut order: Vec<usize> = (0..items.len()).collect();
    order.sort_by(|&a, &b| cost(&items[b]).total_cmp(&cost(&items[a])).then(a.cmp(&b)));
    let results: Mutex<Vec<Option<Result<R, E>>>> =
        Mutex::new((0..items.len()).map(|_| None).collect());
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let work = || {
        loop {
            if failed.load(Ordering::Relaxed) {
                break;
            }
            let n = next.fetch_add(1, Ordering::Relaxed);
            let Some(&i) = order.get(n) else { break };
            let r = f(i, &items[i]);
            if r.is_err() {
                failed.store(true, Ordering::Relaxed);
            }
            results.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(r);
        }
    };
    let threads = self::jobs(jobs).min(items.len()).max(1);
    if threads == 1 {
        work();
    } else {
        std::thread::scope(|s| {
            for _ in 0..threads {
                s.spawn(work);
            }
        });
    }
    let results = results.into_inner().unwrap_or_else(|e| e.into_inner());
    let mut out = Vec::with_capacity(items.len());
    let mut first_err = None;
    for r in results {
        match r {
            Some(Ok(v)) => out.push(v),
            Some(Err(e)) => {
                first_err = Some(e);
                break;
            }
            None => {}
        }
    }
    match first_err {
        Some(e) => Err(e),
        None => Ok(out),
    }
}

/// A progress bar on stderr for many runs: redrawn in place on a terminal
/// (`[#####.....] 12/40 runs  9.8 s, about 23 s left`), one line about every
/// 10 % otherwise (a log file gets no carriage returns).
#[derive(Debug)]
pub struct Bar {
    total: usize,
    done: AtomicUsize,
    start: Instant,
    tty: bool,
    lock: Mutex<()>,
}

impl Bar {
    /// A bar over `total` runs, starting now.
    pub fn new(total: usize) -> Self {
        Bar {
            total,
            done: AtomicUsize::new(0),
            start: Instant::now(),
            tty: std::io::stderr().is_terminal(),
            lock: Mutex::new(()),
        }
    }

    /// One more run finished.
    pub fn tick(&self) {
        let _g = self.lock.lock().unwrap_or_else(|e| e.into_inner());
        let done = self.done.fetch_add(1, Ordering::Relaxed) + 1;
        let elapsed = self.start.elapsed().as_secs_f64();
        let left = elapsed / done as f64 * (self.total - done) as f64;
        let mut err = std::io::stderr().lock();
        if self.tty {
            const WIDTH: usize = 30;
            let filled = WIDTH * done / self.total.max(1);
            let _ = write!(
                err,
                "\r[{}{}] {done}/{} runs  {elapsed:.1} s, about {left:.0} s left ",
                "#".repeat(filled),
                ".".repeat(WIDTH - filled),
                self.total
            );
            if done == self.total {
                let _ = writeln!(err);
            }
            let _ = err.flush();
        } else {
            let tenth = |d: usize| d * 10 / self.total.max(1);
            if done == self.total || tenth(done) != tenth(done - 1) {
                let _ = writeln!(
                    err,
                    "  {done}/{} runs done, {elapsed:.1} s, about {left:.0} s left",
                    self.total
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn try_map_returns_results_in_request_order_whatever_the_thread_count() {
        let items: Vec<u64> = (0..37).collect();
        for jobs in [1, 2, 5] {
            let r: Vec<u64> = try_map(
                &items,
                jobs,
                |&x| (x % 7) as f64,
                |i, &x| {
                    assert_eq!(i as u64, x);
                    Ok::<_, ()>(x * x)
                },
            )
            .unwrap();
            assert_eq!(
                r,
                items.iter().map(|x| x * x).collect::<Vec<_>>(),
                "jobs {jobs}"
            );
        }
    }

    #[test]
    fn try_map_reports_the_first_failing_job_in_request_order() {
        let items: Vec<u64> = (0..10).collect();
        let r = try_map(
            &items,
            1,
            |_| 0.0,
            |_, &x| if x >= 4 { Err(x) } else { Ok(x) },
        );
        assert_eq!(r, Err(4));
    }
}
