//! What an observer can tell of the predators' decisions from two consecutive snapshots of a
//! mission: the field the predators decided on at a step, each predator's view of it and the
//! move it made. Online opponent models learn from this (agents' `online`), and prediction
//! accuracy is scored with it; neither sees a predator's network or private state, only the
//! bodies, cells and headings every navigator is sent.
//!
//! The reconstruction follows the step order of [`crate::Mission`] (spec §3.6): navigators
//! move first, then every predator decides on the field after the navigator moves. So the
//! predators' field is the later snapshot with each predator put back where it stood, and with
//! the navigators that were still active when the predators decided active again: those caught
//! by a predator's move (phase 2) and those timed out at the end of the step. A navigator caught
//! because it stepped onto a predator (phase 1) had ended before the predators decided; it is
//! told apart by its cell, which is that predator's cell before the step.

use crate::geom::Action;
use crate::snapshot::{Outcome, PhaseView, Role, Snapshot, StateLayout};

/// One predator's decision at a step, as an observer reconstructs it.
#[derive(Debug, Clone, PartialEq)]
pub struct ObservedMove {
    /// The predator's body index in the snapshot.
    pub body: usize,
    /// What the predator saw and could do when it decided (its state vector after any
    /// dead-end turn, its valid actions, its cell and heading).
    pub view: PhaseView,
    /// The move it made.
    pub action: Action,
    /// Chebyshev distance to the nearest navigator active when it decided (`None`: none was).
    pub nearest_navigator: Option<i32>,
}

/// The predators' decisions of one step that could be reconstructed, and how many could not.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Observed {
    pub moves: Vec<ObservedMove>,
    /// Predators whose move matches no valid action of their reconstructed view, or every
    /// predator when the two snapshots are not of consecutive steps of one mission.
    pub skipped: u64,
}

/// The field the predators decided on during the step between `before` (the snapshot at the
/// step's start, as the navigators observed it) and `after` (the next one); `None` when the two
/// cannot be consecutive snapshots of one mission (another field or other bodies).
pub fn predator_phase(before: &Snapshot, after: &Snapshot) -> Option<Snapshot> {
    if before.field != after.field
        || before.bodies.len() != after.bodies.len()
        || before
            .bodies
            .iter()
            .zip(&after.bodies)
            .any(|(b, a)| b.role != a.role || (b.ended.is_some() && a.ended != b.ended))
    {
        return None;
    }
    let mut s = after.clone();
    for (i, b) in before.bodies.iter().enumerate() {
        match b.role {
            Role::Predator => {
                s.bodies[i].cell = b.cell;
                s.bodies[i].heading = b.heading;
            }
            Role::Navigator if b.ended.is_none() => {
                let stepped_onto_a_predator = || {
                    before
                        .bodies
                        .iter()
                        .any(|p| p.role == Role::Predator && p.cell == after.bodies[i].cell)
                };
                let active_when_predators_decided = match after.bodies[i].ended {
                    None | Some(Outcome::Timeout) => true,
                    Some(Outcome::Captured) => !stepped_onto_a_predator(),
                    Some(_) => false,
                };
                if active_when_predators_decided {
                    s.bodies[i].ended = None;
                }
            }
            Role::Navigator => {}
        }
    }
    Some(s)
}

/// Every predator's decision between `before` and `after` (see [`predator_phase`]), its view
/// in `layout`.
pub fn observed_moves(before: &Snapshot, after: &Snapshot, layout: &StateLayout) -> Observed {
    let predators = || (0..after.bodies.len()).filter(|&i| after.bodies[i].role == Role::Predator);
    let Some(field) = predator_phase(before, after) else {
        return Observed {
            moves: Vec::new(),
            skipped: predators().count() as u64,
        };
    };
    let mut out = Observed::default();
    for i in predators() {
        let view = field.phase_view(i, layout);
        let to = &after.bodies[i];
        match view
            .valid
            .iter()
            .find(|a| a.apply(view.cell, view.heading) == (to.cell, to.heading))
        {
            Some(action) => out.moves.push(ObservedMove {
                body: i,
                nearest_navigator: field
                    .bodies
                    .iter()
                    .filter(|b| b.role == Role::Navigator && b.is_active())
                    .map(|b| b.cell.chebyshev(view.cell))
                    .min(),
                view,
                action,
            }),
            None => out.skipped += 1,
        }
    }
    out
}
