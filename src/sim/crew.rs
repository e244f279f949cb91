//! One helper thread for the short, frequent parallel sections of a step (internal to
//! `sim`: [`super::schedule`] is its only user, and holds its only `unsafe` call).
//!
//! rayon's idle threads go to sleep soon after their last job, and waking one can cost more
//! than a small team's whole parallel section. A [`Crew`] keeps one helper thread that waits
//! for work by spinning (with `spin_loop` hints, yielding now and then) for up to
//! [`SPIN_FOR`] after its last job, then parks: a hand-off to a spinning helper costs far
//! less than waking a sleeping thread. The price is a second core kept busy while a run goes
//! on. (What it saves: PERFORMANCE.md.)
//!
//! [`Crew::join`] is rayon's `join` with that helper: `a` runs on the calling thread, `b` on
//! the helper, or on the caller if the helper has not taken it by the time `a` is done. So
//! nothing waits for a helper that is late, descheduled or parked. [`Crew::spawn`] starts a
//! background job on the helper and returns at once; the helper takes a join's work again
//! when the job is done, and [`Crew::wait`] waits for it (or runs it, if not yet started).

use std::cell::UnsafeCell;
use std::panic::{self, AssertUnwindSafe};
use std::sync::Arc;
use std::sync::atomic::{AtomicU32, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

/// How long the helper spins for the next job before it parks.
pub(crate) const SPIN_FOR: Duration = Duration::from_millis(1);

/// How long the helper spins between yields of its core (to any other thread that wants it).
const YIELD_EVERY: Duration = Duration::from_micros(20);

const EMPTY: u32 = 0;
const READY: u32 = 1;
const RUNNING: u32 = 2;
const DONE: u32 = 3;
const EXIT: u32 = 4;

/// A job for the helper: a closure on the stack of the thread in [`Crew::join`], which does
/// not return before the job is done or revoked.
type Job = *mut (dyn FnMut() + Send + 'static);

struct Slot {
    state: AtomicU32,
    /// Written by the joining thread before it publishes READY; read by whoever moves the
    /// state from READY to RUNNING.
    job: UnsafeCell<Option<Job>>,
}

// The job pointer is only dereferenced by the thread that claimed it (READY -> RUNNING),
// while the joining thread waits; the closure behind it is Send.
unsafe impl Sync for Slot {}
unsafe impl Send for Slot {}

/// The helper's two mailboxes: the second half of a join, and a background job.
struct Shared {
    fore: Slot,
    back: Slot,
    /// A background job's panic, for [`Crew::wait`] to resume.
    panic: std::sync::Mutex<Option<Box<dyn std::any::Any + Send>>>,
}

/// The calling thread and one spinning helper.
pub struct Crew {
    shared: Arc<Shared>,
    helper: Option<std::thread::JoinHandle<()>>,
    /// The background job started and not yet waited for (its closure, on the heap, is what
    /// the back slot points to).
    background: Option<Box<dyn FnMut() + Send + 'static>>,
}

impl Crew {
    /// Starts the helper thread.
    pub fn new() -> std::io::Result<Self> {
        let slot = || Slot {
            state: AtomicU32::new(EMPTY),
            job: UnsafeCell::new(None),
        };
        let shared = Arc::new(Shared {
            fore: slot(),
            back: slot(),
            panic: std::sync::Mutex::new(None),
        });
        let theirs = shared.clone();
        let helper = std::thread::Builder::new()
            .name("gamenav-helper".into())
            .spawn(move || help(&theirs))?;
        Ok(Self {
            shared,
            helper: Some(helper),
            background: None,
        })
    }

    /// Starts `job` on the helper, after waiting for the previous background job, and
    /// returns at once. While it runs, joins run on the calling thread alone (`map_chunks`
    /// shares out what is left when the helper comes free).
    ///
    /// # Safety
    ///
    /// `job` may borrow data that does not outlive the crew: the caller must call
    /// [`Crew::wait`] before any of it is dropped, moved or used mutably elsewhere, on
    /// every path (the crew's own drop waits too, but may come too late for that).
    pub unsafe fn spawn<'a>(&mut self, job: impl FnOnce() + Send + 'a) {
        self.wait();
        let shared = self.shared.clone();
        let mut job = Some(job);
        let wrapper: Box<dyn FnMut() + Send + 'a> = Box::new(move || {
            if let Some(job) = job.take()
                && let Err(p) = panic::catch_unwind(AssertUnwindSafe(job))
            {
                *shared.panic.lock().unwrap_or_else(|e| e.into_inner()) = Some(p);
            }
        });
        // SAFETY: only the lifetime is erased; the caller keeps the borrowed data alive
        // until `wait`, which returns only once the job is done or run here.
        let mut wrapper: Box<dyn FnMut() + Send + 'static> =
            unsafe { std::mem::transmute(wrapper) };
        let ptr: Job = &mut *wrapper;
        // SAFETY: the back slot is EMPTY (waited above), so nobody reads its job.
        unsafe { *self.shared.back.job.get() = Some(ptr) };
        self.background = Some(wrapper);
        self.shared.back.state.store(READY, Ordering::Release);
        if let Some(h) = &self.helper {
            h.thread().unpark();
        }
    }

    /// Waits for the background job like [`Crew::wait`], but keeps a panic of it to
    /// itself (for drops while unwinding; an unstarted job is then dropped unrun).
    pub fn settle(&mut self) {
        if self.background.is_some() {
            drop(Finish(&self.shared.back));
            self.background = None;
        }
    }

    /// Waits for the background job (running it here if the helper has not started it);
    /// resumes its panic, if it panicked.
    pub fn wait(&mut self) {
        if self.background.is_none() {
            return;
        }
        self.settle();
        let p = self
            .shared
            .panic
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .take();
        if let Some(p) = p {
            panic::resume_unwind(p);
        }
    }

    /// Runs `a` here and `b` on the helper (or here, after `a`, if the helper has not
    /// started it by then); returns both results. A panic in either is resumed here, after
    /// both are finished or `b` is dropped unstarted.
    pub fn join<A, B, RA, RB>(&mut self, a: A, b: B) -> (RA, RB)
    where
        A: FnOnce() -> RA,
        B: FnOnce() -> RB + Send,
        RB: Send,
    {
        let mut b = Some(b);
        let mut rb: Option<std::thread::Result<RB>> = None;
        let mut job = || {
            if let Some(b) = b.take() {
                rb = Some(panic::catch_unwind(AssertUnwindSafe(b)));
            }
        };
        let short: *mut (dyn FnMut() + Send + '_) = &mut job;
        // SAFETY: only the lifetime is erased. The closure outlives every use of the
        // pointer: `Finish` (also run when `a` panics) returns only once the job is done,
        // or revoked before anyone started it, and the slot is emptied then.
        let long: Job = unsafe { std::mem::transmute(short) };
        let slot = &self.shared.fore;
        // SAFETY: the slot is EMPTY (joins do not nest: `&mut self`), so nobody reads `job`.
        unsafe { *slot.job.get() = Some(long) };
        slot.state.store(READY, Ordering::Release);
        if let Some(h) = &self.helper {
            h.thread().unpark();
        }
        let finish = Finish(slot);
        let ra = a();
        drop(finish);
        match rb {
            Some(Ok(rb)) => (ra, rb),
            Some(Err(p)) => panic::resume_unwind(p),
            None => unreachable!("a finished join ran its job"),
        }
    }

    /// `f` over the chunks `0..chunk, chunk..2 chunk, ..` of `0..items`, shared between
    /// the two threads as they come free; the results in chunk order.
    pub fn map_chunks<T, F>(&mut self, items: usize, chunk: usize, f: F) -> Vec<T>
    where
        T: Send,
        F: Fn(std::ops::Range<usize>) -> T + Sync,
    {
        let chunk = chunk.max(1);
        let chunks = items.div_ceil(chunk);
        let next = AtomicUsize::new(0);
        let work = || {
            let mut done = Vec::new();
            loop {
                let c = next.fetch_add(1, Ordering::Relaxed);
                if c >= chunks {
                    return done;
                }
                done.push((c, f(c * chunk..((c + 1) * chunk).min(items))));
            }
        };
        let (mine, theirs) = self.join(work, work);
        let mut all: Vec<(usize, T)> = mine.into_iter().chain(theirs).collect();
        all.sort_unstable_by_key(|(c, _)| *c);
        all.into_iter().map(|(_, t)| t).collect()
    }
}

/// Completes a join: runs the job here if the helper has not claimed it, or waits for the
/// helper to finish it; when unwinding, an unclaimed job is revoked instead.
struct Finish<'a>(&'a Slot);

impl Drop for Finish<'_> {
    fn drop(&mut self) {
        let slot = self.0;
        let claimed = slot
            .state
            .compare_exchange(READY, RUNNING, Ordering::Acquire, Ordering::Acquire)
            .is_err();
        if !claimed {
            if !std::thread::panicking() {
                // SAFETY: we moved READY -> RUNNING, so the job is ours and still alive.
                if let Some(job) = unsafe { *slot.job.get() } {
                    unsafe { (*job)() };
                }
            }
        } else {
            let mut spins = 0u32;
            while slot.state.load(Ordering::Acquire) != DONE {
                spins = spins.wrapping_add(1);
                if spins.is_multiple_of(4096) {
                    std::thread::yield_now();
                } else {
                    std::hint::spin_loop();
                }
            }
        }
        // SAFETY: nobody holds the job any more.
        unsafe { *slot.job.get() = None };
        slot.state.store(EMPTY, Ordering::Release);
    }
}

impl Drop for Crew {
    fn drop(&mut self) {
        self.settle();
        // EXIT goes in the back slot: the helper looks there first.
        self.shared.back.state.store(EXIT, Ordering::Release);
        if let Some(h) = self.helper.take() {
            h.thread().unpark();
            let _ = h.join();
        }
    }
}

/// The helper's loop: wait for a job (spinning, then parked), run it, say so. A background
/// job goes before a join's half.
fn help(shared: &Shared) {
    loop {
        let mut idle = Instant::now();
        let mut since_yield = idle;
        let mut spins = 0u32;
        let slot = loop {
            match shared.back.state.load(Ordering::Acquire) {
                READY => break &shared.back,
                EXIT => return,
                _ => {}
            }
            if shared.fore.state.load(Ordering::Acquire) == READY {
                break &shared.fore;
            }
            std::hint::spin_loop();
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(256) {
                let now = Instant::now();
                if now - idle > SPIN_FOR {
                    std::thread::park_timeout(Duration::from_millis(100));
                    idle = Instant::now();
                    since_yield = idle;
                } else if now - since_yield > YIELD_EVERY {
                    std::thread::yield_now();
                    since_yield = Instant::now();
                }
            }
        };
        if slot
            .state
            .compare_exchange(READY, RUNNING, Ordering::Acquire, Ordering::Relaxed)
            .is_err()
        {
            // The thread that posted it took it back.
            continue;
        }
        // SAFETY: we moved READY -> RUNNING: the posting thread waits for DONE and keeps
        // the closure alive until then. The closure catches its own panics.
        if let Some(job) = unsafe { *slot.job.get() } {
            unsafe { (*job)() };
        }
        slot.state.store(DONE, Ordering::Release);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn join_returns_both_results_in_order() {
        let mut crew = Crew::new().unwrap();
        for k in 0..2000u64 {
            let (a, b) = crew.join(|| k * 2, || k * 3);
            assert_eq!((a, b), (k * 2, k * 3));
        }
    }

    #[test]
    fn map_chunks_covers_every_item_once_in_order() {
        let mut crew = Crew::new().unwrap();
        for items in [0, 1, 7, 64, 1000, 1001] {
            let parts = crew.map_chunks(items, 16, |r| r.collect::<Vec<_>>());
            let flat: Vec<usize> = parts.into_iter().flatten().collect();
            assert_eq!(flat, (0..items).collect::<Vec<_>>());
        }
    }

    #[test]
    fn a_late_helper_does_not_block_the_join() {
        let mut crew = Crew::new().unwrap();
        // Let the helper park, then join at once: the caller runs b itself if need be.
        std::thread::sleep(SPIN_FOR * 3);
        let (a, b) = crew.join(|| 1, || 2);
        assert_eq!((a, b), (1, 2));
    }

    #[test]
    fn panics_reach_the_caller_and_the_crew_survives() {
        let mut crew = Crew::new().unwrap();
        let r = panic::catch_unwind(AssertUnwindSafe(|| crew.join(|| 1, || panic!("in b"))));
        assert!(r.is_err());
        let r = panic::catch_unwind(AssertUnwindSafe(|| {
            crew.join(
                || panic!("in a"),
                || std::thread::sleep(Duration::from_millis(5)),
            )
        }));
        assert!(r.is_err());
        assert_eq!(crew.join(|| 3, || 4), (3, 4));
    }

    #[test]
    fn background_jobs_run_in_order_beside_joins() {
        let mut crew = Crew::new().unwrap();
        let log = std::sync::Mutex::new(Vec::new());
        let log = &log;
        let mut total = 0;
        for k in 0..500u64 {
            // SAFETY: `log` outlives the crew's last wait below.
            unsafe { crew.spawn(move || log.lock().unwrap().push(k)) };
            // Shared work while the background job may still run.
            total += crew
                .map_chunks(100, 7, |r| r.len())
                .into_iter()
                .sum::<usize>();
        }
        crew.wait();
        assert_eq!(total, 500 * 100);
        assert_eq!(*log.lock().unwrap(), (0..500).collect::<Vec<_>>());
    }

    #[test]
    fn a_background_panic_reaches_wait() {
        let mut crew = Crew::new().unwrap();
        // SAFETY: the job borrows nothing.
        unsafe { crew.spawn(|| panic!("in the background")) };
        let r = panic::catch_unwind(AssertUnwindSafe(|| crew.wait()));
        assert!(r.is_err());
        assert_eq!(crew.join(|| 5, || 6), (5, 6));
    }

    #[test]
    fn borrowed_data_is_shared_and_written() {
        let mut crew = Crew::new().unwrap();
        let data: Vec<u64> = (0..10_000).collect();
        let mut out = [0u64; 2];
        let (left, right) = out.split_at_mut(1);
        crew.join(
            || left[0] = data[..5000].iter().sum(),
            || right[0] = data[5000..].iter().sum(),
        );
        assert_eq!(out[0] + out[1], data.iter().sum::<u64>());
    }
}
