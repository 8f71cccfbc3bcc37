//! `memas bench world`: world steps per second without learning — the rules alone
//! (`Mission::run_step`, every agent taking a random valid action) on the classic task, the
//! default predator task and a scaled field — against the in-process system step of the same
//! scenario with its learning navigators and predators, measured in the same run: how much of
//! a step the world is.

use std::time::{Duration, Instant};

use memas_world::rng::stream;
use memas_world::{Mission, TaskConfig};
use rand::Rng;
use serde_json::{json, Value};

use crate::run::in_process::run_in_process;
use crate::scenario::resolve;
use crate::Failure;

/// World steps per second of `task` under random valid actions, for at least `min`.
fn rules_rate(task: &TaskConfig, min: Duration) -> (f64, u64) {
    let mut wr = stream(1, "world", 0, "missions");
    let mut pr = stream(1, "bench", 0, "policy");
    let mut steps = 0u64;
    let t0 = Instant::now();
    while t0.elapsed() < min {
        let mut m = Mission::new(task, &mut wr);
        while !m.is_over() {
            m.run_step(|o| o.valid.nth(pr.random_range(0..o.valid.len().max(1))));
            steps += 1;
        }
    }
    (steps as f64 / t0.elapsed().as_secs_f64(), steps)
}

pub fn world(scale: f64) -> Result<Value, Failure> {
    let min = Duration::from_secs_f64((2.0 * scale).clamp(0.2, 2.0));
    let missions = ((300.0 * scale) as u64).max(10);
    let mut points = Vec::new();
    // (name, scenario overrides): the system baseline runs the same task
    let cases: [(&str, Vec<String>); 3] = [
        (
            "classic 16x16, 10 mines, 1 navigator",
            vec![
                "navigators=1".into(),
                "predators=0".into(),
                "field.size=16".into(),
                "field.mines=10".into(),
                "navigator.social=none".into(),
            ],
        ),
        ("default: 3 navigators, 3 chase predators", Vec::new()),
        (
            "scaled: 24 navigators, 24 chase predators, 34x34, 24 mines",
            vec![
                "navigators=24".into(),
                "predators=24".into(),
                "field.size=34".into(),
                "field.mines=24".into(),
            ],
        ),
    ];
    for (name, set) in cases {
        let mut set = set;
        set.push(format!("missions={missions}"));
        let sc = resolve(None, &set)?;
        let task = sc.world().task();
        let (rules, rules_steps) = rules_rate(&task, min);
        let t0 = Instant::now();
        let r = run_in_process(&sc, 1, None)?;
        let system = r.steps as f64 / t0.elapsed().as_secs_f64();
        points.push(json!({
            "task": name,
            "agents": task.agents(),
            "rules_steps_per_s": rules,
            "rules_steps": rules_steps,
            "system_steps_per_s": system,
            "system_steps": r.steps,
            "system_missions": missions,
            "system_step_vs_rules_step": rules / system,
        }));
    }
    Ok(json!({
        "benchmark": "world",
        "machine": crate::bench::machine(),
        "rules": "Mission::run_step with every agent (navigators and predators) taking a random valid action: the world's rules alone, no learning, no transport",
        "system": "the same scenario in one process (memas run): the world node, learning navigators and predators over the in-memory transport",
        "points": points,
    }))
}

pub fn print(r: &Value) {
    println!("task                                                       agents  rules steps/s  system steps/s  system/rules");
    for p in r["points"].as_array().into_iter().flatten() {
        println!(
            "{:<58} {:>6} {:>14.0} {:>15.0} {:>12.1}×",
            p["task"].as_str().unwrap_or(""),
            p["agents"],
            p["rules_steps_per_s"].as_f64().unwrap_or(f64::NAN),
            p["system_steps_per_s"].as_f64().unwrap_or(f64::NAN),
            p["system_step_vs_rules_step"].as_f64().unwrap_or(f64::NAN)
        );
    }
}
