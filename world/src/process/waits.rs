//! What the world waits for, and how long: its lockstep's states ([`State`], each with what it
//! waits for), whom it still waits for, and the deadlines it checks at every wake (the start
//! barrier's `startup_s`, every other wait's `deadline_s`, the byes' `DRAIN`), each missed one
//! an error naming the processes it waited for.

use std::time::Duration;

use memas_bus::messages::{Control, Kind};
use memas_bus::{Outbox, Topic};

use super::{frame, WorldNode, DRAIN};
use crate::mission::Phase;

/// Where the world's lockstep is, and so what it waits for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum State {
    Hello,
    Phase(Phase),
    Reports,
    /// Shutdown sent; waiting for every agent's bye.
    Draining,
    Done,
}

impl State {
    /// What the world waits for in this state, for its messages.
    pub(super) fn waits_for(self) -> &'static str {
        match self {
            State::Hello => "the start barrier: every agent's hello",
            State::Phase(Phase::Navigators) => "the navigators' actions",
            State::Phase(Phase::Predators) => "the predators' actions",
            State::Reports => "the reports at the mission's end",
            State::Draining => "the byes after the shutdown",
            State::Done => "nothing",
        }
    }
}

impl WorldNode {
    /// Whom the world still waits for in its state.
    pub(super) fn waiting_for(&self) -> Vec<String> {
        match self.state {
            State::Hello => (0..self.n())
                .filter(|&i| self.hello[i].is_none())
                .map(|i| match self.beats[i] {
                    0 => self.label(i),
                    1 => format!("{} (still setting up: 1 sign of life)", self.label(i)),
                    k => format!("{} (still setting up: {k} signs of life)", self.label(i)),
                })
                .collect(),
            State::Phase(_) => (0..self.n())
                .filter(|&i| self.awaiting[i])
                .map(|i| self.label(i))
                .collect(),
            State::Reports => (0..self.n())
                .filter(|&i| self.reports[i].is_none())
                .map(|i| self.label(i))
                .collect(),
            State::Draining => (0..self.n())
                .filter(|&i| !self.byes[i])
                .map(|i| self.label(i))
                .collect(),
            State::Done => vec![],
        }
    }

    /// The deadlines, at every wake: the shutdown repeated while draining, and a wait past
    /// its deadline an error naming whom it waits for.
    pub(super) fn check_waits(&mut self, out: &mut Outbox) -> Result<(), String> {
        // deadlines run from `progressed`, not from the last frame of any kind (`_idle`)
        if let Some(e) = &self.fatal {
            return Err(e.clone());
        }
        if self.state == State::Draining {
            // repeat the shutdown every 250 ms for agents that have not said bye; a lost bye
            // must not fail a finished run, so stop waiting after DRAIN
            let due = Duration::from_millis(250) * (self.drain_ticks as u32 + 1);
            if self.progressed.elapsed() >= due {
                self.drain_ticks += 1;
                out.send(
                    Topic::Control,
                    frame(self.header(Kind::Control, 0), &Control::Shutdown),
                );
            }
            if self.progressed.elapsed() > DRAIN {
                self.state = State::Done;
            }
            return Ok(());
        }
        let limit = if self.state == State::Hello {
            self.sc.runtime.startup_s
        } else {
            self.sc.runtime.deadline_s
        };
        let waited = self.progressed.elapsed();
        if self.state != State::Done && waited.as_secs_f64() > limit {
            let step = self.mission.as_ref().map_or(0, |m| m.step());
            let wall = self.progressed.wall_elapsed();
            let stops = if wall > waited + Duration::from_secs(1) {
                format!(
                    " ({:.1} s on the wall clock, stops left out)",
                    wall.as_secs_f64()
                )
            } else {
                String::new()
            };
            return Err(format!(
                "deadline of {limit} s missed at mission {} step {step} ({}): waiting for {}{stops}",
                self.mission_index,
                self.state.waits_for(),
                self.waiting_for().join(", ")
            ));
        }
        Ok(())
    }
}
