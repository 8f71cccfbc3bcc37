//! FALCON's unit tests.

use super::search::{node_of, TOP};
use super::*;

/// A classic 18-entry state: 5 sonar values complement coded + bearing one-hot.
fn state(sonar: [f64; 5], bearing: usize) -> Vec<f64> {
    let mut v: Vec<f64> = sonar.to_vec();
    v.extend(sonar.iter().map(|s| 1.0 - s));
    let mut b = [0.0; 8];
    b[bearing] = 1.0;
    v.extend_from_slice(&b);
    v
}

fn s0() -> Vec<f64> {
    state([0.2, 1.0, 0.5, 1.0 / 3.0, 0.25], 1)
}

#[test]
fn choice_values_of_spec_11() {
    let mut f = Falcon::new(18, FalconParams::default());
    let tu = f.uncommitted_choice(6.0);
    assert!((tu - 0.2638).abs() < 5e-5, "{tu}");
    f.learn(&s0(), Action::FRONT, 0.7);
    // FALCON's own choice function: same state, same action: 0.5·6/6.1 + 0.5·1/1.1
    let s1 = overlap(&s0(), &f.row(0)[..18]);
    assert_eq!(s1, 6.0);
    let same = f.choice(0, s1, Action::FRONT.index());
    assert!((same - 0.9463).abs() < 5e-5, "{same}");
    // another action: the state term alone
    let other = f.choice(0, s1, Action::LEFT.index());
    assert!((other - 0.4918).abs() < 5e-5, "{other}");
}

#[test]
fn empty_network_predicts_initial_q_and_commits() {
    let mut f = Falcon::new(18, FalconParams::default());
    let mut q = [0.0; 5];
    f.q_values(&s0(), &mut q);
    assert_eq!(q, [0.5; 5]);
    assert_eq!(
        f.learn(&s0(), Action::LEFT, 0.9),
        LearnOutcome::Committed(0)
    );
    assert_eq!(f.node_count(), 2);
    f.q_values(&s0(), &mut q);
    assert_eq!(q[0], 0.9);
    // another action on the same state: the committed node's state term (0.49) is
    // above the novelty threshold (0.26), so it wins and its Q is read out
    assert_eq!(q[2], 0.9);
}

#[test]
fn reward_vigilance_vectors_of_spec_11() {
    // a node with w³ = (0.6, 0.2): Q interval [0.6, 0.8]
    let mut f = Falcon::new(18, FalconParams::default());
    f.learn(&s0(), Action::FRONT, 0.6);
    f.learn(&s0(), Action::FRONT, 0.8);
    let r = f.node(0).unwrap().reward;
    assert!((r[0] - 0.6).abs() < 1e-12 && (r[1] - 0.2).abs() < 1e-12);
    // Q = 0.3: match 0.5 passes, the interval grows to [0.3, 0.8]
    let mut g = f.clone();
    assert_eq!(
        g.learn(&s0(), Action::FRONT, 0.3),
        LearnOutcome::Resonance(0)
    );
    let r = g.node(0).unwrap().reward;
    assert!((r[0] - 0.3).abs() < 1e-12 && (r[1] - 0.2).abs() < 1e-12);
    // Q = 0.25: match 0.45 fails; the state match is 1, so the node is overwritten
    let mut h = f.clone();
    assert_eq!(
        h.learn(&s0(), Action::FRONT, 0.25),
        LearnOutcome::Overwritten(0)
    );
    assert_eq!(h.node(0).unwrap().reward, &[0.25, 0.75]);
    assert_eq!(h.committed(), 1);
}

#[test]
fn perfect_mismatch_can_take_over_another_actions_node() {
    // Exact-state node with action LEFT; learning (s, RIGHT) finds it first (state term
    // 0.49 beats the uncommitted 0.26), its action match is 0, its state match is 1:
    // the node is overwritten and (s, LEFT) is forgotten (spec §1.5, the rarer case).
    let mut f = Falcon::new(18, FalconParams::default());
    f.learn(&s0(), Action::LEFT, 0.9);
    assert_eq!(
        f.learn(&s0(), Action::RIGHT, 0.1),
        LearnOutcome::Overwritten(0)
    );
    assert_eq!(f.node(0).unwrap().action, &[0.0, 0.0, 0.0, 0.0, 1.0]);
    // with the overwrite disabled, the node is reset and a new one is committed
    let p = FalconParams {
        perfect_mismatch_overwrite: false,
        ..FalconParams::default()
    };
    let mut g = Falcon::new(18, p);
    g.learn(&s0(), Action::LEFT, 0.9);
    assert_eq!(
        g.learn(&s0(), Action::RIGHT, 0.1),
        LearnOutcome::Committed(1)
    );
}

#[test]
fn a_box_that_merely_contains_the_state_is_reset_not_overwritten() {
    let mut f = Falcon::new(18, FalconParams::default());
    let a = state([0.2, 0.2, 0.2, 0.2, 0.2], 0);
    let b = state([0.25, 0.25, 0.25, 0.25, 0.25], 0);
    f.learn(&a, Action::FRONT, 0.9);
    assert_eq!(f.learn(&b, Action::FRONT, 0.9), LearnOutcome::Resonance(0));
    // the box spans [0.2, 0.25] and contains c, but with complement coding x ≤ w only
    // holds for a point box equal to x (spec §1.5): c's state match is below 1, so a Q far
    // from the node's interval resets the node and commits a new one
    let c = state([0.22, 0.22, 0.22, 0.22, 0.22], 0);
    assert_eq!(f.learn(&c, Action::FRONT, 0.1), LearnOutcome::Committed(1));
}

#[test]
fn match_tracking_raises_state_vigilance_above_the_failed_match() {
    let x = state([0.5; 5], 0);
    let a = state([0.5, 0.5, 0.5, 0.5, 1.0], 0); // m¹(x) = 5.5/6
    let b = state([0.5, 0.5, 0.5, 1.0, 1.0], 0); // m¹(x) = 5/6
    let mut only_b = Falcon::new(18, FalconParams::default());
    only_b.learn(&b, Action::FRONT, 0.1);
    assert_eq!(
        only_b.learn(&x, Action::FRONT, 0.1),
        LearnOutcome::Resonance(0)
    );
    let mut f = Falcon::new(18, FalconParams::default());
    f.learn(&a, Action::FRONT, 0.9);
    assert_eq!(f.learn(&b, Action::FRONT, 0.1), LearnOutcome::Committed(1));
    // a wins the choice, fails on reward, raises ρ¹ to 5.5/6 + ψ; b (5/6) then fails on
    // state although it passes the baseline 0.2 and its Q matches: a new node is made
    assert_eq!(f.learn(&x, Action::FRONT, 0.1), LearnOutcome::Committed(2));
}

#[test]
fn ties_go_to_the_lowest_index() {
    // two nodes with identical templates: insert forces the second one
    let mut f = Falcon::new(18, FalconParams::default());
    let s = s0();
    f.insert(&s, Action::FRONT, 0.3);
    // same state different Q in INSERT mode: reward match < 1, state match 1 → overwrite,
    // so force a twin through the weights directly
    f.weights.extend_from_within(0..f.stride);
    f.norms.push(f.norms[0]);
    let sl = f.state_len;
    f.weights[f.stride + sl + ACTION_LEN] = 0.8;
    f.refresh_norms(1);
    let mut q = [0.0; 5];
    f.q_values(&s, &mut q);
    assert_eq!(q[2], 0.3);
    assert_eq!(f.predict_q(&s, Action::FRONT), 0.3);
}

#[test]
fn direct_access_reads_the_winners_action() {
    let mut f = Falcon::new(18, FalconParams::default());
    assert_eq!(f.direct_access(&s0()), None);
    f.learn(&s0(), Action::RIGHT_FRONT, 0.9);
    assert_eq!(f.direct_access(&s0()), Some(Action::RIGHT_FRONT));
}

#[test]
fn capacity_cap_stops_commitment() {
    let p = FalconParams {
        max_nodes: 1,
        ..FalconParams::default()
    };
    let mut f = Falcon::new(18, p);
    f.learn(&s0(), Action::LEFT, 0.9);
    let far = state([1.0, 1.0, 1.0, 1.0, 1.0], 5);
    assert_eq!(f.learn(&far, Action::RIGHT, 0.1), LearnOutcome::Full);
    assert_eq!(f.committed(), 1);
}

mod memo {
    use super::*;
    use proptest::prelude::*;

    /// One step of a random use of a network: read Q of state `s` (through the memo or not),
    /// learn, or insert.
    #[derive(Debug, Clone)]
    enum Op {
        Read(usize),
        Learn(usize, u8, f64),
        Insert(usize, u8, f64),
    }

    fn op() -> impl Strategy<Value = Op> {
        // few states, so that they repeat as a TD step's s and s′ do
        prop_oneof![
            3 => (0..6usize).prop_map(Op::Read),
            3 => (0..6usize, 0..5u8, 0.0..1.0f64).prop_map(|(s, a, q)| Op::Learn(s, a, q)),
            1 => (0..6usize, 0..5u8, 0.0..1.0f64).prop_map(|(s, a, q)| Op::Insert(s, a, q)),
        ]
    }

    fn states() -> impl Strategy<Value = Vec<Vec<f64>>> {
        prop::collection::vec(
            (prop::array::uniform5(0..5u8), 0..8usize)
                .prop_map(|(sonar, b)| state(sonar.map(|v| v as f64 / 4.0), b)),
            6,
        )
    }

    /// The learning search as the spec says it, written plainly: every committed node's T by
    /// `choice`, those with T ≥ T(uncommitted) in decreasing T (ties to the lower index),
    /// each matched by `test` in turn — what `present` must find, by a way that shares none
    /// of its passes (the memo's terms, `choices`, `offer_all`, the deep search's heap).
    fn reference_search(
        f: &Falcon,
        state: &[f64],
        a: Action,
        q: f64,
        rho0: [f64; 3],
    ) -> Option<(usize, bool)> {
        let ai = a.index();
        let nx1 = overlap(state, state);
        let tu = f.uncommitted_choice(nx1);
        let mut cands: Vec<Node> = by_choice(f, state, ai)
            .into_iter()
            .filter(|c| c.t >= tu)
            .collect();
        cands.sort_by(|x, y| y.t.total_cmp(&x.t).then(x.j.cmp(&y.j)));
        let q = q.clamp(0.0, 1.0);
        let mut rho = rho0;
        cands
            .iter()
            .find_map(|c| f.test(c.j, c.s1, nx1, ai, [q, 1.0 - q], &mut rho))
    }

    /// A committed node as the reference search sees it.
    struct Node {
        t: f64,
        j: usize,
        s1: f64,
    }

    /// Every committed node as the spec computes it for `state` and action `ai`: its overlap
    /// s1 and its T by `choice`.
    fn by_choice(f: &Falcon, state: &[f64], ai: usize) -> Vec<Node> {
        let sl = f.state_len();
        (0..f.committed())
            .map(|j| {
                let s1 = overlap(state, &f.row(j)[..sl]);
                Node {
                    t: f.choice(j, s1, ai),
                    j,
                    s1,
                }
            })
            .collect()
    }

    /// What a learning outcome says the search found.
    fn found(o: LearnOutcome) -> Option<(usize, bool)> {
        match o {
            LearnOutcome::Resonance(j) => Some((j, true)),
            LearnOutcome::Overwritten(j) => Some((j, false)),
            LearnOutcome::Committed(_) | LearnOutcome::Full => None,
        }
    }

    proptest! {
        /// The memo is a cache, nothing else: a network read through it gives every Q value
        /// and every learning outcome bit for bit as its twin read without it, and ends with
        /// the same weights. The opponent models' readouts, chosen at run time among their
        /// compiled versions, give what their baseline code gives, bit for bit, along the way.
        #[test]
        fn reading_through_the_memo_changes_no_bit(
            states in states(),
            ops in prop::collection::vec(op(), 1..300),
            vigilance in prop::array::uniform3(0.0..1.0f64),
            slow in prop::bool::ANY,
            // (a quarter of the cases: the rest keep the action channel's resets, which make
            // the deep searches and the commitments)
            any_action in prop::bool::weighted(0.25),
            choice in prop::array::uniform3(0.01..1.0f64),
            // γ < 0 makes no sense, but it gives state terms of −0.0, whose sign T must keep
            contribution in prop::array::uniform3(-0.5..1.0f64),
        ) {
            // slow learning gives action weights other than 0 and 1, but only where a node
            // resonates with an action it does not carry: with no action vigilance
            let learning_rate = if slow { [0.7, 0.5, 0.6] } else { [1.0; 3] };
            let mut vigilance = vigilance;
            if any_action {
                vigilance[1] = 0.0;
            }
            let params = FalconParams {
                vigilance,
                learning_rate,
                choice,
                contribution,
                ..FalconParams::default()
            };
            let mut memo = Falcon::new(18, params.clone());
            let mut plain = Falcon::new(18, params);
            for op in ops {
                match op {
                    Op::Read(s) => {
                        let (mut a, mut b) = ([0.0; 5], [0.0; 5]);
                        memo.q_values_memo(&states[s], &mut a);
                        plain.q_values(&states[s], &mut b);
                        prop_assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits));
                        // the opponent models' readouts, compiled also for AVX2 and chosen at
                        // run time, find what their code compiled here (the baseline) finds
                        plain.q_values_inline(&states[s], &mut a);
                        prop_assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits));
                        let valid = ActionSet::from_bits((s as u8).wrapping_mul(7) & 0b1_1111);
                        let keep = |act: &[f64]| label(act).is_some_and(|a| valid.contains(a));
                        let want = plain
                            .best_state_choice(&states[s], keep)
                            .and_then(|(j, _)| label(plain.action_weights(j)));
                        prop_assert_eq!(plain.label_within(&states[s], valid), want);
                    }
                    Op::Learn(s, a, q) => {
                        let a = Action::new(a).unwrap();
                        // the search's T of every node is `choice`'s, bit for bit
                        memo.memo_nodes();
                        let (mut terms, mut ts) = (Vec::new(), Vec::new());
                        super::super::memo::overlap_terms(&memo, &states[s], &mut terms);
                        memo.choices(&terms, a.index(), &mut ts);
                        let want: Vec<u64> = by_choice(&memo, &states[s], a.index())
                            .iter()
                            .map(|c| c.t.to_bits())
                            .collect();
                        prop_assert_eq!(ts.iter().map(|t| t.to_bits()).collect::<Vec<_>>(), want);
                        // and the search finds what the plain reading of it finds
                        let rho = plain.params().vigilance;
                        let want = reference_search(&plain, &states[s], a, q, rho);
                        let got = plain.learn(&states[s], a, q);
                        prop_assert_eq!(found(got), want);
                        prop_assert_eq!(memo.learn(&states[s], a, q), got);
                    }
                    Op::Insert(s, a, q) => {
                        let a = Action::new(a).unwrap();
                        let want = reference_search(&plain, &states[s], a, q, [1.0; 3]);
                        let got = plain.insert(&states[s], a, q);
                        prop_assert_eq!(found(got), want);
                        prop_assert_eq!(memo.insert(&states[s], a, q), got);
                    }
                }
            }
            prop_assert!(memo == plain);
            let bits = |f: &Falcon| f.weights.iter().map(|w| w.to_bits()).collect::<Vec<_>>();
            prop_assert_eq!(bits(&memo), bits(&plain));
        }
    }

    /// T values the search can meet, edges included: both zeros, both infinities, a NaN, and
    /// few enough distinct values that ties are common.
    fn t_value() -> impl Strategy<Value = f64> {
        prop_oneof![
            4 => (0..6u8).prop_map(|k| k as f64 / 4.0),
            1 => prop::sample::select(vec![0.0, -0.0, f64::INFINITY, f64::NEG_INFINITY, f64::NAN]),
            1 => -1.0..2.0f64,
        ]
    }

    proptest! {
        /// `offer_all` and the ranks keep what a sort finds: the count of T ≥ tu, and the
        /// largest of them in decreasing T (`total_cmp`), ties to the lower index — over
        /// lengths that cross its chunks, with ties, zeros of both signs, infinities and NaNs.
        #[test]
        fn the_top_is_what_a_sort_finds(
            ts in prop::collection::vec(t_value(), 0..41),
            tu in t_value(),
        ) {
            let mut search = Search::default();
            search.ts.extend_from_slice(&ts);
            search.offer_all(tu);
            let mut want: Vec<usize> = (0..ts.len()).filter(|&j| ts[j] >= tu).collect();
            prop_assert_eq!(search.n, want.len());
            want.sort_by(|&x, &y| ts[y].total_cmp(&ts[x]).then(x.cmp(&y)));
            want.truncate(TOP);
            let got: Vec<usize> = search
                .top
                .iter()
                .take_while(|&&r| r != 0)
                .map(|&r| node_of(r))
                .collect();
            prop_assert_eq!(got, want);
            prop_assert!(search.top.iter().skip_while(|&&r| r != 0).all(|&r| r == 0));
        }
    }
}
