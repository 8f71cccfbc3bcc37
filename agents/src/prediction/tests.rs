//! Behaviour prediction's unit tests.

use super::*;
use memas_world::{Body, Field, Heading, Outcome};

/// Always predicts one fixed action.
struct Fixed(Action);
impl OpponentModel for Fixed {
    fn name(&self) -> &str {
        "fixed"
    }
    fn predict(&self, _: usize, _: &[f64], valid: ActionSet) -> Option<Action> {
        valid.contains(self.0).then_some(self.0).or(valid.nth(0))
    }
    fn codes(&self) -> usize {
        0
    }
}

fn field() -> Field {
    Field {
        width: 8,
        height: 8,
        mines: vec![false; 64],
        flag: Cell::new(7, 7),
    }
}

/// A navigator at (3,3) facing north, a predator at (3,1) facing south.
fn snap() -> Snapshot {
    Snapshot {
        field: field(),
        bodies: vec![
            Body {
                role: Role::Navigator,
                cell: Cell::new(3, 3),
                heading: Heading::new(0),
                ended: None,
            },
            Body {
                role: Role::Predator,
                cell: Cell::new(3, 1),
                heading: Heading::new(4),
                ended: None,
            },
        ],
    }
}

fn spec() -> PredictionSpec {
    PredictionSpec {
        enabled: true,
        ..PredictionSpec::default()
    }
}

/// Agent `index`'s predictor (seed 1) with one candidate: "the predator steps FRONT".
fn front_predictor(index: usize, spec: &PredictionSpec) -> Predictor {
    Predictor::new(
        index,
        1,
        spec,
        vec![Box::new(Fixed(Action::FRONT))],
        Duration::ZERO,
    )
}

#[test]
fn the_move_into_the_predicted_cell_is_discarded() {
    let mut p = front_predictor(0, &spec());
    let s = snap();
    let f = p.filter(&s, 0, ActionSet::ALL, Asker::Own).unwrap();
    // the predator steps south to (3,2): moving front (north) to (3,2) is caught
    let front = Action::FRONT;
    assert!(!f.allowed.contains(front), "{:?}", f.allowed);
    assert_eq!(f.allowed.len(), 4);
    assert_eq!(p.counters.predictions, 1);
    assert_eq!(p.counters.discarded, 1);
}

/// `s` after the navigator's `nav` move and predator body 1's `pred` move.
fn after(s: &Snapshot, nav: Action, pred: Action) -> Snapshot {
    s.with_move(0, nav).with_move(1, pred)
}

#[test]
fn exact_move_accuracy_counts_the_predicted_move_whatever_the_score() {
    let mut p = front_predictor(0, &spec());
    let s = snap();
    p.begin_step(&s, 0, 0);
    let f = p.filter(&s, 0, ActionSet::ALL, Asker::Own).unwrap();
    p.commit(f, Asker::Own, Action::LEFT);
    // the predator stepped front, as predicted
    let s1 = after(&s, Action::LEFT, Action::FRONT);
    p.begin_step(&s1, 0, 1);
    assert_eq!(p.moves(), (1, 1));
    assert_eq!(p.counters.confusion[2][2], 1);
    assert_eq!(p.counters.observed_moves, 1);
    // next it turns left: the survival score is a hit, the move a miss
    let f = p.filter(&s1, 0, ActionSet::ALL, Asker::Own).unwrap();
    p.commit(f, Asker::Own, Action::RIGHT);
    let s2 = after(&s1, Action::RIGHT, Action::LEFT);
    p.begin_step(&s2, 0, 2);
    assert_eq!((p.counters.hits, p.counters.misses), (2, 0));
    assert_eq!(p.moves(), (2, 1));
    assert_eq!(p.counters.confusion[2][0], 1);
    assert_eq!(p.model_moves(), &[(2, 1)]);
    // a snapshot of another mission: nothing observed, nothing checked
    let f = p.filter(&s2, 0, ActionSet::ALL, Asker::Own).unwrap();
    p.commit(f, Asker::Own, Action::RIGHT);
    p.begin_step(&s, 1, 0);
    assert_eq!(p.counters.observed_moves, 2);
    assert_eq!(p.moves().0, 2);
}

/// A student may vary its teacher's demonstration: the teacher's prediction, made for
/// the demonstrated move, is not checked against a predator that answered another move.
#[test]
fn a_prediction_for_a_move_the_subject_did_not_make_is_not_checked() {
    let mut p = front_predictor(1, &spec());
    let s = snap();
    p.begin_step(&s, 0, 0);
    let asker = Asker::Student {
        index: 0,
        mission: 0,
        step: 0,
    };
    let f = p.filter(&s, 0, ActionSet::ALL, asker).unwrap();
    p.commit(f, asker, Action::LEFT);
    // the student went right instead
    p.begin_step(&after(&s, Action::RIGHT, Action::FRONT), 0, 1);
    assert_eq!(p.moves().0, 0);
    assert_eq!(p.counters.observed_moves, 1);
}

#[test]
fn the_online_model_learns_each_observed_move_after_predicting_it() {
    let spec = PredictionSpec {
        online: true,
        ..spec()
    };
    let mut p = Predictor::new(0, 1, &spec, Vec::new(), Duration::ZERO);
    assert_eq!(p.model_names(), vec!["online"]);
    let s = snap();
    p.begin_step(&s, 0, 0);
    let s1 = after(&s, Action::LEFT, Action::RIGHT_FRONT);
    p.begin_step(&s1, 0, 1);
    // it knew nothing before the first move
    assert_eq!((p.counters.online_checked, p.counters.online_hits), (1, 0));
    assert_eq!(p.online().unwrap().counters.updates, 1);
    // the predator's view at that step, asked again, gets the move it made
    let view = s
        .with_move(0, Action::LEFT)
        .phase_view(1, &StateLayout::adapted());
    assert_eq!(
        p.model(0).predict(0, &view.state, view.valid),
        Some(Action::RIGHT_FRONT)
    );
    // and a prediction with it is the online model's
    let f = p.filter(&s1, 0, ActionSet::ALL, Asker::Own);
    assert!(f.is_some_and(|f| f.model == 0));
}

#[test]
fn no_opponent_in_radius_means_no_prediction() {
    let mut p = front_predictor(0, &spec());
    let mut s = snap();
    s.bodies[1].cell = Cell::new(3, 0); // distance 3
    assert!(p.filter(&s, 0, ActionSet::ALL, Asker::Own).is_none());
    assert_eq!(p.counters.predictions, 0);
}

#[test]
fn when_every_move_fails_all_valid_moves_stay() {
    // a model that always predicts the navigator's destination is impossible to dodge
    // with only one valid action into the predator's path
    let mut p = front_predictor(0, &spec());
    let s = snap();
    let only_front = ActionSet::from_bits(1 << Action::FRONT.index());
    let f = p.filter(&s, 0, only_front, Asker::Own).unwrap();
    assert_eq!(f.allowed, only_front);
}

#[test]
fn confidence_follows_the_outcome_and_is_clamped() {
    let spec = PredictionSpec {
        conf_limit: 2,
        score: PredictionScore::Cell,
        ..spec()
    };
    let mut p = front_predictor(0, &spec);
    let s = snap();
    for k in 0..4 {
        let f = p.filter(&s, 0, ActionSet::ALL, Asker::Own).unwrap();
        p.commit(f, Asker::Own, Action::LEFT);
        // the predator did step south as predicted
        let mut next = s.clone();
        next.bodies[1].cell = Cell::new(3, 2);
        p.begin_step(&next, 0, k as u32 + 1);
        assert_eq!(p.confidences()[0], (k + 1).min(2));
    }
    let f = p.filter(&s, 0, ActionSet::ALL, Asker::Own).unwrap();
    p.commit(f, Asker::Own, Action::LEFT);
    p.begin_step(&s, 0, 5); // it stayed: a miss
    assert_eq!(p.confidences()[0], 1);
    assert_eq!((p.counters.hits, p.counters.misses), (4, 1));
}

/// The default score: +1 when the navigator was not caught at the next step, whatever cell
/// the predator went to; −1 when it was.
#[test]
fn the_survival_score_follows_the_navigators_fate_not_the_predicted_cell() {
    assert_eq!(spec().score, PredictionScore::Survival);
    let mut p = front_predictor(0, &spec());
    let s = snap();
    let f = p.filter(&s, 0, ActionSet::ALL, Asker::Own).unwrap();
    p.commit(f, Asker::Own, Action::LEFT);
    p.begin_step(&s, 0, 1); // the predator stayed (a wrong cell), the navigator lives
    assert_eq!(p.confidences()[0], 1);
    let f = p.filter(&s, 0, ActionSet::ALL, Asker::Own).unwrap();
    p.commit(f, Asker::Own, Action::LEFT);
    let mut caught = s.clone();
    caught.bodies[0].ended = Some(Outcome::Captured);
    p.begin_step(&caught, 0, 2);
    assert_eq!(p.confidences()[0], 0);
    assert_eq!((p.counters.hits, p.counters.misses), (1, 1));
}

/// The `move` score: +1 when the predator made the predicted move, −1 when it made
/// another, nothing when the move cannot be checked (the navigator went elsewhere).
#[test]
fn the_move_score_follows_the_predators_move_and_skips_what_cannot_be_checked() {
    let spec = PredictionSpec {
        score: PredictionScore::Move,
        ..spec()
    };
    let mut p = front_predictor(0, &spec);
    let s = snap();
    p.begin_step(&s, 0, 0);
    let f = p.filter(&s, 0, ActionSet::ALL, Asker::Own).unwrap();
    p.commit(f, Asker::Own, Action::LEFT);
    let s1 = after(&s, Action::LEFT, Action::FRONT); // as predicted
    p.begin_step(&s1, 0, 1);
    assert_eq!(p.confidences()[0], 1);
    let f = p.filter(&s1, 0, ActionSet::ALL, Asker::Own).unwrap();
    p.commit(f, Asker::Own, Action::RIGHT);
    // the predator turned left: the navigator lives (survival would score +1), a miss here
    let s2 = after(&s1, Action::RIGHT, Action::LEFT);
    p.begin_step(&s2, 0, 2);
    assert_eq!(p.confidences()[0], 0);
    assert_eq!((p.counters.hits, p.counters.misses), (1, 1));
    // predicted for a move the navigator did not make: not scored
    let f = p.filter(&s2, 0, ActionSet::ALL, Asker::Own).unwrap();
    p.commit(f, Asker::Own, Action::RIGHT);
    p.begin_step(&after(&s2, Action::LEFT, Action::FRONT), 0, 3);
    assert_eq!(p.confidences()[0], 0);
    assert_eq!((p.counters.hits, p.counters.misses), (1, 1));
}

/// The `rate` score settles where the hit rate puts it, also below half: a model right a
/// fifth of the time ranks above one right a tenth (under `move` both sink to the floor).
#[test]
fn the_rate_score_ranks_models_by_their_hit_rate_even_below_half() {
    let lim = 100 * super::score::RATE_SCALE;
    let settle = |hits_in_10: usize| {
        let mut c = 0;
        let mut sum = 0i64;
        for k in 0..4000 {
            let target = if k % 10 < hits_in_10 { lim } else { -lim };
            c = super::score::rate_step(c, target);
            if k >= 2000 {
                sum += c as i64;
            }
        }
        (sum / 2000) as i32 / super::score::RATE_SCALE
    };
    // near 100·(2·rate − 1): −80, −60, +20
    let (a, b, h) = (settle(1), settle(2), settle(6));
    assert!((-84..=-76).contains(&a), "{a}");
    assert!((-64..=-56).contains(&b), "{b}");
    assert!((16..=24).contains(&h), "{h}");
    // it stays within the limit on a run of hits
    let mut c = -lim;
    for _ in 0..2000 {
        c = super::score::rate_step(c, lim);
    }
    assert!(c <= lim && c > lim - super::score::RATE_SCALE, "{c}");
}

#[test]
fn predictions_older_than_the_previous_step_are_dropped_unscored() {
    let mut p = front_predictor(1, &spec());
    let s = snap();
    p.begin_step(&s, 0, 3);
    // served while this teacher's own mission was over: step 7 of mission 0
    let asker = Asker::Student {
        index: 0,
        mission: 0,
        step: 7,
    };
    let f = p.filter(&s, 0, ActionSet::ALL, asker).unwrap();
    p.commit(f, asker, Action::LEFT);
    p.begin_step(&s, 1, 0);
    assert_eq!((p.counters.hits, p.counters.misses), (0, 0));
    assert_eq!(p.confidences()[0], 0);
}

#[test]
fn eps_model_decays_per_prediction_at_the_next_step() {
    let mut p = Predictor::new(
        0,
        1,
        &spec(),
        vec![
            Box::new(Fixed(Action::FRONT)),
            Box::new(Fixed(Action::LEFT)),
        ],
        Duration::ZERO,
    );
    let s = snap();
    for _ in 0..3 {
        p.filter(&s, 0, ActionSet::ALL, Asker::Own);
    }
    assert_eq!(p.eps_model(), 1.0, "frozen within the step");
    p.begin_step(&s, 0, 1);
    assert!((p.eps_model() - (1.0 - 3.0 * 0.0005)).abs() < 1e-12);
}

#[test]
fn a_students_request_gets_the_same_model_whatever_else_happened_in_the_step() {
    let models = || -> Vec<Box<dyn OpponentModel>> {
        vec![
            Box::new(Fixed(Action::FRONT)),
            Box::new(Fixed(Action::LEFT)),
            Box::new(Fixed(Action::RIGHT)),
        ]
    };
    let s = snap();
    let ask = |p: &mut Predictor, student| {
        p.filter(
            &s,
            0,
            ActionSet::ALL,
            Asker::Student {
                index: student,
                mission: 4,
                step: 2,
            },
        )
        .unwrap()
        .model
    };
    let mut a = Predictor::new(2, 9, &spec(), models(), Duration::ZERO);
    let mut b = Predictor::new(2, 9, &spec(), models(), Duration::ZERO);
    let a0 = ask(&mut a, 0);
    let a1 = ask(&mut a, 1);
    let b1 = ask(&mut b, 1);
    let b0 = ask(&mut b, 0);
    assert_eq!((a0, a1), (b0, b1));
}

/// A teacher whose own mission ended observes no more steps of it: its predictions for a
/// student are scored at its next step on the outcome the student sent, in the same
/// canonical order whatever order the outcomes came in — or dropped with `after_end =
/// "drop"`, as before.
#[test]
fn a_finished_teachers_predictions_are_scored_on_the_students_outcome() {
    let s = snap();
    let teach = |after_end: AfterEnd, outcome_first: bool| {
        let spec = PredictionSpec {
            after_end,
            ..spec()
        };
        let mut p = front_predictor(1, &spec);
        // the teacher's own mission ended at step 0 of mission 0
        p.begin_step(&s, 0, 0);
        let mut s_now = s.clone();
        let mut next = Vec::new();
        for step in 0..2u32 {
            let asker = Asker::Student {
                index: 0,
                mission: 0,
                step,
            };
            let f = p.filter(&s_now, 0, ActionSet::ALL, asker).unwrap();
            // the student goes left; the predator steps front (as predicted), then left
            p.commit(f, asker, Action::LEFT);
            let pred = if step == 0 {
                Action::FRONT
            } else {
                Action::LEFT
            };
            let s_next = after(&s_now, Action::LEFT, pred);
            next.push((step + 1, s_next.clone()));
            s_now = s_next;
        }
        if !outcome_first {
            next.reverse();
        }
        for (step, snap) in &next {
            p.student_outcome(0, 0, *step, snap);
        }
        // nothing is scored before the teacher's next step
        assert_eq!(p.moves(), (0, 0));
        p.begin_step(&s, 1, 0);
        (p.moves(), p.counters.hits, p.confidences())
    };
    assert_eq!(teach(AfterEnd::Score, true), ((2, 1), 2, vec![2]));
    assert_eq!(teach(AfterEnd::Score, false), teach(AfterEnd::Score, true));
    assert_eq!(teach(AfterEnd::Drop, true), ((0, 0), 0, vec![0]));
}

/// While the teacher still observes the mission, its own snapshot scores its predictions
/// for the student; an outcome the student sends changes nothing.
#[test]
fn a_teacher_still_in_its_mission_scores_on_its_own_snapshot() {
    let s = snap();
    let asker = Asker::Student {
        index: 0,
        mission: 0,
        step: 0,
    };
    let run = |outcome: Option<&Snapshot>| {
        let mut p = front_predictor(1, &spec());
        p.begin_step(&s, 0, 0);
        let f = p.filter(&s, 0, ActionSet::ALL, asker).unwrap();
        p.commit(f, asker, Action::LEFT);
        if let Some(o) = outcome {
            p.student_outcome(0, 0, 1, o);
        }
        p.begin_step(&after(&s, Action::LEFT, Action::FRONT), 0, 1);
        (p.moves(), p.counters.hits)
    };
    // a forged outcome (the predator turned left instead) is not used
    let other = after(&s, Action::LEFT, Action::LEFT);
    assert_eq!(run(None), ((1, 1), 1));
    assert_eq!(run(Some(&other)), run(None));
}

#[test]
fn a_greedy_teacher_predicts_for_students_with_its_most_confident_model() {
    let models = || -> Vec<Box<dyn OpponentModel>> {
        vec![
            Box::new(Fixed(Action::FRONT)),
            Box::new(Fixed(Action::LEFT)),
        ]
    };
    let s = snap();
    let chosen = |choice: TeacherChoice| {
        let spec = PredictionSpec {
            teacher_choice: choice,
            ..spec()
        };
        let mut p = Predictor::new(2, 9, &spec, models(), Duration::ZERO);
        p.conf = vec![0, 5];
        (0..40)
            .map(|step| {
                let asker = Asker::Student {
                    index: 0,
                    mission: 0,
                    step,
                };
                p.filter(&s, 0, ActionSet::ALL, asker).unwrap().model
            })
            .collect::<Vec<_>>()
    };
    // eps_model is 1 at the start: exploring, the teacher picks both models
    assert!(chosen(TeacherChoice::Explore).contains(&0));
    assert!(chosen(TeacherChoice::Greedy).iter().all(|&m| m == 1));
}

/// With `teach_models` a demonstration's predicted moves teach the student's online
/// model, on the predator's view after the demonstrated move; what is not a predator's
/// valid move is refused.
#[test]
fn a_demonstrations_predicted_moves_teach_the_students_online_model() {
    let spec = PredictionSpec {
        online: true,
        models: vec![],
        ..spec()
    };
    let mut p = Predictor::new(0, 1, &spec, Vec::new(), Duration::ZERO);
    let s = snap();
    let view = s
        .with_move(0, Action::LEFT)
        .phase_view(1, &StateLayout::adapted());
    let online = |p: &Predictor| p.online().unwrap().predict(0, &view.state, view.valid);
    assert_eq!(online(&p), None, "nothing learnt yet");
    let front = Action::FRONT.index() as u8;
    p.learn_taught(
        &s,
        0,
        Action::LEFT,
        &[(1, front), (0, front), (1, 9), (7, front)],
    );
    assert_eq!((p.counters.taught_moves, p.counters.taught_refused), (1, 3));
    // learnt at the agent's next step, not when the demonstration came
    assert_eq!(online(&p), None, "nothing learnt within the step");
    p.begin_step(&s, 1, 0);
    assert_eq!(online(&p), Some(Action::FRONT));
}
