//! `memas bench spin`: what a spin before blocking (`runtime.spin_us`) does to the live
//! system's step, against no spin and against the WaitSet's spin, measured in the same run — the bench of issue 33's item 4,
//! ready for a host with a core per process. Each process watches its doorbell's word for the
//! spin before it counts itself as waiting, so a ring within the spin costs neither side a
//! system call (`bus/src/ipc/door.rs`, `Door::wait`); with fewer cores than processes a
//! spinning process holds the core its peer needs (docs/results/ipc.md).

use serde_json::{json, Value};

use crate::bench::timed_launch;
use crate::scenario::resolve;
use crate::Failure;

/// The spins tried: on the doorbell or (false) on the WaitSet, in µs; the first is the
/// baseline.
const SPINS: [(bool, u64); 4] = [(true, 0), (true, 20), (true, 100), (false, 20)];

/// The runs tried: navigators, predators, missions at a time scale of 1.
const SIZES: [(usize, usize, f64); 3] = [(1, 0, 300.0), (3, 3, 150.0), (6, 6, 60.0)];

pub fn spin(scale: f64) -> Result<Value, Failure> {
    let tmp = std::env::temp_dir().join(format!("memas-bench-spin-{}", std::process::id()));
    // the spins alternate, so that the machine's drift falls on each alike
    let rounds = if scale >= 1.0 { 3 } else { 2 };
    let mut sizes = Vec::new();
    for (navigators, predators, missions) in SIZES {
        let missions = ((missions * scale) as u64).max(10);
        // per spin: the step's p50 and p99 and the wall, one entry a round
        let mut by_spin: Vec<(Vec<f64>, Vec<f64>, Vec<f64>)> =
            vec![Default::default(); SPINS.len()];
        let mut digests = Vec::new();
        for round in 0..rounds {
            for (k, (doorbell, us)) in SPINS.iter().enumerate() {
                let sc = resolve(
                    None,
                    &[
                        format!("navigators={navigators}"),
                        format!("predators={predators}"),
                        format!("missions={missions}"),
                        format!("runtime.spin_us={us}"),
                        format!("runtime.doorbell={doorbell}"),
                        "runtime.measure_steps=true".into(),
                    ],
                )?;
                let dir = tmp.join(format!("{navigators}-{predators}-{doorbell}-{us}-{round}"));
                let (end, wall) = timed_launch(&sc, &dir, None)?;
                let step = end.step_us.unwrap_or([f64::NAN; 5]);
                by_spin[k].0.push(step[0]);
                by_spin[k].1.push(step[2]);
                by_spin[k].2.push(wall);
                digests.push(end.digest);
            }
        }
        let median = |v: &[f64]| {
            let mut v = v.to_vec();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let base = median(&by_spin[0].0);
        let base_wall = median(&by_spin[0].2);
        let points: Vec<Value> = SPINS
            .iter()
            .zip(&by_spin)
            .map(|((doorbell, us), (p50, p99, wall))| {
                json!({
                    "spin_us": us,
                    "waits_on": if *doorbell { "doorbell" } else { "waitset" },
                    "step_p50_us": median(p50),
                    "step_p99_us": median(p99),
                    "wall_s": median(wall),
                    "step_p50_vs_no_spin": median(p50) / base,
                    "wall_vs_no_spin": median(wall) / base_wall,
                    "rounds": {"step_p50_us": p50, "step_p99_us": p99, "wall_s": wall},
                })
            })
            .collect();
        sizes.push(json!({
            "processes": 1 + navigators + predators,
            "navigators": navigators,
            "predators": predators,
            "missions": missions,
            "points": points,
            "same_digest": digests.windows(2).all(|w| w[0] == w[1]),
        }));
    }
    let _ = std::fs::remove_dir_all(&tmp);
    Ok(json!({
        "benchmark": "spin",
        "machine": crate::bench::machine(),
        "step": "one world step of the default scenario's kind (MeMAS navigators, chase predators), as runtime.measure_steps measures it; the medians over rounds alternated",
        "spin": "runtime.spin_us: on the doorbell each process watches its door's word that long before it counts itself as waiting and blocks in futex(FUTEX_WAIT); on the WaitSet (runtime.doorbell=false) it watches its subscriptions' queues before the WaitSet's wait",
        "baseline": "the doorbell without a spin",
        "sizes": sizes,
    }))
}

/// The spin benchmark's figures, for a person.
pub fn print(r: &Value) {
    let cores = r["machine"]["cores"].as_u64().unwrap_or(0);
    println!("spin before blocking, on {cores} cores: world step p50 / p99 µs, wall s (median of rounds)");
    for s in r["sizes"].as_array().into_iter().flatten() {
        println!(
            "  {} processes ({} missions){}",
            s["processes"],
            s["missions"],
            if s["same_digest"].as_bool() == Some(true) {
                ""
            } else {
                "  DIGESTS DIFFER"
            }
        );
        for p in s["points"].as_array().into_iter().flatten() {
            let f = |k: &str| p[k].as_f64().unwrap_or(f64::NAN);
            println!(
                "    {:<8} spin {:>4} µs: {:>9.1} / {:>9.1}  wall {:>6.2} s  ({:.2}× the step, {:.2}× the wall of no spin)",
                p["waits_on"].as_str().unwrap_or("?"),
                p["spin_us"],
                f("step_p50_us"),
                f("step_p99_us"),
                f("wall_s"),
                f("step_p50_vs_no_spin"),
                f("wall_vs_no_spin")
            );
        }
    }
}
