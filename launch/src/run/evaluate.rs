//! `memas evaluate RUN_DIR`: a launch's navigators as they learnt, greedy and frozen (their
//! learners take nothing in; they ask and teach no one), against missions they never saw (the
//! field's own stream `evaluate`), against the run's predators. It is a run of its own, in one
//! process (`--launch`: a process each), from the run's scenario with `[evaluate]` naming the
//! checkpoints its navigators start from: those of the run's end (each navigator of a launch
//! writes one there), or their newest checkpoint when the run stopped or has no end's.

use std::path::{Path, PathBuf};

use memas_agents::scenario::PredatorPolicy;

use crate::run::command::LiveOptions;
use crate::Failure;

/// What `memas evaluate` is asked.
pub struct EvaluateOptions {
    pub run_dir: PathBuf,
    pub missions: u64,
    pub out: Option<PathBuf>,
    pub force: bool,
    /// One process per node (`memas launch`) instead of one process.
    pub launch: bool,
}

/// The overrides that make the scenario of the run in `dir` its evaluation over `missions`
/// missions (the checkpoint its navigators start from said on standard error).
pub fn overrides(dir: &Path, missions: u64) -> Result<Vec<String>, Failure> {
    let sc = crate::scenario::load_run_scenario(dir)?;
    let ckpt = dir.join("ckpt");
    let labels: Vec<String> = (0..sc.navigators)
        .map(|i| format!("navigator-{i}"))
        .collect();
    let end = crate::run::spawn::latest_end_checkpoint(&ckpt, &labels);
    let mid = crate::run::spawn::latest_checkpoint(&ckpt, &labels);
    let Some(at) = end.max(mid) else {
        return Err(Failure::Config(format!(
            "{}: no checkpoint of its navigators in {} (a `memas launch` keeps them, every \
             runtime.checkpoint_every missions and at its end; `memas run` keeps none)",
            dir.display(),
            ckpt.display()
        )));
    };
    let ended = crate::files::read_json(&dir.join("summary.json"))
        .filter(|s| s["complete"] == true)
        .and_then(|s| s["missions"].as_u64());
    let which = if end == Some(at) && ended == Some(at) {
        format!("at the run's end, mission {at}")
    } else if end == Some(at) && at >= sc.missions {
        format!("at the run's end, mission {at} (its summary is not of a finished run)")
    } else if end == Some(at) {
        format!(
            "at the end of its first {at} missions (the run went on, to {})",
            sc.missions
        )
    } else if at < sc.missions && ended != Some(sc.missions) {
        format!("at mission {at}, their newest checkpoint: the run stopped before its end")
    } else {
        format!(
            "at mission {at}, their newest checkpoint: no checkpoint of the run's end was kept \
             (an older build's run, its last reports never came, or it could not be written: \
             see logs/navigator-<i>.log)"
        )
    };
    eprintln!("evaluating the navigators of {} {which}", dir.display());
    let mut set = vec![
        format!("name={:?}", format!("{}-evaluate", sc.name)),
        format!(
            "evaluate.from={:?}",
            ckpt.canonicalize().unwrap_or(ckpt).display().to_string()
        ),
        format!("evaluate.mission={at}"),
        format!("missions={missions}"),
        format!("block={missions}"),
        "field.stream=\"evaluate\"".into(),
        "navigator.social=\"none\"".into(),
    ];
    if sc.predator.policy == PredatorPolicy::Learn {
        // learning predators saved what they learnt at the run's end, if told where
        if sc.predator.checkpoints.is_empty() {
            return Err(Failure::Config(format!(
                "{}: its predators learnt (predator.policy = \"learn\") and kept no checkpoint \
                 (predator.checkpoints is empty): there are no predators to evaluate against",
                dir.display()
            )));
        }
        set.push("predator.policy=\"frozen\"".into());
    }
    Ok(set)
}

/// Evaluate the navigators of the run in `o.run_dir` (a run folder of its own).
pub fn evaluate(o: EvaluateOptions) -> Result<(), Failure> {
    if o.missions == 0 {
        return Err(Failure::Config("--missions must be at least 1".into()));
    }
    let set = overrides(&o.run_dir, o.missions)?;
    crate::run::command::run(
        LiveOptions {
            config: Some(o.run_dir.join("config").join("scenario.toml")),
            seed: None,
            missions: None,
            block: None,
            set,
            out: o
                .out
                .or_else(|| Some(crate::files::default_out("evaluate"))),
            record: false,
            resume: None,
            force: o.force,
            hosts: None,
        },
        o.launch,
    )
}
