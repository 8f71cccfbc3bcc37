//! The one admission layer (issue 16, item 2): every frame a node receives passes here, in one
//! order, before a handler sees it — decode (the codec's checks), run, kind, sender, and then
//! the body against the run's layout ([`Limits`]): lengths, finite values, action and set
//! ranges, counts. A frame that fails is counted under its service and reason
//! ([`Rejections`]) and goes no further. The world and every agent use it alike; what is left
//! to a handler is the protocol's state (is this the step awaited, a duplicate, a past
//! mission), which only it knows.
//!
//! Before this layer, over iceoryx2, the transport has checked the frame's tag
//! ([`crate::auth`]), so what arrives here is from a process of the run; the checks below
//! hold against anything else that reaches a node (the in-memory transport, a replayed log,
//! a fuzzer) too.

use std::collections::BTreeMap;

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::codec::{decode, decode_header, Header};
use crate::messages::{self, Kind};
use crate::topic::Topic;

/// Frames dropped, by `"service: reason"`. Serialised as the plain map (checkpoints).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Rejections(BTreeMap<String, u64>);

impl Rejections {
    /// Count one frame dropped on `topic` for `reason`. Without allocating once the entry
    /// exists: a flood of refused frames costs a lookup each, not two strings.
    pub fn count(&mut self, topic: Topic, reason: &str) {
        use std::io::Write;
        let mut buf = [0u8; 128];
        let mut w = std::io::Cursor::new(&mut buf[..]);
        let written = write!(w, "{topic}: {reason}").is_ok();
        let len = w.position() as usize;
        let key = std::str::from_utf8(&buf[..len]).ok().filter(|_| written);
        match key.and_then(|k| self.0.get_mut(k)) {
            Some(c) => *c = c.saturating_add(1),
            None => {
                let c = self.0.entry(format!("{topic}: {reason}")).or_default();
                *c = c.saturating_add(1);
            }
        }
    }

    pub fn total(&self) -> u64 {
        self.0.values().fold(0, |a, c| a.saturating_add(*c))
    }

    /// At most [`messages::MAX_REJECTED_ENTRIES`] entries, for a report or status.
    pub fn entries(&self) -> Vec<(String, u64)> {
        messages::rejected_entries(&self.0)
    }

    pub fn as_map(&self) -> &BTreeMap<String, u64> {
        &self.0
    }
}

impl From<BTreeMap<String, u64>> for Rejections {
    fn from(m: BTreeMap<String, u64>) -> Self {
        Rejections(m)
    }
}

/// What a body is checked against: the run's layout, as the receiving process knows it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Agents of the run (navigators first) and navigators among them.
    pub agents: usize,
    pub navigators: usize,
    /// Length of the state vector of the observations this process receives.
    pub obs_state: usize,
    /// Length of a navigator's state (demonstration requests, PTL tuples).
    pub navigator_state: usize,
}

/// Largest field side a snapshot may claim.
pub const MAX_SIDE: i32 = 4096;
/// Most entries of a per-model list in a report (a navigator's candidates and online parts).
pub const MAX_MODELS: usize = 64;
/// Most rounds an observation may carry (PTL: every round since the agent's previous
/// observation, at most a mission's steps and the mission boundary).
pub const MAX_ROUNDS: usize = 4096;

/// A body's own consistency against the run's layout; `Err` names what is wrong.
pub trait Wellformed {
    fn wellformed(&self, limits: &Limits) -> Result<(), &'static str>;
}

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

const ACTIONS: u8 = 5;
const SET_BITS: u8 = (1 << ACTIONS) - 1;

impl Wellformed for messages::SnapshotMsg {
    fn wellformed(&self, l: &Limits) -> Result<(), &'static str> {
        if !(1..=MAX_SIDE).contains(&self.width) || !(1..=MAX_SIDE).contains(&self.height) {
            return Err("field_size");
        }
        let inside = |x: i32, y: i32| x >= 0 && y >= 0 && x < self.width && y < self.height;
        if self.mines.len() > (self.width * self.height) as usize
            || !self.mines.iter().all(|&(x, y)| inside(x, y))
            || !inside(self.flag.0, self.flag.1)
        {
            return Err("cell");
        }
        if self.bodies.len() != l.agents {
            return Err("bodies");
        }
        for (i, b) in self.bodies.iter().enumerate() {
            if !inside(b.x, b.y) || b.heading > 7 || b.role != (i >= l.navigators) as u8 {
                return Err("body");
            }
        }
        Ok(())
    }
}

fn snapshot_ok(s: &Option<messages::SnapshotMsg>, l: &Limits) -> Result<(), &'static str> {
    s.as_ref().map_or(Ok(()), |s| s.wellformed(l))
}

impl Wellformed for messages::Obs {
    fn wellformed(&self, l: &Limits) -> Result<(), &'static str> {
        if self.state.len() != l.obs_state {
            return Err("state_len");
        }
        if !all_finite(&self.state) || !self.reward.is_finite() {
            return Err("not_finite");
        }
        if self.transition > 2 || self.valid > SET_BITS || (self.active && self.valid == 0) {
            return Err("range");
        }
        if self.prev_rounds.len() > MAX_ROUNDS
            || self.prev_rounds.iter().any(|r| {
                r.navigators.len() > l.navigators
                    || r.navigators.iter().any(|&j| j as usize >= l.navigators)
            })
        {
            return Err("rounds");
        }
        snapshot_ok(&self.snapshot, l)
    }
}

impl Wellformed for messages::Act {
    fn wellformed(&self, _: &Limits) -> Result<(), &'static str> {
        (self.action < ACTIONS).then_some(()).ok_or("action")
    }
}

impl Wellformed for messages::Hello {
    fn wellformed(&self, _: &Limits) -> Result<(), &'static str> {
        (self.role <= 1).then_some(()).ok_or("role")
    }
}

impl Wellformed for messages::Control {
    fn wellformed(&self, _: &Limits) -> Result<(), &'static str> {
        Ok(())
    }
}

impl Wellformed for messages::DemoRequest {
    fn wellformed(&self, l: &Limits) -> Result<(), &'static str> {
        if self.state.len() != l.navigator_state {
            return Err("state_len");
        }
        if !all_finite(&self.state) {
            return Err("not_finite");
        }
        if self.valid == 0 || self.valid > SET_BITS || self.teacher as usize >= l.navigators {
            return Err("range");
        }
        snapshot_ok(&self.snapshot, l)
    }
}

impl Wellformed for messages::Demo {
    fn wellformed(&self, l: &Limits) -> Result<(), &'static str> {
        if self.action >= ACTIONS || self.allowed > SET_BITS {
            return Err("action");
        }
        if self.predicted.len() > messages::MAX_TAUGHT_MOVES
            || self
                .predicted
                .iter()
                .any(|&(b, a)| b as usize >= l.agents || a >= ACTIONS)
        {
            return Err("predicted");
        }
        Ok(())
    }
}

impl Wellformed for messages::Tuples {
    fn wellformed(&self, l: &Limits) -> Result<(), &'static str> {
        for t in &self.tuples {
            if t.state.len() != l.navigator_state {
                return Err("state_len");
            }
            if !all_finite(&t.state) || !t.q.is_finite() {
                return Err("not_finite");
            }
            if t.action >= ACTIONS {
                return Err("action");
            }
        }
        Ok(())
    }
}

impl Wellformed for messages::Report {
    fn wellformed(&self, l: &Limits) -> Result<(), &'static str> {
        let floats = [
            self.fitness,
            self.eps_action,
            self.cq,
            self.aq,
            self.bq,
            self.prediction_s,
            self.train_s,
        ];
        if !all_finite(&floats) {
            return Err("not_finite");
        }
        if !(0.0..=1.0).contains(&self.fitness) {
            return Err("fitness");
        }
        let lists = [
            self.confidences.len(),
            self.model_moves_checked.len(),
            self.model_moves_hit.len(),
            self.online_part_checked.len(),
            self.online_part_hit.len(),
        ];
        if lists.iter().any(|&n| n > MAX_MODELS)
            || !matches!(self.confusion.len(), 0 | 25)
            || self.rejected_by.len() > messages::MAX_REJECTED_ENTRIES
        {
            return Err("counts");
        }
        snapshot_ok(&self.last_snapshot, l)
    }
}

/// The admission of one process: its run, its layout and what it has dropped.
#[derive(Debug, Clone)]
pub struct Admission {
    run_id: u64,
    limits: Limits,
    pub rejected: Rejections,
}

impl Admission {
    pub fn new(run_id: u64, limits: Limits) -> Admission {
        Admission {
            run_id,
            limits,
            rejected: Rejections::default(),
        }
    }

    pub fn limits(&self) -> &Limits {
        &self.limits
    }

    /// Count a frame dropped on `topic` for `reason`.
    pub fn reject(&mut self, topic: Topic, reason: &str) {
        self.rejected.count(topic, reason);
    }

    /// The header of a frame on `topic` if it decodes, is of this run, of one of `kinds`, and
    /// from a sender `sender_ok` allows there; else counted and `None`.
    pub fn header(
        &mut self,
        topic: Topic,
        bytes: &[u8],
        kinds: &[Kind],
        sender_ok: impl Fn(u32) -> bool,
    ) -> Option<(Header, Kind)> {
        let h = match decode_header(bytes) {
            Ok(h) => h,
            Err(e) => {
                self.reject(topic, e.reason());
                return None;
            }
        };
        let why = if h.run_id != self.run_id {
            "run_id"
        } else if let Some(k) = Kind::from_u16(h.kind).filter(|k| kinds.contains(k)) {
            if sender_ok(h.sender) {
                return Some((h, k));
            }
            "sender"
        } else {
            "kind"
        };
        self.reject(topic, why);
        None
    }

    /// The body of a frame whose header was admitted, if it decodes and is well formed.
    pub fn body<T: DeserializeOwned + Wellformed>(
        &mut self,
        topic: Topic,
        bytes: &[u8],
    ) -> Option<T> {
        match decode::<T>(bytes) {
            Ok((_, b)) => match b.wellformed(&self.limits) {
                Ok(()) => Some(b),
                Err(why) => {
                    self.reject(topic, why);
                    None
                }
            },
            Err(e) => {
                self.reject(topic, e.reason());
                None
            }
        }
    }

    /// [`Admission::header`] for one kind, then [`Admission::body`].
    pub fn admit<T: DeserializeOwned + Wellformed>(
        &mut self,
        topic: Topic,
        kind: Kind,
        bytes: &[u8],
        sender_ok: impl Fn(u32) -> bool,
    ) -> Option<(Header, T)> {
        let (h, _) = self.header(topic, bytes, &[kind], sender_ok)?;
        Some((h, self.body(topic, bytes)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::codec::encode;
    use crate::messages::*;
    use proptest::prelude::*;

    const L: Limits = Limits {
        agents: 3,
        navigators: 2,
        obs_state: 4,
        navigator_state: 4,
    };

    fn obs() -> Obs {
        Obs {
            active: true,
            reward: 0.0,
            transition: 0,
            outcome: 0,
            state: vec![0.5; 4],
            valid: 31,
            prev_rounds: vec![],
            snapshot: Some(SnapshotMsg {
                width: 4,
                height: 4,
                mines: vec![(1, 1)],
                flag: (3, 3),
                bodies: (0..3)
                    .map(|i| BodyMsg {
                        role: (i >= 2) as u8,
                        x: i,
                        y: 0,
                        heading: 0,
                        ended: 0,
                    })
                    .collect(),
            }),
        }
    }

    #[test]
    fn bodies_that_break_the_layout_are_named() {
        assert_eq!(obs().wellformed(&L), Ok(()));
        let bad = |f: fn(&mut Obs)| {
            let mut o = obs();
            f(&mut o);
            o.wellformed(&L).unwrap_err()
        };
        assert_eq!(bad(|o| o.state.push(0.0)), "state_len");
        assert_eq!(bad(|o| o.state[1] = f64::NAN), "not_finite");
        assert_eq!(bad(|o| o.reward = f64::INFINITY), "not_finite");
        assert_eq!(bad(|o| o.valid = 0), "range");
        assert_eq!(bad(|o| o.valid = 32), "range");
        assert_eq!(bad(|o| o.transition = 3), "range");
        assert_eq!(
            bad(|o| o.prev_rounds.push(Round {
                mission: 0,
                step: 0,
                navigators: vec![2]
            })),
            "rounds"
        );
        assert_eq!(
            bad(|o| o.snapshot.as_mut().unwrap().bodies.pop().map(drop).unwrap()),
            "bodies"
        );
        assert_eq!(
            bad(|o| o.snapshot.as_mut().unwrap().bodies[0].role = 1),
            "body"
        );
        assert_eq!(
            bad(|o| o.snapshot.as_mut().unwrap().bodies[1].x = 4),
            "body"
        );
        assert_eq!(
            bad(|o| o.snapshot.as_mut().unwrap().mines[0] = (-1, 0)),
            "cell"
        );
        assert_eq!(
            bad(|o| o.snapshot.as_mut().unwrap().width = 0),
            "field_size"
        );
        let demo = |action, predicted| Demo {
            corr: 1,
            action,
            allowed: 31,
            predicted,
        };
        assert_eq!(demo(4, vec![(2, 4)]).wellformed(&L), Ok(()));
        assert_eq!(demo(5, vec![]).wellformed(&L), Err("action"));
        assert_eq!(demo(0, vec![(3, 0)]).wellformed(&L), Err("predicted"));
        let t = |q: f64, action| Tuples {
            tuples: vec![Tuple {
                state: vec![0.0; 4],
                action,
                q,
            }],
        };
        assert_eq!(t(0.5, 4).wellformed(&L), Ok(()));
        assert_eq!(t(f64::NAN, 0).wellformed(&L), Err("not_finite"));
        assert_eq!(t(0.5, 9).wellformed(&L), Err("action"));
        let r = Report {
            fitness: 1.5,
            ..Report::default()
        };
        assert_eq!(r.wellformed(&L), Err("fitness"));
    }

    #[test]
    fn admission_checks_in_one_order_and_counts_by_service_and_reason() {
        let mut a = Admission::new(7, L);
        let t = Topic::Obs(0);
        let f = |run, sender, kind: Kind, o: &Obs| {
            encode(&Header::new(run, sender, kind as u16, 0, 0), o).unwrap()
        };
        let world = |s: u32| s == WORLD;
        assert!(a
            .admit::<Obs>(t, Kind::Obs, &f(7, WORLD, Kind::Obs, &obs()), world)
            .is_some());
        assert!(a
            .admit::<Obs>(t, Kind::Obs, &f(8, WORLD, Kind::Obs, &obs()), world)
            .is_none());
        assert!(a
            .admit::<Obs>(t, Kind::Obs, &f(7, WORLD, Kind::Act, &obs()), world)
            .is_none());
        assert!(a
            .admit::<Obs>(t, Kind::Obs, &f(7, 1, Kind::Obs, &obs()), world)
            .is_none());
        let mut o = obs();
        o.state[0] = f64::NAN;
        assert!(a
            .admit::<Obs>(t, Kind::Obs, &f(7, WORLD, Kind::Obs, &o), world)
            .is_none());
        assert!(a.admit::<Obs>(t, Kind::Obs, b"short", world).is_none());
        let keys: Vec<&str> = a.rejected.as_map().keys().map(String::as_str).collect();
        assert_eq!(
            keys,
            [
                "sim/agent/0/obs: kind",
                "sim/agent/0/obs: not_finite",
                "sim/agent/0/obs: run_id",
                "sim/agent/0/obs: sender",
                "sim/agent/0/obs: short"
            ]
        );
        assert_eq!(a.rejected.total(), 5);
    }

    proptest! {
        /// A valid header of the run and anything after it, for every kind on the services
        /// that take it: admitted or counted, never a panic; what is admitted is well formed.
        #[test]
        fn any_body_behind_a_valid_header_is_admitted_well_formed_or_counted(
            kind in 1u16..=10,
            body in proptest::collection::vec(any::<u8>(), 0..200),
        ) {
            let mut a = Admission::new(7, L);
            let mut bytes = encode(&Header::new(7, WORLD, kind, 0, 0), &()).unwrap();
            bytes.extend_from_slice(&body);
            let t = Topic::Obs(0);
            let any = |_: u32| true;
            let admitted = match Kind::from_u16(kind).unwrap() {
                Kind::Obs => a.admit::<Obs>(t, Kind::Obs, &bytes, any).map(|(_, b)| b.wellformed(&L)),
                Kind::Act => a.admit::<Act>(t, Kind::Act, &bytes, any).map(|(_, b)| b.wellformed(&L)),
                Kind::Hello => a.admit::<Hello>(t, Kind::Hello, &bytes, any).map(|(_, b)| b.wellformed(&L)),
                Kind::Report => a.admit::<Report>(t, Kind::Report, &bytes, any).map(|(_, b)| b.wellformed(&L)),
                Kind::DemoRequest => a.admit::<DemoRequest>(t, Kind::DemoRequest, &bytes, any).map(|(_, b)| b.wellformed(&L)),
                Kind::Demo => a.admit::<Demo>(t, Kind::Demo, &bytes, any).map(|(_, b)| b.wellformed(&L)),
                Kind::Control => a.admit::<Control>(t, Kind::Control, &bytes, any).map(|(_, b)| b.wellformed(&L)),
                Kind::Status | Kind::Heartbeat => None,
                Kind::Tuples => a.admit::<Tuples>(t, Kind::Tuples, &bytes, any).map(|(_, b)| b.wellformed(&L)),
            };
            match admitted {
                Some(r) => prop_assert_eq!(r, Ok(())),
                None => prop_assert!(
                    [Kind::Status as u16, Kind::Heartbeat as u16].contains(&kind)
                        || a.rejected.total() == 1
                ),
            }
        }
    }
}
