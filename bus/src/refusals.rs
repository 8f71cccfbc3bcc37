//! Log lines for refused frames, rate limited: a flood of refused frames writes one line per
//! service and reason per [`EVERY`], with the count since the last, not a line a frame (a
//! bridge that logged each refusal filled the disk under a flood, issue 29).

use std::collections::HashMap;
use std::time::{Duration, Instant};

use crate::topic::Topic;

/// The most often one (service, reason) is logged.
pub const EVERY: Duration = Duration::from_secs(10);

/// The refusals of one process, by service and reason: when each was last logged and how
/// many have come since.
#[derive(Debug, Default)]
pub struct Refusals {
    seen: HashMap<(Topic, &'static str), (Instant, u64)>,
}

impl Refusals {
    /// Count a refused frame; return the line to log when one is due: the first refusal of a
    /// (service, reason) at once, then at most one line per [`EVERY`] with the count since.
    pub fn refused(&mut self, topic: Topic, why: &'static str) -> Option<String> {
        self.refused_at(topic, why, Instant::now())
    }

    fn refused_at(&mut self, topic: Topic, why: &'static str, now: Instant) -> Option<String> {
        match self.seen.get_mut(&(topic, why)) {
            None => {
                self.seen.insert((topic, why), (now, 0));
                Some(format!(
                    "a frame on {topic} refused: {why} (more are counted, and logged at most \
                     every {} s)",
                    EVERY.as_secs()
                ))
            }
            Some((last, since)) => {
                *since += 1;
                if now.saturating_duration_since(*last) < EVERY {
                    return None;
                }
                let line = format!(
                    "{since} more frames on {topic} refused: {why}, in the last {:.0} s",
                    now.saturating_duration_since(*last).as_secs_f64()
                );
                *last = now;
                *since = 0;
                Some(line)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_line_per_service_and_reason_per_interval() {
        let mut r = Refusals::default();
        let t0 = Instant::now();
        let act = Topic::Act(0);
        assert!(r
            .refused_at(act, "auth", t0)
            .unwrap()
            .contains("sim/agent/0/act"));
        // a flood within the interval: nothing logged, everything counted
        for k in 1..=10_000u64 {
            let at = t0 + Duration::from_micros(k);
            assert_eq!(r.refused_at(act, "auth", at), None);
        }
        // another reason or service is its own line
        assert!(r.refused_at(act, "too_long", t0).is_some());
        assert!(r.refused_at(Topic::Reports, "auth", t0).is_some());
        let line = r.refused_at(act, "auth", t0 + EVERY).unwrap();
        assert!(line.starts_with("10001 more frames"), "{line}");
        assert_eq!(r.refused_at(act, "auth", t0 + EVERY), None);
    }
}
