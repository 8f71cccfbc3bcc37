//! `memas bench opponents`: what the online opponent model costs per update and per
//! prediction, at several sizes, against the prediction it replaces measured in the same run —
//! the actual model's readout (a FALCON of a pre-trained predator's size, ~250 nodes, Q over
//! the five actions) — and against an offline ARAM candidate's readout at the same size.

use std::hint::black_box;
use std::time::Duration;

use memas_agents::bench_support::random_adapted_state;
use memas_agents::model::OpponentModel;
use memas_agents::online::OnlineModel;
use memas_agents::scenario::OnlineFallback;
use memas_agents::{Falcon, FalconParams};
use memas_world::{Action, ActionSet, StateLayout, ACTIONS};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

use crate::bench::{machine, rate};

/// A deterministic stand-in policy over views: the bearing's side, so tables and fallbacks see
/// a function as they do with frozen predators.
fn policy(state: &[f64]) -> Action {
    let b = state[state.len() - 8..]
        .iter()
        .position(|v| *v == 1.0)
        .unwrap_or(0);
    Action::new([2, 3, 4, 4, 2, 0, 0, 1][b]).expect("in range")
}

pub fn opponents(scale: f64) -> Value {
    let min = Duration::from_secs_f64((1.0 * scale).max(0.05));
    let layout = StateLayout::adapted();
    let mut rng = ChaCha8Rng::seed_from_u64(14);
    // the baseline: a predator-sized FALCON's Q readout (the actual model's prediction)
    let mut actual = Falcon::new(layout.len(), FalconParams::default());
    while actual.committed() < 250 {
        let s = random_adapted_state(&mut rng);
        let a = Action::new(rng.random_range(0..ACTIONS as u8)).expect("in range");
        actual.insert(&s, a, rng.random_range(0.0..1.0));
    }
    let probe: Vec<Vec<f64>> = (0..4096).map(|_| random_adapted_state(&mut rng)).collect();
    let mut k = 0usize;
    let actual_rate = rate(min, || {
        let mut q = [0.0; ACTIONS];
        actual.q_values(&probe[k % probe.len()], &mut q);
        black_box(q);
        k += 1;
    });
    let mut points = Vec::new();
    for &n in &[1_000usize, 10_000, 50_000] {
        let seen: Vec<Vec<f64>> = (0..n).map(|_| random_adapted_state(&mut rng)).collect();
        let mut m = OnlineModel::new(&layout, 0.5, 0.95, OnlineFallback::Aram);
        for s in &seen {
            m.learn(0, s, policy(s), true);
        }
        let codes = m.codes();
        // an update of a state seen before (the table only) and of a new one (table + ART)
        let mut k = 0usize;
        let mut again = m.clone();
        let update_seen = rate(min, || {
            let s = &seen[k % seen.len()];
            again.learn(0, s, policy(s), true);
            k += 1;
        });
        let fresh: Vec<Vec<f64>> = (0..4096).map(|_| random_adapted_state(&mut rng)).collect();
        let mut k = 0usize;
        let mut grow = m.clone();
        let update_new = rate(min / 4, || {
            let s = &fresh[k % fresh.len()];
            grow.learn(0, s, policy(s), true);
            k += 1;
        });
        let mut k = 0usize;
        let predict_seen = rate(min, || {
            black_box(m.predict_part(0, &seen[k % seen.len()], ActionSet::ALL));
            k += 1;
        });
        let mut k = 0usize;
        let predict_new = rate(min, || {
            black_box(m.predict_part(0, &fresh[k % fresh.len()], ActionSet::ALL));
            k += 1;
        });
        points.push(json!({
            "states": n,
            "codes": codes,
            "us_per_update_seen_state": 1e6 / update_seen,
            "us_per_update_new_state": 1e6 / update_new,
            "us_per_prediction_seen_state": 1e6 / predict_seen,
            "us_per_prediction_unseen_state": 1e6 / predict_new,
            "unseen_prediction_vs_actual_model": actual_rate / predict_new,
            "seen_prediction_vs_actual_model": actual_rate / predict_seen,
        }));
    }
    json!({
        "benchmark": "opponents",
        "machine": machine(),
        "baseline": "the actual model's prediction: Q readout of the five actions of a 250-node FALCON (a pre-trained predator's size)",
        "baseline_us_per_prediction": 1e6 / actual_rate,
        "points": points,
    })
}

/// The human-readable table.
pub fn print(r: &Value) {
    println!(
        "baseline (actual model, 250-node FALCON): {:.2} µs per prediction",
        r["baseline_us_per_prediction"].as_f64().unwrap_or(f64::NAN)
    );
    println!(
        "states   size   update µs: seen / new   predict µs: seen / unseen   unseen × baseline"
    );
    for p in r["points"].as_array().into_iter().flatten() {
        let f = |k: &str| p[k].as_f64().unwrap_or(f64::NAN);
        println!(
            "{:>6} {:>6}   {:>9.2} / {:>8.1}   {:>11.2} / {:>8.1}   {:>8.2}",
            p["states"],
            p["codes"],
            f("us_per_update_seen_state"),
            f("us_per_update_new_state"),
            f("us_per_prediction_seen_state"),
            f("us_per_prediction_unseen_state"),
            f("unseen_prediction_vs_actual_model"),
        );
    }
}
