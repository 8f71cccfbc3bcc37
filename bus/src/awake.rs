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
//! (`crate::LoopTiming`); the transport calls [`woke`] each time it does, and the node reads
//! the clock for its deadlines between wakes. A gap between two reads (wakes included) longer
//! than [`STOPPED`] is counted as stopped time, less the tick the loop may legitimately have
//! waited and less the CPU time the thread spent in it: a node busy for a second between two
//! reads (a flood of frames to verify, a long step) was working, not stopped, and that time
//! counts against its deadlines like any other (issue 29: a flood kept the world inside its
//! receive loop, and the whole stretch was forgiven as if the world had been stopped). Time
//! the thread was runnable but given no CPU (a starved machine) is left out with the stops.
//! The thread's CPU clock is a system call, so it is read at most every [`CPU_EVERY`] and at
//! each long gap, never per read. The count is kept per thread: a node's loop runs on a thread
//! of its own (a process's, or one of `runtime.in_process_threads`), or shares one with the
//! other nodes driven in turns (`memory::run_in_turns`), which then read one clock; either way
//! one stop seen by eight in-process nodes counts once against each of their deadlines, not
//! eight times.
//!
//! Architecture Invariant: every deadline a node keeps (the world's, a navigator's wait for
//! reports, tuples or a demonstration, the drain) is measured with [`AwakeInstant`], never with
//! `std::time::Instant`. Rates and timings reported in results stay on the wall clock.

use std::cell::Cell;
use std::time::Duration;

/// A gap between two wakes of a loop longer than this is time the loop was stopped. Far
/// above a tick (50 ms by default) and a step's work; far below a deadline (10 s).
pub const STOPPED: Duration = Duration::from_secs(1);

/// The thread's CPU clock is read at most this often outside a long gap: the work it counts
/// in a gap may include up to this much from before the gap began, so a stop is forgiven up
/// to this much short, never too long.
pub const CPU_EVERY: Duration = Duration::from_millis(100);

/// One thread's awake clock.
#[derive(Clone, Copy)]
struct Clock {
    /// The last read of the clock (`None`: no loop has begun on this thread).
    last: Option<std::time::Instant>,
    /// The stopped time counted so far.
    stopped: Duration,
    /// The tick of the loop: the longest it blocks.
    tick: Duration,
    /// When the thread's CPU clock was last read, and what it said.
    cpu: Option<(std::time::Instant, Duration)>,
}

thread_local! {
    static CLOCK: Cell<Clock> = const {
        Cell::new(Clock { last: None, stopped: Duration::ZERO, tick: Duration::ZERO, cpu: None })
    };
}

/// Called by a transport as its loop begins: the time before it (another run on this
/// thread, the node's set-up) is not a gap of this loop.
pub fn began() {
    let now = std::time::Instant::now();
    CLOCK.with(|c| {
        let k = c.get();
        c.set(Clock {
            last: Some(now),
            cpu: Some((now, crate::process::thread_cpu_time())),
            ..k
        })
    });
}

/// Called by a transport each time its loop wakes; `tick` is the longest it blocks.
pub fn woke(tick: Duration) {
    woke_at(std::time::Instant::now(), tick);
}

fn woke_at(now: std::time::Instant, tick: Duration) {
    CLOCK.with(|c| {
        let k = c.get();
        // a wake is a loop's: a thread's first one starts its clock
        c.set(Clock {
            last: k.last.or(Some(now)),
            tick,
            cpu: k
                .cpu
                .or_else(|| Some((now, crate::process::thread_cpu_time()))),
            ..k
        })
    });
    observe(now);
}

/// Count the gap since the last read of this thread's clock if it is a stop. Every read
/// counts, not only the loop's wakes: a process stopped in the middle of handling a frame
/// reads a deadline before its loop wakes again, and that read must already leave the stop
/// out (the flaky failure of the stop-and-continue test: the world, stopped while it
/// published, found its deadline missed on its first read after the continue).
fn observe(now: std::time::Instant) -> Duration {
    CLOCK.with(|c| {
        let mut k = c.get();
        let Some(last) = k.last else {
            return k.stopped; // not a node's loop: the wall clock
        };
        let gap = now.saturating_duration_since(last);
        let long = gap > STOPPED + k.tick;
        let stale = k
            .cpu
            .is_none_or(|(at, _)| now.saturating_duration_since(at) > CPU_EVERY);
        if long || stale {
            let cpu = crate::process::thread_cpu_time();
            if long {
                // the CPU time since the last reading, at or before the gap's start
                let worked = k.cpu.map_or(Duration::ZERO, |(_, c)| cpu.saturating_sub(c));
                let lost = gap.saturating_sub(k.tick).saturating_sub(worked);
                k.stopped += lost;
                if lost > STOPPED {
                    tracing::info!(
                        "this loop did not run for {:.1} s (stopped, or starved of CPU): \
                         not counted against any deadline",
                        lost.as_secs_f64()
                    );
                }
            }
            k.cpu = Some((now, cpu));
        }
        k.last = Some(now.max(last));
        c.set(k);
        k.stopped
    })
}

/// A moment on this thread's awake clock.
#[derive(Clone, Copy, Debug)]
pub struct AwakeInstant {
    wall: std::time::Instant,
    stopped: Duration,
}

impl AwakeInstant {
    pub fn now() -> Self {
        let wall = std::time::Instant::now();
        AwakeInstant {
            wall,
            stopped: observe(wall),
        }
    }

    /// The time since this moment that the thread's loop was awake.
    pub fn elapsed(&self) -> Duration {
        let now = std::time::Instant::now();
        let lost = observe(now).saturating_sub(self.stopped);
        now.saturating_duration_since(self.wall)
            .saturating_sub(lost)
    }

    /// The time since this moment on the wall clock, stops included (for an error message).
    pub fn wall_elapsed(&self) -> Duration {
        self.wall.elapsed()
    }
}

impl std::ops::Sub<Duration> for AwakeInstant {
    type Output = AwakeInstant;
    fn sub(self, d: Duration) -> AwakeInstant {
        AwakeInstant {
            wall: self.wall - d,
            stopped: self.stopped,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stopped() -> Duration {
        CLOCK.with(|c| c.get().stopped)
    }

    #[test]
    fn a_stop_between_two_wakes_is_not_counted_and_ticks_are() {
        let tick = Duration::from_millis(50);
        // a fresh thread, so that the counts of other tests do not mix in
        std::thread::spawn(move || {
            let t0 = std::time::Instant::now() - Duration::from_millis(30_950);
            woke_at(t0, tick);
            let since = AwakeInstant {
                wall: t0,
                stopped: stopped(),
            };
            // ticks and a slow step: awake
            woke_at(t0 + Duration::from_millis(50), tick);
            woke_at(t0 + Duration::from_millis(900), tick);
            assert_eq!(stopped(), Duration::ZERO);
            // 30 s without a wake: stopped, less the one tick it may have waited
            woke_at(t0 + Duration::from_millis(30_900), tick);
            // less the little CPU time the thread used meanwhile (none, had it been stopped)
            let s = stopped();
            assert!(
                s <= Duration::from_millis(29_950) && s > Duration::from_millis(29_900),
                "{s:?}"
            );
            let e = since.elapsed();
            assert!(
                e >= Duration::from_secs(1) && e < Duration::from_secs(2),
                "{e:?}"
            );
            assert!(since.wall_elapsed() >= Duration::from_millis(30_950));
            // a moment taken after the stop does not lose it again
            assert!(AwakeInstant::now().elapsed() < Duration::from_secs(1));
        })
        .join()
        .unwrap();
    }

    #[test]
    fn a_stop_in_the_middle_of_a_step_is_left_out_of_the_first_deadline_read_after_it() {
        let tick = Duration::from_millis(50);
        std::thread::spawn(move || {
            // the loop woke, took a deadline's start, and was stopped for 20 s while it
            // handled a frame; continued, it reads the deadline before it waits again
            let t0 = std::time::Instant::now() - Duration::from_secs(20);
            woke_at(t0, tick);
            let since = AwakeInstant {
                wall: t0,
                stopped: stopped(),
            };
            let e = since.elapsed();
            assert!(e < Duration::from_secs(1), "{e:?}");
            assert!(stopped() >= Duration::from_millis(19_950));
        })
        .join()
        .unwrap();
    }

    #[test]
    fn time_a_loop_spent_working_between_two_reads_counts_against_its_deadlines() {
        let tick = Duration::from_millis(50);
        std::thread::spawn(move || {
            began();
            woke(tick);
            let since = AwakeInstant::now();
            // busy, not stopped, for 1.5 s of this thread's CPU (a flood of frames to verify)
            let cpu0 = crate::process::thread_cpu_time();
            let mut x = 0u64;
            while crate::process::thread_cpu_time() - cpu0 < Duration::from_millis(1_500) {
                x = std::hint::black_box(x.wrapping_mul(31).wrapping_add(7));
            }
            woke(tick);
            let e = since.elapsed();
            // the old rule took every gap over a second for a stop and left it out
            assert!(e >= Duration::from_millis(1_400), "{e:?} of 1.5 s of work");
        })
        .join()
        .unwrap();
    }

    #[test]
    fn a_thread_that_runs_no_loop_keeps_the_wall_clock() {
        std::thread::spawn(|| {
            let since = AwakeInstant {
                wall: std::time::Instant::now() - Duration::from_secs(5),
                stopped: Duration::ZERO,
            };
            assert!(since.elapsed() >= Duration::from_secs(5));
        })
        .join()
        .unwrap();
    }
}
