//! `memas launch` and `memas run`: claim the run folder, resolve the scenario (or take the
//! stopped run's own, `--resume`), run it over processes or in one, and write what it did —
//! also when it stopped early (issue 13: nothing done is lost).

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::report::progress::Progress;
use crate::run::end::Stop;
use crate::run::folder::{self, Reuse};
use crate::run::in_process;
use crate::scenario::{CrashPolicy, Scenario};
use crate::{files, Failure};

/// What `launch`/`run` were asked (main.rs maps its flags here).
#[derive(Debug, Default)]
pub struct LiveOptions {
    pub config: Option<PathBuf>,
    pub seed: Option<u64>,
    pub missions: Option<u64>,
    /// Missions per reported block (the scenario's `block`).
    pub block: Option<u64>,
    pub set: Vec<String>,
    pub out: Option<PathBuf>,
    pub record: bool,
    /// `--resume RUN_DIR`: continue that stopped run from its checkpoints.
    pub resume: Option<PathBuf>,
    /// `--force`: replace a run already in `--out`.
    pub force: bool,
    /// `--hosts HOSTS.toml`: the run over several iceoryx2 domains, bridged by zenoh.
    pub hosts: Option<PathBuf>,
}

pub fn run(o: LiveOptions, multi_process: bool) -> Result<(), Failure> {
    let command = if multi_process { "launch" } else { "run" };
    if o.hosts.is_some() && !multi_process {
        return Err(Failure::Config(
            "--hosts: a run over hosts is a launch (`memas launch --hosts`)".into(),
        ));
    }
    if o.hosts.is_some() && o.resume.is_some() {
        return Err(Failure::Config(
            "--hosts with --resume: a run over hosts resumes over the hosts it ran on, kept in \
             its folder (config/hosts.json); give --resume alone"
                .into(),
        ));
    }
    let (folder, sc, run_id, resume_from, given) = match &o.resume {
        Some(dir) => {
            let (folder, sc, run_id, resume_from) = resumed(&o, dir, multi_process)?;
            (folder, sc, run_id, resume_from, None)
        }
        None => {
            let (folder, sc, given) = fresh(&o, command)?;
            let sc = crate::scenario::in_run_folder(&sc, folder.dir());
            (folder, sc, in_process::new_run_id(), None, given)
        }
    };
    let dir = folder.dir();
    let hosts = hosts_of(given, dir, &o, &sc)?;
    banner(command, &sc, &run_id, resume_from, dir);
    let progress = std::sync::Arc::new(Progress::new(sc.missions, command));
    if let Some(m) = resume_from {
        progress.resume_at(m);
    }
    let csv = crate::report::blocks::LiveCsv::start(dir, sc.seed, resume_from)?;
    let bar = Some(crate::run::end::bar_callback(&progress, csv));
    let t0 = Instant::now();
    let end = if multi_process {
        crate::run::spawn::launch(
            &sc,
            dir,
            &run_id,
            bar,
            o.record,
            resume_from,
            hosts.as_ref(),
        )?
    } else {
        in_process(&sc, dir, &run_id, bar, o.record)?
    };
    progress.finish();
    let wall = t0.elapsed().as_secs_f64();
    let Some(result) = &end.result else {
        return Err(end.stop.map_or_else(
            || Failure::Io("the world wrote no result".into()),
            |s| s.failure(),
        ));
    };
    let stopped_by = end.stop.as_ref().map(Stop::reason);
    let summary = crate::report::summary::write_run_outputs(
        dir,
        &sc,
        result,
        wall,
        command,
        stopped_by.as_deref(),
    )?;
    print_outcome(&summary, dir);
    if let Some(stop) = &end.stop {
        let go_on = if multi_process {
            format!("`memas launch --resume {}` continues it", dir.display())
        } else {
            "a `memas run` keeps no checkpoints to continue from".to_string()
        };
        eprintln!(
            "stopped after {} of {} missions; what was done is in {} (complete: false); {go_on}",
            result.results.len(),
            sc.missions,
            dir.join("summary.json").display(),
        );
        return Err(stop.failure());
    }
    Ok(())
}

/// A fresh run's scenario, its hosts (checked before the folder is taken: a refused hosts
/// file leaves nothing behind, issue 34: a lone memas.lock, which `memas runs` listed), and
/// its folder claimed.
fn fresh(
    o: &LiveOptions,
    command: &str,
) -> Result<
    (
        folder::RunFolder,
        Scenario,
        Option<crate::run::hosts::Hosts>,
    ),
    Failure,
> {
    let sc = resolve(o)?;
    refuse_record_with_restart(o.record, &sc)?;
    let given = match &o.hosts {
        Some(p) => {
            let h = crate::run::hosts::Hosts::load(p, sc.navigators, sc.predators)?;
            crate::run::join::check(&h, &sc, o.record)?;
            Some(h)
        }
        None => None,
    };
    let dir = o.out.clone().unwrap_or_else(|| files::default_out(command));
    let reuse = if o.force {
        Reuse::Replace
    } else {
        Reuse::Refuse
    };
    let inputs: Vec<&Path> = o
        .config
        .iter()
        .chain(&o.hosts)
        .map(|p| p.as_path())
        .collect();
    let folder = folder::claim(&dir, reuse, "--out", &inputs)?;
    Ok((folder, sc, given))
}

/// The run's hosts: those given, or on `--resume` those kept in its folder; kept as given
/// (ports 0 still 0: a resumption binds them again), then bound.
fn hosts_of(
    given: Option<crate::run::hosts::Hosts>,
    dir: &Path,
    o: &LiveOptions,
    sc: &Scenario,
) -> Result<Option<crate::run::hosts::Hosts>, Failure> {
    let kept = dir.join("config").join(crate::run::hosts::KEPT);
    let hosts = match (given, o.resume.is_some()) {
        (Some(h), _) => Some(h),
        (None, true) if kept.exists() => {
            let h = crate::run::hosts::Hosts::kept(&kept, sc)?;
            crate::run::join::check(&h, sc, o.record)?;
            Some(h)
        }
        (None, _) => None,
    };
    let Some(mut h) = hosts else {
        return Ok(None);
    };
    h.keep(&kept)?;
    h.bind()?;
    Ok(Some(h))
}

/// The line a launch or run starts with: what runs, which run, where it writes.
fn banner(command: &str, sc: &Scenario, run_id: &str, resume_from: Option<u64>, dir: &Path) {
    let predators = match sc.predator.policy {
        memas_agents::scenario::PredatorPolicy::Chase => "scripted chase predators",
        memas_agents::scenario::PredatorPolicy::Learn => "learning predators",
        memas_agents::scenario::PredatorPolicy::Frozen => "pre-trained predators",
    };
    let from = resume_from.map_or(String::new(), |m| format!(", resumed at mission {m}"));
    // the slots that run a command of the user's (`external.*`)
    let external: String = sc
        .external
        .commands(sc.navigators, sc.predators)
        .iter()
        .enumerate()
        .filter_map(|(i, c)| {
            let c = c.as_ref()?;
            Some(format!(
                " ({} runs `{}`)",
                memas_world::process::agent_label(sc.navigators, i),
                c.join(" ")
            ))
        })
        .collect();
    eprintln!(
        "memas {command}: {} navigators + {} {predators}{external}, {} missions, seed {}, run {run_id}{from}; writing {}",
        sc.navigators,
        sc.predators,
        sc.missions,
        sc.seed,
        dir.display()
    );
    if let Some(what) = default_expectation(sc) {
        eprintln!("{what}");
    }
}

/// What the shipped default scenario is and what success to expect of it, for a scenario that
/// is the default but for its seed, missions and block; `None` for any other. The range was
/// measured: `memas run --seed S` for S = 1…8 ended at 4.0–9.7 % (docs/results/README.md).
fn default_expectation(sc: &Scenario) -> Option<String> {
    let mut d = crate::scenario::resolve(None, &[]).ok()?;
    (d.seed, d.missions) = (sc.seed, sc.missions);
    if crate::scenario::identity(&d) != crate::scenario::identity(sc) {
        return None;
    }
    Some(format!(
        "the default scenario: a {0}×{0} minefield of {1} mines, {2} TD-FALCON navigators \
         learning with MeMAS against {3} predators that chase them. After 300 missions expect \
         4–10 % success: the navigators are just starting, and most are caught. The paper's \
         experiments run 3000 missions against pre-trained predators: `memas experiment fig5`, \
         or every one with `memas reproduce` (docs/results/README.md).",
        sc.field.size, sc.field.mines, sc.navigators, sc.predators
    ))
}

/// Decided before the folder is claimed (a `--force` would already have removed the old run).
fn refuse_record_with_restart(record: bool, sc: &Scenario) -> Result<(), Failure> {
    if record && sc.on_agent_crash == CrashPolicy::Restart {
        return Err(Failure::Config(
            "--record with on_agent_crash = \"restart\": not supported (a restart would cut the \
             message logs at its checkpoint)"
                .into(),
        ));
    }
    Ok(())
}

fn resolve(o: &LiveOptions) -> Result<Scenario, Failure> {
    let mut set = o.set.clone();
    if let Some(s) = o.seed {
        set.push(format!("seed={s}"));
    }
    if let Some(m) = o.missions {
        set.push(format!("missions={m}"));
    }
    if let Some(b) = o.block {
        set.push(format!("block={b}"));
    }
    let sc = crate::scenario::resolve(o.config.as_deref(), &set)?;
    crate::scenario::check_files(&sc)?;
    Ok(sc)
}

/// `--resume DIR`: the stopped run's own scenario and run id, and the newest mission every
/// process has a checkpoint of.
fn resumed(
    o: &LiveOptions,
    dir: &Path,
    multi_process: bool,
) -> Result<(folder::RunFolder, Scenario, String, Option<u64>), Failure> {
    if !multi_process {
        return Err(Failure::Config(
            "--resume: only a `memas launch` keeps checkpoints to resume from".into(),
        ));
    }
    if o.config.is_some() || o.seed.is_some() || o.block.is_some() || !o.set.is_empty() {
        return Err(Failure::Config(
            "--resume continues a run as it was configured: no CONFIG, --seed, --block or --set \
             (--missions M extends it to M missions)"
                .into(),
        ));
    }
    if o.out.is_some() || o.force {
        return Err(Failure::Config(
            "--resume RUN_DIR writes into RUN_DIR: no --out or --force".into(),
        ));
    }
    // a resumed run's message logs would start at its checkpoint, and a recorded run's would
    // stay cut where it stopped: neither replays
    if o.record || dir.join("record").exists() {
        return Err(Failure::Config(format!(
            "--resume {}: a recorded run cannot be resumed (its message logs would be cut at \
             the checkpoint, and `memas replay` needs them whole); run it again with --force",
            dir.display()
        )));
    }
    // decided before the folder is claimed: a refused folder is left as it was, its lock too
    // (without a scenario the claim says the folder holds no run)
    let missions = match dir.join("config").join("scenario.toml").exists() {
        true => {
            let sc = crate::scenario::load_run_scenario(dir)?;
            Some(missions_to_resume_to(dir, &sc, o.missions)?)
        }
        false => None,
    };
    let folder = folder::claim(dir, Reuse::Resume, "--resume", &[])?;
    let mut sc = crate::scenario::load_run_scenario(dir)?;
    sc.missions = missions.unwrap_or(sc.missions);
    if !sc.navigator.prediction.queries.is_empty() {
        return Err(Failure::Config(format!(
            "--resume {}: a run that writes query logs (navigator.prediction.queries) cannot be \
             resumed (the logs would start at the checkpoint); run it again with --force",
            dir.display()
        )));
    }
    crate::scenario::check_files(&sc)?;
    // (a joined host's processes' checkpoints are its own: processes.json says which)
    let resume_from = crate::run::spawn::resume_point(dir, &crate::run::spawn::process_labels(&sc));
    let run_id = files::read_json(&dir.join("processes.json"))
        .and_then(|p| p["run_id"].as_str().map(str::to_string))
        .unwrap_or_else(in_process::new_run_id);
    Ok((folder, sc, run_id, resume_from))
}

/// The missions a resumed run goes on to: its own, or `--missions M`, which extends it (a
/// finished run too: its checkpoints are those of a longer run, whose first missions it ran).
/// A finished run without `--missions`, and an `M` that would cut a run short, are refused.
fn missions_to_resume_to(dir: &Path, sc: &Scenario, given: Option<u64>) -> Result<u64, Failure> {
    // the missions a finished run ended at (an extension stopped before its end leaves the
    // old summary, complete, of fewer missions than its scenario's)
    let finished = files::read_json(&dir.join("summary.json"))
        .filter(|s| s["complete"] != false)
        .map(|s| s["missions"].as_u64().unwrap_or(sc.missions));
    match given {
        None if finished == Some(sc.missions) => Err(Failure::Config(format!(
            "--resume {}: this run is finished ({} missions); nothing to continue. \
             `--missions M` extends it to M missions",
            dir.display(),
            sc.missions
        ))),
        None => Ok(sc.missions),
        Some(m) if m < sc.missions || finished.is_some_and(|f| m <= f) => {
            let has = match finished {
                Some(f) if f < sc.missions => {
                    format!("the run has {f} missions and goes on to {}", sc.missions)
                }
                Some(f) => format!("the run has {f} missions"),
                None => format!("the run goes on to {} missions", sc.missions),
            };
            Err(Failure::Config(format!(
                "--resume {} --missions {m}: {has}; --missions only extends a run, to more",
                dir.display()
            )))
        }
        Some(m) => Ok(m),
    }
}

/// The run in this process, the resolved scenario kept as a launch keeps it (`memas render`
/// and `replay` read it).
fn in_process(
    sc: &Scenario,
    dir: &Path,
    run_id: &str,
    bar: Option<crate::run::end::OnMission>,
    record: bool,
) -> Result<crate::run::end::LaunchEnd, Failure> {
    let io = |p: &Path, e: std::io::Error| Failure::Io(format!("{}: {e}", p.display()));
    let id = memas_bus::process::parse_run_id(run_id).map_err(|e| Failure::Io(e.to_string()))?;
    let cfg = dir.join("config");
    std::fs::create_dir_all(&cfg).map_err(|e| io(&cfg, e))?;
    let p = cfg.join("scenario.toml");
    files::write_atomic(&p, sc.to_toml().as_bytes()).map_err(|e| io(&p, e))?;
    let stop = crate::signals::interrupted();
    if !record {
        let none: Option<&mut [memas_bus::record::LogWriter]> = None;
        return in_process::run_in_process_until(sc, id, bar, none, stop);
    }
    let rec = dir.join("record");
    std::fs::create_dir_all(&rec).map_err(|e| io(&rec, e))?;
    let mut sinks = crate::run::spawn::process_labels(sc)
        .iter()
        .map(|label| {
            let p = crate::run::procs::log_path(dir, label);
            memas_bus::record::LogWriter::create(
                &p,
                &memas_bus::record::LogHeader::new(run_id, label),
            )
            .map_err(|e| io(&p, e))
        })
        .collect::<Result<Vec<_>, _>>()?;
    in_process::run_in_process_until(sc, id, bar, Some(&mut sinks), stop)
}

/// The closing lines: the outcome of the last block, in full, and where the results are.
fn print_outcome(summary: &serde_json::Value, dir: &Path) {
    let f = &summary["final_outcomes"];
    let pct = |k: &str| f[k].as_f64().unwrap_or(f64::NAN);
    let counts = format!(
        "{} steps, {} demonstrations served, {} frames rejected",
        summary["steps"], summary["demos_served"], summary["rejected_frames_total"],
    );
    match last_window(summary) {
        None => println!(
            "no block of missions finished ({} missions), so no success rate; {counts}",
            summary["missions"]
        ),
        Some(w) => println!(
            "final success rate {:.1} % (the last {w} mission{}: captured {:.1} %, mine {:.1} %, \
             collision {:.1} %, timeout {:.1} %), {counts}",
            pct("success"),
            if w == 1 { "" } else { "s" },
            pct("captured"),
            pct("mine"),
            pct("collision"),
            pct("timeout"),
        ),
    }
    if let Some(acc) = summary["prediction_accuracy"].as_f64() {
        println!(
            "prediction accuracy {acc:.1} % of {} predator moves predicted",
            summary["prediction"]["checked"]
        );
    }
    if summary["complete"] == false {
        println!(
            "digest so far ({} missions and the steps of the next) {}",
            summary["missions"],
            summary["digest"].as_str().unwrap_or("")
        );
    } else {
        println!("digest {}", summary["digest"].as_str().unwrap_or(""));
    }
    println!("results in {}", dir.display());
}

/// How many missions the final outcomes of a run's summary cover: its last block (a finished
/// run's may be a part of one; a stopped run reports whole blocks only), `None` without one.
fn last_window(summary: &serde_json::Value) -> Option<u64> {
    let block = summary["block"]
        .as_u64()
        .unwrap_or(crate::report::blocks::BLOCK as u64);
    let n = summary["success_rate_by_block"].as_array()?.len() as u64;
    if n == 0 {
        return None;
    }
    if summary["complete"] != true {
        return Some(block);
    }
    let missions = summary["missions"].as_u64()?;
    Some(missions.saturating_sub((n - 1) * block).clamp(1, block))
}

#[cfg(test)]
mod tests {
    use super::last_window;
    use serde_json::json;

    #[test]
    fn the_final_line_names_the_missions_it_sums_up() {
        let s = |missions: u64, blocks: usize, complete: bool| {
            json!({"missions": missions, "complete": complete,
                   "success_rate_by_block": vec![0.0; blocks]})
        };
        assert_eq!(last_window(&s(10, 1, true)), Some(10));
        assert_eq!(last_window(&s(300, 3, true)), Some(100));
        assert_eq!(last_window(&s(250, 3, true)), Some(50));
        // stopped at 6 949: the blocks finished, the last a whole one
        assert_eq!(last_window(&s(6949, 69, false)), Some(100));
        assert_eq!(last_window(&s(0, 0, true)), None);
    }
}
