//! The determinism-critical gates of an agent's process loop, pure (no I/O, no clock): what
//! the other agents have sent, and the rules that make a run's result independent of the order
//! in which frames arrive (DESIGN.md, lockstep):
//! - an observation is acted on only once every other navigator's report of the previous
//!   mission is in (at a mission start) and, under PTL, every announced round's tuples
//!   ([`Coordinator::ready`]);
//! - PTL tuples are merged in round order, then sender order ([`Coordinator::take_tuples`]);
//! - the peer table of a mission start comes from the reports of the mission before
//!   ([`Coordinator::peers`]);
//! - a teacher answers a request for (m, t) only once it has learned from its own step-t
//!   observation, or its mission is over ([`answerable`]);
//! - a replayed report or tuple set is refused, never taken twice.

use std::collections::BTreeMap;

use memas_bus::messages::{Report, Round, Tuple};

use crate::machine::Peer;

/// Reports by mission (navigators only, by index), PTL tuples by round and sender.
pub type Reports = BTreeMap<u64, Vec<Option<Report>>>;
pub type RoundTuples = BTreeMap<(u64, u32), BTreeMap<u32, Vec<Tuple>>>;

/// What an observation waits for from another navigator.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Missing {
    /// Its report of this mission.
    Report(u64),
    /// Its tuples of this round (mission, step).
    Tuples(u64, u32),
}

impl std::fmt::Display for Missing {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Missing::Report(m) => write!(f, "report of mission {m}"),
            Missing::Tuples(m, s) => write!(f, "tuples of mission {m} step {s}"),
        }
    }
}

/// What agent `me` holds of the other agents' reports and tuples.
#[derive(Debug, Clone)]
pub struct Coordinator {
    me: usize,
    navigators: usize,
    pub reports: Reports,
    pub tuples: RoundTuples,
    /// Each agent's last report's mission.
    report_seen: Vec<Option<u64>>,
}

impl Coordinator {
    pub fn new(me: usize, navigators: usize, agents: usize) -> Coordinator {
        Coordinator {
            me,
            navigators,
            reports: BTreeMap::new(),
            tuples: BTreeMap::new(),
            report_seen: vec![None; agents],
        }
    }

    /// Agent `j`'s report of `mission`, this agent last at `at`: kept (navigators' reports),
    /// or refused as `stale`. An agent reports once a mission, in mission order, so one of a
    /// mission at or before its last is a replay; so is one of a mission before the last
    /// (a report is needed at the start of the next mission only). `Ok(true)` when kept.
    pub fn add_report(
        &mut self,
        j: usize,
        mission: u64,
        at: Option<(u64, u32)>,
        r: Report,
    ) -> Result<bool, &'static str> {
        if self.report_seen[j].is_some_and(|m| mission <= m)
            || at.is_some_and(|(m, _)| mission + 1 < m)
        {
            return Err("stale");
        }
        self.report_seen[j] = Some(mission);
        // predators' reports are for the world only
        if j >= self.navigators {
            return Ok(false);
        }
        let n = self.navigators;
        self.reports.entry(mission).or_insert_with(|| vec![None; n])[j] = Some(r);
        Ok(true)
    }

    /// Navigator `j`'s tuples of round (mission, step), this agent last at `at`: kept, or
    /// refused — those of a round before `at` were merged already (`stale`), a second set of
    /// a round is a replay (`duplicate`).
    pub fn add_tuples(
        &mut self,
        j: u32,
        round: (u64, u32),
        at: Option<(u64, u32)>,
        tuples: Vec<Tuple>,
    ) -> Result<(), &'static str> {
        if at.is_some_and(|at| round < at) {
            return Err("stale");
        }
        let got = self.tuples.entry(round).or_default();
        if got.contains_key(&j) {
            return Err("duplicate");
        }
        got.insert(j, tuples);
        Ok(())
    }

    /// Is everything an observation of (mission, step) that announces `rounds` depends on in,
    /// for a navigator (`ptl`: under Parallel Transfer Learning)?
    pub fn ready(&self, mission: u64, step: u32, ptl: bool, rounds: &[Round]) -> bool {
        self.missing(mission, step, ptl, rounds).is_empty()
    }

    /// What [`Coordinator::ready`] still waits for: each navigator whose report of the mission
    /// before, or whose tuples of an announced round, are not in.
    pub fn missing(
        &self,
        mission: u64,
        step: u32,
        ptl: bool,
        rounds: &[Round],
    ) -> Vec<(u32, Missing)> {
        let mut v = Vec::new();
        let others = |ids: &mut dyn Iterator<Item = u32>| -> Vec<u32> {
            ids.filter(|&j| j as usize != self.me).collect()
        };
        if step == 0 && mission > 0 {
            let rs = self.reports.get(&(mission - 1));
            for j in others(&mut (0..self.navigators as u32)) {
                if rs.is_none_or(|rs| rs[j as usize].is_none()) {
                    v.push((j, Missing::Report(mission - 1)));
                }
            }
        }
        if ptl {
            for r in rounds {
                let got = self.tuples.get(&(r.mission, r.step));
                for j in others(&mut r.navigators.iter().copied()) {
                    if got.is_none_or(|g| !g.contains_key(&j)) {
                        v.push((j, Missing::Tuples(r.mission, r.step)));
                    }
                }
            }
        }
        v
    }

    /// The tuples of `rounds`, taken out, in round order, then sender order: the order they
    /// are merged in.
    pub fn take_tuples(&mut self, rounds: &[Round]) -> Vec<Tuple> {
        let mut v = Vec::new();
        for r in rounds {
            if let Some(got) = self.tuples.remove(&(r.mission, r.step)) {
                v.extend(got.into_values().flatten());
            }
        }
        v
    }

    /// The peer table at the start of `mission`: every navigator's fitness and qualities from
    /// its report of the mission before (defaults where there is none), this agent's `own`;
    /// reports older than the mission before are dropped.
    pub fn peers(&mut self, mission: u64, own: Peer) -> Vec<Peer> {
        let mut peers = vec![Peer::default(); self.navigators];
        if mission > 0 {
            if let Some(rs) = self.reports.get(&(mission - 1)) {
                for (j, r) in rs.iter().enumerate() {
                    if let Some(r) = r {
                        peers[j] = Peer {
                            fitness: r.fitness,
                            aq: r.aq,
                            bq: r.bq,
                            teaches: r.teaches,
                        };
                    }
                }
            }
        }
        peers[self.me] = own;
        self.reports.retain(|k, _| *k + 1 >= mission);
        peers
    }
}

/// Can a teacher last at `at` (its mission over: `finished`) answer a request for (mission,
/// step) now? `Some(false)`: not yet (also before its first observation); `None`: the request
/// is from a past mission, drop it.
pub fn answerable(at: Option<(u64, u32)>, finished: bool, mission: u64, step: u32) -> Option<bool> {
    let Some((m, t)) = at else {
        return Some(false);
    };
    if mission < m {
        return None;
    }
    Some(mission == m && (finished || t >= step))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(fitness: f64) -> Report {
        Report {
            fitness,
            ..Report::default()
        }
    }

    fn tuple(q: f64) -> Tuple {
        Tuple {
            state: vec![],
            action: 0,
            q,
        }
    }

    fn round(mission: u64, step: u32, navigators: &[u32]) -> Round {
        Round {
            mission,
            step,
            navigators: navigators.to_vec(),
        }
    }

    #[test]
    fn a_mission_start_waits_for_every_other_navigators_report_and_a_replay_is_refused() {
        let mut c = Coordinator::new(1, 3, 4);
        assert!(c.ready(0, 0, false, &[]), "mission 0 needs no report");
        assert!(!c.ready(1, 0, false, &[]));
        assert_eq!(c.add_report(0, 0, Some((0, 5)), report(0.5)), Ok(true));
        assert!(!c.ready(1, 0, false, &[]), "navigator 2's is missing");
        assert_eq!(c.missing(1, 0, false, &[]), [(2, Missing::Report(0))]);
        // a predator's report is seen but not kept
        assert_eq!(c.add_report(3, 0, Some((0, 5)), report(0.0)), Ok(false));
        assert!(!c.ready(1, 0, false, &[]));
        assert_eq!(c.add_report(2, 0, Some((0, 5)), report(0.25)), Ok(true));
        assert!(c.ready(1, 0, false, &[]));
        assert!(c.ready(1, 3, false, &[]), "only a mission start waits");
        assert!(c.missing(1, 0, false, &[]).is_empty());
        // the same report again, or one of a mission long past: replays
        assert_eq!(c.add_report(2, 0, Some((0, 5)), report(0.9)), Err("stale"));
        assert_eq!(c.add_report(3, 0, Some((0, 5)), report(0.9)), Err("stale"));
        let mut d = Coordinator::new(1, 3, 4);
        assert_eq!(d.add_report(0, 3, Some((5, 0)), report(0.5)), Err("stale"));
        // the peer table: the reports' fitness, this agent's own, defaults elsewhere
        let own = Peer {
            fitness: 0.75,
            ..Peer::default()
        };
        let p = c.peers(1, own);
        assert_eq!(
            p.iter().map(|p| p.fitness).collect::<Vec<_>>(),
            [0.5, 0.75, 0.25]
        );
        assert_eq!(c.peers(2, own)[0], Peer::default());
        assert!(
            c.reports.is_empty(),
            "reports older than the mission before are dropped"
        );
    }

    #[test]
    fn ptl_waits_for_every_announced_round_and_merges_in_round_then_sender_order() {
        let mut c = Coordinator::new(0, 3, 3);
        let rounds = [round(0, 2, &[0, 1, 2]), round(0, 1, &[0, 2])];
        assert!(c.ready(0, 3, false, &rounds), "no wait without PTL");
        assert!(!c.ready(0, 3, true, &rounds));
        // arrival order: 2's round (0,2), 1's (0,2), 2's (0,1)
        c.add_tuples(2, (0, 2), Some((0, 1)), vec![tuple(0.22)])
            .unwrap();
        c.add_tuples(1, (0, 2), Some((0, 1)), vec![tuple(0.12)])
            .unwrap();
        assert!(!c.ready(0, 3, true, &rounds));
        assert_eq!(c.missing(0, 3, true, &rounds), [(2, Missing::Tuples(0, 1))]);
        c.add_tuples(2, (0, 1), Some((0, 1)), vec![tuple(0.21)])
            .unwrap();
        assert!(c.ready(0, 3, true, &rounds));
        assert_eq!(
            c.add_tuples(2, (0, 1), Some((0, 1)), vec![tuple(0.9)]),
            Err("duplicate")
        );
        assert_eq!(
            c.add_tuples(1, (0, 0), Some((0, 1)), vec![tuple(0.9)]),
            Err("stale")
        );
        // the announced order, then sender order, whatever the arrival order
        let q: Vec<f64> = c.take_tuples(&rounds).iter().map(|t| t.q).collect();
        assert_eq!(q, [0.12, 0.22, 0.21]);
        assert!(c.tuples.is_empty());
    }

    #[test]
    fn a_request_is_answered_once_the_teacher_has_learned_that_step() {
        assert_eq!(answerable(None, false, 0, 0), Some(false));
        assert_eq!(answerable(Some((2, 4)), false, 2, 5), Some(false));
        assert_eq!(answerable(Some((2, 5)), false, 2, 5), Some(true));
        assert_eq!(answerable(Some((2, 7)), false, 2, 5), Some(true));
        assert_eq!(
            answerable(Some((2, 3)), true, 2, 5),
            Some(true),
            "its mission is over"
        );
        assert_eq!(
            answerable(Some((2, 9)), true, 3, 0),
            Some(false),
            "the next mission"
        );
        assert_eq!(
            answerable(Some((3, 0)), false, 2, 9),
            None,
            "a past mission"
        );
    }
}
