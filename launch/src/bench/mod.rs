//! `memas bench`: macro benchmarks with a baseline measured in the same run, so that the
//! figures that matter are ratios, not bare times (DEVELOPERS.md "Fast where it matters").
//!
//! `memas bench falcon`: decisions per second (Q readout of all five actions + one learn) at 100, 1 000 and
//! 5 000 committed F2 nodes, with the one-pass readout against the 2008 code's five scans;
//! and whole-trial throughput of the classic task against the bare world with a random policy.
//! `falcon.rs` is that benchmark; `ipc.rs`, `opponents.rs`, `spin.rs` and `world.rs` are
//! `memas bench ipc`, `opponents`, `spin` and `world`; each prints its own figures.
//!
//! May use: everything below it — [`crate::experiments`] (the classic task), [`crate::run`],
//! the scenario, [`crate::report`]. Nothing uses a bench.

pub mod falcon;
pub mod ipc;
pub mod opponents;
pub mod spin;
pub mod world;

use std::time::{Duration, Instant};

use serde_json::{json, Value};

use crate::Failure;

pub fn run(what: &str, json_out: bool, scale: f64) -> Result<(), Failure> {
    let report = match what {
        "falcon" => falcon::falcon(scale),
        "ipc" => crate::bench::ipc::ipc(scale)?,
        "opponents" => crate::bench::opponents::opponents(scale),
        "spin" => crate::bench::spin::spin(scale)?,
        "world" => crate::bench::world::world(scale)?,
        other => {
            return Err(Failure::Config(format!(
            "bench: unknown benchmark '{other}' (available: falcon, ipc, world, opponents, spin)"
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

/// Launch `sc` as its processes into `dir` (made first), over `hosts` if given, and wait for
/// its end: its result and its wall time in seconds, start-up included.
pub(crate) fn timed_launch(
    sc: &crate::scenario::Scenario,
    dir: &std::path::Path,
    hosts: Option<&crate::run::hosts::Hosts>,
) -> Result<(memas_world::process::WorldResult, f64), Failure> {
    std::fs::create_dir_all(dir).map_err(|e| Failure::Io(e.to_string()))?;
    let t0 = Instant::now();
    let id = crate::run::in_process::new_run_id();
    let r = crate::run::spawn::launch(sc, dir, &id, None, false, None, hosts)?.finished()?;
    Ok((r, t0.elapsed().as_secs_f64()))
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

/// The figures of a report, for a person.
fn print_human(r: &Value) {
    match r["benchmark"].as_str() {
        Some("opponents") => opponents::print(r),
        Some("world") => world::print(r),
        Some("ipc") => ipc::print(r),
        Some("spin") => spin::print(r),
        _ => falcon::print(r),
    }
}
