use super::*;
use crate::fixtures::classic_state as state;

#[test]
fn a_seen_state_is_answered_from_the_table_an_unseen_one_by_the_fallback() {
    let mut m = OnlineModel::new(&StateLayout::classic(), 0.5, 0.9, OnlineFallback::Aram);
    assert_eq!(
        m.predict(0, &state(1), ActionSet::ALL),
        None,
        "knows nothing yet"
    );
    m.learn(0, &state(1), Action::LEFT, true);
    m.learn(0, &state(2), Action::RIGHT, true);
    assert_eq!(
        m.predict_part(0, &state(1), ActionSet::ALL),
        Some((Action::LEFT, Part::Table))
    );
    assert_eq!(
        m.predict_part(0, &state(2), ActionSet::ALL),
        Some((Action::RIGHT, Part::Table))
    );
    // an unseen state: the fallback's nearest label
    assert_eq!(
        m.predict_part(0, &state(7), ActionSet::ALL).map(|x| x.1),
        Some(Part::Fallback)
    );
    // another predator is modelled apart
    assert_eq!(m.predict(1, &state(1), ActionSet::ALL), None);
    m.learn(1, &state(1), Action::FRONT, true);
    assert_eq!(m.predict(1, &state(1), ActionSet::ALL), Some(Action::FRONT));
    assert_eq!(m.predict(0, &state(1), ActionSet::ALL), Some(Action::LEFT));
}

#[test]
fn only_valid_actions_are_answered() {
    let mut m = OnlineModel::new(&StateLayout::classic(), 1.0, 0.9, OnlineFallback::Aram);
    m.learn(0, &state(1), Action::LEFT, true);
    m.learn(0, &state(1), Action::LEFT, true);
    m.learn(0, &state(1), Action::FRONT, true);
    let no_left = ActionSet::from_bits(ActionSet::ALL.bits() & !1);
    assert_eq!(m.predict(0, &state(1), ActionSet::ALL), Some(Action::LEFT));
    assert_eq!(m.predict(0, &state(1), no_left), Some(Action::FRONT));
}

#[test]
fn decayed_counts_follow_a_predator_that_changes() {
    // with plain counts three old moves outvote two new ones; decayed by 0.5 they do not
    for (decay, after_two) in [(1.0, Action::LEFT), (0.5, Action::RIGHT)] {
        let mut m = OnlineModel::new(&StateLayout::classic(), decay, 0.9, OnlineFallback::Aram);
        for _ in 0..3 {
            m.learn(0, &state(3), Action::LEFT, true);
        }
        m.learn(0, &state(3), Action::RIGHT, true);
        m.learn(0, &state(3), Action::RIGHT, true);
        assert_eq!(
            m.predict(0, &state(3), ActionSet::ALL),
            Some(after_two),
            "decay {decay}"
        );
    }
}

#[test]
fn the_backoff_answers_an_unseen_state_from_a_coarser_view() {
    let layout = StateLayout::adapted();
    let mut m = OnlineModel::new(&layout, 1.0, 0.95, OnlineFallback::Backoff);
    let mut s = vec![0.0; layout.len()];
    s[0] = 0.5; // a mine reading
    s[layout.len() - 8] = 1.0; // bearing 0
    m.learn(0, &s, Action::RIGHT, true);
    // the same view but another mine reading: unseen, answered without the mine sonar
    let mut t = s.clone();
    t[0] = 0.25;
    assert_eq!(
        m.predict_part(0, &t, ActionSet::ALL),
        Some((Action::RIGHT, Part::Fallback))
    );
    // another bearing: nothing at any level but the frequencies
    let mut u = t.clone();
    u[layout.len() - 8] = 0.0;
    u[layout.len() - 7] = 1.0;
    assert_eq!(
        m.predict_part(0, &u, ActionSet::ALL),
        Some((Action::RIGHT, Part::Prior))
    );
}

#[test]
fn a_state_of_the_wrong_length_is_ignored() {
    let mut m = OnlineModel::new(&StateLayout::classic(), 0.5, 0.9, OnlineFallback::Aram);
    m.learn(0, &[0.5; 7], Action::LEFT, true);
    assert_eq!(m.counters.updates, 0);
    assert_eq!(m.predict(0, &[0.5; 7], ActionSet::ALL), None);
}

/// A predator that answers 40 views one way, again and again, then the other way: the
/// drift detector resets its model soon after the change (and never before it), after
/// which the new answers are learnt; without forgetting, the old answers linger.
#[test]
fn a_predator_that_changes_is_forgotten_and_learnt_anew() {
    let run = |forget: OnlineForget| {
        let mut m = OnlineModel::new(&StateLayout::classic(), 1.0, 0.9, OnlineFallback::Aram)
            .with_forget(forget);
        let mut reset_at = Vec::new();
        let mut hits_late = 0;
        for t in 0..4000usize {
            let k = t % 40;
            let a = if t < 2000 {
                Action::LEFT
            } else {
                Action::RIGHT
            };
            let hit = m.predict(0, &state(k), ActionSet::ALL) == Some(a);
            if m.track(0, hit) {
                reset_at.push(t);
            }
            if t >= 3000 {
                hits_late += hit as usize;
            }
            m.learn(0, &state(k), a, true);
        }
        (reset_at, hits_late, m.counters.resets)
    };
    let (at, late, resets) = run(OnlineForget::Ddm);
    assert_eq!(at.len(), 1, "resets at {at:?}");
    assert!((2000..2100).contains(&at[0]), "reset at {}", at[0]);
    assert_eq!((late, resets), (1000, 1));
    // plain counts (decay 1) never forget 2000 LEFTs in 2000 RIGHTs
    let (at, late, _) = run(OnlineForget::None);
    assert!(at.is_empty());
    assert_eq!(late, 0);
}

/// A predator whose move depends on one input only (the front mine reading): the tree answers
/// views it never saw by that input, whatever the others are; ART's nearest box, which weighs
/// every input alike, does not.
#[test]
fn the_tree_answers_unseen_views_by_the_input_that_decides() {
    let layout = StateLayout::adapted();
    let view = |front: f64, noise: u64| {
        let mut s = vec![0.0; layout.len()];
        s[2] = front;
        s[7] = 1.0 - front;
        // the other sonar readings vary and do not matter
        for (k, g) in [1usize, 3, 10, 11, 12, 13, 14, 20, 21, 22, 23, 24]
            .iter()
            .enumerate()
        {
            let v = ((noise >> (3 * k)) & 7) as f64 / 8.0;
            s[*g] = v;
            s[*g + 5] = 1.0 - v;
        }
        s[layout.len() - 8 + (noise as usize % 8)] = 1.0;
        s
    };
    let act = |front: f64| {
        if front > 0.5 {
            Action::LEFT
        } else {
            Action::FRONT
        }
    };
    let mut x: u64 = 0x2545_f491_4f6c_dd1d;
    let mut next = || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let score = |fallback: OnlineFallback, next: &mut dyn FnMut() -> u64| {
        let mut m = OnlineModel::new(&layout, 0.5, 0.95, fallback);
        for _ in 0..400 {
            let front = (next() % 8) as f64 / 8.0;
            m.learn(0, &view(front, next()), act(front), true);
        }
        let mut hits = 0;
        for _ in 0..200 {
            let front = (next() % 8) as f64 / 8.0;
            let v = view(front, next());
            let (a, part) = m.predict_part(0, &v, ActionSet::ALL).unwrap();
            assert_eq!(part, Part::Fallback, "an unseen view");
            hits += (a == act(front)) as u32;
        }
        hits
    };
    let tree = score(OnlineFallback::Tree, &mut next);
    let forest = score(OnlineFallback::Forest, &mut next);
    let aram = score(OnlineFallback::Aram, &mut next);
    assert_eq!(tree, 200, "the tree splits on the front reading");
    assert!(forest >= 190, "forest {forest} of 200");
    assert!(
        aram < 190,
        "ART {aram} of 200: the test tells the fallbacks apart"
    );
}

#[test]
fn the_trees_answer_only_valid_moves_and_grow_the_same_every_time() {
    let layout = StateLayout::classic();
    let grow = || {
        let mut m = OnlineModel::new(&layout, 0.5, 0.95, OnlineFallback::Forest);
        for k in 0..60 {
            let a = [Action::LEFT, Action::RIGHT, Action::FRONT][k % 3];
            m.learn(0, &state(k), a, true);
        }
        m
    };
    let (a, b) = (grow(), grow());
    assert_eq!(format!("{a:?}"), format!("{b:?}"), "deterministic");
    assert!(a.codes() > a.states(), "the forest has grown");
    let only_front = ActionSet::from_bits(1 << Action::FRONT.index());
    for k in 60..80 {
        let got = a.predict(0, &state(k), only_front);
        assert!(got.is_none() || got == Some(Action::FRONT), "{got:?}");
    }
}

#[test]
fn priming_learns_each_predators_recorded_moves_as_its_own() {
    use crate::predator::Instance;
    let inst = |k: usize, a: Action| Instance {
        state: state(k),
        action: a.index() as u8,
        q: 0.0,
    };
    let zero = [inst(1, Action::LEFT), inst(2, Action::RIGHT)];
    let one = [inst(1, Action::FRONT)];
    let mut m = OnlineModel::new(&StateLayout::classic(), 0.5, 0.9, OnlineFallback::Aram);
    m.prime(&[&zero, &one]);
    assert_eq!(m.counters.updates, 3);
    assert_eq!(m.predict(0, &state(1), ActionSet::ALL), Some(Action::LEFT));
    assert_eq!(m.predict(0, &state(2), ActionSet::ALL), Some(Action::RIGHT));
    assert_eq!(m.predict(1, &state(1), ActionSet::ALL), Some(Action::FRONT));
}
