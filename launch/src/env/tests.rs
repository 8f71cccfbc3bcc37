use super::*;
use crate::scenario::resolve;

fn scenario(set: &[&str]) -> Scenario {
    let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
    resolve(None, &set).expect("scenario")
}

/// Replay a recorded run's navigator actions into the environment: the same fields at
/// every step, the same predator moves, the same digest.
fn replays(sc: Scenario, missions: u64) {
    let (rec, digest) = record_run(&sc, missions).expect("recorded");
    assert_eq!(rec.len() as u64, missions);
    let mut env = Env::new(sc.clone()).expect("env");
    for (k, m) in rec.iter().enumerate() {
        let seed = (k == 0).then_some(sc.seed);
        let mut obs = env.reset(seed).expect("reset");
        assert_eq!(
            env.snapshot(),
            Some(&m.frames[0]),
            "mission {k}: the layout"
        );
        for (t, a) in m.actions.iter().enumerate() {
            let acts: Vec<(usize, i64)> = obs
                .iter()
                .filter(|o| o.obs.active)
                .map(|o| {
                    // no move recorded: it ended earlier in the phase (a collision, a
                    // capture) and any valid action is void
                    let a = a[o.agent].or_else(|| o.obs.valid.iter().next());
                    (o.agent, a.expect("a valid action").index() as i64)
                })
                .collect();
            obs = env.step(&acts).expect("a recorded action is valid");
            assert_eq!(
                env.frames().last(),
                Some(&m.frames[t + 1]),
                "mission {k}, step {t}: the field"
            );
        }
        assert_eq!(env.frames(), &m.frames[..], "mission {k}");
        assert!(env.is_over(), "mission {k} over with the run's");
        assert!(obs.iter().all(|o| !o.obs.active));
    }
    assert_eq!(env.digest(), digest, "the run's digest");
}

/// With the predators the caller's: two steps a world step, the predators' phase on the
/// field after the navigators' moves; played with the run's own moves, the run's digest.
#[test]
fn the_caller_can_play_the_predators_in_their_phase() {
    let sc = scenario(&["seed=9"]);
    let (rec, digest) = record_run(&sc, 6).expect("recorded");
    let mut env = Env::with_predators(sc.clone(), Predators::Caller).expect("env");
    assert_eq!(env.players(), 6);
    for (k, m) in rec.iter().enumerate() {
        let mut obs = env.reset((k == 0).then_some(sc.seed)).expect("reset");
        for (t, a) in m.actions.iter().enumerate() {
            for phase in [Phase::Navigators, Phase::Predators] {
                assert_eq!(env.phase(), phase);
                let acts: Vec<(usize, i64)> = obs
                    .iter()
                    .filter(|o| o.obs.active)
                    .map(|o| {
                        assert_eq!(o.role, phase.role(), "mission {k}, step {t}");
                        let a = a[o.agent].or_else(|| o.obs.valid.iter().next());
                        (o.agent, a.expect("a valid action").index() as i64)
                    })
                    .collect();
                if phase == Phase::Predators {
                    assert_eq!(acts.len(), 3, "every predator acts");
                    // the navigators' moves are on the field the predators observe
                    assert_eq!(env.frames().len(), t + 1);
                }
                obs = env.step(&acts).expect("the run's actions are valid");
            }
            assert_eq!(env.frames().last(), Some(&m.frames[t + 1]));
        }
        assert!(env.is_over());
        // every agent's last observation, predators' too (a truncation)
        let ends: Vec<usize> = obs.iter().map(|o| o.agent).collect();
        assert!(ends.ends_with(&[3, 4, 5]), "{ends:?}");
        assert!(obs
            .iter()
            .filter(|o| o.agent >= 3)
            .all(AgentStep::truncated));
    }
    assert_eq!(env.digest(), digest);
    // a predator's action in the navigators' phase is refused, naming it
    env.reset(None).unwrap();
    let e = env.step(&[(4, 0)]).unwrap_err().to_string();
    assert!(e.contains("predator 1 is not acting"), "{e}");
}

#[test]
fn without_predators_the_callers_step_is_the_whole_world_step() {
    let sc = scenario(&["predators=0"]);
    let mut env = Env::with_predators(sc, Predators::Caller).expect("env");
    let obs = env.reset(Some(2)).expect("reset");
    let acts: Vec<(usize, i64)> = obs
        .iter()
        .map(|o| (o.agent, o.obs.valid.iter().next().unwrap().index() as i64))
        .collect();
    env.step(&acts).expect("step");
    assert_eq!(env.step_index(), 1);
    assert_eq!(env.phase(), Phase::Navigators);
}

/// A mission left half-way still counts for the predators: one that switches policy at
/// mission 2 plays its new policy in the stream's mission 2 however mission 1 ended.
#[test]
fn a_mission_left_half_way_is_counted_by_the_predators() {
    let mut env = Env::new(scenario(&[])).expect("env");
    env.reset(Some(4)).expect("reset");
    env.reset(None).expect("reset");
    assert_eq!(env.mission_index(), 1);
    let obs = env.reset(None).expect("reset");
    assert_eq!(env.mission_index(), 2);
    assert_eq!(obs.len(), 3);
    assert!(env.predators.iter().all(|p| p.missions() == 2));
}

#[test]
fn the_same_seed_and_actions_give_memas_runs_missions() {
    replays(scenario(&["seed=7"]), 12);
}

/// The mutation check of this test: a predator that does not play (no predator phase)
/// would fail it at the first step a predator moves.
#[test]
fn and_so_do_other_scenarios() {
    replays(
        scenario(&[
            "seed=3",
            "navigators=4",
            "predators=1",
            "field.size=9",
            "field.reward=\"immediate\"",
        ]),
        8,
    );
}

#[test]
fn a_refused_action_names_the_mission_step_and_navigator_and_changes_nothing() {
    let mut env = Env::new(scenario(&[])).expect("env");
    assert!(matches!(env.step(&[]), Err(EnvError::NoMission { .. })));
    let obs = env.reset(Some(5)).expect("reset");
    let before = env.snapshot().cloned();
    let o = &obs[0];
    let bad = (0..5i64)
        .find(|a| !o.obs.valid.contains(Action::new(*a as u8).unwrap()))
        .unwrap_or(9);
    let all: Vec<(usize, i64)> = obs
        .iter()
        .map(|o| (o.agent, o.obs.valid.iter().next().unwrap().index() as i64))
        .collect();
    let mut wrong = all.clone();
    wrong[0].1 = bad;
    let e = env.step(&wrong).unwrap_err().to_string();
    assert!(
        e.starts_with("mission 0, step 0: navigator 0: action"),
        "{e}"
    );
    assert_eq!(env.snapshot().cloned(), before);
    let mut twice = all.clone();
    twice.push(all[0]);
    let e = env.step(&twice).unwrap_err().to_string();
    assert!(e.ends_with("two actions for navigator 0"), "{e}");
    let mut negative = all.clone();
    negative[1].1 = -1;
    let e = env.step(&negative).unwrap_err().to_string();
    assert!(e.contains("navigator 1: action -1 is not one of"), "{e}");
    let e = env.step(&all[1..]).unwrap_err();
    assert!(matches!(e, EnvError::Missing { agent: 0, .. }), "{e}");
    let e = env.step(&[(7, 0)]).unwrap_err();
    assert!(matches!(e, EnvError::NotActing { agent: 7, .. }), "{e}");
    env.step(&all).expect("valid actions");
    assert_eq!(env.step_index(), 1);
}

#[test]
fn terminations_and_truncations_follow_the_outcome() {
    let mut env = Env::new(scenario(&["predators=0", "field.max_steps=3"])).expect("env");
    let mut obs = env.reset(Some(1)).expect("reset");
    let mut ended = Vec::new();
    while !env.is_over() {
        let acts: Vec<(usize, i64)> = obs
            .iter()
            .filter(|o| o.obs.active)
            .map(|o| (o.agent, o.obs.valid.iter().next().unwrap().index() as i64))
            .collect();
        obs = env.step(&acts).expect("step");
        ended.extend(obs.iter().filter(|o| !o.obs.active).cloned());
    }
    assert_eq!(ended.len(), 3, "each navigator told once: {ended:?}");
    for o in &ended {
        let timeout = o.obs.outcome == Some(Outcome::Timeout);
        assert_eq!(o.truncated(), timeout);
        assert_eq!(o.terminated(), !timeout);
    }
    assert_eq!(env.state().len(), env.state_len());
    assert!(env.ansi().lines().count() == 13, "{}", env.ansi());
}
