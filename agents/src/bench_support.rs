//! Inputs for the benchmarks (`memas bench falcon` and the criterion benches): random
//! classic-task states and FALCON networks of a given size. Not used by the system itself.

use memas_world::{Action, ACTIONS};
use rand::Rng;

use crate::falcon::{Falcon, FalconParams};

/// A random 18-entry classic state: sonar readings 1/k (k = 1..=16) complement coded, and a
/// one-hot bearing.
pub fn random_classic_state(rng: &mut impl Rng) -> Vec<f64> {
    let sonar: Vec<f64> = (0..5)
        .map(|_| 1.0 / rng.random_range(1..=16) as f64)
        .collect();
    let mut v = sonar.clone();
    v.extend(sonar.iter().map(|s| 1.0 - s));
    let mut b = [0.0; 8];
    b[rng.random_range(0..8)] = 1.0;
    v.extend_from_slice(&b);
    v
}

/// A random 38-entry adapted-task view (mine, navigator and predator sonar, bearing), built as
/// [`random_classic_state`]'s.
pub fn random_adapted_state(rng: &mut impl Rng) -> Vec<f64> {
    let mut v = Vec::with_capacity(38);
    for _ in 0..3 {
        let sonar: Vec<f64> = (0..5)
            .map(|_| 1.0 / rng.random_range(1..=12) as f64)
            .collect();
        v.extend_from_slice(&sonar);
        v.extend(sonar.iter().map(|s| 1.0 - s));
    }
    let mut b = [0.0; 8];
    b[rng.random_range(0..8)] = 1.0;
    v.extend_from_slice(&b);
    v
}

/// A FALCON with exactly `nodes` committed nodes, inserted as rules from random states.
pub fn falcon_with_nodes(nodes: usize, rng: &mut impl Rng) -> Falcon {
    let mut f = Falcon::new(18, FalconParams::default());
    while f.committed() < nodes {
        let s = random_classic_state(rng);
        let a = Action::new(rng.random_range(0..ACTIONS as u8)).expect("in range");
        f.insert(&s, a, rng.random_range(0.0..1.0));
    }
    f
}
