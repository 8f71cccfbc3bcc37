//! The planner every experiment runs through: `memas experiment NAME` plans one experiment,
//! `memas reproduce` all of the paper's at once. It lists every (experiment, run, seed) task,
//! folds tasks whose scenarios are the same run (Table 2's L, M, H and All are Fig. 6's; Table
//! 3's All and DL are Fig. 6's) into one group that runs once, makes each seed's predator set
//! once per folder, runs the groups on `jobs` workers under one progress bar, and writes each
//! experiment's outputs from its own runs.
//!
//! Architecture Invariant: a group runs in its first task's folder; every other task of the
//! group gets the same `world-result.json` and a `done.json` naming its own scenario and the
//! run it shares (`same_run_as`), so each experiment's folder stays whole and resumable on its
//! own (`memas experiment fig6 --out REPRODUCE/fig6` resumes from it), and a group already
//! finished in any of its folders is not run again.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use memas_world::process::WorldResult;
use serde_json::Value;

use crate::experiments::experiment::{
    check_reuse, predator_folder, predator_seeds, recipe, run_dir, scenario_for, seed_sets_at,
    set_dir, Experiment, Options, RunDone, SeedPredators, SWITCH_SEED,
};
use crate::experiments::predators::{self, PredatorSet};
use crate::experiments::task::{finished, run_one, write_done};
use crate::files::write_atomic;
use crate::report::blocks::blocks;
use crate::report::progress::Progress;
use crate::Failure;

/// One (experiment, run, seed) of a plan.
#[derive(Debug, Clone, Copy)]
struct Task {
    job: usize,
    run: usize,
    seed: u64,
}

/// Tasks that are one run: the same scenario (its label aside) on the same transport.
struct Group {
    tasks: Vec<Task>,
}

/// The predator sets of a plan, each made once: by (folder, seed).
type Sets = BTreeMap<(PathBuf, u64), Mutex<Option<PredatorSet>>>;

/// A plan's experiments and, per experiment, its options.
pub type Jobs = [(Experiment, Options)];

/// What a plan did: per experiment its summary, and how many runs it shared with another.
pub struct Outcome {
    pub summaries: Vec<Value>,
    pub groups: usize,
    pub tasks: usize,
}

/// What makes two tasks the same run: the scenario without its label, and the transport.
fn identity(jobs: &Jobs, t: Task) -> Result<String, Failure> {
    let (e, o) = &jobs[t.job];
    let sc = scenario_for(
        e,
        &e.runs[t.run],
        o,
        t.seed,
        seed_sets_at(e, o, t.seed).as_ref(),
    )?;
    Ok(format!(
        "{}\n{}",
        o.in_process,
        crate::scenario::identity(&sc)
    ))
}

/// Every task of `jobs`, grouped by [`identity`] (in plan order: a group's first task is the
/// first experiment's that has it).
fn groups(jobs: &Jobs) -> Result<Vec<Group>, Failure> {
    let mut out: Vec<Group> = Vec::new();
    let mut by_key: BTreeMap<String, usize> = BTreeMap::new();
    for (job, (e, o)) in jobs.iter().enumerate() {
        for run in 0..e.runs.len() {
            for k in 0..o.seeds {
                let t = Task {
                    job,
                    run,
                    seed: o.first_seed + k,
                };
                let key = identity(jobs, t)?;
                match by_key.get(&key) {
                    Some(&g) => out[g].tasks.push(t),
                    None => {
                        by_key.insert(key, out.len());
                        out.push(Group { tasks: vec![t] });
                    }
                }
            }
        }
    }
    Ok(out)
}

/// Give `dir` the result of the run in `from`: its `world-result.json`, and a `done.json`
/// with this task's own scenario (so `finished` accepts it) and where the run was made.
fn share(
    dir: &Path,
    sc: &crate::scenario::Scenario,
    r: &WorldResult,
    wall_s: f64,
    from: &Path,
    in_process: bool,
) -> Result<(), Failure> {
    let io = |e: std::io::Error| Failure::Io(format!("{}: {e}", dir.display()));
    std::fs::create_dir_all(dir).map_err(io)?;
    let bytes = serde_json::to_vec(r).map_err(|e| Failure::Io(e.to_string()))?;
    write_atomic(&dir.join("world-result.json"), &bytes).map_err(io)?;
    write_done(dir, sc, wall_s, in_process, Some(from))
}

/// The core each worker's runs are kept on (empty: any core). Multi-process with a worker for
/// every core or more, the processes of one run share a core: each wakes its peers on its
/// own core rather than by an interrupt to another, and the other runs keep the rest busy
/// (docs/results/ipc.md, "A core per run"). With fewer workers than cores a run is left
/// free, for its navigators decide at once on several cores.
fn worker_cores(workers: usize, multi_process: bool) -> Vec<usize> {
    let cpus = memas_bus::process::allowed_cpus();
    if !multi_process || cpus.len() < 2 || workers < cpus.len() {
        return Vec::new();
    }
    (0..workers).map(|w| cpus[w % cpus.len()]).collect()
}

/// A plan while it runs: what its workers share.
struct Running<'a> {
    jobs: &'a Jobs,
    sets: Sets,
    progress: Arc<Progress>,
    /// Per experiment, its runs done.
    results: Vec<Mutex<Vec<RunDone>>>,
    resumed: AtomicUsize,
}

/// Run (or resume) every experiment of `jobs` on `workers` workers under one bar labelled
/// `label`; write each experiment's outputs; return their summaries.
pub fn run(jobs: &Jobs, workers: usize, label: &str) -> Result<Outcome, Failure> {
    for (e, o) in jobs {
        check_reuse(e, o)?;
    }
    for (_, o) in jobs {
        std::fs::create_dir_all(&o.out)
            .map_err(|err| Failure::Io(format!("{}: {err}", o.out.display())))?;
    }
    let groups = groups(jobs)?;
    let n_tasks: usize = groups.iter().map(|g| g.tasks.len()).sum();
    // every predator set of the plan, made once, by whichever group needs it first
    let mut sets: Sets = BTreeMap::new();
    let mut prep_missions = 0;
    for (e, o) in jobs {
        for s in predator_seeds(e, o) {
            if sets
                .insert((predator_folder(o), s), Mutex::new(None))
                .is_none()
            {
                prep_missions += predators::missions(&recipe(e, o, s));
            }
        }
    }
    let total = groups
        .iter()
        .map(|g| jobs[g.tasks[0].job].1.missions)
        .sum::<u64>()
        + prep_missions;
    let plan = Running {
        jobs,
        sets,
        progress: Arc::new(Progress::new(total, label)),
        results: jobs.iter().map(|_| Mutex::new(Vec::new())).collect(),
        resumed: AtomicUsize::new(0),
    };
    let t0 = Instant::now();
    let failure = plan.run_groups(&groups, workers);
    plan.progress.finish();
    if let Some(f) = failure {
        return Err(plan.kept_on(f));
    }
    let n_resumed = plan.resumed.load(Ordering::Relaxed);
    if n_resumed > 0 {
        eprintln!("resumed {n_resumed} finished run(s)");
    }
    let summaries = plan.write_outputs(t0.elapsed().as_secs_f64())?;
    Ok(Outcome {
        summaries,
        groups: groups.len(),
        tasks: n_tasks,
    })
}

impl Running<'_> {
    /// Run `groups` on `workers` workers, each taking the next group until none is left or
    /// one fails; the first failure.
    fn run_groups(&self, groups: &[Group], workers: usize) -> Option<Failure> {
        let next = AtomicUsize::new(0);
        let failure: Mutex<Option<Failure>> = Mutex::new(None);
        let workers = workers.max(1).min(groups.len().max(1));
        let cores = worker_cores(workers, self.jobs.iter().any(|(_, o)| !o.in_process));
        std::thread::scope(|s| {
            for w in 0..workers {
                let core = cores.get(w).copied();
                let (failure, next) = (&failure, &next);
                s.spawn(move || {
                    if let Some(c) = core {
                        if let Err(e) = memas_bus::process::pin_this_thread(c) {
                            tracing::warn!("{e}: this worker's runs go on any core");
                        }
                    }
                    loop {
                        if failure.lock().unwrap().is_some() {
                            break;
                        }
                        let k = next.fetch_add(1, Ordering::Relaxed);
                        let Some(g) = groups.get(k) else {
                            break;
                        };
                        if let Err(err) = self.run_group(g) {
                            *failure.lock().unwrap() = Some(err);
                            break;
                        }
                    }
                });
            }
        });
        failure.into_inner().unwrap()
    }

    /// The predator set of `seed` for experiment `e`: made by the first task that needs it.
    fn prepare(&self, e: &Experiment, o: &Options, seed: u64) -> Result<PredatorSet, Failure> {
        let folder = predator_folder(o);
        let mut slot = self.sets[&(folder.clone(), seed)].lock().unwrap();
        if let Some(p) = slot.as_ref() {
            return Ok(p.clone());
        }
        let b = self.progress.clone();
        let on: crate::run::end::OnMission = Arc::new(move |_| b.inc(1));
        let p = predators::prepare(&set_dir(o, seed), &recipe(e, o, seed), on)?;
        self.progress.note(&format!(
            "predators of seed {seed}: {} F2 nodes, {} instances",
            p.summary["predator_f2_nodes"], p.summary["instances"]
        ));
        *slot = Some(p.clone());
        Ok(p)
    }

    /// Each task's own scenario, with the predator sets it reads made.
    fn scenarios(&self, g: &Group) -> Result<Vec<crate::scenario::Scenario>, Failure> {
        let mut scs = Vec::with_capacity(g.tasks.len());
        for t in &g.tasks {
            let (e, o) = &self.jobs[t.job];
            let pset: Option<SeedPredators> = if e.predators {
                let own = self.prepare(e, o, t.seed)?;
                let next = if e.switch {
                    Some(self.prepare(e, o, t.seed + SWITCH_SEED)?)
                } else {
                    None
                };
                Some((own, next))
            } else {
                None
            };
            let sc = scenario_for(e, &e.runs[t.run], o, t.seed, pset.as_ref())?;
            // each run writes its query logs into its own folder: an absolute folder would
            // be written by every run of the experiment
            let q = &sc.navigator.prediction.queries;
            if std::path::Path::new(q).is_absolute() {
                return Err(Failure::Config(format!(
                    "navigator.prediction.queries = {q:?}: in an experiment, a folder relative to each run's folder"
                )));
            }
            let sc = crate::scenario::in_run_folder(&sc, &run_dir(&o.out, &e.runs[t.run], t.seed));
            crate::scenario::check_files(&sc)?;
            scs.push(sc);
        }
        Ok(scs)
    }

    /// Run group `g` once (or take its run finished in any of its folders) and give every
    /// task of it the result.
    fn run_group(&self, g: &Group) -> Result<(), Failure> {
        let (jobs, progress) = (self.jobs, &self.progress);
        let scs = self.scenarios(g)?;
        let dirs: Vec<PathBuf> = g
            .tasks
            .iter()
            .map(|t| {
                let (e, o) = &jobs[t.job];
                run_dir(&o.out, &e.runs[t.run], t.seed)
            })
            .collect();
        let done: Vec<Option<(WorldResult, f64)>> = dirs
            .iter()
            .zip(&scs)
            .map(|(d, sc)| finished(d, sc))
            .collect();
        let first = &g.tasks[0];
        let (e0, o0) = &jobs[first.job];
        // a run finished in any of the group's folders is the group's run
        let (result, wall_s, from, was_resumed) = match done.iter().position(Option::is_some) {
            Some(k) => {
                let (r, w) = done[k].clone().expect("found");
                self.resumed.fetch_add(1, Ordering::Relaxed);
                progress.skip(o0.missions);
                (r, w, dirs[k].clone(), true)
            }
            None => {
                let b = progress.clone();
                let on: crate::run::end::OnMission = Arc::new(move |_| b.inc(1));
                let (r, w, at) = run_one(&scs[0], &dirs[0], o0.in_process, on)?;
                if let Some(at) = at {
                    progress.say(&format!(
                        "{} {} seed {}: resumed at mission {at} from its checkpoints",
                        e0.name, e0.runs[first.run].name, first.seed
                    ));
                }
                (r, w, dirs[0].clone(), false)
            }
        };
        let last = blocks(&result.results, scs[0].block)
            .last()
            .map_or(0.0, |(_, v)| v[0]);
        progress.note(&format!(
            "{} {} seed {}: {last:.1} %",
            e0.name, e0.runs[first.run].name, first.seed
        ));
        for (k, t) in g.tasks.iter().enumerate() {
            let (_, o) = &jobs[t.job];
            if done[k].is_none() && dirs[k] != from {
                share(&dirs[k], &scs[k], &result, wall_s, &from, o.in_process)?;
            }
            self.results[t.job].lock().unwrap().push(RunDone {
                run: t.run,
                seed: t.seed,
                result: result.clone(),
                wall_s,
                resumed: was_resumed || dirs[k] != from,
                models: (0..scs[k].navigators)
                    .map(|i| scs[k].navigator.prediction.candidates_of(i))
                    .collect(),
            });
        }
        Ok(())
    }

    /// The failure that stopped the plan, saying what of it is kept (an interruption).
    fn kept_on(&self, f: Failure) -> Failure {
        let kept: usize = self.results.iter().map(|r| r.lock().unwrap().len()).sum();
        let outs: Vec<String> = self
            .jobs
            .iter()
            .map(|(_, o)| o.out.display().to_string())
            .collect();
        let in_process = self.jobs.iter().all(|(_, o)| o.in_process);
        match f {
            Failure::Interrupted(why) => Failure::Interrupted(format!(
                "{why}; {kept} run(s) of this command finished and are kept in {}: the same \
                 command goes on from them{}",
                outs.join(", "),
                if in_process {
                    ""
                } else {
                    " (and a run stopped half-way from its checkpoints)"
                }
            )),
            f => f,
        }
    }

    /// Every experiment's outputs from its own runs and predator sets: their summaries.
    fn write_outputs(self, wall: f64) -> Result<Vec<Value>, Failure> {
        let mut summaries = Vec::new();
        for ((e, o), rs) in self.jobs.iter().zip(self.results) {
            let mut rs = rs.into_inner().unwrap();
            rs.sort_by_key(|r| (r.run, r.seed));
            let own: Vec<PredatorSet> = predator_seeds(e, o)
                .into_iter()
                .filter_map(|s| self.sets[&(predator_folder(o), s)].lock().unwrap().clone())
                .collect();
            summaries.push(crate::experiments::report::write_outputs(
                e, o, &rs, &own, wall,
            )?);
        }
        Ok(summaries)
    }
}

/// Run (or resume) experiment `e`; write its outputs; return the summary.
pub fn experiment(e: &Experiment, o: Options) -> Result<Value, Failure> {
    let jobs = o.jobs;
    let label = format!("experiment {}", e.name);
    let mut out = run(&[(e.clone(), o)], jobs, &label)?;
    Ok(out.summaries.remove(0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_get_a_core_each_only_multi_process_with_a_worker_per_core() {
        let cpus = memas_bus::process::allowed_cpus();
        let n = cpus.len();
        assert!(worker_cores(n + 1, false).is_empty(), "in one process");
        if n < 2 {
            assert!(
                worker_cores(4, true).is_empty(),
                "one core: nothing to choose"
            );
            return;
        }
        assert!(
            worker_cores(n - 1, true).is_empty(),
            "fewer workers than cores"
        );
        let cores = worker_cores(n + 1, true);
        assert_eq!(cores[..n], cpus[..]);
        assert_eq!(cores[n], cpus[0], "past the cores, round again");
    }
}
