//! The one worker pool, shared by `eval`, `check` and `bench`: scoped threads pulling items from
//! one queue in order, each worker keeping its own state across items (its environment, GL
//! context and policy), results handed to the calling thread as they finish. Plain threads rather
//! than rayon: a worker must keep its GL context and environment across the episodes of a task,
//! which work stealing would not guarantee.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;

/// Where a worker takes its next item from.
pub trait Queue<I>: Sync {
    /// The next item for worker `worker`, or `None` when there is none left.
    fn next(&self, worker: usize) -> Option<I>;
}

/// Items in the order given, whichever worker asks.
struct InOrder<T>(Mutex<T>);

impl<I, T: Iterator<Item = I> + Send> Queue<I> for InOrder<T> {
    fn next(&self, _: usize) -> Option<I> {
        // A worker that panicked while holding the queue leaves the rest to the others.
        self.0.lock().map_or(None, |mut q| q.next())
    }
}

/// Runs `work(state, item)` for every item on `jobs` threads (at least one), where each worker's
/// `state` is made by `init(worker)`. `sink` sees every result on the calling thread; an error
/// from it stops the pool and is returned. Once `stop(result)` is true for a result, no worker
/// takes another item (the items already taken still finish and reach `sink`).
pub fn run<I, S, R, E>(
    jobs: usize,
    items: impl IntoIterator<Item = I, IntoIter: Send>,
    init: impl Fn(usize) -> S + Sync,
    work: impl Fn(&mut S, I) -> R + Sync,
    stop: impl Fn(&R) -> bool + Sync,
    sink: impl FnMut(R) -> Result<(), E>,
) -> Result<(), E>
where
    I: Send,
    R: Send,
{
    run_from(jobs, &InOrder(Mutex::new(items.into_iter())), init, work, stop, sink)
}

/// [`run`], each worker taking its items from `queue`.
pub fn run_from<I, S, R, E>(
    jobs: usize,
    queue: &impl Queue<I>,
    init: impl Fn(usize) -> S + Sync,
    work: impl Fn(&mut S, I) -> R + Sync,
    stop: impl Fn(&R) -> bool + Sync,
    mut sink: impl FnMut(R) -> Result<(), E>,
) -> Result<(), E>
where
    I: Send,
    R: Send,
{
    let stopped = AtomicBool::new(false);
    let (tx, rx) = mpsc::channel::<R>();
    std::thread::scope(|scope| {
        let mut workers = Vec::new();
        for worker in 0..jobs.max(1) {
            let tx = tx.clone();
            let (stopped, init, work, stop) = (&stopped, &init, &work, &stop);
            workers.push(scope.spawn(move || {
                crate::observe::gl::set_worker(worker);
                let mut state = init(worker);
                loop {
                    if stopped.load(Ordering::Relaxed) {
                        break;
                    }
                    let Some(item) = queue.next(worker) else { break };
                    let result = work(&mut state, item);
                    // Set here, not when the result is consumed, so no worker starts another item.
                    if stop(&result) {
                        stopped.store(true, Ordering::Relaxed);
                    }
                    if tx.send(result).is_err() {
                        break;
                    }
                }
            }));
        }
        drop(tx);
        let mut outcome = Ok(());
        for result in rx {
            if let Err(e) = sink(result) {
                stopped.store(true, Ordering::Relaxed);
                outcome = Err(e);
                break;
            }
        }
        // Joined here rather than left to the scope: its implicit join returns once the workers'
        // closures end, before their threads' thread-local destructors have run (rust-lang/rust
        // #116179); an explicit join waits for them. One of them frees libglvnd's EGL thread
        // state, and a process exiting meanwhile freed it twice ("double free or corruption"
        // after a finished `collect`; the same race as gfx-rs/wgpu#4285).
        for w in workers {
            if let Err(panic) = w.join() {
                std::panic::resume_unwind(panic);
            }
        }
        outcome
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_item_is_done_once_with_per_worker_state() {
        let mut seen = Vec::new();
        run(
            3,
            0..100,
            |w| (w, 0usize),
            |s, i| {
                s.1 += 1;
                (i, s.0)
            },
            |_| false,
            |(i, _)| -> Result<(), ()> {
                seen.push(i);
                Ok(())
            },
        )
        .unwrap();
        seen.sort();
        assert_eq!(seen, (0..100).collect::<Vec<_>>());
    }

    #[test]
    fn a_stop_result_ends_the_queue_and_a_sink_error_is_returned() {
        let mut n = 0;
        run(
            1,
            0..100,
            |_| (),
            |_, i| i,
            |i| *i == 4,
            |_| -> Result<(), ()> {
                n += 1;
                Ok(())
            },
        )
        .unwrap();
        assert_eq!(n, 5);
        assert_eq!(run(2, 0..10, |_| (), |_, i| i, |_| false, |i| if i == 3 { Err(i) } else { Ok(()) }), Err(3));
    }

    #[test]
    fn the_workers_thread_locals_are_torn_down_when_the_pool_returns() {
        // As libglvnd's EGL thread state is: a destructor that runs as the thread exits, slowly.
        static TORN_DOWN: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        struct Teardown;
        impl Drop for Teardown {
            fn drop(&mut self) {
                std::thread::sleep(std::time::Duration::from_millis(50));
                TORN_DOWN.fetch_add(1, Ordering::SeqCst);
            }
        }
        thread_local! { static STATE: Teardown = const { Teardown }; }
        run(3, 0..3, |_| STATE.with(|_| ()), |_, i| i, |_| false, |_| -> Result<(), ()> { Ok(()) }).unwrap();
        assert_eq!(TORN_DOWN.load(Ordering::SeqCst), 3);
    }
}
