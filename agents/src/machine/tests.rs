use super::*;
use memas_world::{StateLayout, Transition};

fn obs(active: bool, valid: ActionSet) -> Observation {
    crate::fixtures::obs(0, active, valid, 0.0, Transition::Continue)
}

/// A peer table of these fitnesses (AE qualities at their defaults).
fn peers(fitness: [f64; 3]) -> [Peer; 3] {
    fitness.map(|fitness| Peer {
        fitness,
        ..Peer::default()
    })
}

#[test]
fn the_fittest_navigator_learns_alone_and_a_weaker_one_asks() {
    let spec = NavigatorSpec::default();
    let mut n0 = Navigator::new(0, 1, &StateLayout::adapted(), spec.clone());
    n0.history.push_back(true);
    n0.begin_mission(1, &peers([0.5, 0.2, 0.1]));
    assert!(matches!(
        n0.observe(&obs(true, ActionSet::ALL), None).0,
        Decision::Act(_)
    ));
    // never varied, so the demonstration is what it does
    let spec = NavigatorSpec {
        variation_prob: 0.0,
        ..spec
    };
    let mut n2 = Navigator::new(2, 1, &StateLayout::adapted(), spec);
    n2.begin_mission(1, &peers([0.5, 0.2, 0.1]));
    assert_eq!(
        n2.observe(&obs(true, ActionSet::ALL), None).0,
        Decision::Ask { teacher: 0 }
    );
    assert_eq!(
        n2.on_demo(Action::RIGHT, ActionSet::ALL),
        Some(Action::RIGHT)
    );
    assert_eq!(n2.counters.demos_received, 1);
}

#[test]
fn own_variation_hands_the_step_to_the_students_own_choice() {
    let peers = peers([0.5, 0.2, 0.1]);
    let ask = |seed: u64, spec: NavigatorSpec| {
        let mut n = Navigator::new(2, seed, &StateLayout::adapted(), spec);
        n.begin_mission(1, &peers);
        let o = obs(true, ActionSet::ALL);
        assert_eq!(n.observe(&o, None).0, Decision::Ask { teacher: 0 });
        (n, o)
    };
    for seed in 0..50 {
        let spec = NavigatorSpec {
            variation: Variation::Own,
            variation_prob: 1.0,
            ..NavigatorSpec::default()
        };
        let (mut n, o) = ask(seed, spec);
        let own = n.td.clone().choose(&o.state, ActionSet::ALL);
        assert_eq!(n.on_demo(Action::LEFT, ActionSet::ALL), own);
    }
    // never varied: the demonstration itself
    let spec = NavigatorSpec {
        variation: Variation::Own,
        variation_prob: 0.0,
        ..NavigatorSpec::default()
    };
    let (mut n, _) = ask(1, spec);
    assert_eq!(n.on_demo(Action::LEFT, ActionSet::ALL), Some(Action::LEFT));
}
// a teacher's answer and its own step's learning: process.rs
// `a_teachers_answer_waits_for_its_own_learning_of_that_step`

/// A policy that answers `answer`, records what it is told, and can teach or take
/// demonstrations as asked.
struct Scripted {
    answer: u8,
    teaches: bool,
    learns: bool,
    told: std::sync::Arc<std::sync::Mutex<Vec<String>>>,
}

impl Policy for Scripted {
    fn act(&mut self, s: &PolicyStep) -> Result<u8, String> {
        let told = format!("act {} {} {:?}", s.mission, s.obs.step, s.executed);
        self.told.lock().unwrap().push(told);
        Ok(self.answer)
    }
    fn end_mission(&mut self, s: &PolicyStep) -> Result<(), String> {
        let told = format!("end {} {:?}", s.mission, s.obs.outcome);
        self.told.lock().unwrap().push(told);
        Err("no".into())
    }
    fn teaches(&self) -> bool {
        self.teaches
    }
    fn learns_from_demos(&self) -> bool {
        self.learns
    }
    fn demonstrate(&mut self, _: &[f64], _: ActionSet) -> Result<u8, String> {
        Ok(self.answer)
    }
    fn on_demo(&mut self, a: Action, s: &PolicyStep) -> Result<(), String> {
        let told = format!("demo {} on {} {}", a.index(), s.mission, s.obs.step);
        self.told.lock().unwrap().push(told);
        Ok(())
    }
    fn checkpoint(&mut self) -> Result<Option<Vec<u8>>, String> {
        Ok(None)
    }
    fn restore(&mut self, _: &[u8]) -> Result<(), String> {
        Err("none".into())
    }
}

fn external(index: usize, answer: u8, teaches: bool, learns: bool) -> (Navigator, Told) {
    let told = Told::default();
    let p = Scripted {
        answer,
        teaches,
        learns,
        told: told.clone(),
    };
    let n = Navigator::new(index, 1, &StateLayout::adapted(), NavigatorSpec::default())
        .with_policy(Box::new(p));
    (n, told)
}
type Told = std::sync::Arc<std::sync::Mutex<Vec<String>>>;

#[test]
fn an_external_policy_decides_and_its_bad_answers_end_the_navigator() {
    let (mut n, told) = external(0, 3, true, false);
    n.begin_mission(4, &peers([0.0, 0.9, 0.9]));
    // fitter peers, but a policy that takes no demonstrations never asks
    let (d, tuple) = n.observe(&obs(true, ActionSet::ALL), None);
    assert_eq!(d, Decision::Act(Action::new(3).unwrap()));
    assert!(tuple.is_none(), "it learns by itself: no tuple");
    n.observe(&obs(true, ActionSet::ALL), None);
    assert_eq!(
        *told.lock().unwrap(),
        ["act 4 0 None", "act 4 0 Some(Action(3))"]
    );
    // an action outside the valid set
    let d = n.observe(&obs(true, ActionSet::from_bits(0b00011)), None).0;
    assert_eq!(d, Decision::Failed);
    let why = n.failure.take().unwrap();
    assert!(
        why.starts_with("mission 4, step 0: act returned action 3, not one of"),
        "{why}"
    );
    // its end_mission's error
    assert_eq!(
        n.observe(&obs(false, ActionSet::EMPTY), None).0,
        Decision::Failed
    );
    assert_eq!(
        n.failure.take().as_deref(),
        Some("mission 4, step 0: end_mission failed: no")
    );
}

#[test]
fn a_navigator_that_cannot_teach_is_never_the_teacher_and_one_that_learns_asks() {
    let (pupil, _) = external(0, 0, false, false);
    assert!(!pupil.teaches() && !pupil.as_peer().teaches);
    let mut table = peers([0.9, 0.5, 0.1]);
    table[0].teaches = false;
    // navigator 2 asks the fittest that can teach: 1, not 0
    let mut n2 = Navigator::new(2, 1, &StateLayout::adapted(), NavigatorSpec::default());
    n2.begin_mission(1, &table);
    assert_eq!(
        n2.observe(&obs(true, ActionSet::ALL), None).0,
        Decision::Ask { teacher: 1 }
    );
    // navigator 1, second fittest, asks nobody: the fittest cannot teach
    let mut n1 = Navigator::new(1, 1, &StateLayout::adapted(), NavigatorSpec::default());
    n1.history.extend([true, false]);
    n1.begin_mission(1, &table);
    assert!(matches!(
        n1.observe(&obs(true, ActionSet::ALL), None).0,
        Decision::Act(_)
    ));
    // an external student that takes demonstrations asks, and executes the demonstration
    let (mut s, told) = external(2, 0, true, true);
    s.begin_mission(1, &peers([0.9, 0.5, 0.1]));
    assert_eq!(
        s.observe(&obs(true, ActionSet::ALL), None).0,
        Decision::Ask { teacher: 0 }
    );
    assert_eq!(
        s.on_demo(Action::RIGHT, ActionSet::ALL),
        Some(Action::RIGHT)
    );
    assert_eq!(*told.lock().unwrap(), ["demo 4 on 1 0"]);
    assert_eq!(
        s.executed,
        Some(Action::RIGHT),
        "told at its next act or end_mission"
    );
}

/// What a PTL navigator shares (`[navigator.ptl]`): every tuple it learns (spec §7), only a
/// mission's outcome (`terminal`), and nothing after the transfer period (`until`).
#[test]
fn ptl_shares_every_tuple_the_outcome_only_or_nothing_after_its_period() {
    use crate::scenario::PtlSpec;
    // the tuples shared over a mission of three steps that ends in a success at mission `m`
    let shared = |ptl: PtlSpec, m: u64| -> Vec<f64> {
        let spec = NavigatorSpec {
            social: Social::Ptl,
            ptl,
            ..NavigatorSpec::default()
        };
        let mut n = Navigator::new(0, 1, &StateLayout::adapted(), spec);
        n.begin_mission(m, &peers([0.0; 3]));
        let mut out = Vec::new();
        for step in 0..4u32 {
            let end = step == 3;
            let o = crate::fixtures::obs(
                0,
                !end,
                if end {
                    ActionSet::EMPTY
                } else {
                    ActionSet::ALL
                },
                if end { 1.0 } else { 0.0 },
                if end {
                    Transition::Success
                } else {
                    Transition::Continue
                },
            );
            if let Some((_, _, q)) = n.observe(&o, None).1 {
                out.push(q);
            }
        }
        out
    };
    let every = shared(PtlSpec::default(), 5);
    assert_eq!(every.len(), 3, "one tuple for each action taken");
    let terminal = shared(
        PtlSpec {
            share: PtlShare::Terminal,
            ..PtlSpec::default()
        },
        5,
    );
    assert_eq!(terminal, [every[2]], "the outcome's tuple alone");
    let period = PtlSpec {
        until: 5,
        ..PtlSpec::default()
    };
    assert_eq!(shared(period, 4).len(), 3);
    assert!(
        shared(period, 5).is_empty(),
        "nothing from mission `until` on"
    );
    // a navigator of another mode shares nothing
    let mut n = Navigator::new(0, 1, &StateLayout::adapted(), NavigatorSpec::default());
    n.begin_mission(1, &peers([0.0; 3]));
    n.observe(&obs(true, ActionSet::ALL), None);
    assert!(n.observe(&obs(true, ActionSet::ALL), None).1.is_none());
}

#[test]
fn a_frozen_navigator_is_greedy_asks_no_one_and_learns_nothing() {
    // a weaker navigator that would ask the fittest, frozen: it acts on its own, greedily
    // (ε 0 across missions), and its learner takes nothing in
    let mut n = Navigator::new(2, 1, &StateLayout::adapted(), NavigatorSpec::default()).frozen();
    let codes = n.codes();
    for m in 1..4 {
        n.begin_mission(m, &peers([0.5, 0.2, 0.1]));
        for _ in 0..5 {
            let (d, learned) = n.observe(&obs(true, ActionSet::ALL), None);
            assert!(matches!(d, Decision::Act(_)), "{d:?}");
            assert!(learned.is_none());
        }
        n.observe(&obs(false, ActionSet::ALL), None);
        assert_eq!(n.td.eps_action(), 0.0, "mission {m}");
    }
    assert_eq!(n.codes(), codes, "it learnt");
    assert_eq!(n.counters, Counters::default());
}
