//! `memas bench`: macro benchmarks with a baseline measured in the same run, so that the
//! figures that matter are ratios, not bare times (DEVELOPERS.md "Fast where it matters").
//!
//! `falcon`: decisions per second (Q readout of all five actions + one learn) at 100, 1 000 and
//! 5 000 committed F2 nodes, with the one-pass readout against the 2008 code's five scans;
//! and whole-trial throughput of the classic task against the bare world with a random policy.
//! `ipc.rs`, `opponents.rs` and `world.rs` are `memas bench ipc`, `opponents` and `world`.
//!
//! May use: everything below it — [`crate::experiments`] (the classic task), [`crate::run`],
//! the scenario, [`crate::report`]. Nothing uses a bench.

pub mod ipc;
pub mod opponents;
pub mod world;

use std::hint::black_box;
use std::time::{Duration, Instant};

use memas_agents::bench_support::{falcon_with_nodes, random_classic_state};
use memas_agents::{Falcon, LearnerKind};
use memas_world::rng::stream;
use memas_world::{Action, Mission, TaskConfig};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::{json, Value};

use crate::experiments::classic::{run_seed, ClassicConfig, LearnerConfig, TrialEnd};
use crate::Failure;

pub fn run(what: &str, json_out: bool, scale: f64) -> Result<(), Failure> {
    let report = match what {
        "falcon" => falcon(scale),
        "ipc" => crate::bench::ipc::ipc(scale)?,
        "opponents" => crate::bench::opponents::opponents(scale),
        "world" => crate::bench::world::world(scale)?,
        other => {
            return Err(Failure::Config(format!(
                "bench: unknown benchmark '{other}' (available: falcon, ipc, world, opponents)"
            )))
        }
    };
    if json_out {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).map_err(|e| Failure::Io(e.to_string()))?
        );
    } else {
        print_human(&report);
    }
    Ok(())
}

/// The machine the figures come from.
pub fn machine() -> Value {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown".into());
    json!({
        "cpu": cpu,
        "cores": std::thread::available_parallelism().map_or(1, |n| n.get()),
        "kernel": kernel,
        "os": std::env::consts::OS,
        "arch": std::env::consts::ARCH,
        "build": if cfg!(debug_assertions) { "debug" } else { "release" },
    })
}

/// Run `f` in growing batches until `min` has passed; returns calls per second.
pub(crate) fn rate(min: Duration, mut f: impl FnMut()) -> f64 {
    let mut n = 0u64;
    let mut batch = 16u64;
    let t0 = Instant::now();
    loop {
        for _ in 0..batch {
            f();
        }
        n += batch;
        let el = t0.elapsed();
        if el >= min {
            return n as f64 / el.as_secs_f64();
        }
        batch = (batch * 2).min(1 << 16);
    }
}

fn decisions(base: &Falcon, states: &[Vec<f64>], one_pass: bool, min: Duration) -> (f64, usize) {
    let mut f = base.clone();
    let mut k = 0usize;
    let r = rate(min, || {
        let s = &states[k % states.len()];
        let mut q = [0.0; 5];
        if one_pass {
            f.q_values(s, &mut q);
        } else {
            for a in Action::all() {
                q[a.index()] = f.predict_q(s, a);
            }
        }
        let a = Action::new((k % 5) as u8).expect("in range");
        // learn the value just read: keeps the network near its size while exercising the
        // whole search (competition, matching, resets)
        f.learn(s, a, black_box(q)[a.index()]);
        k += 1;
    });
    (r, f.committed())
}

/// TD steps per second on a copy of `base`: read Q(s), read Q(s′), learn (s, a), read Q(s′)
/// again to choose — the calls of `TdLearner::learn_from` and `choose`, s′ of one step the s of
/// the next — through FALCON's memo (`memo`) or with the plain readout of the build before it.
/// (The values are the same either way: agents/src/falcon/tests.rs.)
fn td_steps(base: &Falcon, states: &[Vec<f64>], memo: bool, min: Duration) -> f64 {
    let mut f = base.clone();
    let mut k = 0usize;
    let read = |f: &mut Falcon, s: &[f64], q: &mut [f64; 5]| {
        if memo {
            f.q_values_memo(s, q)
        } else {
            f.q_values(s, q)
        }
    };
    rate(min, || {
        let (s, next) = (&states[k % states.len()], &states[(k + 1) % states.len()]);
        let a = Action::new((k % 5) as u8).expect("in range");
        let mut q = [0.0; 5];
        read(&mut f, s, &mut q);
        let q_sa = q[a.index()];
        read(&mut f, next, &mut q);
        let target = memas_agents::td::q_target(
            &memas_agents::td::TdParams::default(),
            q_sa,
            0.0,
            memas_agents::td::max_q(&q),
        );
        f.learn(s, a, target);
        read(&mut f, next, &mut q);
        black_box(q);
        k += 1;
    })
}

fn falcon(scale: f64) -> Value {
    let min = Duration::from_secs_f64((1.5 * scale).max(0.05));
    let mut points = Vec::new();
    for &n in &[100usize, 1000, 5000] {
        let mut rng = ChaCha8Rng::seed_from_u64(n as u64);
        let net = falcon_with_nodes(n, &mut rng);
        let states: Vec<Vec<f64>> = (0..4096).map(|_| random_classic_state(&mut rng)).collect();
        let (one, after_one) = decisions(&net, &states, true, min);
        let (five, after_five) = decisions(&net, &states, false, min);
        points.push(json!({
            "nodes": n,
            "decisions_per_s": one,
            "us_per_decision": 1e6 / one,
            "baseline_five_scans_decisions_per_s": five,
            "speedup_vs_five_scans": one / five,
            "nodes_after": after_one.max(after_five),
        }));
    }
    // the TD step at the size a classic run reaches (≈ 700 nodes at 3000 trials), with the
    // memo and with the plain readout, in this run; both end with the same network
    let td = {
        let mut rng = ChaCha8Rng::seed_from_u64(700);
        let net = falcon_with_nodes(700, &mut rng);
        let states: Vec<Vec<f64>> = (0..4096).map(|_| random_classic_state(&mut rng)).collect();
        let memo = td_steps(&net, &states, true, min);
        let plain = td_steps(&net, &states, false, min);
        json!({
            "nodes": 700,
            "us_per_step_memo": 1e6 / memo,
            "us_per_step_plain": 1e6 / plain,
            "memo_speedup": memo / plain,
        })
    };
    // whole trials: the learning agent against the bare world with a random policy
    let cfg = ClassicConfig {
        field: 16,
        mines: 10,
        agents: 1,
        max_steps: 30,
        trials: (3000.0 * scale).clamp(200.0, 3000.0) as u32,
        seeds: 1,
        first_seed: 1,
        block: 100,
        av_sonar: false,
        reward: memas_world::RewardMode::Delayed,
        learners: vec![LearnerConfig::defaults(LearnerKind::Falcon, None)],
    };
    // a decision at the node counts a run reaches, timed inside the one run at every trial's
    // end: its last third, and tenths of the run by the nodes agent 0 holds in them
    let t0 = Instant::now();
    let mut ends: Vec<(Duration, TrialEnd)> = Vec::with_capacity(cfg.trials as usize + 1);
    ends.push((
        Duration::ZERO,
        TrialEnd {
            done: 0,
            steps: 0,
            codes: 0,
        },
    ));
    let r = run_seed(&cfg, &cfg.learners[0], 1, |end| {
        ends.push((t0.elapsed(), end))
    });
    let learn_s = t0.elapsed().as_secs_f64();
    let window = |from: usize, to: usize| {
        let ((ta, a), (tb, b)) = (ends[from], ends[to]);
        json!({
            "trials": [a.done + 1, b.done],
            "codes": [a.codes, b.codes],
            "us_per_decision": 1e6 * (tb - ta).as_secs_f64() / b.steps.saturating_sub(a.steps).max(1) as f64,
        })
    };
    let n = cfg.trials as usize;
    let late = window(n * 2 / 3, n);
    let by_tenth: Vec<Value> = (0..10)
        .map(|k| window(n * k / 10, n * (k + 1) / 10))
        .collect();
    let task = TaskConfig::classic(16, 10, 1, false);
    let mut wr = stream(1, "world", 0, "missions");
    let mut pr = stream(1, "navigator", 0, "policy");
    let mut world_steps = 0u64;
    let t1 = Instant::now();
    while t1.elapsed() < min {
        let mut m = Mission::new(&task, &mut wr);
        while !m.is_over() {
            m.run_step(|o| o.valid.nth(pr.random_range(0..o.valid.len().max(1))));
            world_steps += 1;
        }
    }
    let world_rate = world_steps as f64 / t1.elapsed().as_secs_f64();
    let learn_rate = r.steps as f64 / learn_s;
    json!({
        "benchmark": "falcon",
        "machine": machine(),
        "decision": "Q readout of all 5 actions + one learn (LEARN mode search and template update)",
        "points": points,
        "td_step": td,
        "trial": {
            "task": "classic 16x16, 10 mines, 1 TD-FALCON agent, delayed reward, discount 0.1",
            "trials": cfg.trials,
            "steps": r.steps,
            "codes_at_end": r.codes,
            "steps_per_s": learn_rate,
            "trials_per_s": cfg.trials as f64 / learn_s,
            "baseline_random_policy_world_steps_per_s": world_rate,
            "learning_step_cost_vs_world_step": world_rate / learn_rate,
            "late": late,
            "by_tenth": by_tenth,
        }
    })
}

fn print_human(r: &Value) {
    if r["benchmark"] == "opponents" {
        return crate::bench::opponents::print(r);
    }
    if r["benchmark"] == "world" {
        return crate::bench::world::print(r);
    }
    if r["benchmark"] == "ipc" {
        let f = |k: &str, q: &str| r[k][q].as_f64().unwrap_or(f64::NAN);
        // a floor's p50 and p99, free and on one core
        let both = |free: &str, one: &str| {
            format!(
                "p50 {:.1} µs free, {:.1} µs on one core (p99 {:.1}, {:.1})",
                f(free, "p50"),
                f(one, "p50"),
                f(free, "p99"),
                f(one, "p99")
            )
        };
        // a floor's p50 against the floor under it, free and on one core
        let against = |key: &str, under: &str| {
            let g = |k: String| r[k].as_f64().unwrap_or(f64::NAN);
            format!(
                "; {:.2}× and {:.2}× the {under}",
                g(key.to_string()),
                g(format!("{key}_one_core"))
            )
        };
        println!(
            "pipe floor, near a futex's wake-up (1 echo process): {}",
            both("pipe_floor_us", "pipe_floor_one_core_us")
        );
        println!(
            "OS floor, a Unix-datagram round trip (1 echo process): {}{}",
            both("os_floor_us", "os_floor_one_core_us"),
            against("os_floor_p50_vs_pipe_floor", "pipe floor")
        );
        println!(
            "bare iceoryx2 round trip (1 echo process): {}{}",
            both("bare_iceoryx2_us", "bare_iceoryx2_one_core_us"),
            against("bare_p50_vs_os_floor", "OS floor")
        );
        println!("agents  raw p50/p99 µs   step p50/p99 µs   ×raw p50  multi/in-process wall");
        for p in r["points"].as_array().into_iter().flatten() {
            let f = |a: &str, b: &str| p[a][b].as_f64().unwrap_or(f64::NAN);
            println!(
                "{:>6}  {:>6.1} / {:>6.1}   {:>7.1} / {:>7.1}   {:>7.2}   {:>6.2}",
                p["agents"],
                f("raw_pingpong_us", "p50"),
                f("raw_pingpong_us", "p99"),
                f("system_step_us", "p50"),
                f("system_step_us", "p99"),
                p["step_p50_vs_raw"].as_f64().unwrap_or(f64::NAN),
                p["multi_vs_in_process_wall"].as_f64().unwrap_or(f64::NAN)
            );
        }
        let h = &r["hosts"];
        let f = |a: &str, b: &str| h[a][b].as_f64().unwrap_or(f64::NAN);
        println!(
            "over two domains bridged by zenoh ({} missions of the default scenario): step p50 {:.1} µs against {:.1} µs on one host ({:.2}×), p99 {:.1} against {:.1}; wall {:.2}×; same digest: {}",
            h["missions"],
            f("two_hosts_step_us", "p50"),
            f("one_host_step_us", "p50"),
            h["step_p50_two_vs_one"].as_f64().unwrap_or(f64::NAN),
            f("two_hosts_step_us", "p99"),
            f("one_host_step_us", "p99"),
            h["wall_two_vs_one"].as_f64().unwrap_or(f64::NAN),
            h["same_digest"]
        );
        return;
    }
    let m = &r["machine"];
    println!(
        "machine: {} ({} cores, {} build, kernel {})",
        m["cpu"].as_str().unwrap_or("?"),
        m["cores"],
        m["build"].as_str().unwrap_or("?"),
        m["kernel"].as_str().unwrap_or("?")
    );
    println!("nodes  decisions/s  µs/decision  five-scan baseline/s  speed-up");
    for p in r["points"].as_array().into_iter().flatten() {
        println!(
            "{:>5}  {:>11.0}  {:>11.2}  {:>20.0}  {:>7.2}×",
            p["nodes"],
            p["decisions_per_s"].as_f64().unwrap_or(0.0),
            p["us_per_decision"].as_f64().unwrap_or(0.0),
            p["baseline_five_scans_decisions_per_s"]
                .as_f64()
                .unwrap_or(0.0),
            p["speedup_vs_five_scans"].as_f64().unwrap_or(0.0)
        );
    }
    let t = &r["trial"];
    let td = &r["td_step"];
    println!(
        "TD step at {} nodes (Q(s), Q(s′), learn, Q(s′)): {:.2} µs with the memo, {:.2} µs with the plain readout: {:.2}×",
        td["nodes"],
        td["us_per_step_memo"].as_f64().unwrap_or(f64::NAN),
        td["us_per_step_plain"].as_f64().unwrap_or(f64::NAN),
        td["memo_speedup"].as_f64().unwrap_or(f64::NAN)
    );
    println!(
        "whole trials: {:.0} steps/s, {:.0} trials/s ({} codes at the end); a learning step costs {:.1}× a bare world step",
        t["steps_per_s"].as_f64().unwrap_or(0.0),
        t["trials_per_s"].as_f64().unwrap_or(0.0),
        t["codes_at_end"],
        t["learning_step_cost_vs_world_step"].as_f64().unwrap_or(0.0)
    );
    let line = |w: &Value| {
        format!(
            "trials {}–{} ({} → {} codes): {:.1} µs",
            w["trials"][0],
            w["trials"][1],
            w["codes"][0],
            w["codes"][1],
            w["us_per_decision"].as_f64().unwrap_or(f64::NAN)
        )
    };
    println!("a decision (world step included) over {}", line(&t["late"]));
    for w in t["by_tenth"].as_array().into_iter().flatten() {
        println!("  {}", line(w));
    }
}
