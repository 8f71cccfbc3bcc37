//! The confidence update of Alg. 2 (spec §5.2, "conf_k ← conf_k ± 1", clamped to
//! ±conf_limit) under the four scores of `navigator.prediction.score` — `survival` (the
//! spec's: the navigator was not captured), `cell` (each predicted predator reached its
//! predicted cell), `move` (each predicted move was the move made) and `rate` (a running hit
//! rate of the exact move) — and, whatever the score, the exact-move accuracy counted per
//! model and in the confusion table.

use memas_world::observed::ObservedMove;
use memas_world::{Action, Outcome, Snapshot};

use super::{Pending, Predicted, Predictor};
use crate::queries::QueryEvent;
use crate::scenario::PredictionScore;

/// The `rate` score keeps its confidences in thousandths of a point, so that a step of
/// 1/RATE_WINDOW of the way is not lost to rounding; they are shown in points like the others.
pub(super) const RATE_SCALE: i32 = 1000;

/// One step of the `rate` score (in thousandths): 1/RATE_WINDOW of the way from `c` to
/// `target` (integers, so every build and host computes the same).
pub(super) fn rate_step(c: i32, target: i32) -> i32 {
    // in i64: a large conf_limit times RATE_SCALE may not fit twice in an i32
    let (c, t) = (c as i64, target as i64);
    (c + (t - c) / crate::scenario::RATE_WINDOW as i64) as i32
}

impl Predictor {
    /// The models' confidences in points, within ±conf_limit.
    pub fn confidences(&self) -> Vec<i32> {
        match self.score {
            PredictionScore::Rate => self.conf.iter().map(|c| c / RATE_SCALE).collect(),
            _ => self.conf.clone(),
        }
    }

    /// Score prediction `p` on `snap`, the snapshot after its step, with `moves` the predators'
    /// moves into it: by the confidence score, and by the exact move.
    pub(super) fn score(&mut self, p: &Pending, snap: &Snapshot, moves: &[ObservedMove]) {
        let moved_as_predicted = snap
            .bodies
            .get(p.subject)
            .is_some_and(|b| b.cell == p.destination);
        // each predicted predator with the move it made, where that move is known
        let checked: Vec<(&Predicted, Action)> = p
            .predicted
            .iter()
            .filter(|_| moved_as_predicted)
            .filter_map(|q| Some((q, moves.iter().find(|m| m.body == q.body)?.action)))
            .collect();
        let outcomes: Vec<bool> = match self.score {
            PredictionScore::Cell => p
                .predicted
                .iter()
                .map(|q| snap.bodies.get(q.body).is_some_and(|b| b.cell == q.cell))
                .collect(),
            PredictionScore::Survival => vec![snap
                .bodies
                .get(p.subject)
                .is_some_and(|b| b.ended != Some(Outcome::Captured))],
            PredictionScore::Move | PredictionScore::Rate => {
                checked.iter().map(|(q, a)| q.action == Some(*a)).collect()
            }
        };
        for ok in outcomes {
            let c = &mut self.conf[p.model];
            *c = match self.score {
                PredictionScore::Rate => {
                    let target = self.limit.saturating_mul(RATE_SCALE);
                    rate_step(*c, if ok { target } else { -target })
                }
                _ => (*c + if ok { 1 } else { -1 }).clamp(-self.limit, self.limit),
            };
            if ok {
                self.counters.hits += 1;
            } else {
                self.counters.misses += 1;
            }
        }
        if let Some(log) = self.queries.as_mut() {
            let first = super::first_predator(snap);
            let online = p.model == self.models.len();
            for (q, a) in &checked {
                if let Some((state, valid)) = &q.view {
                    log.events.push(QueryEvent::Asked {
                        mission: p.at.0,
                        opponent: (q.body - first) as u32,
                        state: state.clone(),
                        valid: *valid,
                        answered: q.action,
                        actual: *a,
                        threat: snap
                            .bodies
                            .get(q.body)
                            .is_some_and(|b| b.cell == p.destination),
                        online,
                    });
                }
            }
        }
        for (q, a) in checked {
            let hit = q.action == Some(a);
            self.model_moves[p.model].0 += 1;
            self.model_moves[p.model].1 += hit as u64;
            if let Some(pa) = q.action {
                self.counters.confusion[pa.index()][a.index()] += 1;
            }
            if let Some(part) = q.part {
                let k = part as usize;
                self.counters.online_parts[k].0 += 1;
                self.counters.online_parts[k].1 += hit as u64;
            }
        }
    }
}
