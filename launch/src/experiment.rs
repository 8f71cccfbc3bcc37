//! `memas experiment NAME`: the paper's experiments over many seeds, multi-process by default
//! (`--in-process` for the in-memory transport), seeds in parallel, resumable: every (method,
//! seed) run keeps its result under `runs/<method>/seed-<k>/`, and a finished run is not
//! repeated when the command is run again with the same `--out`.
//!
//! `fig4` (the seed's §5.3): six TD-FALCON navigators on the 12 × 12 field with 6 mines and no
//! predators learn alone (conventional MAS), with Advice Exchange, with Parallel Transfer
//! Learning, or with MeMAS.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use memas_world::process::WorldResult;
use serde_json::{json, Value};

use crate::live::{self, blocks, LaunchEnd};
use crate::output::write_atomic;
use crate::plot::{write_chart, Chart, Series};
use crate::progress::Progress;
use crate::scenario::{resolve, Scenario};
use crate::stats::summarize;
use crate::Failure;

/// One method of an experiment: a name and the scenario overrides that make it.
#[derive(Debug, Clone)]
pub struct Method {
    pub name: &'static str,
    pub label: &'static str,
    pub set: Vec<String>,
}

/// An experiment: its methods and base overrides.
#[derive(Debug, Clone)]
pub struct Experiment {
    pub name: &'static str,
    pub title: &'static str,
    pub base: Vec<String>,
    pub methods: Vec<Method>,
}

/// The experiments this build knows.
pub fn by_name(name: &str) -> Result<Experiment, Failure> {
    match name {
        "fig4" => Ok(Experiment {
            name: "fig4",
            title: "Fig. 4: six navigators, 12×12, 6 mines, no predators",
            base: vec![
                "name=\"fig4\"".into(),
                "navigators=6".into(),
                "predators=0".into(),
                "field.size=12".into(),
                "field.mines=6".into(),
            ],
            methods: [
                ("conv", "Conventional MAS", "none"),
                ("ae", "AE", "ae"),
                ("ptl", "PTL", "ptl"),
                ("memas", "MeMAS", "memas"),
            ]
            .into_iter()
            .map(|(name, label, social)| Method {
                name,
                label,
                set: vec![format!("navigator.social={social}")],
            })
            .collect(),
        }),
        "fig5" | "table2" | "table3" | "fig6" | "fig7" | "scaling" => Err(Failure::Config(format!(
            "experiment {name}: not built yet (it needs the pre-trained predators and behaviour prediction of issue 5, or the scaling work of issue 6)"
        ))),
        other => Err(Failure::Config(format!(
            "experiment: unknown experiment '{other}' (fig4, fig5, table2, table3, fig6, fig7, scaling)"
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
}

/// One finished (method, seed) run.
struct RunDone {
    method: usize,
    seed: u64,
    result: WorldResult,
    /// The run's own wall time (recorded when it ran, also when resumed).
    wall_s: f64,
    resumed: bool,
}

fn run_dir(out: &Path, m: &Method, seed: u64) -> PathBuf {
    out.join("runs").join(m.name).join(format!("seed-{seed}"))
}

fn scenario_for(e: &Experiment, m: &Method, o: &Options, seed: u64) -> Result<Scenario, Failure> {
    let mut set = e.base.clone();
    set.extend(m.set.iter().cloned());
    set.extend(o.set.iter().cloned());
    set.push(format!("seed={seed}"));
    set.push(format!("missions={}", o.missions));
    resolve(None, &set)
}

/// A run already finished under `dir` with this scenario (resumption), if any.
fn finished(dir: &Path, sc: &Scenario) -> Option<(WorldResult, f64)> {
    let done: Value = serde_json::from_slice(&std::fs::read(dir.join("done.json")).ok()?).ok()?;
    if done["scenario"] != Value::String(sc.to_toml()) {
        return None;
    }
    let r: WorldResult =
        serde_json::from_slice(&std::fs::read(dir.join("world-result.json")).ok()?).ok()?;
    Some((r, done["wall_s"].as_f64().unwrap_or(0.0)))
}

fn run_one(
    sc: &Scenario,
    dir: &Path,
    in_process: bool,
    on: live::OnMission,
) -> Result<(WorldResult, f64), Failure> {
    std::fs::create_dir_all(dir).map_err(|e| Failure::Io(e.to_string()))?;
    let t0 = Instant::now();
    let run_id = live::new_run_id();
    let r = if in_process {
        let id =
            memas_bus::process::parse_run_id(&run_id).map_err(|e| Failure::Io(e.to_string()))?;
        let r = live::run_in_process(sc, id, Some(on))?;
        let bytes = serde_json::to_vec(&r).map_err(|e| Failure::Io(e.to_string()))?;
        write_atomic(&dir.join("world-result.json"), &bytes)
            .map_err(|e| Failure::Io(e.to_string()))?;
        r
    } else {
        match live::launch(sc, dir, &run_id, Some(on))? {
            LaunchEnd::Finished(r) => r,
            LaunchEnd::AgentDied(m) => return Err(Failure::AgentDied(m)),
            LaunchEnd::Failed(m) => return Err(Failure::Io(m)),
            LaunchEnd::Interrupted => return Err(Failure::Interrupted("interrupted".into())),
        }
    };
    let wall = t0.elapsed().as_secs_f64();
    let done = json!({"scenario": sc.to_toml(), "wall_s": wall, "transport": if in_process { "in-process" } else { "multi-process" }});
    write_atomic(&dir.join("done.json"), done.to_string().as_bytes())
        .map_err(|e| Failure::Io(e.to_string()))?;
    Ok((r, wall))
}

/// Run (or resume) experiment `e`; write its outputs; return the summary.
pub fn run(e: &Experiment, o: &Options) -> Result<Value, Failure> {
    std::fs::create_dir_all(&o.out).map_err(|e| Failure::Io(e.to_string()))?;
    let seeds: Vec<u64> = (0..o.seeds).map(|k| o.first_seed + k).collect();
    let tasks: Vec<(usize, u64)> = (0..e.methods.len())
        .flat_map(|m| seeds.iter().map(move |&s| (m, s)))
        .collect();
    let total = tasks.len() as u64 * o.missions;
    let progress = Progress::new(total, &format!("experiment {}", e.name));
    let bar = progress.handle();
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<RunDone>> = Mutex::new(Vec::new());
    let failure: Mutex<Option<Failure>> = Mutex::new(None);
    let resumed = AtomicUsize::new(0);
    let t0 = Instant::now();
    std::thread::scope(|s| {
        for _ in 0..o.jobs.max(1).min(tasks.len().max(1)) {
            s.spawn(|| loop {
                if failure.lock().unwrap().is_some() {
                    break;
                }
                let k = next.fetch_add(1, Ordering::Relaxed);
                let Some(&(mi, seed)) = tasks.get(k) else {
                    break;
                };
                let m = &e.methods[mi];
                let out = (|| -> Result<RunDone, Failure> {
                    let sc = scenario_for(e, m, o, seed)?;
                    let dir = run_dir(&o.out, m, seed);
                    let (result, wall_s, was_resumed) = match finished(&dir, &sc) {
                        Some((r, w)) => {
                            resumed.fetch_add(1, Ordering::Relaxed);
                            bar.inc(o.missions);
                            (r, w, true)
                        }
                        None => {
                            let b = bar.clone();
                            let on: live::OnMission = Arc::new(move |_, _| b.inc(1));
                            let (r, w) = run_one(&sc, &dir, o.in_process, on)?;
                            (r, w, false)
                        }
                    };
                    Ok(RunDone {
                        method: mi,
                        seed,
                        result,
                        wall_s,
                        resumed: was_resumed,
                    })
                })();
                match out {
                    Ok(r) => {
                        let last = blocks(&r.result.results).last().map_or(0.0, |(_, v)| v[0]);
                        progress.note(&format!("{} seed {}: {:.1} %", m.name, r.seed, last));
                        results.lock().unwrap().push(r);
                    }
                    Err(err) => {
                        *failure.lock().unwrap() = Some(err);
                        break;
                    }
                }
            });
        }
    });
    progress.finish();
    if let Some(f) = failure.into_inner().unwrap() {
        return Err(f);
    }
    let mut rs = results.into_inner().unwrap();
    rs.sort_by_key(|r| (r.method, r.seed));
    let n_resumed = resumed.load(Ordering::Relaxed);
    if n_resumed > 0 {
        eprintln!(
            "resumed {n_resumed} finished run(s) from {}",
            o.out.display()
        );
    }
    write_outputs(e, o, &rs, t0.elapsed().as_secs_f64())
}

fn write_outputs(
    e: &Experiment,
    o: &Options,
    rs: &[RunDone],
    wall_s: f64,
) -> Result<Value, Failure> {
    let io = |err: std::io::Error| Failure::Io(err.to_string());
    let mut by_method = serde_json::Map::new();
    let mut series = Vec::new();
    let mut csv = String::from("method,seed,block_end,success,collision,captured,mine,timeout\n");
    let mut digest = memas_world::digest::RunDigest::new();
    let mut steps = 0u64;
    let mut rows = Vec::new();
    for (mi, m) in e.methods.iter().enumerate() {
        let mine: Vec<&RunDone> = rs.iter().filter(|r| r.method == mi).collect();
        let per_seed: Vec<Vec<(usize, [f64; 5])>> =
            mine.iter().map(|r| blocks(&r.result.results)).collect();
        for (r, b) in mine.iter().zip(&per_seed) {
            digest.absorb_bytes(m.name.as_bytes(), r.result.digest.as_bytes());
            steps += r.result.steps;
            for (end, v) in b {
                csv.push_str(&format!(
                    "{},{},{end},{:.4},{:.4},{:.4},{:.4},{:.4}\n",
                    m.name, r.seed, v[0], v[1], v[2], v[3], v[4]
                ));
            }
        }
        let nb = per_seed.iter().map(|b| b.len()).min().unwrap_or(0);
        let stat =
            |k: usize, b: usize| summarize(&per_seed.iter().map(|s| s[b].1[k]).collect::<Vec<_>>());
        let sr: Vec<_> = (0..nb).map(|b| stat(0, b)).collect();
        let x: Vec<f64> = (0..nb).map(|b| per_seed[0][b].0 as f64).collect();
        series.push(Series {
            name: m.label.into(),
            x: x.clone(),
            mean: sr.iter().map(|s| s.mean).collect(),
            lo: sr.iter().map(|s| (s.mean - s.ci95).max(0.0)).collect(),
            hi: sr.iter().map(|s| (s.mean + s.ci95).min(100.0)).collect(),
        });
        let last = nb.saturating_sub(1);
        let final_sr = sr.last().copied();
        let outcome = |k: usize| if nb > 0 { stat(k, last).mean } else { f64::NAN };
        let sum_over = |f: &dyn Fn(&memas_bus::messages::Report) -> u64| -> f64 {
            let per_run: Vec<f64> = mine
                .iter()
                .map(|r| {
                    r.result.reports.iter().flatten().map(f).sum::<u64>() as f64
                        / r.result.missions.max(1) as f64
                })
                .collect();
            summarize(&per_run).mean
        };
        let demos = sum_over(&|x| x.demos_received);
        let tuples = sum_over(&|x| x.tuples_merged);
        let codes = summarize(
            &mine
                .iter()
                .map(|r| {
                    let navs: Vec<f64> = r
                        .result
                        .reports
                        .iter()
                        .flatten()
                        .map(|x| x.codes as f64)
                        .collect();
                    navs.iter().sum::<f64>() / navs.len().max(1) as f64
                })
                .collect::<Vec<_>>(),
        )
        .mean;
        let wall = summarize(&mine.iter().map(|r| r.wall_s).collect::<Vec<_>>()).mean;
        by_method.insert(
            m.name.into(),
            json!({
                "label": m.label,
                "block_end": x,
                "success_rate_by_block": sr.iter().map(|s| s.mean).collect::<Vec<_>>(),
                "ci95_by_block": sr.iter().map(|s| s.ci95).collect::<Vec<_>>(),
                "final_success_rate": final_sr.map(|s| s.mean),
                "ci95": final_sr.map(|s| s.ci95),
                "final_collision": outcome(1),
                "final_captured": outcome(2),
                "final_mine": outcome(3),
                "final_timeout": outcome(4),
                "demonstrations_per_mission": demos,
                "tuples_merged_per_mission": tuples,
                "f2_nodes": codes,
                "wall_s_per_run": wall,
                "seeds": mine.iter().map(|r| r.seed).collect::<Vec<_>>(),
                "digests": mine.iter().map(|r| r.result.digest.clone()).collect::<Vec<_>>(),
            }),
        );
        rows.push((
            m,
            final_sr,
            outcome(1),
            outcome(3),
            outcome(4),
            demos,
            tuples,
            wall,
        ));
    }
    let pick = |k: &str| {
        Value::Object(
            by_method
                .iter()
                .map(|(n, v)| (n.clone(), v[k].clone()))
                .collect(),
        )
    };
    let summary = json!({
        "experiment": e.name,
        "transport": if o.in_process { "in-process" } else { "multi-process" },
        "seeds": (0..o.seeds).map(|k| o.first_seed + k).collect::<Vec<_>>(),
        "missions": o.missions,
        "config": {"base": e.base, "set": o.set, "methods": e.methods.iter().map(|m| json!({"name": m.name, "set": m.set})).collect::<Vec<_>>()},
        "success_rate_by_block": pick("success_rate_by_block"),
        "final_success_rate": pick("final_success_rate"),
        "ci95": pick("ci95"),
        "f2_nodes": pick("f2_nodes"),
        "methods": by_method,
        "steps": steps,
        "digest": digest.finish_hex(),
        "wall_s": wall_s,
        "runs_wall_s_total": rs.iter().map(|r| r.wall_s).sum::<f64>(),
        "resumed_runs": rs.iter().filter(|r| r.resumed).count(),
    });
    write_atomic(
        &o.out.join("summary.json"),
        &serde_json::to_vec_pretty(&summary).map_err(|e| Failure::Io(e.to_string()))?,
    )
    .map_err(io)?;
    write_atomic(&o.out.join("blocks.csv"), csv.as_bytes()).map_err(io)?;
    let mut md = format!(
        "# {}\n\n{} seeds × {} missions per method, {} transport; the runs took {:.0} s of wall time added up ({} resumed from an earlier invocation, this one took {:.0} s).\n\n| method | final success % (± 95 % CI) | collision % | mine % | timeout % | demonstrations / mission | tuples merged / mission | wall s / run |\n|---|---|---|---|---|---|---|---|\n",
        e.title,
        o.seeds,
        o.missions,
        if o.in_process { "in-process" } else { "multi-process" },
        rs.iter().map(|r| r.wall_s).sum::<f64>(),
        rs.iter().filter(|r| r.resumed).count(),
        wall_s
    );
    for (m, f, col, mine, to, demos, tuples, wall) in rows {
        md.push_str(&format!(
            "| {} | {} | {:.1} | {:.1} | {:.1} | {:.2} | {:.2} | {:.1} |\n",
            m.label,
            f.map_or("-".into(), |s| format!("{:.1} ± {:.1}", s.mean, s.ci95)),
            col,
            mine,
            to,
            demos,
            tuples,
            wall
        ));
    }
    md.push_str(&format!("\nSuccess rate per {} missions, mean over the navigators and seeds; the interval is the 95 % interval of the mean over seeds (Student t).\n\n![{}]({}.png)\n", live::BLOCK, e.name, e.name));
    write_atomic(&o.out.join("report.md"), md.as_bytes()).map_err(io)?;
    let chart = Chart {
        title: format!("{} ({} seeds)", e.title, o.seeds),
        x_label: "missions".into(),
        y_label: format!(
            "success rate per {} missions (%), mean ± 95 % CI",
            live::BLOCK
        ),
        y_range: (0.0, 100.0),
        series,
    };
    if let Err(err) = write_chart(&o.out, e.name, &chart) {
        eprintln!("warning: plot not written: {err}");
    }
    Ok(summary)
}
