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
