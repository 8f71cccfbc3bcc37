//! Between the rules' types and the protocol's messages: snapshots, observations, outcome and
//! transition codes, and the names and frames of the world's side of the protocol.

use memas_bus::codec::{encode, Header};
use memas_bus::messages::{self, BodyMsg, SnapshotMsg};
use serde::Serialize;

use crate::geom::{ActionSet, Cell, Heading};
use crate::mission::{Observation, Transition};
use crate::snapshot::{Body, Field, Outcome, Role, Snapshot};

/// The name of agent `i` (global index) in logs, the node list and messages to users.
pub fn agent_label(navigators: usize, i: usize) -> String {
    if i < navigators {
        format!("navigator-{i}")
    } else {
        format!("predator-{}", i - navigators)
    }
}

/// Encode a frame; our own messages are far below the size limit.
pub fn frame<T: Serialize>(h: Header, body: &T) -> Vec<u8> {
    encode(&h, body).expect("own message encodes")
}

pub fn snapshot_to_msg(s: &Snapshot) -> SnapshotMsg {
    SnapshotMsg {
        width: s.field.width,
        height: s.field.height,
        mines: s.field.mine_cells().map(|c| (c.x, c.y)).collect(),
        flag: (s.field.flag.x, s.field.flag.y),
        bodies: s
            .bodies
            .iter()
            .map(|b| BodyMsg {
                role: (b.role == Role::Predator) as u8,
                x: b.cell.x,
                y: b.cell.y,
                heading: b.heading.index(),
                ended: b.ended.map_or(0, |o| o.code()),
            })
            .collect(),
    }
}

fn outcome_from_code(c: u8) -> Option<Outcome> {
    Outcome::ALL.into_iter().find(|o| o.code() == c)
}

/// Rebuild a snapshot from its message; `None` if it is inconsistent (untrusted input).
pub fn snapshot_from_msg(m: &SnapshotMsg) -> Option<Snapshot> {
    if m.width < 1 || m.height < 1 || m.width > 4096 || m.height > 4096 {
        return None;
    }
    let mut mines = vec![false; (m.width * m.height) as usize];
    let field_inside = |x: i32, y: i32| x >= 0 && y >= 0 && x < m.width && y < m.height;
    for &(x, y) in &m.mines {
        if !field_inside(x, y) {
            return None;
        }
        mines[(y * m.width + x) as usize] = true;
    }
    if !field_inside(m.flag.0, m.flag.1) {
        return None;
    }
    let mut bodies = Vec::with_capacity(m.bodies.len());
    for b in &m.bodies {
        if !field_inside(b.x, b.y) || b.heading > 7 || b.role > 1 {
            return None;
        }
        bodies.push(Body {
            role: if b.role == 1 {
                Role::Predator
            } else {
                Role::Navigator
            },
            cell: Cell::new(b.x, b.y),
            heading: Heading::new(b.heading),
            ended: if b.ended == 0 {
                None
            } else {
                Some(outcome_from_code(b.ended)?)
            },
        });
    }
    Some(Snapshot {
        field: Field {
            width: m.width,
            height: m.height,
            mines,
            flag: Cell::new(m.flag.0, m.flag.1),
        },
        bodies,
    })
}

pub(super) fn transition_code(t: Transition) -> u8 {
    match t {
        Transition::Continue => 0,
        Transition::Success => 1,
        Transition::Failure => 2,
    }
}

/// Rebuild an observation for agent `agent` from its message; `None` if inconsistent.
pub fn observation_from_msg(agent: usize, step: u32, m: &messages::Obs) -> Option<Observation> {
    Some(Observation {
        agent,
        step,
        active: m.active,
        reward: m.reward,
        transition: match m.transition {
            0 => Transition::Continue,
            1 => Transition::Success,
            2 => Transition::Failure,
            _ => return None,
        },
        outcome: if m.outcome == 0 {
            None
        } else {
            Some(outcome_from_code(m.outcome)?)
        },
        state: m.state.clone(),
        valid: ActionSet::from_bits(m.valid),
    })
}

/// p50, p90, p99, max and count of `v`.
pub fn percentiles(v: &[f32]) -> [f64; 5] {
    if v.is_empty() {
        return [f64::NAN, f64::NAN, f64::NAN, f64::NAN, 0.0];
    }
    let mut s = v.to_vec();
    s.sort_by(f32::total_cmp);
    let at = |q: f64| s[((s.len() - 1) as f64 * q).round() as usize] as f64;
    [at(0.5), at(0.9), at(0.99), at(1.0), s.len() as f64]
}
