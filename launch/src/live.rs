//! `memas run` (every node in one process over the in-memory transport) and `memas launch`
//! (one OS process per node over iceoryx2), and the summary both write from the world's
//! result — so the same scenario and seed give the same figures and digest either way.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use memas_agents::process::AgentNode;
use memas_bus::memory::Hub;
use memas_bus::record::{FrameSink, Recorded};
use memas_bus::{Node, Transport};
use memas_world::process::{agent_label, WorldNode, WorldResult};
use serde_json::json;

use crate::output::write_atomic;
use crate::plot::{write_chart, Chart, Series};
use crate::progress::Progress;
use crate::scenario::Scenario;
use crate::Failure;

/// Missions per reported block.
pub use crate::blocks::{blocks, BLOCK};

/// A fresh run id: 12 hex digits from the clock and the pid.
pub fn new_run_id() -> String {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let mixed = t ^ ((std::process::id() as u64) << 40) ^ t.rotate_left(17);
    format!("{:012x}", mixed & 0xffff_ffff_ffff)
}

/// Called at every mission end with the world's progress (missions done, recent success %,
/// at a block's end the block).
pub type OnMission = std::sync::Arc<dyn Fn(&memas_world::process::Progress) + Send + Sync>;

/// A mission callback that moves `p`'s bar and, when given, grows the run's `blocks.csv`.
pub fn bar_callback(
    p: &std::sync::Arc<Progress>,
    csv: Option<crate::blocks::LiveCsv>,
) -> OnMission {
    let h = p.clone();
    std::sync::Arc::new(move |pr| {
        h.set(
            pr.missions_done,
            &format!("success {:.1} %", pr.recent_success),
        );
        if let (Some(c), Some(v)) = (&csv, &pr.block) {
            c.append(pr.missions_done, v);
        }
    })
}

/// Run every node of `sc` in this process over the in-memory transport (one thread each).
pub fn run_in_process(
    sc: &Scenario,
    run_id: u64,
    on_mission: Option<OnMission>,
) -> Result<WorldResult, Failure> {
    run_in_process_with(sc, run_id, on_mission, None)
}

/// [`run_in_process`] with a hook that sees every mission's field after each step.
pub fn run_in_process_with(
    sc: &Scenario,
    run_id: u64,
    on_mission: Option<OnMission>,
    on_step: Option<memas_world::process::StepHook>,
) -> Result<WorldResult, Failure> {
    run_nodes::<Vec<(memas_bus::Topic, Vec<u8>)>>(sc, run_id, on_mission, on_step, None, None)
        .map(|(r, _)| r)
}

/// [`run_in_process`] with every node's published frames given to its sink: `sinks[0]` the
/// world's, `sinks[1 + i]` agent i's (`memas run --record`, `memas replay`).
pub fn run_in_process_recorded<S: FrameSink + Send>(
    sc: &Scenario,
    run_id: u64,
    on_mission: Option<OnMission>,
    sinks: &mut [S],
) -> Result<WorldResult, Failure> {
    assert_eq!(sinks.len(), 1 + sc.agents(), "one sink per node");
    run_nodes(sc, run_id, on_mission, None, Some(sinks), None).map(|(r, _)| r)
}

/// `memas run`: the run in this process, through `sinks` when given, until it is over or
/// `stop` is set (Ctrl-C); then what was done, as a launch gives it.
pub fn run_in_process_until<S: FrameSink + Send>(
    sc: &Scenario,
    run_id: u64,
    on_mission: Option<OnMission>,
    sinks: Option<&mut [S]>,
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
) -> Result<LaunchEnd, Failure> {
    let (r, interrupted) = run_nodes(sc, run_id, on_mission, None, sinks, Some(stop))?;
    Ok(LaunchEnd {
        result: Some(Box::new(r)),
        stop: interrupted.then_some(Stop::Interrupted),
    })
}

fn run_nodes<S: FrameSink + Send>(
    sc: &Scenario,
    run_id: u64,
    on_mission: Option<OnMission>,
    on_step: Option<memas_world::process::StepHook>,
    sinks: Option<&mut [S]>,
    stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
) -> Result<(WorldResult, bool), Failure> {
    let hub = Hub::new();
    if let Some(f) = &stop {
        hub.stop_when(f.clone());
    }
    let agents_view = sc.agents_view();
    let mut agents: Vec<AgentNode> = (0..sc.agents())
        .map(|i| AgentNode::new(&agents_view, i, run_id))
        .collect::<Result<_, _>>()
        .map_err(Failure::Config)?;
    let mut world = WorldNode::new(sc.world(), run_id);
    if let Some(f) = on_mission {
        world = world.on_progress(move |pr| f(&pr));
    }
    if let Some(f) = on_step {
        world = world.on_step(f);
    }
    let mut world_t = hub.endpoint(&world.subscriptions());
    let mut agent_t: Vec<_> = agents
        .iter()
        .map(|a| hub.endpoint(&a.subscriptions()))
        .collect();
    let (world_sink, mut agent_sinks): (Option<&mut S>, Vec<Option<&mut S>>) = match sinks {
        Some(s) => {
            let (w, rest) = s.split_first_mut().expect("one sink per node");
            (Some(w), rest.iter_mut().map(Some).collect())
        }
        None => (None, agents.iter().map(|_| None).collect()),
    };
    /// Run `node` over `t`, through its sink when it has one.
    fn run_one<S: FrameSink>(
        t: &mut memas_bus::memory::MemoryTransport,
        node: &mut dyn memas_bus::Node,
        sink: Option<&mut S>,
    ) -> Result<memas_bus::RunEnd, memas_bus::BusError> {
        match sink {
            Some(s) => t.run(&mut Recorded::new(node, s)),
            None => t.run(node),
        }
    }
    let failure: std::sync::Mutex<Option<String>> = Default::default();
    std::thread::scope(|s| {
        for ((a, t), sink) in agents
            .iter_mut()
            .zip(agent_t.iter_mut())
            .zip(agent_sinks.drain(..))
        {
            let failure = &failure;
            s.spawn(move || {
                let label = a.label();
                if let Err(e) = run_one(t, a, sink) {
                    *failure.lock().unwrap() = Some(format!("{label}: {e}"));
                }
            });
        }
        if let Err(e) = run_one(&mut world_t, &mut world, world_sink) {
            *failure.lock().unwrap() = Some(format!("world: {e}"));
            // unblock the agents: they exit on a shutdown
            hub.publish(
                memas_bus::Topic::Control,
                &memas_world::process::frame(
                    memas_bus::Header::new(
                        run_id,
                        memas_bus::messages::WORLD,
                        memas_bus::Kind::Control as u16,
                        0,
                        0,
                    ),
                    &memas_bus::messages::Control::Shutdown,
                ),
            );
        }
    });
    if let Some(f) = failure.into_inner().unwrap() {
        return Err(Failure::Io(f));
    }
    let interrupted = stop.is_some_and(|f| f.load(Ordering::Relaxed)) && !world.done();
    Ok((world.result(), interrupted))
}

/// Per-service rejection counts (`Report/Status.rejected_by`) as a JSON object.
pub fn rejected_json(entries: &[(String, u64)]) -> serde_json::Value {
    entries
        .iter()
        .map(|(k, v)| (k.clone(), json!(v)))
        .collect::<serde_json::Map<_, _>>()
        .into()
}

/// Write `summary.json`, `blocks.csv` and `success.svg/png` of a run into `dir`.
pub fn write_run_outputs(
    dir: &Path,
    sc: &Scenario,
    r: &WorldResult,
    wall_s: f64,
    transport: &str,
    stopped_by: Option<&str>,
) -> Result<serde_json::Value, Failure> {
    let io = |e: std::io::Error| Failure::Io(e.to_string());
    // a run stopped early reports the blocks it finished, not a part of one
    let done = match stopped_by {
        Some(_) => r.results.len() / BLOCK * BLOCK,
        None => r.results.len(),
    };
    let bl = blocks(&r.results[..done]);
    let sr: Vec<f64> = bl.iter().map(|(_, v)| v[0]).collect();
    let nav_reports: Vec<&memas_bus::messages::Report> =
        r.reports[..sc.navigators].iter().flatten().collect();
    let f2 =
        nav_reports.iter().map(|x| x.codes as f64).sum::<f64>() / nav_reports.len().max(1) as f64;
    let per_agent: Vec<serde_json::Value> = r
        .reports
        .iter()
        .enumerate()
        .map(|(i, rep)| {
            let rep = rep.as_ref();
            json!({
                "agent": agent_label(sc.navigators, i),
                "pid": r.pids.get(i).copied().unwrap_or(0),
                "fitness": rep.map(|x| x.fitness),
                "f2_nodes": rep.map(|x| x.codes),
                "demos_requested": rep.map(|x| x.demos_requested),
                "demos_received": rep.map(|x| x.demos_received),
                "demos_served": rep.map(|x| x.demos_served),
                "rejected_frames": rep.map(|x| x.rejected_frames),
                "rejected_by": rep.map(|x| rejected_json(&x.rejected_by)),
                "tuples_merged": rep.map(|x| x.tuples_merged),
                "aq": rep.map(|x| x.aq),
                "predictions": rep.map(|x| x.predictions),
                "prediction_s": rep.map(|x| x.prediction_s),
                "train_s": rep.map(|x| x.train_s),
                "prediction_hits": rep.map(|x| x.prediction_hits),
                "prediction_misses": rep.map(|x| x.prediction_misses),
                "confidences": rep.map(|x| x.confidences.clone()),
                "models": (i < sc.navigators).then(|| sc.navigator.prediction.candidates_of(i)),
                "moves_checked": rep.map(|x| x.moves_checked),
                "moves_hit": rep.map(|x| x.moves_hit),
                "taught_moves": rep.map(|x| x.taught_moves),
                "online_resets": rep.map(|x| x.online_resets),
                "peak_rss_kib": rep.map(|x| x.peak_rss_kib),
            })
        })
        .collect();
    let last = bl.last().map(|(_, v)| *v).unwrap_or([f64::NAN; 5]);
    let names: Vec<Vec<String>> = (0..sc.navigators)
        .map(|i| sc.navigator.prediction.candidates_of(i))
        .collect();
    let accuracy =
        crate::accuracy::RunAccuracy::of(r, &(0..sc.navigators).collect::<Vec<_>>(), &names);
    let summary = json!({
        "command": transport,
        "complete": stopped_by.is_none(),
        "stopped_by": stopped_by,
        "seed": r.seed,
        "missions": r.missions,
        "config": sc,
        "success_rate_by_block": sr,
        "block": BLOCK,
        "final_success_rate": last[0],
        "ci95": serde_json::Value::Null,
        "final_outcomes": {
            "success": last[0], "collision": last[1], "captured": last[2], "mine": last[3], "timeout": last[4],
        },
        "f2_nodes": f2,
        "prediction_accuracy": accuracy.all(),
        "prediction": accuracy.any().then(|| accuracy.json(BLOCK)),
        "steps": r.steps,
        "agent_steps": r.agent_steps,
        "loop_s": r.loop_s,
        "step_us": r.step_us.map(|p| json!({"p50": p[0], "p90": p[1], "p99": p[2], "max": p[3], "count": p[4]})),
        "world_peak_rss_kib": r.peak_rss_kib,
        "digest": r.digest,
        "wall_s": wall_s,
        "agents": per_agent,
        "demos_served": r.reports.iter().flatten().map(|x| x.demos_served).sum::<u64>(),
        "rejected_frames": r.rejected,
        "rejected_frames_total": r.rejected.values().sum::<u64>()
            + r.reports.iter().flatten().map(|x| x.rejected_frames).sum::<u64>(),
        "refused_actions": r.refused_actions,
        "run_id": format!("{:012x}", r.run_id),
    });
    write_atomic(
        &dir.join("summary.json"),
        &serde_json::to_vec_pretty(&summary).map_err(|e| Failure::Io(e.to_string()))?,
    )
    .map_err(io)?;
    let mut csv = String::from(crate::blocks::HEADER);
    for (end, v) in &bl {
        csv.push_str(&crate::blocks::line(r.seed, *end, v));
    }
    write_atomic(&dir.join("blocks.csv"), csv.as_bytes()).map_err(io)?;
    let chart = Chart {
        title: format!(
            "{}: {} navigators vs {} predators, {}×{}, seed {}",
            sc.name, sc.navigators, sc.predators, sc.field.size, sc.field.size, sc.seed
        ),
        x_label: "missions".into(),
        y_label: format!("navigator success rate per {BLOCK} missions (%)"),
        y_range: (0.0, 100.0),
        series: vec![Series {
            name: "navigators".into(),
            x: bl.iter().map(|(e, _)| *e as f64).collect(),
            mean: sr.clone(),
            lo: sr.clone(),
            hi: sr.clone(),
        }],
        log_x: false,
    };
    if let Err(e) = write_chart(dir, "success", &chart) {
        eprintln!("warning: plot not written: {e}");
    }
    Ok(summary)
}

/// One spawned process of a launch.
struct Proc {
    label: String,
    role: &'static str,
    id: usize,
    child: Child,
    exited: Option<std::process::ExitStatus>,
}

pub fn bin_dir() -> Result<PathBuf, Failure> {
    let exe = std::env::current_exe().map_err(|e| Failure::Io(format!("own path: {e}")))?;
    Ok(exe.parent().map(Path::to_path_buf).unwrap_or_default())
}

/// Outcome of a launch.
pub struct LaunchEnd {
    /// The world's result: of the whole run, or of the missions done when it stopped early
    /// (the world writes it when it is stopped, issue 13); `None` if it wrote none.
    pub result: Option<Box<WorldResult>>,
    /// Why the run stopped before its last mission, if it did.
    pub stop: Option<Stop>,
}

/// Why a launch stopped before its last mission.
#[derive(Debug, Clone)]
pub enum Stop {
    /// An agent died (exit 3): the message names it.
    AgentDied(String),
    /// Another failure (the world's own error: a missed deadline, …).
    Failed(String),
    /// Ctrl-C, SIGTERM or SIGHUP: every process was stopped.
    Interrupted,
}

impl Stop {
    /// What `summary.json` says in `stopped_by`.
    pub fn reason(&self) -> String {
        match self {
            Stop::AgentDied(m) | Stop::Failed(m) => m.clone(),
            Stop::Interrupted => "interrupted: every process of the run was stopped".into(),
        }
    }

    pub fn failure(&self) -> Failure {
        match self {
            Stop::AgentDied(m) => Failure::AgentDied(m.clone()),
            Stop::Failed(m) => Failure::Io(m.clone()),
            Stop::Interrupted => Failure::Interrupted(self.reason()),
        }
    }
}

impl LaunchEnd {
    /// The result of a run that went to its last mission; any early stop is the failure.
    pub fn finished(self) -> Result<WorldResult, Failure> {
        match (self.stop, self.result) {
            (None, Some(r)) => Ok(*r),
            (Some(s), _) => Err(s.failure()),
            (None, None) => Err(Failure::Io("the world wrote no result".into())),
        }
    }
}

/// How one start of a launch ended (`supervise`).
enum Ended {
    Finished(Box<WorldResult>),
    Stopped(Stop),
}

/// Files of a run whose name starts with the run's iceoryx2 prefix, below `/dev/shm` and the
/// iceoryx2 root path; removed once no process of the run is alive.
pub fn stale_files(prefix: &str) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![PathBuf::from("/dev/shm"), PathBuf::from("/tmp/iceoryx2")];
    while let Some(d) = stack.pop() {
        let Ok(rd) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in rd.flatten() {
            let p = e.path();
            let name = e.file_name().to_string_lossy().to_string();
            if name.starts_with(prefix) {
                out.push(p);
            } else if p.is_dir() && !p.is_symlink() {
                stack.push(p);
            }
        }
    }
    out
}

/// Remove the iceoryx2 files of earlier runs that have no live process left (a launcher that
/// was killed could not clean up). A run with any live node is left alone, and so is a run
/// whose newest file is younger than [`STALE_AFTER`] (it may be starting up). Returns the run
/// ids cleaned and the number of files removed.
pub const STALE_AFTER: Duration = Duration::from_secs(3);

pub fn clean_dead_runs(own: &str) -> (Vec<String>, usize) {
    let mut runs: std::collections::BTreeSet<String> = Default::default();
    for f in stale_files("iox2_") {
        let name = f
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        // iox2_<12 hex>_…: the prefix of a memas run
        let Some(rest) = name.strip_prefix("iox2_") else {
            continue;
        };
        let run: String = rest.chars().take_while(|c| *c != '_').collect();
        if run.len() == 12 && run.chars().all(|c| c.is_ascii_hexdigit()) && run != own {
            runs.insert(run);
        }
    }
    let Ok(template) = broker_config() else {
        return (Vec::new(), 0);
    };
    let mut cleaned = Vec::new();
    let mut files = 0;
    for run in runs {
        let Ok(cfg) = memas_bus::ipc::load_config(&template, &run) else {
            continue;
        };
        let nodes = memas_bus::ipc::list_nodes(&cfg, false).unwrap_or_default();
        if nodes.iter().any(|n| n.alive) {
            continue;
        }
        let prefix = memas_bus::ipc::prefix_of(&run);
        let found = stale_files(&prefix);
        let young = found.iter().any(|f| {
            std::fs::metadata(f)
                .and_then(|m| m.modified())
                .ok()
                .and_then(|t| t.elapsed().ok())
                .is_none_or(|age| age < STALE_AFTER)
        });
        if young {
            continue;
        }
        files += found.len();
        let _ = memas_bus::ipc::list_nodes(&cfg, true);
        remove_stale(&prefix);
        cleaned.push(run);
    }
    (cleaned, files)
}

pub fn remove_stale(prefix: &str) -> usize {
    let files = stale_files(prefix);
    for f in &files {
        if f.is_dir() {
            let _ = std::fs::remove_dir_all(f);
        } else {
            let _ = std::fs::remove_file(f);
        }
    }
    files.len()
}

/// Write `<dir>/config/iceoryx2.toml`: the template with the run's prefix (what `iox2` reads
/// when started from the run folder). Returns the config and the file.
pub fn write_run_config(
    dir: &Path,
    run_id: &str,
) -> Result<(memas_bus::ipc::Config, PathBuf), Failure> {
    let cfg_dir = dir.join("config");
    std::fs::create_dir_all(&cfg_dir).map_err(|e| Failure::Io(e.to_string()))?;
    let template = broker_config()?;
    let cfg = memas_bus::ipc::load_config(&template, run_id)
        .map_err(|e| Failure::Config(e.to_string()))?;
    let iox_path = cfg_dir.join("iceoryx2.toml");
    let text = memas_bus::ipc::config_toml(&cfg).map_err(|e| Failure::Io(e.to_string()))?;
    write_atomic(&iox_path, text.as_bytes()).map_err(|e| Failure::Io(e.to_string()))?;
    Ok((cfg, iox_path))
}

/// The labels of a run's processes, in node order: `world`, then every agent
/// (`navigator-0`, …, `predator-0`, …) — the names of their logs, message logs and
/// checkpoints.
pub fn process_labels(sc: &Scenario) -> Vec<String> {
    std::iter::once("world".to_string())
        .chain((0..sc.agents()).map(|i| agent_label(sc.navigators, i)))
        .collect()
}

/// The message log of process `label` in a run folder (`memas launch --record`).
pub fn log_path(dir: &Path, label: &str) -> PathBuf {
    dir.join("record").join(format!("{label}.log"))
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
) -> Result<LaunchEnd, Failure> {
    let io = |e: std::io::Error| Failure::Io(e.to_string());
    let cfg_dir = dir.join("config");
    let logs = dir.join("logs");
    std::fs::create_dir_all(&cfg_dir).map_err(io)?;
    std::fs::create_dir_all(&logs).map_err(io)?;
    if record {
        std::fs::create_dir_all(dir.join("record")).map_err(io)?;
    }
    let scenario_path = cfg_dir.join("scenario.toml");
    write_atomic(&scenario_path, sc.to_toml().as_bytes()).map_err(io)?;
    let (cleaned, files) = clean_dead_runs(run_id);
    if !cleaned.is_empty() {
        eprintln!(
            "removed {files} stale iceoryx2 files of {} dead run(s): {}",
            cleaned.len(),
            cleaned.join(", ")
        );
    }
    let (cfg, iox_path) = write_run_config(dir, run_id)?;
    let prefix = memas_bus::ipc::prefix_of(run_id);
    let bins = bin_dir()?;
    let common = |c: &mut Command, label: &str| {
        c.arg("--scenario")
            .arg(&scenario_path)
            .arg("--run-id")
            .arg(run_id)
            .arg("--iox-config")
            .arg(&iox_path);
        if record {
            c.arg("--record").arg(log_path(dir, label));
        }
    };
    // a restart appends to the logs, so the crash stays readable
    let log_file = |name: &str| {
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(logs.join(format!("{name}.log")))
    };
    let result_path = dir.join("world-result.json");
    let ckpt_dir = dir.join("ckpt");
    let every = sc.runtime.checkpoint_every;
    let labels = process_labels(sc);
    // the run's secret, which each child reads on standard input (memas_bus::auth)
    let spawn = |c: &mut Command,
                 what: &std::path::Path,
                 key: &memas_bus::auth::RunKey|
     -> Result<Child, Failure> {
        let mut child = c
            .stdin(Stdio::piped())
            .spawn()
            .map_err(|e| Failure::Io(format!("spawn {}: {e}", what.display())))?;
        hand_key(&mut child, key).map_err(|e| Failure::Io(format!("{}: {e}", what.display())))?;
        Ok(child)
    };
    // every process of the run, going on from the checkpoints of mission `resume` if given,
    // with a key of their own: a key per start, so that no frame from before a restart can be
    // replayed after it
    let spawn_all =
        |resume: Option<u64>| -> Result<(Vec<Proc>, std::process::ChildStdout), Failure> {
            let key = memas_bus::auth::RunKey::generate().map_err(Failure::Io)?;
            // a result left by an earlier start is not this start's
            match std::fs::remove_file(&result_path) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(Failure::Io(format!("{}: {e}", result_path.display())))
                }
                _ => {}
            }
            let with_ckpt = |c: &mut Command| {
                if every > 0 {
                    c.arg("--checkpoints")
                        .arg(&ckpt_dir)
                        .arg("--checkpoint-every")
                        .arg(every.to_string());
                }
                if let Some(m) = resume {
                    c.arg("--resume").arg(m.to_string());
                }
            };
            let mut procs: Vec<Proc> = Vec::new();
            // the world first: it creates every service with QoS sized for the run
            let mut wc = Command::new(bins.join("world"));
            common(&mut wc, "world");
            with_ckpt(&mut wc);
            wc.arg("--result").arg(&result_path);
            wc.stdout(Stdio::piped())
                .stderr(log_file("world").map_err(io)?);
            let mut world = spawn(&mut wc, &bins.join("world"), &key)?;
            let world_out = world.stdout.take().expect("piped");
            procs.push(Proc {
                label: "world".into(),
                role: "world",
                id: 0,
                child: world,
                exited: None,
            });
            for i in 0..sc.agents() {
                let (role, id) = if i < sc.navigators {
                    ("navigator", i)
                } else {
                    ("predator", i - sc.navigators)
                };
                let label = agent_label(sc.navigators, i);
                let mut c = Command::new(bins.join(role));
                common(&mut c, &label);
                with_ckpt(&mut c);
                c.arg("--index").arg(id.to_string());
                let f = log_file(&label).map_err(io)?;
                c.stdout(f.try_clone().map_err(io)?).stderr(f);
                let child = spawn(&mut c, &bins.join(role), &key)?;
                procs.push(Proc {
                    label,
                    role,
                    id,
                    child,
                    exited: None,
                });
            }
            Ok((procs, world_out))
        };
    let interrupted = crate::signals::interrupted();
    let mut restarts = 0u32;
    let mut resume: Option<u64> = resume_from;
    let mut pss = PssPeaks::new(1 + sc.agents());
    let (end, mut procs) = loop {
        // iceoryx2 creates the prefix's node-id counter 0666 with the prefix's first node:
        // let that node be the launcher's, and make the file owner-only before any child
        // starts (the supervisor's poll below stays as a second line)
        let _first_node = memas_bus::ipc::IpcTransport::new(
            &cfg,
            run_id,
            "launcher",
            sc.agents(),
            memas_bus::LoopTiming::default(),
            memas_bus::ipc::Membership::Observer,
        )
        .map_err(|e| Failure::Io(e.to_string()))?;
        let tight = owner_only(&prefix);
        tracing::debug!("node-id counter made owner-only before the children: {tight} file(s)");
        let (mut procs, world_out) = spawn_all(resume)?;
        let listing: Vec<serde_json::Value> = procs
            .iter()
            .map(|p| json!({"name": p.label, "role": p.role, "id": p.id, "pid": p.child.id()}))
            .collect();
        write_atomic(
            &dir.join("processes.json"),
            &serde_json::to_vec_pretty(&json!({"run_id": run_id, "prefix": prefix,
                "restarts": restarts, "processes": listing}))
            .map_err(|e| Failure::Io(e.to_string()))?,
        )
        .map_err(io)?;
        // the world's progress lines drive the bar
        let bar = on_mission.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(world_out).lines().map_while(Result::ok) {
                if let (Some(p), Some(cb)) = (parse_progress(&line), &bar) {
                    cb(&p);
                }
            }
        });
        let end = supervise(
            &mut procs,
            &mut pss,
            &interrupted,
            &prefix,
            &result_path,
            &cfg,
            &logs,
        )?;
        if let Ended::Stopped(Stop::AgentDied(why)) = &end {
            if sc.on_agent_crash == crate::scenario::CrashPolicy::Restart {
                if restarts < sc.max_restarts {
                    stop_all(&mut procs);
                    let _ = memas_bus::ipc::list_nodes(&cfg, true);
                    remove_stale(&prefix);
                    resume = latest_checkpoint(&ckpt_dir, &labels);
                    restarts += 1;
                    eprintln!(
                        "{why}: restarting every process from {} (restart {restarts} of at most {})",
                        resume.map_or("the start".to_string(), |m| format!("the checkpoint of mission {m}")),
                        sc.max_restarts
                    );
                    continue;
                }
                let msg = format!(
                    "{why}; no restart left (max_restarts = {})",
                    sc.max_restarts
                );
                break (Ended::Stopped(Stop::AgentDied(msg)), procs);
            }
        }
        break (end, procs);
    };
    stop_all(&mut procs);
    let statuses: Vec<serde_json::Value> = procs
        .iter()
        .zip(&pss.each)
        .map(|(p, peak)| {
            json!({"name": p.label, "role": p.role, "id": p.id, "pid": p.child.id(),
                   "exit": p.exited.map(describe_status), "peak_pss_kib": peak})
        })
        .collect();
    let _ = write_atomic(
        &dir.join("processes.json"),
        &serde_json::to_vec_pretty(&json!({"run_id": run_id, "prefix": prefix,
            "restarts": restarts, "peak_pss_total_kib": pss.total, "processes": statuses,
            "stopped_by": match &end { Ended::Stopped(s) => Some(s.reason()), Ended::Finished(_) => None }}))
        .unwrap_or_default(),
    );
    let _ = memas_bus::ipc::list_nodes(&cfg, true);
    let removed = remove_stale(&prefix);
    if removed > 0 {
        tracing::debug!("removed {removed} stale iceoryx2 files of {prefix}");
    }
    Ok(match end {
        Ended::Finished(r) => LaunchEnd {
            result: Some(r),
            stop: None,
        },
        // the world wrote what it had done when it was stopped (stop_all waited for it)
        Ended::Stopped(stop) => LaunchEnd {
            result: read_result(&result_path).ok().map(Box::new),
            stop: Some(stop),
        },
    })
}

fn read_result(path: &Path) -> Result<WorldResult, Failure> {
    let bytes = std::fs::read(path).map_err(|e| Failure::Io(format!("{}: {e}", path.display())))?;
    serde_json::from_slice(&bytes).map_err(|e| Failure::Io(format!("{}: {e}", path.display())))
}

/// Watch the processes of one start of a launch until the run ends, a process dies, or
/// Ctrl-C; samples memory and tightens file modes on the way.
#[allow(clippy::too_many_arguments)]
fn supervise(
    procs: &mut [Proc],
    pss: &mut PssPeaks,
    interrupted: &std::sync::atomic::AtomicBool,
    prefix: &str,
    result_path: &Path,
    cfg: &memas_bus::ipc::Config,
    logs: &Path,
) -> Result<Ended, Failure> {
    let mut tightened = false;
    loop {
        std::thread::sleep(Duration::from_millis(20));
        pss.sample(procs);
        if !tightened {
            tightened = owner_only(prefix) > 0;
        }
        if interrupted.load(Ordering::Relaxed) {
            return Ok(Ended::Stopped(Stop::Interrupted));
        }
        reap(procs);
        let world_st = procs[0].exited;
        // an agent that died before the world finished
        if let Some(dead) = procs[1..]
            .iter()
            .find(|p| p.exited.is_some_and(|s| !s.success()))
        {
            let st = dead.exited.expect("exited");
            // its own last words, when it said why (a deadline names whom it waited for)
            let why = last_line(&logs.join(format!("{}.log", dead.label)));
            let why = if why.starts_with("error:") {
                format!(" ({why})")
            } else {
                String::new()
            };
            return Ok(Ended::Stopped(Stop::AgentDied(format!(
                "{} {} (pid {}) died: {}{why}",
                dead.role,
                dead.id,
                dead.child.id(),
                describe_status(st)
            ))));
        }
        match world_st {
            Some(st) if st.success() => {
                // wait for the agents to read the shutdown
                let t0 = Instant::now();
                while procs[1..].iter().any(|p| p.exited.is_none())
                    && t0.elapsed() < Duration::from_secs(10)
                {
                    reap(procs);
                    std::thread::sleep(Duration::from_millis(10));
                }
                let r = read_result(result_path)?;
                return Ok(Ended::Finished(Box::new(r)));
            }
            Some(st) => {
                // the world failed (a missed deadline, or it was killed): find out whether a
                // process of the run died
                let mut dead: Vec<String> = memas_bus::ipc::list_nodes(cfg, false)
                    .unwrap_or_default()
                    .into_iter()
                    .filter(|n| !n.alive)
                    .map(|n| format!("{} (pid {})", n.name, n.pid.unwrap_or(0)))
                    .collect();
                use std::os::unix::process::ExitStatusExt;
                if st.signal().is_some() && dead.is_empty() {
                    dead.push(format!("world (pid {})", procs[0].child.id()));
                }
                let last = last_line(&logs.join("world.log"));
                if dead.is_empty() {
                    return Ok(Ended::Stopped(Stop::Failed(format!(
                        "world exited with {}: {last}",
                        describe_status(st)
                    ))));
                }
                return Ok(Ended::Stopped(Stop::AgentDied(format!(
                    "dead: {} ({last})",
                    dead.join(", ")
                ))));
            }
            None => {}
        }
    }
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

/// Stop whatever still runs (SIGTERM, then SIGKILL after 3 s) and reap everything.
fn stop_all(procs: &mut [Proc]) {
    for p in procs.iter_mut() {
        if p.exited.is_none() {
            memas_bus::process::terminate(p.child.id());
        }
    }
    let t0 = Instant::now();
    for p in procs.iter_mut() {
        while p.exited.is_none() {
            match p.child.try_wait() {
                Ok(Some(st)) => p.exited = Some(st),
                Ok(None) if t0.elapsed() > Duration::from_secs(3) => {
                    let _ = p.child.kill();
                    p.exited = p.child.wait().ok();
                }
                Ok(None) => std::thread::sleep(Duration::from_millis(10)),
                Err(_) => break,
            }
        }
    }
}

/// The newest mission for which every process of the run (`labels`) has a checkpoint in
/// `dir`: a crash between two processes' writes leaves an incomplete newest set.
pub fn latest_checkpoint(dir: &Path, labels: &[String]) -> Option<u64> {
    let mut common = memas_bus::files::checkpoint_missions(dir, &labels[0]);
    for l in &labels[1..] {
        let m = memas_bus::files::checkpoint_missions(dir, l);
        common.retain(|x| m.contains(x));
    }
    common.into_iter().next_back()
}

/// Make the run's iceoryx2 node-id counter (`<prefix>…global_mgmt` in /dev/shm) owner-only.
/// iceoryx2 0.10 creates it 0666, explicitly (a umask does not change it); every other file
/// of the run it makes 0600 or 0400. Returns how many files were found (0 until the world
/// has created it).
pub fn owner_only(prefix: &str) -> usize {
    use std::os::unix::fs::PermissionsExt;
    let Ok(rd) = std::fs::read_dir("/dev/shm") else {
        return 0;
    };
    let mut found = 0;
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        if name.starts_with(prefix) && name.ends_with("global_mgmt") {
            found += 1;
            let _ = std::fs::set_permissions(e.path(), std::fs::Permissions::from_mode(0o600));
        }
    }
    found
}

/// Peaks of the processes' proportional set sizes, sampled about once a second.
struct PssPeaks {
    each: Vec<u64>,
    total: u64,
    last: Option<Instant>,
}

impl PssPeaks {
    fn new(n: usize) -> PssPeaks {
        PssPeaks {
            each: vec![0; n],
            total: 0,
            last: None,
        }
    }

    fn sample(&mut self, procs: &[Proc]) {
        if self
            .last
            .is_some_and(|t| t.elapsed() < Duration::from_secs(1))
        {
            return;
        }
        self.last = Some(Instant::now());
        let mut sum = 0;
        for (p, peak) in procs.iter().zip(self.each.iter_mut()) {
            if p.exited.is_none() {
                let v = memas_bus::process::pss_kib(p.child.id() as u64).unwrap_or(0);
                *peak = (*peak).max(v);
                sum += v;
            }
        }
        self.total = self.total.max(sum);
    }
}

/// Record the exit status of every child that has exited (reaping it).
fn reap(procs: &mut [Proc]) {
    for p in procs.iter_mut().filter(|p| p.exited.is_none()) {
        if let Ok(Some(st)) = p.child.try_wait() {
            p.exited = Some(st);
        }
    }
}

fn describe_status(st: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (st.code(), st.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "unknown status".into(),
    }
}

/// The last non-empty line of the file at `p` (a process's log), or "".
pub(crate) fn last_line(p: &Path) -> String {
    std::fs::read_to_string(p)
        .ok()
        .and_then(|s| {
            s.lines()
                .rev()
                .find(|l| !l.trim().is_empty())
                .map(str::to_string)
        })
        .unwrap_or_default()
}

/// The iceoryx2 config template: `broker-config/iceoryx2.toml` of the source tree, or next to
/// the binaries, or `$MEMAS_BROKER_CONFIG`.
pub fn broker_config() -> Result<PathBuf, Failure> {
    if let Ok(p) = std::env::var("MEMAS_BROKER_CONFIG") {
        return Ok(PathBuf::from(p));
    }
    let mut candidates = vec![PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../broker-config/iceoryx2.toml"
    ))];
    if let Ok(b) = bin_dir() {
        candidates.push(b.join("broker-config/iceoryx2.toml"));
    }
    candidates.push(PathBuf::from("broker-config/iceoryx2.toml"));
    candidates.into_iter().find(|p| p.exists()).ok_or_else(|| {
        Failure::Config("broker-config/iceoryx2.toml not found (set MEMAS_BROKER_CONFIG)".into())
    })
}

/// Write the run key to `child`'s standard input and close it: the child reads it to the end
/// (memas_bus::auth::RunKey::read_from).
pub fn hand_key(child: &mut Child, key: &memas_bus::auth::RunKey) -> std::io::Result<()> {
    use std::io::Write;
    let mut stdin = child
        .stdin
        .take()
        .ok_or_else(|| std::io::Error::other("the child's standard input is not a pipe"))?;
    stdin.write_all(format!("{}\n", key.to_hex()).as_bytes())
}
