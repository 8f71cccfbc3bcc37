//! Property tests of FALCON (issue 2 item 4): weights stay in [0, 1], the uncommitted node is
//! always last, committed nodes keep one action bit, the one-pass readout equals the per-action
//! scan, and a newly committed (s, a, Q) is read back exactly.

use memas_agents::bench_support::random_classic_state;
use memas_agents::{Falcon, FalconParams, LearnOutcome};
use memas_world::Action;
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn trained(seed: u64, n: usize) -> (Falcon, ChaCha8Rng) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut f = Falcon::new(18, FalconParams::default());
    for _ in 0..n {
        let s = random_classic_state(&mut rng);
        let a = Action::new(rng.random_range(0..5)).unwrap();
        f.learn(&s, a, rng.random_range(0.0..=1.0));
    }
    (f, rng)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn weights_stay_in_unit_interval_and_uncommitted_is_last(seed in any::<u64>(), n in 1usize..300) {
        let (f, _) = trained(seed, n);
        prop_assert_eq!(f.node_count(), f.committed() + 1);
        prop_assert!(f.node(f.committed()).is_none(), "index committed() is the uncommitted node");
        for j in 0..f.committed() {
            let v = f.node(j).unwrap();
            for w in v.state.iter().chain(v.action).chain(v.reward) {
                prop_assert!((0.0..=1.0).contains(w), "weight {} of node {}", w, j);
            }
            prop_assert_eq!(v.action.iter().filter(|&&w| w == 1.0).count(), 1);
            prop_assert_eq!(v.action.iter().sum::<f64>(), 1.0);
            // the Q interval never widens past the reward vigilance
            prop_assert!(1.0 - v.reward[0] - v.reward[1] <= 0.5 + 1e-9);
        }
    }

    #[test]
    fn one_pass_readout_equals_the_per_action_scan(seed in any::<u64>(), n in 0usize..200) {
        let (f, mut rng) = trained(seed, n);
        for _ in 0..20 {
            let s = random_classic_state(&mut rng);
            let mut q = [0.0; 5];
            f.q_values(&s, &mut q);
            for a in Action::all() {
                prop_assert_eq!(q[a.index()], f.predict_q(&s, a));
            }
        }
    }

    #[test]
    fn a_committed_or_overwritten_rule_is_read_back(seed in any::<u64>(), n in 0usize..200, q in 0.0f64..=1.0) {
        let (mut f, mut rng) = trained(seed, n);
        let s = random_classic_state(&mut rng);
        let a = Action::new(rng.random_range(0..5)).unwrap();
        match f.learn(&s, a, q) {
            LearnOutcome::Committed(_) | LearnOutcome::Overwritten(_) => {
                prop_assert_eq!(f.predict_q(&s, a), q);
            }
            LearnOutcome::Resonance(j) => {
                // fast learning keeps the lower end of the interval
                prop_assert!(f.node(j).unwrap().reward[0] <= q + 1e-12);
            }
            LearnOutcome::Full => prop_assert!(false, "capacity is 9999"),
        }
    }

    #[test]
    fn a_fresh_network_reads_back_what_it_learned(q in 0.0f64..=1.0, seed in any::<u64>()) {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut f = Falcon::new(18, FalconParams::default());
        let s = random_classic_state(&mut rng);
        let a = Action::new(rng.random_range(0..5)).unwrap();
        prop_assert_eq!(f.learn(&s, a, q), LearnOutcome::Committed(0));
        prop_assert_eq!(f.predict_q(&s, a), q);
        prop_assert_eq!(f.learn(&s, a, q), LearnOutcome::Resonance(0));
        prop_assert_eq!(f.predict_q(&s, a), q);
    }
}
