//! The mission rules of spec §3.3–3.6: outcome classification order, collisions, captures
//! (both ways), predator immunity to mines, timeouts, and invariants under random play.

use memas_world::digest::RunDigest;
use memas_world::rng::stream;
use memas_world::{
    Action, Body, Cell, Field, Heading, Mission, Outcome, Phase, Role, Snapshot, TaskConfig,
    Transition,
};
use proptest::prelude::*;
use rand::Rng;

fn field(w: i32, mines: &[Cell], flag: Cell) -> Field {
    let mut m = vec![false; (w * w) as usize];
    for c in mines {
        m[(c.y * w + c.x) as usize] = true;
    }
    Field {
        width: w,
        height: w,
        mines: m,
        flag,
    }
}

fn body(role: Role, x: i32, y: i32, h: Heading) -> Body {
    Body {
        role,
        cell: Cell::new(x, y),
        heading: h,
        ended: None,
    }
}

fn cfg(n: usize, p: usize) -> TaskConfig {
    let mut c = TaskConfig::adapted(n, p);
    c.width = 8;
    c.height = 8;
    c.mines = 0;
    c
}

fn outcome(m: &Mission, i: usize) -> Option<Outcome> {
    m.snapshot().bodies[i].ended
}

#[test]
fn reaching_the_flag_is_success_with_reward_one() {
    let snap = Snapshot {
        field: field(8, &[], Cell::new(3, 2)),
        bodies: vec![body(Role::Navigator, 3, 3, Heading::N)],
    };
    let mut m = Mission::from_snapshot(&cfg(1, 0), snap);
    m.begin_phase(Phase::Navigators);
    m.observe(0);
    assert!(m.apply(Phase::Navigators, &[(0, Action::FRONT)]).is_empty());
    m.end_step();
    assert!(m.is_over());
    let o = m.observe(0);
    assert_eq!(
        (o.active, o.reward, o.transition),
        (false, 1.0, Transition::Success)
    );
    assert_eq!(o.outcome, Some(Outcome::Success));
}

#[test]
fn collision_ends_both_navigators_and_beats_mine_and_capture() {
    // navigator 1 sits on a mine cell (2, 2) together with… nothing; navigator 0 walks onto it:
    // collision is classified before mine.
    let snap = Snapshot {
        field: field(8, &[Cell::new(2, 2)], Cell::new(7, 7)),
        bodies: vec![
            body(Role::Navigator, 2, 3, Heading::N),
            body(Role::Navigator, 2, 2, Heading::S),
        ],
    };
    let mut m = Mission::from_snapshot(&cfg(2, 0), snap);
    m.begin_phase(Phase::Navigators);
    // navigator 1 acts second: its move is void, it already collided
    let errs = m.apply(Phase::Navigators, &[(0, Action::FRONT), (1, Action::LEFT)]);
    assert!(errs.is_empty(), "{errs:?}");
    assert_eq!(m.snapshot().bodies[1].cell, Cell::new(2, 2));
    assert_eq!(outcome(&m, 0), Some(Outcome::Collision));
    assert_eq!(outcome(&m, 1), Some(Outcome::Collision));
}

#[test]
fn walking_onto_a_predator_is_a_capture_before_a_mine_and_credits_the_predator() {
    let snap = Snapshot {
        field: field(8, &[Cell::new(4, 4)], Cell::new(0, 0)),
        bodies: vec![
            body(Role::Navigator, 4, 5, Heading::N),
            body(Role::Predator, 4, 4, Heading::S),
        ],
    };
    let mut m = Mission::from_snapshot(&cfg(1, 1), snap);
    m.begin_phase(Phase::Navigators);
    m.apply(Phase::Navigators, &[(0, Action::FRONT)]);
    assert_eq!(outcome(&m, 0), Some(Outcome::Captured));
    // the predator's next observation reports the capture as a terminal success
    let ids = m.begin_phase(Phase::Predators);
    assert!(ids.contains(&1));
    let o = m.observe(1);
    assert_eq!((o.reward, o.transition), (1.0, Transition::Success));
}

#[test]
fn a_predator_moving_onto_a_navigator_captures_it_and_ignores_mines() {
    let snap = Snapshot {
        field: field(8, &[Cell::new(5, 5)], Cell::new(0, 0)),
        bodies: vec![
            body(Role::Navigator, 5, 4, Heading::N),
            body(Role::Predator, 5, 6, Heading::N),
        ],
    };
    let mut m = Mission::from_snapshot(&cfg(1, 1), snap);
    m.begin_phase(Phase::Navigators);
    m.apply(Phase::Navigators, &[(0, Action::RIGHT)]); // to (6, 4)
    m.begin_phase(Phase::Predators);
    m.apply(Phase::Predators, &[(1, Action::FRONT)]); // onto the mine (5, 5): immune
    assert_eq!(m.snapshot().bodies[1].cell, Cell::new(5, 5));
    assert!(m.snapshot().bodies[1].is_active());
    m.end_step();
    m.begin_phase(Phase::Navigators);
    m.apply(Phase::Navigators, &[(0, Action::LEFT)]); // heading E → N, to (6, 3)
    m.begin_phase(Phase::Predators);
    m.apply(Phase::Predators, &[(1, Action::FRONT)]); // (5, 4)
    m.end_step();
    m.begin_phase(Phase::Navigators);
    m.apply(Phase::Navigators, &[(0, Action::LEFT)]); // N → W, to (5, 3)
    m.begin_phase(Phase::Predators);
    m.apply(Phase::Predators, &[(1, Action::FRONT)]); // (5, 3): capture
    assert_eq!(outcome(&m, 0), Some(Outcome::Captured));
    m.end_step();
    assert!(m.is_over());
}

#[test]
fn a_navigator_still_active_after_max_steps_times_out() {
    let mut c = cfg(1, 0);
    c.max_steps = 2;
    let snap = Snapshot {
        field: field(8, &[], Cell::new(7, 7)),
        bodies: vec![body(Role::Navigator, 0, 4, Heading::N)],
    };
    let mut m = Mission::from_snapshot(&c, snap);
    for _ in 0..2 {
        m.run_step(|o| o.valid.nth(0));
    }
    assert!(m.is_over());
    assert_eq!(outcome(&m, 0), Some(Outcome::Timeout));
    let mut last = None;
    m.close(|o| last = Some(o));
    let o = last.unwrap();
    assert_eq!((o.active, o.transition), (false, Transition::Continue));
    assert_eq!(m.navigator_results()[0].steps, 2);
}

#[test]
fn a_dead_end_turns_the_agent_around_before_it_observes() {
    let snap = Snapshot {
        field: field(8, &[], Cell::new(7, 7)),
        bodies: vec![body(Role::Navigator, 0, 0, Heading::NW)],
    };
    let mut m = Mission::from_snapshot(&cfg(1, 0), snap);
    m.begin_phase(Phase::Navigators);
    let o = m.observe(0);
    assert_eq!(m.snapshot().bodies[0].heading, Heading::SE);
    assert!(!o.valid.is_empty());
}

#[test]
fn invalid_and_out_of_turn_actions_are_refused() {
    let snap = Snapshot {
        field: field(8, &[], Cell::new(7, 7)),
        bodies: vec![
            body(Role::Navigator, 0, 4, Heading::W),
            body(Role::Predator, 4, 4, Heading::N),
        ],
    };
    let mut m = Mission::from_snapshot(&cfg(1, 1), snap);
    m.begin_phase(Phase::Navigators);
    let e = m.apply(Phase::Navigators, &[(0, Action::FRONT), (1, Action::FRONT)]);
    assert_eq!(e.len(), 2, "{e:?}");
    assert_eq!(m.snapshot().bodies[0].cell, Cell::new(0, 4));
}

#[test]
fn config_validation_names_the_key() {
    let mut c = TaskConfig::adapted(3, 3);
    assert!(c.validate().is_ok());
    c.mines = 200;
    assert_eq!(c.validate().unwrap_err().key, "field.mines");
    c.mines = 0;
    c.navigators = 200;
    assert_eq!(c.validate().unwrap_err().key, "navigators");
    c.navigators = 3;
    c.max_steps = 0;
    assert_eq!(c.validate().unwrap_err().key, "max_steps");
}

fn play(seed: u64, task: &TaskConfig, missions: u64) -> (String, u64) {
    let mut wr = stream(seed, "world", 0, "missions");
    let mut pr = stream(seed, "navigator", 0, "policy");
    let mut d = RunDigest::new();
    for k in 0..missions {
        let mut m = Mission::new(task, &mut wr);
        while !m.is_over() {
            let (errs, acts) = m.run_step(|o| {
                o.active
                    .then(|| o.valid.nth(pr.random_range(0..o.valid.len())))
                    .flatten()
            });
            assert!(errs.is_empty());
            d.absorb_step(k, &m, &acts);
        }
    }
    let steps = d.steps();
    (d.finish_hex(), steps)
}

#[test]
fn the_same_seed_gives_the_same_digest() {
    let t = TaskConfig::adapted(3, 3);
    let a = play(5, &t, 50);
    assert_eq!(a, play(5, &t, 50));
    assert_ne!(a.0, play(6, &t, 50).0);
    assert!(a.1 > 50);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn random_play_keeps_every_rule(seed in 0u64..1_000_000, navs in 1usize..5, preds in 0usize..4) {
        let task = TaskConfig::adapted(navs, preds);
        let mut wr = stream(seed, "world", 0, "missions");
        let mut pr = stream(seed, "navigator", 0, "policy");
        for _ in 0..5 {
            let mut m = Mission::new(&task, &mut wr);
            // initial placement: distinct cells, no mine, flag free
            let s = m.snapshot().clone();
            for (i, b) in s.bodies.iter().enumerate() {
                prop_assert!(!s.field.is_mine(b.cell));
                prop_assert!(b.cell != s.field.flag);
                prop_assert!(s.bodies[..i].iter().all(|o| o.cell != b.cell));
            }
            prop_assert_eq!(s.field.mine_cells().count(), task.mines);
            while !m.is_over() {
                m.run_step(|o| o.active.then(|| o.valid.nth(pr.random_range(0..o.valid.len()))).flatten());
                let s = m.snapshot();
                for b in &s.bodies {
                    prop_assert!(s.field.inside(b.cell));
                }
                let active: Vec<_> = s.bodies.iter().filter(|b| b.role == Role::Navigator && b.is_active()).collect();
                for (i, a) in active.iter().enumerate() {
                    prop_assert!(active[..i].iter().all(|o| o.cell != a.cell));
                    prop_assert!(!s.field.is_mine(a.cell));
                    prop_assert!(s.bodies.iter().all(|p| p.role != Role::Predator || p.cell != a.cell));
                }
                prop_assert!(m.step() <= task.max_steps);
            }
            for r in m.navigator_results() {
                prop_assert!(r.steps <= task.max_steps);
                if r.outcome == Outcome::Success {
                    prop_assert!(r.steps as i32 >= r.start_distance);
                }
            }
        }
    }
}
