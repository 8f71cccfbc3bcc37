//! The clock the deadlines run on: the wall clock with the stretches cut out in which this
//! node's loop did not run at all — the process stopped (Ctrl-Z, `SIGSTOP`, a frozen cgroup)
//! or the machine suspended.
//!
//! A deadline says "the others are not answering". A node that was itself stopped for a
//! minute has no grounds to say that of anyone when it wakes: everything it waited for may
//! have been stopped with it (Ctrl-Z stops the launcher's whole process group; the in-process
//! runs share one process). So a stop must not count.
//!
//! How a stop is seen: a node's loop wakes at least every [`LoopTiming::tick`]
//! (`crate::LoopTiming`); the transport calls [`woke`] each time it does. A gap between two
//! wakes longer than [`STOPPED`] is counted as stopped time, less the tick the loop may
//! legitimately have waited. Each node's loop runs on its own thread, so the count is kept
//! per thread: one stop seen by eight in-process nodes is one stop to each of them, not eight.
//!
//! Architecture Invariant: every deadline a node keeps (the world's, a navigator's wait for
//! reports, tuples or a demonstration, the drain) is measured with [`Instant`], never with
//! `std::time::Instant`. Rates and timings reported in results stay on the wall clock.

use std::cell::Cell;
use std::time::Duration;

/// A gap between two wakes of a loop longer than this is time the loop was stopped. Far
/// above a tick (50 ms by default) and a step's work; far below a deadline (10 s).
pub const STOPPED: Duration = Duration::from_secs(1);

thread_local! {
    /// (the last wake of this thread's loop, the stopped time counted so far)
    static CLOCK: Cell<(Option<std::time::Instant>, Duration)> =
        const { Cell::new((None, Duration::ZERO)) };
}

/// Called by a transport as its loop begins: the time before it (another run on this
/// thread, the node's set-up) is not a gap of this loop.
pub fn began() {
    CLOCK.with(|c| c.set((Some(std::time::Instant::now()), c.get().1)));
}

/// Called by a transport each time its loop wakes; `tick` is the longest it blocks.
pub fn woke(tick: Duration) {
    woke_at(std::time::Instant::now(), tick);
}

fn woke_at(now: std::time::Instant, tick: Duration) {
    CLOCK.with(|c| {
        let (last, mut stopped) = c.get();
        if let Some(last) = last {
            let gap = now.saturating_duration_since(last);
            if gap > STOPPED + tick {
                stopped += gap - tick;
            }
        }
        c.set((Some(now), stopped));
    });
}

fn stopped() -> Duration {
    CLOCK.with(|c| c.get().1)
}

/// A moment on this thread's awake clock.
#[derive(Clone, Copy, Debug)]
pub struct Instant {
    wall: std::time::Instant,
    stopped: Duration,
}

impl Instant {
    pub fn now() -> Self {
        Instant {
            wall: std::time::Instant::now(),
            stopped: stopped(),
        }
    }

    /// The time since this moment that the thread's loop was awake.
    pub fn elapsed(&self) -> Duration {
        let lost = stopped().saturating_sub(self.stopped);
        self.wall.elapsed().saturating_sub(lost)
    }
}

impl std::ops::Sub<Duration> for Instant {
    type Output = Instant;
    fn sub(self, d: Duration) -> Instant {
        Instant {
            wall: self.wall - d,
            stopped: self.stopped,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stop_between_two_wakes_is_not_counted_and_ticks_are() {
        let tick = Duration::from_millis(50);
        // a fresh thread, so that the counts of other tests do not mix in
        std::thread::spawn(move || {
            let t0 = std::time::Instant::now() - Duration::from_secs(60);
            woke_at(t0, tick);
            let since = Instant {
                wall: t0,
                stopped: stopped(),
            };
            // ticks and a slow step: awake
            woke_at(t0 + Duration::from_millis(50), tick);
            woke_at(t0 + Duration::from_millis(900), tick);
            assert_eq!(stopped(), Duration::ZERO);
            // 30 s without a wake: stopped, less the one tick it may have waited
            woke_at(t0 + Duration::from_millis(30_900), tick);
            assert_eq!(stopped(), Duration::from_millis(29_950));
            let e = since.elapsed();
            assert!(
                e >= Duration::from_secs(30) && e < Duration::from_secs(31),
                "{e:?}"
            );
            // a moment taken after the stop does not lose it again
            assert!(Instant::now().elapsed() < Duration::from_secs(1));
        })
        .join()
        .unwrap();
    }
}
