//! What the online model learns besides the predator moves a navigator observes: the moves a
//! teacher's demonstration taught (`teach_models`), and D before the run (`online_prime`).

use std::time::Instant;

use memas_world::{Action, Role, Snapshot};

use super::{first_predator, Predictor, Taught};
use crate::predator::Instance;

impl Predictor {
    /// A teacher's demonstration of `demo` for body `subject` of `snap` came with its model's
    /// predicted moves of the detected predators (`teach_models`): the online model learns
    /// each on the predator's view after the demonstrated move, as if observed, at this
    /// agent's next step — so that what it answers its own students within this step never
    /// depends on when the demonstration came. A body that is not a predator, or a move its
    /// view does not allow, is refused and counted.
    pub fn learn_taught(
        &mut self,
        snap: &Snapshot,
        subject: usize,
        demo: Action,
        moves: &[(u32, u8)],
    ) {
        if self.online.is_none() || subject >= snap.bodies.len() {
            return;
        }
        let first = first_predator(snap);
        let moved = snap.with_move(subject, demo);
        for &(body, a) in moves {
            let body = body as usize;
            let ok = snap
                .bodies
                .get(body)
                .is_some_and(|b| b.role == Role::Predator);
            let view = ok.then(|| moved.phase_view(body, &self.layout));
            match (view, Action::new(a)) {
                (Some(v), Some(a)) if v.valid.contains(a) => {
                    self.taught.push(Taught {
                        opponent: body - first,
                        state: v.state,
                        action: a,
                    });
                    self.counters.taught_moves += 1;
                }
                _ => self.counters.taught_refused += 1,
            }
        }
    }

    /// The online model learns each predator's recorded moves (`online_prime`; D's instances,
    /// predator k's in `by_predator[k]`) before the run; the time counts as training (MT).
    pub fn prime_online(&mut self, by_predator: &[&[Instance]]) {
        if let Some(online) = self.online.as_mut() {
            let t0 = Instant::now();
            online.prime(by_predator);
            self.counters.train += t0.elapsed();
        }
    }
}
