//! `memas experiment NAME`: the paper's experiments over many seeds, multi-process by default
//! (`--in-process` for the in-memory transport), seeds in parallel, resumable: every (method,
//! seed) run keeps its result under `runs/<method>/seed-<k>/`, and a finished run is not
//! repeated when the command is run again with the same `--out`.
//!
//! `fig4` (the seed's §5.3): six TD-FALCON navigators on the 12 × 12 field with 6 mines and no
//! predators learn alone (conventional MAS), with Advice Exchange, with Parallel Transfer
//! Learning, or with MeMAS.

use std::path::{Path, PathBuf};
use std::time::Instant;

use memas_world::process::WorldResult;
use serde_json::{json, Value};

use crate::live;
use crate::output::write_atomic;
use crate::predators::{PredatorSet, Recipe};
use crate::scenario::{resolve, Scenario};
use crate::Failure;

/// One scenario variant of an experiment, run once per seed.
#[derive(Debug, Clone)]
pub struct Run {
    pub name: &'static str,
    pub set: Vec<String>,
}

/// One curve / table row of an experiment: the navigators `navigators` (all if `None`) of
/// run `run`, or the per-seed mean of other methods (`combine`, e.g. Fig. 6's AVG).
#[derive(Debug, Clone)]
pub struct Method {
    pub name: &'static str,
    pub label: &'static str,
    pub run: &'static str,
    pub navigators: Option<Vec<usize>>,
    pub combine: Vec<&'static str>,
}

impl Method {
    pub(crate) fn of_run(name: &'static str, label: &'static str) -> Method {
        Method {
            name,
            label,
            run: name,
            navigators: None,
            combine: Vec::new(),
        }
    }
}

/// An experiment: base overrides, its runs and the methods it reports.
#[derive(Debug, Clone)]
pub struct Experiment {
    pub name: &'static str,
    pub title: &'static str,
    pub base: Vec<String>,
    pub runs: Vec<Run>,
    pub methods: Vec<Method>,
    /// Frozen pre-trained predators and opponent data, made per seed (spec §5.1).
    pub predators: bool,
    /// At half the missions every predator switches to the policy of another predator set,
    /// pre-trained with seed + [`SWITCH_SEED`] (`memas experiment drift`).
    pub switch: bool,
    /// Extra plots `<name>-<suffix>.svg/png`, each with some of the methods (the paper's
    /// panels (a), (b)).
    pub panels: Vec<Panel>,
}

/// One extra plot of an experiment.
#[derive(Debug, Clone)]
pub struct Panel {
    pub suffix: &'static str,
    pub title: &'static str,
    pub methods: Vec<&'static str>,
}

pub(crate) fn panel(suffix: &'static str, title: &'static str, methods: &[&'static str]) -> Panel {
    Panel {
        suffix,
        title,
        methods: methods.to_vec(),
    }
}

pub(crate) fn variant(name: &'static str, set: &[&str]) -> Run {
    Run {
        name,
        set: set.iter().map(|s| s.to_string()).collect(),
    }
}

/// Overrides for behaviour prediction with these model lists (one for all navigators, or one
/// per navigator; an empty list = no prediction for that navigator).
pub(crate) fn models(lists: &[&[&str]]) -> String {
    let inner: Vec<String> = lists
        .iter()
        .map(|l| {
            format!(
                "[{}]",
                l.iter()
                    .map(|m| format!("\"{m}\""))
                    .collect::<Vec<_>>()
                    .join(",")
            )
        })
        .collect();
    format!("navigator.prediction.models=[{}]", inner.join(","))
}

pub(crate) const PREDICT: &str = "navigator.prediction.enabled=true";
pub(crate) const ALONE: &str = "navigator.social=\"none\"";
pub(crate) const DEMO: &str = "navigator.social=\"memas\"";

pub(crate) fn predator_base(name: &str) -> Vec<String> {
    vec![
        format!("name=\"{name}\""),
        "navigators=3".into(),
        "predators=3".into(),
        "field.size=12".into(),
        "field.mines=6".into(),
    ]
}

impl Experiment {
    /// Keep only the runs named in `only` (and the methods that can still be computed).
    pub fn only(mut self, only: &[String]) -> Result<Experiment, Failure> {
        if only.is_empty() {
            return Ok(self);
        }
        for o in only {
            if !self.runs.iter().any(|r| r.name == o) {
                return Err(Failure::Config(format!(
                    "--only: experiment {} has no run `{o}` (runs: {})",
                    self.name,
                    self.runs
                        .iter()
                        .map(|r| r.name)
                        .collect::<Vec<_>>()
                        .join(", ")
                )));
            }
        }
        self.runs.retain(|r| only.iter().any(|o| o == r.name));
        let kept: Vec<&str> = self.runs.iter().map(|r| r.name).collect();
        let mut methods: Vec<Method> = Vec::new();
        for m in self.methods {
            let ok = if m.combine.is_empty() {
                kept.contains(&m.run)
            } else {
                m.combine
                    .iter()
                    .all(|c| methods.iter().any(|k| k.name == *c))
            };
            if ok {
                methods.push(m);
            }
        }
        self.methods = methods;
        let names: Vec<&str> = self.methods.iter().map(|m| m.name).collect();
        for p in &mut self.panels {
            p.methods.retain(|m| names.contains(m));
        }
        Ok(self)
    }
}

/// The experiments this build knows.
pub fn by_name(name: &str) -> Result<Experiment, Failure> {
    let all6: &[&str] = &["L1", "L2", "M1", "M2", "H1", "H2"];
    let (l, m, h): (&[&str], &[&str], &[&str]) = (&["L1", "L2"], &["M1", "M2"], &["H1", "H2"]);
    let simple = |runs: Vec<Run>, labels: &[&'static str]| -> Vec<Method> {
        runs.iter()
            .zip(labels)
            .map(|(r, l)| Method::of_run(r.name, l))
            .collect()
    };
    match name {
        "fig4" => {
            let runs: Vec<Run> = [
                ("conv", "none"),
                ("ae", "ae"),
                ("ptl", "ptl"),
                ("memas", "memas"),
            ]
            .into_iter()
            .map(|(name, social)| Run {
                name,
                set: vec![format!("navigator.social={social}")],
            })
            .collect();
            Ok(Experiment {
                name: "fig4",
                title: "Fig. 4: six navigators, 12×12, 6 mines, no predators",
                base: vec![
                    "name=\"fig4\"".into(),
                    "navigators=6".into(),
                    "predators=0".into(),
                    "field.size=12".into(),
                    "field.mines=6".into(),
                ],
                methods: simple(runs.clone(), &["Conventional MAS", "AE", "PTL", "MeMAS"]),
                runs,
                predators: false,
                switch: false,
                panels: Vec::new(),
            })
        }
        "fig5" => {
            let actual = models(&[&["actual"]]);
            let runs = vec![
                variant("conv", &[ALONE]),
                variant("bp", &[ALONE, PREDICT, &actual]),
                variant("dl", &[DEMO]),
                variant("bd", &[DEMO, PREDICT, &actual]),
            ];
            Ok(Experiment {
                name: "fig5",
                title: "Fig. 5: 3 navigators vs 3 pre-trained predators, actual predator model",
                base: predator_base("fig5"),
                methods: simple(
                    runs.clone(),
                    &["Navigator-Conv", "Navigator-BP", "Navigator-DL", "Navigator-BD"],
                ),
                runs,
                predators: true,
                switch: false,
                panels: Vec::new(),
            })
        }
        "table2" | "fig6" | "table3" => {
            let mut runs = Vec::new();
            let mut methods = Vec::new();
            if name == "table2" {
                for (k, mname) in all6.iter().enumerate() {
                    let r = ["s-l1", "s-l2", "s-m1", "s-m2", "s-h1", "s-h2"][k];
                    let label = [
                        "S (0.05,0.05,0.05)",
                        "S (0.05,0.05,0.1)",
                        "S (0.2,0.2,0.5)",
                        "S (0.5,0.5,0.5)",
                        "S (0.5,0.5,0.9)",
                        "S (0.9,0.9,0.9)",
                    ][k];
                    runs.push(variant(r, &[ALONE, PREDICT, &models(&[&[mname]])]));
                    methods.push(Method::of_run(r, label));
                }
            }
            if name != "table3" {
                for (r, label, set) in [("l", "Navigator-L", l), ("m", "Navigator-M", m), ("h", "Navigator-H", h)] {
                    runs.push(variant(r, &[ALONE, PREDICT, &models(&[set])]));
                    methods.push(Method::of_run(r, label));
                }
                methods.push(Method {
                    name: "avg",
                    label: "Navigator-AVG",
                    run: "",
                    navigators: None,
                    combine: vec!["l", "m", "h"],
                });
            }
            runs.push(variant("all", &[ALONE, PREDICT, &models(&[all6])]));
            methods.push(Method::of_run("all", "Navigator-All"));
            if name != "table2" {
                runs.push(variant("dl", &[DEMO, PREDICT, &models(&[l, m, h])]));
                methods.push(Method::of_run("dl", "Navigator-DL"));
            }
            let title = match name {
                "table2" => "Table 2: single, per-set and all FALCON candidate models",
                "fig6" => "Fig. 6: Navigator-L, M, H, AVG, All and DL",
                _ => "Table 3: model training and prediction cost, Navigator-DL vs Navigator-All",
            };
            Ok(Experiment {
                name: match name {
                    "table2" => "table2",
                    "fig6" => "fig6",
                    _ => "table3",
                },
                title,
                base: predator_base(name),
                runs,
                methods,
                predators: true,
                switch: false,
                panels: if name == "fig6" {
                    vec![
                        panel("a", "Fig. 6(a): Navigator-L, M, H and AVG", &["l", "m", "h", "avg"]),
                        panel("b", "Fig. 6(b): Navigator-All, AVG and DL", &["all", "avg", "dl"]),
                    ]
                } else {
                    Vec::new()
                },
            })
        }
        "fig7" => {
            // one run per panel: navigator 0 predicts with FALCON (ρ of the predators), 1 with
            // the MLP, 2 without models; and a run where every navigator holds both
            let mixed = models(&[&["M1"], &["mlp"], &[]]);
            let both = models(&[&["M1", "mlp"]]);
            let runs = vec![
                variant("mixed", &[ALONE, PREDICT, &mixed]),
                variant("all", &[ALONE, PREDICT, &both]),
                variant("mixed-dl", &[DEMO, PREDICT, &mixed]),
                variant("all-dl", &[DEMO, PREDICT, &both]),
            ];
            let pick = |name, label, run, k: usize| Method {
                name,
                label,
                run,
                navigators: Some(vec![k]),
                combine: Vec::new(),
            };
            let methods = vec![
                pick("falcon", "Navigator-FALCON", "mixed", 0),
                pick("mlp", "Navigator-MLP", "mixed", 1),
                Method::of_run("all", "Navigator-All"),
                pick("conv", "Navigator-Conv", "mixed", 2),
                pick("falcon-dl", "Navigator-FALCON + DL", "mixed-dl", 0),
                pick("mlp-dl", "Navigator-MLP + DL", "mixed-dl", 1),
                Method::of_run("all-dl", "Navigator-All + DL"),
                pick("conv-dl", "Navigator-Conv + DL", "mixed-dl", 2),
            ];
            Ok(Experiment {
                name: "fig7",
                title: "Fig. 7: FALCON and/or MLP candidate models, without and with demonstration learning",
                base: predator_base("fig7"),
                runs,
                methods,
                predators: true,
                switch: false,
                panels: vec![
                    panel(
                        "a",
                        "Fig. 7(a): no demonstration learning",
                        &["falcon", "mlp", "all", "conv"],
                    ),
                    panel(
                        "b",
                        "Fig. 7(b): with demonstration learning",
                        &["falcon-dl", "mlp-dl", "all-dl", "conv-dl"],
                    ),
                ],
            })
        }
        "opponents" => Ok(crate::opponents::opponents()),
        "drift" => Ok(crate::opponents::drift()),
        "scaling" => Err(Failure::Config(format!(
            "experiment {name}: not built yet (the scaling work of issue 6)"
        ))),
        other => Err(Failure::Config(format!(
            "experiment: unknown experiment '{other}' (fig4, fig5, table2, table3, fig6, fig7, opponents, drift, scaling)"
        ))),
    }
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
    out.join("runs").join(m.name).join(format!("seed-{seed}"))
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

/// A run already finished under `dir` with this scenario (resumption), if any.
pub(crate) fn finished(dir: &Path, sc: &Scenario) -> Option<(WorldResult, f64)> {
    let done = crate::output::read_json(&dir.join("done.json"))?;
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
    on: live::OnMission,
) -> Result<(WorldResult, f64, Option<u64>), Failure> {
    std::fs::create_dir_all(dir).map_err(|e| Failure::Io(e.to_string()))?;
    // whatever ran here before is not finished until this run says so
    let done = dir.join("done.json");
    match std::fs::remove_file(&done) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            return Err(Failure::Io(format!("{}: {e}", done.display())))
        }
        _ => {}
    }
    let t0 = Instant::now();
    let run_id = live::new_run_id();
    let (r, resumed_at) = if in_process {
        let id =
            memas_bus::process::parse_run_id(&run_id).map_err(|e| Failure::Io(e.to_string()))?;
        // Ctrl-C stops the run between two steps, as it stops a multi-process one; the runs
        // finished before it are kept (their done.json), and the same command goes on
        let r = live::run_in_process_until::<Vec<(memas_bus::Topic, Vec<u8>)>>(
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
        let resume_from = match stored {
            Ok(s) if crate::scenario::same_scenario(&s, sc) => {
                live::latest_checkpoint(&ckpt, &live::process_labels(sc))
            }
            _ => None,
        };
        if resume_from.is_none() && ckpt.exists() {
            std::fs::remove_dir_all(&ckpt)
                .map_err(|e| Failure::Io(format!("{}: {e}", ckpt.display())))?;
        }
        for _ in 0..resume_from.unwrap_or(0) {
            on(&crate::predators::SKIPPED);
        }
        let r = live::launch(sc, dir, &run_id, Some(on), false, resume_from)?.finished()?;
        (r, resume_from)
    };
    let wall = t0.elapsed().as_secs_f64();
    let done = json!({"scenario": sc.to_toml(), "wall_s": wall, "transport": if in_process { "in-process" } else { "multi-process" }});
    write_atomic(&dir.join("done.json"), done.to_string().as_bytes())
        .map_err(|e| Failure::Io(e.to_string()))?;
    Ok((r, wall, resumed_at))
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

/// The tasks of `e`: every (run, seed).
fn tasks(e: &Experiment, o: &Options) -> Vec<(usize, u64)> {
    (0..e.runs.len())
        .flat_map(|m| (0..o.seeds).map(move |k| (m, o.first_seed + k)))
        .collect()
}

/// Refuse (exit 2, listing them) to redo the finished runs in `o.out` that were made with
/// another configuration, unless `o.force`; decided before anything is written.
pub fn check_reuse(e: &Experiment, o: &Options) -> Result<(), Failure> {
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
    let folder = predator_folder(o);
    tasks
        .iter()
        .filter_map(|&(mi, seed)| {
            let m = &e.runs[mi];
            let done = crate::output::read_json(&run_dir(&o.out, m, seed).join("done.json"))?;
            let stored = done["scenario"].as_str()?;
            // named as `predators::prepare` names a set: by its canonical path
            let set = |s: u64| {
                let d = folder.join(format!("seed-{s}"));
                PredatorSet::at(d.canonicalize().unwrap_or(d))
            };
            let pset = e
                .predators
                .then(|| (set(seed), e.switch.then(|| set(seed + SWITCH_SEED))));
            let sc = scenario_for(e, m, o, seed, pset.as_ref()).ok()?;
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

/// Run (or resume) experiment `e`; write its outputs; return the summary.
pub fn run(e: &Experiment, o: Options) -> Result<Value, Failure> {
    let jobs = o.jobs;
    let label = format!("experiment {}", e.name);
    let mut out = crate::plan::run(&[(e.clone(), o)], jobs, &label)?;
    Ok(out.summaries.remove(0))
}
