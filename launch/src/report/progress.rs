//! Progress reporting: an indicatif bar on standard error when it is a terminal
//! (CONTRACT.md), otherwise a plain line at every tenth of the work.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

use indicatif::{ProgressBar, ProgressStyle};

pub struct Progress {
    bar: Option<ProgressBar>,
    total: AtomicU64,
    done: AtomicU64,
    label: String,
    last_note: Mutex<String>,
}

impl Progress {
    pub fn new(total: u64, label: &str) -> Progress {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = ProgressBar::new(total);
            b.set_style(
                ProgressStyle::with_template(
                    "{prefix} [{elapsed_precise}] {wide_bar} {pos}/{len} ({eta} left) {msg}",
                )
                .expect("valid template"),
            );
            b.set_prefix(label.to_string());
            b
        });
        Progress {
            bar,
            total: AtomicU64::new(total),
            done: AtomicU64::new(0),
            label: label.into(),
            last_note: Mutex::new(String::new()),
        }
    }

    pub fn inc(&self, n: u64) {
        let before = self.done.fetch_add(n, Ordering::Relaxed);
        match &self.bar {
            Some(b) => b.inc(n),
            None => self.plain_line(before, before + n),
        }
    }

    /// Take `n` units of work off the total: work found done by an earlier command, which
    /// says nothing of how fast the rest goes (so the ETA does not count it).
    pub fn skip(&self, n: u64) {
        match &self.bar {
            Some(b) => b.set_length(b.length().unwrap_or(0).saturating_sub(n)),
            None => {
                let _ = self
                    .total
                    .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |t| {
                        Some(t.saturating_sub(n))
                    });
            }
        }
    }

    /// Move to `pos` with `msg` beside it (a run's missions done and its success rate).
    pub fn set(&self, pos: u64, msg: &str) {
        let before = self.done.swap(pos, Ordering::Relaxed);
        match &self.bar {
            Some(b) => {
                b.set_position(pos);
                b.set_message(msg.to_string());
            }
            None => {
                *self.last_note.lock().unwrap_or_else(|e| e.into_inner()) = msg.to_string();
                self.plain_line(before, pos);
            }
        }
    }

    /// Start from `pos` units already done by an earlier command (a resumed run's missions):
    /// shown, but the estimate of what is left counts only this command's rate (before, the
    /// jump to `pos` counted as done at once, and the estimate after a resume was off by 25×).
    pub fn resume_at(&self, pos: u64) {
        let before = self.done.swap(pos, Ordering::Relaxed);
        match &self.bar {
            Some(b) => {
                b.set_position(pos);
                // the estimator takes `pos` as where it stands, then forgets the rate it saw
                b.tick();
                b.reset_eta();
            }
            // without a terminal, the plain line says where the resumed run stands
            None => self.plain_line(before, pos),
        }
    }

    /// Without a terminal: a plain line each time the work passes a tenth of its total.
    fn plain_line(&self, before: u64, now: u64) {
        let total = self.total.load(Ordering::Relaxed);
        let tenth = (total / 10).max(1);
        if now / tenth > before / tenth {
            eprintln!(
                "{}: {}/{} {}",
                self.label,
                now,
                total,
                self.last_note.lock().unwrap_or_else(|e| e.into_inner())
            );
        }
    }

    /// A progress that shows nothing (nested runs inside benchmarks).
    pub fn hidden() -> Progress {
        Progress {
            bar: Some(ProgressBar::hidden()),
            total: AtomicU64::new(0),
            done: AtomicU64::new(0),
            label: String::new(),
            last_note: Mutex::new(String::new()),
        }
    }

    /// A short status shown beside the bar (e.g. the latest success rate).
    pub fn note(&self, msg: &str) {
        match &self.bar {
            Some(b) => b.set_message(msg.to_string()),
            None => *self.last_note.lock().unwrap_or_else(|e| e.into_inner()) = msg.to_string(),
        }
    }

    /// A line of its own, above the bar (or among the plain progress lines).
    pub fn say(&self, msg: &str) {
        match &self.bar {
            Some(b) => b.println(msg),
            None => eprintln!("{msg}"),
        }
    }

    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// After a resume at mission 6 000 of 8 000, the rate is this command's own: a few
    /// missions at 10 ms each, not the 6 000 of the earlier command as if done at once.
    #[test]
    fn a_resumed_bar_estimates_from_its_own_rate() {
        let p = Progress {
            bar: Some(ProgressBar::with_draw_target(
                Some(8000),
                indicatif::ProgressDrawTarget::hidden(),
            )),
            total: AtomicU64::new(8000),
            done: AtomicU64::new(0),
            label: "run".into(),
            last_note: Mutex::new(String::new()),
        };
        p.resume_at(6000);
        for _ in 0..5 {
            std::thread::sleep(std::time::Duration::from_millis(10));
            p.inc(1);
            p.bar.as_ref().unwrap().tick();
        }
        let b = p.bar.as_ref().unwrap();
        assert_eq!(b.position(), 6005);
        // at most one mission per 10 ms: 100 a second (a slower machine only lowers it)
        assert!(b.per_sec() < 1_000.0, "{} missions/s", b.per_sec());
    }
}
