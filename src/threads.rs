//! Thread count as an explicit argument (never the global pool).

use std::cell::UnsafeCell;
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};

use serde::Serialize;

/// How many threads a parallel kernel may use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Threads {
    /// One thread: the sequential path.
    One,
    /// This many threads in a local pool.
    N(usize),
    /// As many as the machine has cores.
    All,
}

impl Threads {
    /// From a count; 0 means all cores.
    pub fn from_count(n: usize) -> Self {
        match n {
            0 => Threads::All,
            1 => Threads::One,
            n => Threads::N(n),
        }
    }

    /// The number of threads.
    pub fn count(self) -> usize {
        match self {
            Threads::One => 1,
            Threads::N(n) => n.max(1),
            Threads::All => std::thread::available_parallelism().map_or(1, |n| n.get()),
        }
    }

    /// Runs `f` inside a local rayon pool of this size.
    pub fn install<R: Send>(self, f: impl FnOnce() -> R + Send) -> R {
        match rayon::ThreadPoolBuilder::new()
            .num_threads(self.count())
            .build()
        {
            Ok(pool) => pool.install(f),
            Err(_) => f(),
        }
    }
}

/// A crew for many short parallel rounds: the calling thread and the rayon
/// pool's other threads, kept awake between rounds. Rayon's fork-join puts an
/// idle worker to sleep within tens of µs, and waking it costs about as much
/// again; a DP stage is 100–300 µs of work with a few µs of sequential work
/// between stages, so fork-join per stage lost ≈ 20 µs a stage (perf: 16 % of
/// the 2-thread time in the scheduler). Here helpers spin (then yield) between
/// rounds and claim chunks of a round from one atomic word.
///
/// Any helper may be missing (the pool busy with other work): the calling
/// thread claims chunks too, so a round always completes, and a helper that
/// starts late joins whatever round is open. What a chunk computes does not
/// depend on which thread runs it, so results are the same for every count.
pub struct Crew {
    /// epoch (32 bits) | chunks (16) | next chunk (16).
    state: AtomicU64,
    done: AtomicUsize,
    finished: AtomicBool,
    panicked: AtomicBool,
    /// The open round's work, valid while a claimed chunk runs (see `round`).
    job: UnsafeCell<Option<JobRef>>,
}

/// A lifetime-erased `&(dyn Fn(usize) + Sync)`.
type JobRef = *const (dyn Fn(usize) + Sync + 'static);

// SAFETY: `job` is written only by the thread running `round`, while no
// chunk of the previous round is running and before the round is published
// (Release on `state`); it is read only after a successful claim of the
// current round (Acquire), which keeps the round open until that chunk is
// done. The pointee is `Sync`.
unsafe impl Sync for Crew {}

/// The most chunks a round takes.
pub const CREW_MAX_CHUNKS: usize = 0xFFFF;

impl Crew {
    /// Runs `body` with a crew of the current rayon pool's threads (just the
    /// caller if the pool has one thread or `parallel` is false).
    pub fn with<R>(parallel: bool, body: impl FnOnce(&Crew) -> R) -> R {
        let crew = Crew {
            state: AtomicU64::new(0),
            done: AtomicUsize::new(0),
            finished: AtomicBool::new(false),
            panicked: AtomicBool::new(false),
            job: UnsafeCell::new(None),
        };
        let helpers = if parallel {
            rayon::current_num_threads().saturating_sub(1)
        } else {
            0
        };
        if helpers == 0 {
            return body(&crew);
        }
        rayon::in_place_scope(|scope| {
            for _ in 0..helpers {
                scope.spawn(|_| crew.help());
            }
            // Stop the helpers however `body` ends.
            struct Finish<'a>(&'a AtomicBool);
            impl Drop for Finish<'_> {
                fn drop(&mut self) {
                    self.0.store(true, Ordering::Release);
                }
            }
            let _finish = Finish(&crew.finished);
            body(&crew)
        })
    }

    /// Runs `work(c)` for every chunk c in 0..chunks on the crew and returns
    /// when all are done.
    pub fn round(&self, chunks: usize, work: &(dyn Fn(usize) + Sync)) {
        assert!(chunks <= CREW_MAX_CHUNKS, "{chunks} chunks in one round");
        if chunks == 0 {
            return;
        }
        // SAFETY: the previous round's chunks are all done (its `round`
        // returned), so no helper reads `job`; the pointer is cleared below
        // before `work` goes out of scope.
        unsafe {
            let work: &'static (dyn Fn(usize) + Sync) = std::mem::transmute(work);
            *self.job.get() = Some(work as JobRef);
        }
        self.done.store(0, Ordering::Relaxed);
        // A panic of the previous round may have unwound past its check.
        self.panicked.store(false, Ordering::Relaxed);
        let epoch = (self.state.load(Ordering::Relaxed) >> 32) + 1;
        self.state
            .store((epoch << 32) | ((chunks as u64) << 16), Ordering::Release);
        /// Waits for every claimed chunk, also when this thread's own chunk
        /// panics: helpers may still be running `work`, which lives in the
        /// caller's frame.
        struct Close<'a>(&'a Crew, usize);
        impl Drop for Close<'_> {
            fn drop(&mut self) {
                let crew = self.0;
                // Claim what is left, so that only running chunks are waited for.
                let mut state = crew.state.load(Ordering::Acquire);
                while let Err(now) = crew.state.compare_exchange_weak(
                    state,
                    (state & !0xFFFF) | ((state >> 16) & 0xFFFF),
                    Ordering::AcqRel,
                    Ordering::Acquire,
                ) {
                    state = now;
                }
                let unclaimed =
                    ((state >> 16) & 0xFFFF) - (state & 0xFFFF).min((state >> 16) & 0xFFFF);
                let mut spins = 0u32;
                while crew.done.load(Ordering::Acquire) + (unclaimed as usize) < self.1 {
                    backoff(&mut spins);
                }
                // SAFETY: every claimed chunk is done and none is left.
                unsafe { *crew.job.get() = None };
            }
        }
        let close = Close(self, chunks);
        while self.claim_and_run() {}
        drop(close);
        // The flag is the round's: taken here, so a later round starts clean.
        if self.panicked.swap(false, Ordering::AcqRel) {
            panic!("a chunk of a crew round panicked");
        }
    }

    /// Runs `f(i, part)` on the crew for every `chunk`-long part of `data`
    /// (the last may be shorter), `i` the index of the part's first element.
    pub fn for_chunks_mut<T: Send>(
        &self,
        data: &mut [T],
        chunk: usize,
        f: impl Fn(usize, &mut [T]) + Sync,
    ) {
        assert!(chunk > 0, "chunks of 0 elements");
        let len = data.len();
        /// The buffer, shared for disjoint parts.
        struct Parts<T>(*mut T);
        // SAFETY: each part is handed to exactly one chunk (below).
        unsafe impl<T: Send> Sync for Parts<T> {}
        let parts = Parts(data.as_mut_ptr());
        let parts = &parts;
        self.round(len.div_ceil(chunk), &|c| {
            let start = c * chunk;
            let n = chunk.min(len - start);
            // SAFETY: chunk c covers start..start + n within `data`, and each
            // chunk index runs once per round, so the parts never overlap;
            // `data` is borrowed mutably for the whole round.
            let part = unsafe { std::slice::from_raw_parts_mut(parts.0.add(start), n) };
            f(start, part)
        });
    }

    /// Claims one chunk of the open round and runs it; false if none is left.
    fn claim_and_run(&self) -> bool {
        let mut state = self.state.load(Ordering::Acquire);
        loop {
            let (chunks, next) = ((state >> 16) & 0xFFFF, state & 0xFFFF);
            if next >= chunks {
                return false;
            }
            match self.state.compare_exchange_weak(
                state,
                state + 1,
                Ordering::AcqRel,
                Ordering::Acquire,
            ) {
                Ok(_) => break,
                Err(now) => state = now,
            }
        }
        /// Counts the chunk done however it ends.
        struct Done<'a>(&'a Crew);
        impl Drop for Done<'_> {
            fn drop(&mut self) {
                if std::thread::panicking() {
                    self.0.panicked.store(true, Ordering::Release);
                }
                self.0.done.fetch_add(1, Ordering::Release);
            }
        }
        let _done = Done(self);
        // SAFETY: the claim succeeded for the open round, whose `job` was set
        // before it was published and stays until this chunk is counted done.
        let work = unsafe { &*(*self.job.get()).expect("a round is open") };
        work((state & 0xFFFF) as usize);
        true
    }

    /// A helper: runs chunks until the crew is finished. A chunk that panics
    /// is counted done and flagged (the round's caller panics); the helper
    /// stays for the next rounds.
    fn help(&self) {
        let mut spins = 0u32;
        while !self.finished.load(Ordering::Acquire) {
            let ran =
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.claim_and_run()));
            if ran.unwrap_or(true) {
                spins = 0;
            } else {
                backoff(&mut spins);
            }
        }
    }
}

/// Spins for the first 2^12 waits, then yields the CPU.
fn backoff(spins: &mut u32) {
    if *spins < 4096 {
        *spins += 1;
        std::hint::spin_loop();
    } else {
        std::thread::yield_now();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rayon::prelude::*;

    /// Many short rounds: every element written once per round, by any
    /// thread count, also with more threads than cores.
    #[test]
    fn a_crew_runs_every_chunk_once_per_round() {
        for threads in [1, 2, 3] {
            let data = Threads::from_count(threads).install(|| {
                let mut data = vec![0u64; 1003];
                Crew::with(true, |crew| {
                    for round in 1..=500u64 {
                        crew.for_chunks_mut(&mut data, 64, |start, part| {
                            for (j, v) in part.iter_mut().enumerate() {
                                *v += round * (start + j) as u64;
                            }
                        });
                    }
                });
                data
            });
            let sum: u64 = (1..=500).sum();
            for (i, v) in data.iter().enumerate() {
                assert_eq!(*v, sum * i as u64, "element {i}, {threads} threads");
            }
        }
    }

    /// Crews inside parallel work on the same pool (the benchmark runs DP
    /// solves side by side): helpers that never start, or start late, leave
    /// each crew's results unchanged.
    #[test]
    fn crews_nested_in_parallel_work_complete() {
        let totals: Vec<u64> = Threads::from_count(2).install(|| {
            (0..6u64)
                .into_par_iter()
                .map(|job| {
                    let mut data = vec![job; 777];
                    Crew::with(true, |crew| {
                        for _ in 0..200 {
                            crew.for_chunks_mut(&mut data, 50, |_, part| {
                                part.iter_mut().for_each(|v| *v += 1)
                            });
                        }
                    });
                    data.iter().sum()
                })
                .collect()
        });
        for (job, total) in totals.iter().enumerate() {
            assert_eq!(*total, 777 * (job as u64 + 200), "job {job}");
        }
    }

    /// A chunk that panics, on whichever thread, ends the round with a panic
    /// instead of a hang or a use of freed work.
    #[test]
    fn a_panicking_chunk_panics_the_round() {
        for bad in [0, 5] {
            let result = Threads::from_count(2).install(|| {
                std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    let mut data = vec![0u8; 640];
                    Crew::with(true, |crew| {
                        crew.for_chunks_mut(&mut data, 64, |start, _| {
                            assert!(start != bad * 64, "chunk {bad} fails");
                        })
                    })
                }))
            });
            assert!(result.is_err(), "chunk {bad}");
        }
    }

    /// After a round that panicked (and was caught), the next round of the
    /// same crew runs every chunk and does not panic.
    #[test]
    fn a_round_after_a_panicked_one_runs_clean() {
        let data = Threads::from_count(2).install(|| {
            let mut data = vec![0u32; 640];
            Crew::with(true, |crew| {
                let failed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    crew.round(10, &|c| assert!(c != 3, "chunk 3 fails"))
                }));
                assert!(failed.is_err());
                crew.for_chunks_mut(&mut data, 64, |start, part| {
                    for (j, v) in part.iter_mut().enumerate() {
                        *v = (start + j) as u32;
                    }
                });
            });
            data
        });
        assert!(data.iter().enumerate().all(|(i, &v)| v == i as u32));
    }
}
