//! One run of an experiment in its own folder (a (run, seed) task of the planner, or a
//! predator set's training and recording runs): run it in one process or over processes,
//! resumed from its checkpoints when it stopped half-way, and mark it done (`done.json`, its
//! scenario and wall time), so a finished run is found again and not repeated.

use std::path::Path;
use std::time::Instant;

use memas_world::process::WorldResult;
use serde_json::json;

use crate::files::write_atomic;
use crate::run::in_process;
use crate::scenario::Scenario;
use crate::Failure;

/// A mission already done by an earlier command: moves a bar, writes nothing.
pub(crate) const SKIPPED: memas_world::process::Progress = memas_world::process::Progress {
    missions_done: 0,
    missions: 0,
    recent_success: 0.0,
    block: None,
};

/// A run already finished under `dir` with this scenario (resumption), if any.
pub(crate) fn finished(dir: &Path, sc: &Scenario) -> Option<(WorldResult, f64)> {
    let done = crate::files::read_json(&dir.join("done.json"))?;
    if !crate::scenario::same_scenario(done["scenario"].as_str()?, sc) {
        return None;
    }
    let r: WorldResult =
        serde_json::from_slice(&std::fs::read(dir.join("world-result.json")).ok()?).ok()?;
    // the result of this very run, whole (a stopped run's world writes its part too)
    if r.seed != sc.seed || r.missions != sc.missions {
        return None;
    }
    Some((r, done["wall_s"].as_f64().unwrap_or(0.0)))
}

pub(crate) fn run_one(
    sc: &Scenario,
    dir: &Path,
    in_process: bool,
    on: crate::run::end::OnMission,
) -> Result<(WorldResult, f64, Option<u64>), Failure> {
    std::fs::create_dir_all(dir).map_err(|e| Failure::Io(e.to_string()))?;
    let sc = &crate::scenario::in_run_folder(sc, dir);
    // whatever ran here before is not finished until this run says so
    let done = dir.join("done.json");
    match std::fs::remove_file(&done) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(Failure::Io(format!("{}: {e}", done.display())))
        }
        _ => {}
    }
    let t0 = Instant::now();
    let run_id = in_process::new_run_id();
    let (r, resumed_at) = if in_process {
        let id =
            memas_bus::process::parse_run_id(&run_id).map_err(|e| Failure::Io(e.to_string()))?;
        // Ctrl-C stops the run between two steps, as it stops a multi-process one; the runs
        // finished before it are kept (their done.json), and the same command goes on
        let r = in_process::run_in_process_until::<Vec<(memas_bus::Topic, Vec<u8>)>>(
            sc,
            id,
            Some(on),
            None,
            crate::signals::interrupted(),
        )?
        .finished()?;
        let bytes = serde_json::to_vec(&r).map_err(|e| Failure::Io(e.to_string()))?;
        write_atomic(&dir.join("world-result.json"), &bytes)
            .map_err(|e| Failure::Io(e.to_string()))?;
        (r, None)
    } else {
        // a run stopped half-way goes on from its checkpoints (the same digest); any other
        // checkpoints there are of another run and go, or a crash would restart from them
        let stored = std::fs::read_to_string(dir.join("config").join("scenario.toml"));
        let ckpt = dir.join("ckpt");
        // (a run writing query logs starts again: its logs would start at the checkpoint)
        let resume_from = match stored {
            Ok(s)
                if crate::scenario::same_scenario(&s, sc)
                    && sc.navigator.prediction.queries.is_empty() =>
            {
                crate::run::spawn::latest_checkpoint(&ckpt, &crate::run::spawn::process_labels(sc))
            }
            _ => None,
        };
        if resume_from.is_none() && ckpt.exists() {
            std::fs::remove_dir_all(&ckpt)
                .map_err(|e| Failure::Io(format!("{}: {e}", ckpt.display())))?;
        }
        for _ in 0..resume_from.unwrap_or(0) {
            on(&SKIPPED);
        }
        let r = crate::run::spawn::launch(sc, dir, &run_id, Some(on), false, resume_from, None)?
            .finished()?;
        (r, resume_from)
    };
    let wall = t0.elapsed().as_secs_f64();
    write_done(dir, sc, wall, in_process, None)?;
    Ok((r, wall, resumed_at))
}

/// A finished run's `done.json`: its scenario (what `finished` compares), its wall time and
/// transport, and, for a run shared from another folder (the planner's), where it was made.
pub(crate) fn write_done(
    dir: &Path,
    sc: &Scenario,
    wall_s: f64,
    in_process: bool,
    same_run_as: Option<&Path>,
) -> Result<(), Failure> {
    let mut done = json!({
        "scenario": sc.to_toml(),
        "wall_s": wall_s,
        "transport": if in_process { "in-process" } else { "multi-process" },
    });
    if let Some(from) = same_run_as {
        done["same_run_as"] = json!(from.display().to_string());
    }
    let p = dir.join("done.json");
    write_atomic(&p, done.to_string().as_bytes())
        .map_err(|e| Failure::Io(format!("{}: {e}", p.display())))
}
