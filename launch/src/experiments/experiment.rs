//! The paper's experiments as data (`launch/experiments.toml`), for `memas experiment NAME`
//! (`plan::experiment`): over many seeds, multi-process by default (`--in-process` for the
//! in-memory transport), seeds in parallel, resumable: every (method, seed) run keeps its
//! result under `runs/<method>/seed-<k>/`, and a finished run is not repeated when the command
//! is run again with the same `--out` (`task.rs`).
//!
//! `fig4` (the seed's §5.3): six TD-FALCON navigators on the 12 × 12 field with 6 mines and no
//! predators learn alone (conventional MAS), with Advice Exchange, with Parallel Transfer
//! Learning, or with MeMAS.

use std::path::{Path, PathBuf};

use memas_world::process::WorldResult;
use serde::Deserialize;

use crate::experiments::predators::{self, PredatorSet, Recipe};
use crate::scenario::{resolve, Scenario};
use crate::Failure;

/// The experiments this build knows, as data (`launch/experiments.toml`).
pub const EXPERIMENTS: &str = include_str!("../../experiments.toml");

/// One scenario variant of an experiment, run once per seed.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Run {
    pub name: String,
    pub set: Vec<String>,
}

/// One curve / table row of an experiment: the navigators `navigators` (all if `None`) of
/// run `run`, or the per-seed mean of other methods (`combine`, e.g. Fig. 6's AVG).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Method {
    pub name: String,
    pub label: String,
    /// The run it reads (the method's own name when not given; none for a `combine`).
    #[serde(default)]
    pub run: String,
    #[serde(default)]
    pub navigators: Option<Vec<usize>>,
    #[serde(default)]
    pub combine: Vec<String>,
}

/// An experiment: base overrides, its runs and the methods it reports.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    pub name: String,
    pub title: String,
    /// `name="<name>"`, then the overrides every run of the experiment starts from.
    pub base: Vec<String>,
    #[serde(rename = "run")]
    pub runs: Vec<Run>,
    #[serde(rename = "method")]
    pub methods: Vec<Method>,
    /// Frozen pre-trained predators and opponent data, made per seed (spec §5.1).
    #[serde(default)]
    pub predators: bool,
    /// At half the missions every predator switches to the policy of another predator set,
    /// pre-trained with seed + [`SWITCH_SEED`] (`memas experiment drift`).
    #[serde(default)]
    pub switch: bool,
    /// Extra plots `<name>-<suffix>.svg/png`, each with some of the methods (the paper's
    /// panels (a), (b)).
    #[serde(default, rename = "panel")]
    pub panels: Vec<Panel>,
    /// Methods each paired against every other, seed by seed, in `report.md` and
    /// `summary.json` (`paired`); the first method when none is named.
    #[serde(default)]
    pub compare: Vec<String>,
}

/// One extra plot of an experiment.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Panel {
    pub suffix: String,
    pub title: String,
    pub methods: Vec<String>,
}

/// Parse a definitions file (as `launch/experiments.toml`), checked: every method reads a run
/// of its experiment or combines earlier methods, every panel shows methods it has.
pub fn parse(text: &str) -> Result<Vec<Experiment>, Failure> {
    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct File {
        experiment: Vec<Experiment>,
    }
    let f: File = toml::from_str(text).map_err(|e| Failure::Config(format!("experiments: {e}")))?;
    let mut out = Vec::new();
    for mut e in f.experiment {
        let bad = |why: String| Failure::Config(format!("experiments: `{}`: {why}", e.name));
        e.base.insert(0, format!("name={:?}", e.name));
        let mut seen: Vec<String> = Vec::new();
        for m in &mut e.methods {
            if m.combine.is_empty() && m.run.is_empty() {
                m.run = m.name.clone();
            }
            if m.combine.is_empty() && !e.runs.iter().any(|r| r.name == m.run) {
                return Err(bad(format!("method `{}` reads no run `{}`", m.name, m.run)));
            }
            if let Some(c) = m.combine.iter().find(|c| !seen.contains(c)) {
                return Err(bad(format!(
                    "method `{}` combines `{c}`, which is not a method before it",
                    m.name
                )));
            }
            seen.push(m.name.clone());
        }
        for p in &e.panels {
            if let Some(m) = p.methods.iter().find(|m| !seen.contains(m)) {
                return Err(bad(format!("panel `{}` shows no method `{m}`", p.suffix)));
            }
        }
        if let Some(m) = e.compare.iter().find(|m| !seen.contains(m)) {
            return Err(bad(format!("compare: no method `{m}`")));
        }
        if let Some(m) = (1..e.compare.len()).find(|&k| e.compare[..k].contains(&e.compare[k])) {
            return Err(bad(format!("compare: `{}` named twice", e.compare[m])));
        }
        out.push(e);
    }
    Ok(out)
}

impl Experiment {
    /// Keep only the runs named in `only` (and the methods that can still be computed).
    pub fn only(mut self, only: &[String]) -> Result<Experiment, Failure> {
        if only.is_empty() {
            return Ok(self);
        }
        for o in only {
            if !self.runs.iter().any(|r| &r.name == o) {
                return Err(Failure::Config(format!(
                    "--only: experiment {} has no run `{o}` (runs: {})",
                    self.name,
                    self.runs
                        .iter()
                        .map(|r| r.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                )));
            }
        }
        self.runs.retain(|r| only.contains(&r.name));
        let kept: Vec<&str> = self.runs.iter().map(|r| r.name.as_str()).collect();
        let mut methods: Vec<Method> = Vec::new();
        for m in self.methods {
            let ok = if m.combine.is_empty() {
                kept.contains(&m.run.as_str())
            } else {
                m.combine
                    .iter()
                    .all(|c| methods.iter().any(|k| &k.name == c))
            };
            if ok {
                methods.push(m);
            }
        }
        self.methods = methods;
        let names: Vec<&str> = self.methods.iter().map(|m| m.name.as_str()).collect();
        for p in &mut self.panels {
            p.methods.retain(|m| names.contains(&m.as_str()));
        }
        Ok(self)
    }
}

/// The experiment called `name`: one of [`EXPERIMENTS`].
pub fn by_name(name: &str) -> Result<Experiment, Failure> {
    let all = parse(EXPERIMENTS)?;
    let names: Vec<String> = all.iter().map(|e| e.name.clone()).collect();
    if name == "scaling" {
        return Err(Failure::Config(format!(
            "experiment {name}: not built yet (the scaling work of issue 6)"
        )));
    }
    all.into_iter().find(|e| e.name == name).ok_or_else(|| {
        Failure::Config(format!(
            "experiment: unknown experiment '{name}' ({}, scaling)",
            names.join(", ")
        ))
    })
}

/// Options of one `memas experiment` call.
pub struct Options {
    pub seeds: u64,
    pub first_seed: u64,
    pub missions: u64,
    pub jobs: usize,
    pub in_process: bool,
    pub set: Vec<String>,
    pub out: PathBuf,
    /// Predator pre-training and recording missions per seed (predator experiments).
    pub train_missions: u64,
    pub record_missions: u64,
    /// Where the per-seed predator sets live (default `<out>/predators`); experiments with
    /// the same recipe can share one folder.
    pub predators: Option<PathBuf>,
    /// Redo finished runs made with another configuration (else they are listed and the
    /// experiment is refused).
    pub force: bool,
    /// Train the sets `predators` lacks (without it, a missing set there is an error; the
    /// default folder always makes what it lacks).
    pub make_predators: bool,
}

impl Options {
    /// Missions per block of the experiment's reports: the `block` of its `--set`s.
    pub(crate) fn block(&self) -> u64 {
        resolve(None, &self.set).map_or(crate::report::blocks::BLOCK as u64, |s| s.block)
    }
}

/// One finished (run, seed) run.
pub(crate) struct RunDone {
    pub run: usize,
    pub seed: u64,
    pub result: WorldResult,
    /// The run's own wall time (recorded when it ran, also when resumed).
    pub wall_s: f64,
    pub resumed: bool,
    /// Each navigator's candidate model names.
    pub models: Vec<Vec<String>>,
}

pub(crate) fn run_dir(out: &Path, m: &Run, seed: u64) -> PathBuf {
    out.join("runs").join(&m.name).join(format!("seed-{seed}"))
}

/// A seed's predator set, and the one its predators switch to (`Experiment::switch`).
pub(crate) type SeedPredators = (PredatorSet, Option<PredatorSet>);

/// The mission at which the predators of a `switch` experiment change: half the missions, or
/// what `--set predator.switch_at=K` says (the later override wins in the scenario too).
pub(crate) fn switch_mission(o: &Options) -> u64 {
    o.set
        .iter()
        .rev()
        .find_map(|s| s.strip_prefix("predator.switch_at=")?.trim().parse().ok())
        .unwrap_or((o.missions / 2).max(1))
}

/// The seed offset of the predator set the predators of a `switch` experiment change to.
pub const SWITCH_SEED: u64 = 1000;

pub(crate) fn scenario_for(
    e: &Experiment,
    m: &Run,
    o: &Options,
    seed: u64,
    predators: Option<&SeedPredators>,
) -> Result<Scenario, Failure> {
    let mut set = e.base.clone();
    if let Some((p, next)) = predators {
        set.extend(p.overrides());
        if let Some(n) = next {
            set.push(format!("predator.switch_at={}", switch_mission(o)));
            set.push(format!(
                "predator.switch_to={:?}",
                n.checkpoints().display().to_string()
            ));
        }
    }
    set.extend(m.set.iter().cloned());
    set.extend(o.set.iter().cloned());
    set.push(format!("seed={seed}"));
    set.push(format!("missions={}", o.missions));
    resolve(None, &set)
}

/// The predator recipe of seed `seed` of an experiment.
pub(crate) fn recipe(e: &Experiment, o: &Options, seed: u64) -> Recipe {
    // the experiment's name is not part of the predators: one set serves every experiment
    let mut set: Vec<String> = e
        .base
        .iter()
        .filter(|s| !s.starts_with("name="))
        .cloned()
        .collect();
    set.extend(o.set.iter().cloned());
    Recipe {
        seed,
        train_missions: o.train_missions,
        record_missions: o.record_missions,
        in_process: o.in_process,
        set,
    }
}

/// The folder of the predator sets of an experiment.
pub(crate) fn predator_folder(o: &Options) -> PathBuf {
    o.predators
        .clone()
        .unwrap_or_else(|| o.out.join("predators"))
}

/// The folder of seed `seed`'s predator set: `--predators DIR` itself when DIR holds one
/// set (what `memas train-predators --out DIR` makes), else DIR's (or the default folder's)
/// `seed-<seed>`.
pub(crate) fn set_dir(o: &Options, seed: u64) -> PathBuf {
    match &o.predators {
        Some(dir) if predators::is_set(dir) => dir.clone(),
        _ => predator_folder(o).join(format!("seed-{seed}")),
    }
}

/// The sets seed `seed`'s scenarios name before they are made (its own, and with a switch
/// the one its predators switch to), each by its canonical path, as `predators::prepare`
/// names it; `None` for an experiment without predator sets.
pub(crate) fn seed_sets_at(e: &Experiment, o: &Options, seed: u64) -> Option<SeedPredators> {
    let at = |s: u64| {
        let d = set_dir(o, s);
        PredatorSet::at(d.canonicalize().unwrap_or(d))
    };
    e.predators
        .then(|| (at(seed), e.switch.then(|| at(seed + SWITCH_SEED))))
}

/// The seeds of experiment `e`'s predator sets: each seed's own, and with a switch the set
/// its predators switch to.
pub(crate) fn predator_seeds(e: &Experiment, o: &Options) -> Vec<u64> {
    if !e.predators {
        return Vec::new();
    }
    (0..o.seeds)
        .flat_map(|k| {
            let s = o.first_seed + k;
            std::iter::once(s).chain(e.switch.then_some(s + SWITCH_SEED))
        })
        .collect()
}

/// `seed 3` or `seeds 3, 1003`.
fn seeds_named(seeds: &[u64]) -> String {
    let v: Vec<String> = seeds.iter().map(u64::to_string).collect();
    format!(
        "seed{} {}",
        if v.len() == 1 { "" } else { "s" },
        v.join(", ")
    )
}

/// Refuse, before anything runs, a `--predators DIR` that is not there or lacks a set the
/// experiment needs (unless `--make-predators` asks to train them), a DIR of one set when the
/// experiment needs others, and a stored set another recipe made. The default folder
/// (`OUT/predators`) makes what it lacks.
fn check_predators(e: &Experiment, o: &Options) -> Result<(), Failure> {
    let seeds = predator_seeds(e, o);
    let Some(dir) = o.predators.as_ref().filter(|_| !seeds.is_empty()) else {
        return Ok(());
    };
    let ask = "--make-predators trains the missing ones there";
    if !dir.is_dir() && (dir.exists() || !o.make_predators) {
        return Err(Failure::Config(format!(
            "--predators {}: {}. It is read, not made: a folder of `memas train-predators \
             --out` (one set), or of sets seed-<S>/ (one per seed); {ask}",
            dir.display(),
            if dir.exists() {
                "not a folder"
            } else {
                "no such folder"
            }
        )));
    }
    // how many predators a set of this experiment has
    let n = scenario_for(e, &e.runs[0], o, seeds[0], None)?.predators;
    if predators::is_set(dir) {
        if !predators::is_whole(dir, n) {
            return Err(Failure::Config(format!(
                "--predators {}: its predator set is damaged (a checkpoint or its \
                 opponent-data.bin is missing or unreadable); it is not trained again in \
                 place: make it again with `memas train-predators --out`",
                dir.display()
            )));
        }
        let own = predators::seed_of(dir);
        if own.is_none_or(|s| seeds != [s]) {
            let own = own.map_or("?".into(), |s| s.to_string());
            let fix = if e.switch {
                "Its predators switch, so each seed needs two sets: give".to_string()
            } else {
                format!("Give `--seeds 1 --seed {own}`, or")
            };
            return Err(Failure::Config(format!(
                "--predators {}: holds one predator set (seed {own}), and this experiment \
                 needs the sets of {}. {fix} a folder of sets seed-<S>/ (`memas \
                 train-predators --seed S --out DIR/seed-S` each)",
                dir.display(),
                seeds_named(&seeds)
            )));
        }
    } else if !o.make_predators {
        let missing: Vec<u64> = seeds
            .iter()
            .copied()
            .filter(|&s| !predators::is_whole(&set_dir(o, s), n))
            .collect();
        if !missing.is_empty() {
            return Err(Failure::Config(format!(
                "--predators {}: no whole predator set for {} (looked for {}); {ask} ({} + \
                 {} missions each)",
                dir.display(),
                seeds_named(&missing),
                set_dir(o, missing[0]).display(),
                o.train_missions,
                o.record_missions
            )));
        }
    }
    for &s in &seeds {
        predators::check_stored(&set_dir(o, s), &recipe(e, o, s))?;
    }
    Ok(())
}

/// The tasks of `e`: every (run, seed).
fn tasks(e: &Experiment, o: &Options) -> Vec<(usize, u64)> {
    (0..e.runs.len())
        .flat_map(|m| (0..o.seeds).map(move |k| (m, o.first_seed + k)))
        .collect()
}

/// Refuse (exit 2, listing them) to redo the finished runs in `o.out` that were made with
/// another configuration, unless `o.force`; decided before anything is written.
pub fn check_reuse(e: &Experiment, o: &Options) -> Result<(), Failure> {
    check_predators(e, o)?;
    let stale = made_otherwise(e, o, &tasks(e, o));
    if stale.is_empty() || o.force {
        return Ok(());
    }
    Err(Failure::Config(format!(
        "--out {}: {} finished run(s) there were made with another configuration and would be \
         redone:\n  {}\nnothing was changed; --force redoes them, or use another --out",
        o.out.display(),
        stale.len(),
        stale.join("\n  ")
    )))
}

/// The finished runs among `tasks` whose stored scenario is not the one this call would run,
/// each as `run/seed-S: key: old → new, …` — decided before anything runs, from the predator
/// sets' folders (which name them in the scenario) whether or not they are made yet.
fn made_otherwise(e: &Experiment, o: &Options, tasks: &[(usize, u64)]) -> Vec<String> {
    tasks
        .iter()
        .filter_map(|&(mi, seed)| {
            let m = &e.runs[mi];
            let done = crate::files::read_json(&run_dir(&o.out, m, seed).join("done.json"))?;
            let stored = done["scenario"].as_str()?;
            let sc = scenario_for(e, m, o, seed, seed_sets_at(e, o, seed).as_ref()).ok()?;
            (!crate::scenario::same_scenario(stored, &sc)).then(|| {
                format!(
                    "{}/seed-{seed}: {}",
                    m.name,
                    crate::scenario::differences(stored, &sc, 3).join(", ")
                )
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_definitions_parse_and_every_method_reads_a_run() {
        let all = parse(EXPERIMENTS).unwrap();
        let names: Vec<&str> = all.iter().map(|e| e.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "fig4",
                "fig5",
                "table2",
                "fig6",
                "table3",
                "fig7",
                "opponents",
                "drift",
                "ptl"
            ]
        );
        for e in &all {
            assert_eq!(e.base[0], format!("name=\"{}\"", e.name));
            // every run's overrides resolve
            for r in &e.runs {
                let mut set = e.base.clone();
                set.extend(r.set.iter().cloned());
                resolve(None, &set).unwrap_or_else(|err| panic!("{}/{}: {err:?}", e.name, r.name));
            }
        }
        let fig6 = by_name("fig6").unwrap();
        let avg = fig6.methods.iter().find(|m| m.name == "avg").unwrap();
        assert_eq!((avg.run.as_str(), avg.combine.len()), ("", 3));
        assert!(by_name("fig9")
            .unwrap_err()
            .to_string()
            .contains("fig4, fig5"));
    }

    #[test]
    fn a_bad_definition_names_the_experiment_and_what_is_wrong() {
        let head = "[[experiment]]\nname = \"x\"\ntitle = \"t\"\nbase = []\n[[experiment.run]]\nname = \"a\"\nset = []\n";
        for (tail, says) in [
            ("[[experiment.method]]\nname = \"b\"\nlabel = \"B\"\n", "reads no run `b`"),
            (
                "[[experiment.method]]\nname = \"m\"\nlabel = \"M\"\ncombine = [\"a\"]\n",
                "combines `a`",
            ),
            (
                "[[experiment.method]]\nname = \"a\"\nlabel = \"A\"\n[[experiment.panel]]\nsuffix = \"p\"\ntitle = \"P\"\nmethods = [\"z\"]\n",
                "no method `z`",
            ),
            ("[[experiment.method]]\nname = \"a\"\nlable = \"A\"\n", "lable"),
        ] {
            let e = parse(&format!("{head}{tail}")).unwrap_err().to_string();
            assert!(e.contains(says), "{e}");
        }
    }
}
