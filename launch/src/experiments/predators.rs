//! Pre-trained predators and the opponent data D (spec §5.1), made by running the system
//! itself: a training run where TD-FALCON predators (ρ = (0.2, 0.2, 0.5)) learn against
//! conventional TD-FALCON navigators and save their checkpoints, then a recording run where
//! the frozen predators play greedily and record their ⟨S, A, R⟩. `memas train-predators`
//! and the predator experiments (fig5, table2, …) both come here; a finished set is reused
//! when its recipe is unchanged.

use std::path::{Path, PathBuf};

use memas_agents::store;
use serde_json::{json, Value};

use crate::experiments::task::{finished, run_one, SKIPPED};
use crate::files::write_atomic;
use crate::report::blocks::blocks;
use crate::scenario::{resolve, Scenario};
use crate::Failure;

/// How a predator set is made.
#[derive(Debug, Clone)]
pub struct Recipe {
    pub seed: u64,
    /// Training missions (spec §5.1 suggests 3000).
    pub train_missions: u64,
    /// Recording missions (spec §5.1 suggests 500).
    pub record_missions: u64,
    pub in_process: bool,
    /// Extra scenario overrides for both runs (e.g. field size).
    pub set: Vec<String>,
}

/// A finished predator set in a folder.
#[derive(Debug, Clone)]
pub struct PredatorSet {
    pub dir: PathBuf,
    pub summary: Value,
}

impl PredatorSet {
    /// The set that lives (or will) in `dir`, for the scenarios that name it before it is
    /// made (an experiment's check of its finished runs).
    pub fn at(dir: PathBuf) -> PredatorSet {
        PredatorSet {
            dir,
            summary: Value::Null,
        }
    }

    pub fn checkpoints(&self) -> PathBuf {
        self.dir.clone()
    }

    pub fn data(&self) -> PathBuf {
        self.dir.join("opponent-data.bin")
    }

    /// The overrides that make a scenario use this set: frozen predators and D.
    pub fn overrides(&self) -> Vec<String> {
        vec![
            "predator.policy=\"frozen\"".into(),
            format!(
                "predator.checkpoints={:?}",
                self.checkpoints().display().to_string()
            ),
            format!(
                "navigator.prediction.data={:?}",
                self.data().display().to_string()
            ),
        ]
    }
}

/// The world streams that lay out the training and the recording missions: each its own, and
/// neither the evaluation's (`missions`), so no evaluated mission was seen in pre-training or
/// recorded in D. A recipe's `set` may override them (`field.stream="missions"` makes the sets
/// of the builds before, which trained and recorded on the evaluation's own layouts).
pub const TRAIN_STREAM: &str = "predator-set/train";
pub const RECORD_STREAM: &str = "predator-set/record";

fn scenario(
    r: &Recipe,
    stream: &str,
    phase: &[String],
    missions: u64,
) -> Result<Scenario, Failure> {
    let mut set = vec![
        "name=\"train-predators\"".to_string(),
        "navigators=3".into(),
        "predators=3".into(),
        "navigator.social=\"none\"".into(),
        "navigator.prediction.enabled=false".into(),
        format!("field.stream={stream:?}"),
    ];
    set.extend(r.set.iter().cloned());
    set.extend(phase.iter().cloned());
    set.push(format!("seed={}", r.seed));
    set.push(format!("missions={missions}"));
    resolve(None, &set)
}

/// Missions a recipe simulates (for progress bars).
pub fn missions(r: &Recipe) -> u64 {
    r.train_missions + r.record_missions
}

/// The training and the recording scenario of the set of recipe `r` in `dir`.
fn scenarios(dir: &Path, r: &Recipe) -> Result<(Scenario, Scenario), Failure> {
    let s = |p: &Path| format!("{:?}", p.display().to_string());
    let train = scenario(
        r,
        TRAIN_STREAM,
        &[
            "predator.policy=\"learn\"".into(),
            format!("predator.checkpoints={}", s(dir)),
        ],
        r.train_missions,
    )?;
    let record = scenario(
        r,
        RECORD_STREAM,
        &[
            "predator.policy=\"frozen\"".into(),
            format!("predator.checkpoints={}", s(dir)),
            format!("predator.record={}", s(&dir.join("instances"))),
        ],
        r.record_missions,
    )?;
    Ok((train, record))
}

/// What the set of recipe `r` in `dir` is made of — its training and recording scenarios
/// without the settings that cannot change them: two recipes of one identity make one set.
pub(crate) fn identity(dir: &Path, r: &Recipe) -> Result<String, Failure> {
    let (train, record) = scenarios(dir, r)?;
    Ok(format!(
        "{}\n---\n{}",
        crate::scenario::identity(&train),
        crate::scenario::identity(&record)
    ))
}

/// Make (or reuse) the predator set of `r` in `dir`. `on` is called once per mission (also
/// for the missions of reused runs). The set is named by its canonical path (as the
/// scenarios that use it name it).
pub fn prepare(
    dir: &Path,
    r: &Recipe,
    on: crate::run::end::OnMission,
) -> Result<PredatorSet, Failure> {
    let io = |e: std::io::Error| Failure::Io(format!("{}: {e}", dir.display()));
    std::fs::create_dir_all(dir).map_err(io)?;
    let dir = dir.canonicalize().map_err(io)?;
    let (train, record) = scenarios(&dir, r)?;
    let rec_dir = dir.join("instances");
    let set = PredatorSet {
        dir: dir.clone(),
        summary: Value::Null,
    };
    let recipe = format!("{}\n---\n{}", train.to_toml(), record.to_toml());
    if let Some(reused) = reuse(&set, &train, &record, r, &on)? {
        return Ok(reused);
    }
    let (tr, train_wall) = match finished(&dir.join("train"), &train) {
        Some(x) if crate::scenario::check_files(&record).is_ok() => {
            for _ in 0..r.train_missions {
                (on)(&SKIPPED);
            }
            x
        }
        _ => {
            let (tr, wall, _) = run_one(&train, &dir.join("train"), r.in_process, on.clone())?;
            (tr, wall)
        }
    };
    let (rr, record_wall, _) = run_one(&record, &dir.join("record"), r.in_process, on)?;
    let n_instances = assemble_data(&set.data(), &rec_dir, r, record.predators)?;
    let summary = set_summary(
        r,
        &recipe,
        &train,
        (&tr, train_wall),
        (&rr, record_wall),
        n_instances,
    );
    write_atomic(
        &dir.join("summary.json"),
        &serde_json::to_vec_pretty(&summary).map_err(|e| Failure::Io(e.to_string()))?,
    )
    .map_err(io)?;
    Ok(PredatorSet { summary, ..set })
}

/// The set stored in `set.dir`, if it was made by this recipe (its training and recording
/// scenarios `train` and `record`) and its files are whole: every mission it ran is reported to `on`
/// as skipped. A set of another recipe is an error, so that runs against it are not mixed
/// with runs against new predators; one whose files are gone is made again.
fn reuse(
    set: &PredatorSet,
    train: &Scenario,
    record: &Scenario,
    r: &Recipe,
    on: &crate::run::end::OnMission,
) -> Result<Option<PredatorSet>, Failure> {
    let rec_dir = set.dir.join("instances");
    if let Ok(done) = std::fs::read(set.dir.join("summary.json")) {
        if let Ok(v) = serde_json::from_slice::<Value>(&done) {
            refuse_another_recipe(&set.dir, &v, train, record)?;
            let data = store::load_opponent_data(&set.data());
            if crate::scenario::check_files(record).is_ok() && data.is_ok() {
                // D from before the predators were told apart: rebuilt from their own files
                // (or recorded again below when they are gone)
                let told_apart = data.is_ok_and(|d| !d.per_predator.is_empty())
                    || assemble_data(&set.data(), &rec_dir, r, record.predators).is_ok();
                if told_apart {
                    for _ in 0..missions(r) {
                        on(&SKIPPED);
                    }
                    return Ok(Some(PredatorSet {
                        summary: v,
                        dir: set.dir.clone(),
                    }));
                }
            }
        }
    }
    Ok(None)
}

/// Whether `dir` holds a finished predator set: a `summary.json` naming its recipe, as
/// `memas train-predators --out DIR` and [`prepare`] leave it.
pub fn is_set(dir: &Path) -> bool {
    crate::files::read_json(&dir.join("summary.json")).is_some_and(|v| v["recipe"].is_string())
}

/// Whether the set in `dir` is whole: its summary, each of its `predators` checkpoints and
/// its opponent data there and readable (what [`prepare`] reuses without training again).
pub fn is_whole(dir: &Path, predators: usize) -> bool {
    is_set(dir)
        && store::load_predators(dir, predators).is_ok()
        && store::load_opponent_data(&dir.join("opponent-data.bin")).is_ok()
}

/// The seed a finished set in `dir` was made with, if `dir` holds one.
pub fn seed_of(dir: &Path) -> Option<u64> {
    crate::files::read_json(&dir.join("summary.json")).and_then(|v| v["seed"].as_u64())
}

/// Refuse, before anything runs, a set stored in `dir` that recipe `r` did not make (`Ok`
/// when `dir` holds none): the same check [`prepare`] makes when it comes to the set.
pub(crate) fn check_stored(dir: &Path, r: &Recipe) -> Result<(), Failure> {
    let Some(v) = crate::files::read_json(&dir.join("summary.json")) else {
        return Ok(());
    };
    let made = (v["train_missions"].as_u64(), v["record_missions"].as_u64());
    if let (Some(t), Some(rec)) = made {
        if (t, rec) != (r.train_missions, r.record_missions) {
            return Err(Failure::Config(format!(
                "{}: its predators were trained {t} missions and recorded {rec}, and this call \
                 asks for {} and {}: give --train-missions {t} --record-missions {rec} to use \
                 them, or another folder to train new ones",
                dir.display(),
                r.train_missions,
                r.record_missions
            )));
        }
    }
    // named as `prepare` names it: by its canonical path
    let dir = dir.canonicalize().unwrap_or_else(|_| dir.to_path_buf());
    let (train, record) = scenarios(&dir, r)?;
    refuse_another_recipe(&dir, &v, &train, &record)
}

/// An error when the set whose summary is `v` was made by other training and recording
/// scenarios than `train` and `record`: runs finished against its predators would be mixed
/// with runs against new ones.
fn refuse_another_recipe(
    dir: &Path,
    v: &Value,
    train: &Scenario,
    record: &Scenario,
) -> Result<(), Failure> {
    let stored = v["recipe"].as_str().and_then(|r| r.split_once("\n---\n"));
    let same = stored.is_some_and(|(t, rec)| {
        crate::scenario::same_scenario(t, train) && crate::scenario::same_scenario(rec, record)
    });
    if same {
        return Ok(());
    }
    Err(Failure::Config(format!(
        "{}: holds a predator set of another recipe ({}); its runs would no longer match \
         it. Use another folder, or remove this one to retrain{}",
        dir.display(),
        recipe_difference(stored, train, record),
        if stored.is_some_and(|(t, _)| !t.contains("stream =")) {
            "; a set made before the predators had streams of their own is reused with \
             --set field.stream=\\\"missions\\\""
        } else {
            ""
        }
    )))
}

/// The set's `summary.json`: its recipe, each run's digest, steps and wall time, and what
/// the predators learnt.
fn set_summary(
    r: &Recipe,
    recipe: &str,
    train: &Scenario,
    (tr, train_wall): (&memas_world::process::WorldResult, f64),
    (rr, record_wall): (&memas_world::process::WorldResult, f64),
    n_instances: usize,
) -> Value {
    let last = |res: &memas_world::process::WorldResult| {
        blocks(&res.results, train.block)
            .last()
            .map(|(_, v)| *v)
            .unwrap_or([f64::NAN; 5])
    };
    let codes: Vec<u32> = tr.reports[train.navigators..]
        .iter()
        .map(|x| x.as_ref().map_or(0, |x| x.codes))
        .collect();
    let (lt, lr) = (last(tr), last(rr));
    json!({
        "recipe": recipe,
        "seed": r.seed,
        "train_missions": r.train_missions,
        "record_missions": r.record_missions,
        "transport": if r.in_process { "in-process" } else { "multi-process" },
        "predator_f2_nodes": codes,
        "instances": n_instances,
        "train": {"digest": tr.digest, "steps": tr.steps, "wall_s": train_wall,
                  "final_navigator_success": lt[0], "final_captured": lt[2]},
        "record": {"digest": rr.digest, "steps": rr.steps, "wall_s": record_wall,
                   "final_navigator_success": lr[0], "final_captured": lr[2]},
    })
}

/// What differs between a stored set's training and recording scenarios and the recipe's,
/// for the message.
fn recipe_difference(stored: Option<(&str, &str)>, train: &Scenario, record: &Scenario) -> String {
    let Some((t, rec)) = stored else {
        return "its summary.json has no recipe".into();
    };
    // the settings whose value differs; keys added since the set was made are left out
    // (they take their defaults), but for the streams, which the hint below names
    let lines = |a: &str, b: &Scenario| -> Vec<String> {
        let old: Vec<&str> = a.lines().collect();
        let key = |l: &str| l.split_once(" = ").map(|(k, _)| k.trim().to_string());
        let known = |l: &str| key(l).is_some_and(|k| old.iter().any(|o| key(o) == Some(k.clone())));
        let new = b.to_toml();
        new.lines()
            .filter(|l| !old.contains(l) && !l.starts_with('[') && known(l))
            .map(|l| l.trim().to_string())
            .collect()
    };
    let mut d = lines(t, train);
    d.extend(lines(rec, record));
    d.sort();
    d.dedup();
    if d.is_empty() {
        "the same settings, other files".into()
    } else {
        format!("this recipe has {}", d.join(", "))
    }
}

/// Write D: every predator's recorded instances (`rec_dir/predator-<k>.instances`), in predator
/// order, with how many are whose. Returns the number of instances.
fn assemble_data(
    path: &Path,
    rec_dir: &Path,
    r: &Recipe,
    predators: usize,
) -> Result<usize, Failure> {
    let mut instances = Vec::new();
    let mut per_predator = Vec::new();
    for k in 0..predators {
        let d =
            store::load_opponent_data(&store::instances_path(rec_dir, k)).map_err(Failure::Io)?;
        per_predator.push(d.instances.len() as u64);
        instances.extend(d.instances);
    }
    let n = instances.len();
    store::save_opponent_data(
        path,
        &store::OpponentData {
            seed: r.seed,
            missions: r.record_missions,
            instances,
            per_predator,
        },
    )
    .map_err(Failure::Io)?;
    Ok(n)
}
