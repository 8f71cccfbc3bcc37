//! The predators' decisions reconstructed from consecutive snapshots (`observed_moves`) are
//! exactly what the predators saw and did, captures of both kinds and timeouts included.

use memas_world::observed::{observed_moves, predator_phase};
use memas_world::rng::stream;
use memas_world::{Action, Mission, Outcome, Phase, Role, Snapshot, TaskConfig};
use rand::Rng;

/// What predator `i` saw and did at a step.
#[derive(Debug, PartialEq)]
struct Decision {
    body: usize,
    state: Vec<f64>,
    valid: u8,
    action: Action,
}

#[test]
fn every_predator_move_is_reconstructed_exactly_from_the_snapshots_around_it() {
    // a small crowded field: many captures, both by a navigator stepping onto a predator and
    // by a predator's move, and timeouts
    let mut task = TaskConfig::adapted(3, 3);
    task.width = 6;
    task.height = 6;
    task.mines = 3;
    task.max_steps = 12;
    let (mut compared, mut phase1, mut phase2, mut timeouts) = (0, 0, 0, 0);
    for seed in 0..40u64 {
        let mut wr = stream(seed, "world", 0, "missions");
        let mut pr = stream(seed, "navigator", 0, "policy");
        for _ in 0..10 {
            let mut m = Mission::new(&task, &mut wr);
            let mut pending: Option<(Snapshot, Vec<Decision>)> = None;
            let check = |before: &Snapshot, truth: &[Decision], after: &Snapshot| {
                let seen = observed_moves(before, after, &task.layout);
                assert_eq!(seen.skipped, 0);
                let got: Vec<Decision> = seen
                    .moves
                    .into_iter()
                    .map(|o| Decision {
                        body: o.body,
                        state: o.view.state,
                        valid: o.view.valid.bits(),
                        action: o.action,
                    })
                    .collect();
                assert_eq!(got, truth);
                truth.len()
            };
            while !m.is_over() {
                let navs = m.begin_phase(Phase::Navigators);
                let before = m.snapshot().clone();
                if let Some((b, truth)) = pending.take() {
                    compared += check(&b, &truth, &before);
                }
                let mut acts = Vec::new();
                for i in navs {
                    let o = m.observe(i);
                    if o.active {
                        acts.push((i, o.valid.nth(pr.random_range(0..o.valid.len())).unwrap()));
                    }
                }
                m.apply(Phase::Navigators, &acts);
                let caught_moving = |s: &Snapshot| {
                    s.bodies
                        .iter()
                        .filter(|b| b.ended == Some(Outcome::Captured))
                        .count()
                };
                let c1 = caught_moving(m.snapshot()) - caught_moving(&before);
                let mut truth = Vec::new();
                let mut acts = Vec::new();
                for i in m.begin_phase(Phase::Predators) {
                    let o = m.observe(i);
                    let a = o.valid.nth(pr.random_range(0..o.valid.len())).unwrap();
                    truth.push(Decision {
                        body: i,
                        state: o.state,
                        valid: o.valid.bits(),
                        action: a,
                    });
                    acts.push((i, a));
                }
                let mid = m.snapshot().clone();
                m.apply(Phase::Predators, &acts);
                phase1 += c1;
                phase2 += caught_moving(m.snapshot()) - caught_moving(&mid);
                m.end_step();
                timeouts += m
                    .snapshot()
                    .bodies
                    .iter()
                    .filter(|b| b.ended == Some(Outcome::Timeout))
                    .count()
                    * m.is_over() as usize;
                pending = Some((before, truth));
            }
            // the last step: the closing observation shows the field after it
            let (b, truth) = pending.take().unwrap();
            compared += check(&b, &truth, m.snapshot());
        }
    }
    assert!(compared > 3000, "{compared} decisions compared");
    assert!(
        phase1 > 10 && phase2 > 10,
        "captures: {phase1} stepping onto a predator, {phase2} by a predator's move"
    );
    assert!(timeouts > 10, "{timeouts} timeouts");
}

#[test]
fn snapshots_of_different_missions_reconstruct_nothing() {
    let task = TaskConfig::adapted(3, 3);
    let mut wr = stream(1, "world", 0, "missions");
    let a = Mission::new(&task, &mut wr).snapshot().clone();
    let b = Mission::new(&task, &mut wr).snapshot().clone();
    assert!(predator_phase(&a, &b).is_none());
    let seen = observed_moves(&a, &b, &task.layout);
    assert!(seen.moves.is_empty());
    assert_eq!(seen.skipped, 3);
    // a predator always moves one cell: one that stayed or jumped two matches no action
    let mut c = a.clone();
    let preds: Vec<usize> = (0..c.bodies.len())
        .filter(|&i| c.bodies[i].role == Role::Predator)
        .collect();
    for &p in &preds[..2] {
        let v = a.phase_view(p, &task.layout);
        let (cell, heading) = v.valid.nth(0).unwrap().apply(v.cell, v.heading);
        c.bodies[p].cell = cell;
        c.bodies[p].heading = heading;
    }
    let seen = observed_moves(&a, &c, &task.layout);
    assert_eq!((seen.moves.len(), seen.skipped), (2, 1));
    c.bodies[preds[2]].cell = c.bodies[preds[2]].cell.step(c.bodies[preds[2]].heading, 2);
    let seen = observed_moves(&a, &c, &task.layout);
    assert_eq!((seen.moves.len(), seen.skipped), (2, 1));
}
