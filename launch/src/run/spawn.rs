//! `memas launch`'s processes: spawn the world and one process per agent over iceoryx2, hand
//! each the run key, have them supervised (`supervise.rs`; a dead agent: exit 3, or a restart
//! of every process from the checkpoints), stop them (Ctrl-C, SIGTERM, the end), and clean up
//! the run's files; and what the world wrote when the run ended, early or not.

use std::io::{BufRead, BufReader};
use std::path::Path;

use memas_world::process::agent_label;
use serde_json::json;

use crate::files::bin_dir;
use crate::files::write_atomic;
use crate::run::end::{LaunchEnd, OnMission, Stop};
use crate::run::hosts::Hosts;
use crate::run::local::LocalRun;
use crate::run::procs::{describe_status, stop_all, Proc, PssPeaks, Share};
use crate::run::supervise::{read_result, supervise, Ended};
use crate::scenario::Scenario;
use crate::Failure;

/// The labels of a run's processes, in node order: `world`, then every agent
/// (`navigator-0`, …, `predator-0`, …) — the names of their logs, message logs and
/// checkpoints.
pub fn process_labels(sc: &Scenario) -> Vec<String> {
    std::iter::once("world".to_string())
        .chain((0..sc.agents()).map(|i| agent_label(sc.navigators, i)))
        .collect()
}

/// Launch every node of `sc` as its own process in `dir` and supervise them (issue 3 item 4);
/// with `record`, every process writes the frames it publishes to [`log_path`].
pub fn launch(
    sc: &Scenario,
    dir: &Path,
    run_id: &str,
    on_mission: Option<OnMission>,
    record: bool,
    resume_from: Option<u64>,
    hosts: Option<&Hosts>,
) -> Result<LaunchEnd, Failure> {
    let mut sc = sc.clone();
    if hosts.is_some() {
        // a bridge relays the frames that wake it, and a quiet one wakes no one;
        sc.runtime.quiet_frames = false;
        // and waits on listeners, which a doorbell does not ring
        sc.runtime.doorbell = false;
    }
    let sc = &sc;
    // every domain this machine runs (one, on one host; a joined host's are its own)
    let here: Vec<usize> = (0..hosts.map_or(1, |h| h.hosts.len()))
        .filter(|&d| !hosts.is_some_and(|h| h.joined(d)))
        .collect();
    let local = LocalRun::prepare(dir, sc, run_id, &here, memas_bus::ipc::prefix_of(run_id))?;
    if record {
        let r = dir.join("record");
        std::fs::create_dir_all(&r).map_err(|e| Failure::Io(format!("{}: {e}", r.display())))?;
    }
    if resume_from.is_some() {
        // a resumed run keeps its run id: what its dead processes left goes first, as before
        // a restart
        local.clean();
    }
    let starts = Starts {
        sc,
        dir,
        run_id,
        local: &local,
        bins: bin_dir()?,
        record,
        hosts,
        result_path: dir.join("world-result.json"),
        ckpt_dir: dir.join("ckpt"),
    };
    let interrupted = crate::signals::interrupted();
    let mut restarts = 0u32;
    let mut resume: Option<u64> = resume_from;
    let mut pss = PssPeaks::new(1 + sc.agents() + hosts.map_or(0, |h| h.hosts.len()));
    let (end, mut procs) = loop {
        let (end, mut procs) =
            starts.once(resume, restarts, &mut pss, &on_mission, &interrupted)?;
        match end {
            Ended::Stopped(Stop::AgentDied(why))
                if sc.on_agent_crash == crate::scenario::CrashPolicy::Restart =>
            {
                if restarts >= sc.max_restarts {
                    let msg = format!(
                        "{why}; no restart left (max_restarts = {})",
                        sc.max_restarts
                    );
                    break (Ended::Stopped(Stop::AgentDied(msg)), procs);
                }
                stop_all(&mut procs);
                local.clean();
                // (after the stop: a joined host's processes say their checkpoints then)
                resume = starts.newest_checkpoint(&procs);
                restarts += 1;
                eprintln!(
                    "{why}: restarting every process from {} (restart {restarts} of at most {})",
                    resume.map_or("the start".to_string(), |m| format!(
                        "the checkpoint of mission {m}"
                    )),
                    sc.max_restarts
                );
            }
            end => break (end, procs),
        }
    };
    stop_all(&mut procs);
    starts.write_ended(&procs, &pss, restarts, &end);
    let removed = local.clean();
    if removed > 0 {
        tracing::debug!("removed {removed} stale iceoryx2 files of {}", local.prefix);
    }
    Ok(match end {
        Ended::Finished(r) => LaunchEnd {
            result: Some(r),
            stop: None,
        },
        // the world wrote what it had done when it was stopped (stop_all waited for it)
        Ended::Stopped(stop) => LaunchEnd {
            result: read_result(&starts.result_path).ok().map(Box::new),
            stop: Some(stop),
        },
    })
}

/// What every start of a launch starts from.
struct Starts<'a> {
    sc: &'a Scenario,
    dir: &'a Path,
    run_id: &'a str,
    local: &'a LocalRun,
    bins: std::path::PathBuf,
    record: bool,
    hosts: Option<&'a Hosts>,
    result_path: std::path::PathBuf,
    ckpt_dir: std::path::PathBuf,
}

impl Starts<'_> {
    /// One start of the run: every process started ([`Starts::start`]), listed in
    /// `processes.json`, and supervised until the run ends, a process dies or Ctrl-C. A
    /// failure on the way (a file it could not write or read) leaves nothing running.
    fn once(
        &self,
        resume: Option<u64>,
        restarts: u32,
        pss: &mut PssPeaks,
        on_mission: &Option<OnMission>,
        interrupted: &std::sync::atomic::AtomicBool,
    ) -> Result<(Ended, Vec<Proc>), Failure> {
        let local = self.local;
        // (again at every start: a restart removed the run's files)
        let _first_nodes = local.first_nodes("launcher", self.sc.agents())?;
        let (mut procs, world_out) = self.start(resume).inspect_err(|_| {
            local.clean();
        })?;
        let listing: Vec<serde_json::Value> = procs.iter().map(listed).collect();
        let written = write_processes(
            self.dir,
            json!({"run_id": self.run_id, "prefix": local.prefix, "restarts": restarts,
                   "processes": listing}),
        );
        let end = written.and_then(|()| {
            follow_progress(world_out, on_mission.clone());
            supervise(
                &mut procs,
                pss,
                interrupted,
                &local.prefix,
                &self.result_path,
                &local.config,
                &local.logs,
            )
        });
        match end {
            Ok(end) => Ok((end, procs)),
            Err(e) => {
                stop_all(&mut procs);
                local.clean();
                Err(e)
            }
        }
    }

    /// `processes.json` as the run ended: each process's exit, its peak memory and (a joined
    /// host's) its checkpoints, and what stopped the run. Best effort: the run's results are
    /// written whether or not this is.
    fn write_ended(&self, procs: &[Proc], pss: &PssPeaks, restarts: u32, end: &Ended) {
        let statuses: Vec<serde_json::Value> = procs
            .iter()
            .zip(&pss.each)
            .map(|(p, peak)| {
                let mut v = listed(p);
                // a joined host's processes' checkpoints, as its join said: a resumption goes
                // on from a mission every host has
                v["checkpoints"] =
                    json!((!p.is_here()).then(|| p.checkpoint_missions(&self.ckpt_dir)));
                v["exit"] = json!(p.exited.map(describe_status));
                v["peak_pss_kib"] = json!(peak);
                v
            })
            .collect();
        let stopped_by = match end {
            Ended::Stopped(s) => Some(s.reason()),
            Ended::Finished(_) => None,
        };
        let _ = write_processes(
            self.dir,
            json!({"run_id": self.run_id, "prefix": self.local.prefix, "restarts": restarts,
                   "peak_pss_total_kib": pss.total, "processes": statuses,
                   "stopped_by": stopped_by}),
        );
    }

    /// Every process of the run, going on from the checkpoints of mission `resume` if given,
    /// with a key of their own: a key per start, so that no frame from before a restart can
    /// be replayed after it. The world's standard output comes with them (its progress).
    fn start(
        &self,
        resume: Option<u64>,
    ) -> Result<(Vec<Proc>, std::process::ChildStdout), Failure> {
        let (sc, hosts) = (self.sc, self.hosts);
        let key = memas_bus::auth::RunKey::generate().map_err(Failure::Io)?;
        // a result left by an earlier start is not this start's
        match std::fs::remove_file(&self.result_path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(Failure::Io(format!("{}: {e}", self.result_path.display())))
            }
            _ => {}
        }
        let every = sc.runtime.checkpoint_every;
        let share = Share {
            bins: self.bins.clone(),
            scenario: self.local.scenario.clone(),
            run_id: self.run_id,
            iox_config: self.local.iox_config.clone(),
            logs: self.local.logs.clone(),
            record: self.record.then(|| self.dir.to_path_buf()),
            checkpoints: (every > 0).then(|| (self.ckpt_dir.clone(), every)),
            resume,
            navigators: sc.navigators,
            hosts,
            external: sc.external.commands(sc.navigators, sc.predators),
        };
        // the world first: it creates every service with QoS sized for the run
        let (world, world_out) = share.world(&self.result_path, &key)?;
        let mut procs = vec![world];
        // the rest; a failure half-way stops what was started
        let rest = (|| -> Result<(), Failure> {
            // over hosts, each domain's bridge, before the agents: it creates its domain's
            // services (a joined host's share, bridge too, is started by its own `memas join`)
            if let Some(h) = hosts {
                for d in 0..h.hosts.len() {
                    if h.joined(d) {
                        procs.extend(crate::run::join::start(
                            h,
                            d,
                            sc,
                            self.run_id,
                            &key,
                            &self.local.logs,
                            resume,
                        )?);
                    } else {
                        procs.extend(share.bridge(d, &key)?);
                    }
                }
            }
            let here = |index: usize| !hosts.is_some_and(|h| h.joined(h.placement[index]));
            for i in (0..sc.agents()).filter(|&i| here(1 + i)) {
                procs.push(share.agent(i, &key)?);
            }
            Ok(())
        })();
        if let Err(e) = rest {
            stop_all(&mut procs);
            return Err(e);
        }
        Ok((procs, world_out))
    }

    /// The newest mission every process of the run has a checkpoint of (a joined host's, as
    /// its join said): where a restart goes on.
    fn newest_checkpoint(&self, procs: &[Proc]) -> Option<u64> {
        newest_common(process_labels(self.sc).iter().map(|l| {
            match procs.iter().find(|p| &p.label == l) {
                Some(p) => p.checkpoint_missions(&self.ckpt_dir),
                None => memas_bus::files::checkpoint_missions(&self.ckpt_dir, l),
            }
        }))
    }
}

/// A process as `processes.json` lists it.
fn listed(p: &Proc) -> serde_json::Value {
    json!({"name": p.label, "role": p.role, "id": p.id, "pid": p.pid, "host": p.host,
           "remote": !p.is_here()})
}

fn write_processes(dir: &Path, v: serde_json::Value) -> Result<(), Failure> {
    let path = dir.join("processes.json");
    let bytes = serde_json::to_vec_pretty(&v).map_err(|e| Failure::Io(e.to_string()))?;
    write_atomic(&path, &bytes).map_err(|e| Failure::Io(format!("{}: {e}", path.display())))
}

/// The world's progress lines drive the bar.
fn follow_progress(world_out: std::process::ChildStdout, on_mission: Option<OnMission>) {
    std::thread::spawn(move || {
        for line in BufReader::new(world_out).lines().map_while(Result::ok) {
            if let (Some(p), Some(cb)) = (parse_progress(&line), &on_mission) {
                cb(&p);
            }
        }
    });
}

/// A progress line of the world process (`world::process::main`), or `None`.
fn parse_progress(line: &str) -> Option<memas_world::process::Progress> {
    let f: Vec<&str> = line.split_whitespace().collect();
    if f.first() != Some(&"progress") || !(f.len() == 4 || f.len() == 9) {
        return None;
    }
    let mut block = [0.0; 5];
    for (v, t) in block.iter_mut().zip(f.iter().skip(4)) {
        *v = t.parse().ok()?;
    }
    Some(memas_world::process::Progress {
        missions_done: f[1].parse().ok()?,
        missions: f[2].parse().ok()?,
        recent_success: f[3].parse().ok()?,
        block: (f.len() == 9).then_some(block),
    })
}

/// Where `memas launch --resume` of the run folder `dir` goes on: the newest mission every
/// process has a checkpoint of — in `dir/ckpt` for the launcher's own, as the folder's
/// `processes.json` says for those of a joined host (one not said there is left to its join,
/// which refuses a mission it lacks).
pub fn resume_point(dir: &Path, labels: &[String]) -> Option<u64> {
    // each process of a joined host, with the missions its join said (if it said them)
    let listed = crate::files::read_json(&dir.join("processes.json"));
    let remote: std::collections::HashMap<&str, Option<std::collections::BTreeSet<u64>>> = listed
        .as_ref()
        .and_then(|p| p["processes"].as_array())
        .into_iter()
        .flatten()
        .filter(|p| p["remote"] == true)
        .filter_map(|p| {
            let said = p["checkpoints"]
                .as_array()
                .map(|m| m.iter().filter_map(|m| m.as_u64()).collect());
            Some((p["name"].as_str()?, said))
        })
        .collect();
    let ckpt = dir.join("ckpt");
    newest_common(labels.iter().filter_map(|l| match remote.get(l.as_str()) {
        Some(said) => said.clone(),
        None => Some(memas_bus::files::checkpoint_missions(&ckpt, l)),
    }))
}

/// The newest mission for which every process of the run (`labels`) has a checkpoint in
/// `dir`: a crash between two processes' writes leaves an incomplete newest set.
pub fn latest_checkpoint(dir: &Path, labels: &[String]) -> Option<u64> {
    newest_common(
        labels
            .iter()
            .map(|l| memas_bus::files::checkpoint_missions(dir, l)),
    )
}

/// The newest mission for which every process of `labels` has an end checkpoint in `dir`
/// (`memas_bus::files::end_checkpoint_path`: what a navigator learnt by the run's end).
pub fn latest_end_checkpoint(dir: &Path, labels: &[String]) -> Option<u64> {
    newest_common(
        labels
            .iter()
            .map(|l| memas_bus::files::end_checkpoint_missions(dir, l)),
    )
}

/// The newest mission in every one of `sets` (each process's checkpoints).
fn newest_common(mut sets: impl Iterator<Item = std::collections::BTreeSet<u64>>) -> Option<u64> {
    let mut common = sets.next()?;
    for m in sets {
        common.retain(|x| m.contains(x));
    }
    common.into_iter().next_back()
}
