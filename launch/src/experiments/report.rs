//! What `memas experiment` writes from its finished runs: `summary.json` (per method the
//! success curve with its intervals, the outcomes, the prediction figures and accuracy, the
//! digests), `blocks.csv`, `report.md` and the plots.

use memas_world::process::WorldResult;
use serde_json::{json, Value};

use crate::experiments::evidence::{figures, Costs, Evidence, Figure};
use crate::experiments::experiment::{switch_mission, Experiment, Method, Options, RunDone};
use crate::experiments::predators::PredatorSet;
use crate::report::blocks::blocks;
use crate::report::outputs::Outputs;
use crate::report::plot::{Chart, Series};
use crate::report::stats::{summarize, Summary};
use crate::Failure;

mod markdown;
mod paired;

use markdown::report_md;

/// Per seed, per block: (block end, outcome percentages).
type SeedBlocks = Vec<Vec<(usize, [f64; 5])>>;

/// The per-mission results of the navigators a method reports.
fn method_results(m: &Method, r: &WorldResult) -> Vec<Vec<memas_world::NavigatorResult>> {
    match &m.navigators {
        None => r.results.clone(),
        Some(ks) => r
            .results
            .iter()
            .map(|mission| ks.iter().filter_map(|&k| mission.get(k).copied()).collect())
            .collect(),
    }
}

/// Mean, over seeds, of a per-navigator report field (Table 3's MT, PN, PT).
fn per_navigator(
    runs: &[&RunDone],
    navigators: &[usize],
    f: &dyn Fn(&memas_bus::messages::Report) -> f64,
) -> Vec<f64> {
    navigators
        .iter()
        .map(|&k| {
            let v: Vec<f64> = runs
                .iter()
                .filter_map(|r| r.result.reports.get(k).and_then(|x| x.as_ref()).map(f))
                .collect();
            summarize(&v).mean
        })
        .collect()
}

/// One method's figures over its seeds: what its `summary.json` entry, its row of
/// `report.md`'s table and its curve are made of.
struct MethodFigures<'a> {
    m: &'a Method,
    /// The method's runs, one per seed (none for a derived method, `combine`).
    mine: Vec<&'a RunDone>,
    per_seed: SeedBlocks,
    /// Block ends, and the success rate's summary over seeds at each.
    x: Vec<f64>,
    sr: Vec<Summary>,
    final_sr: Option<Summary>,
    /// Learning speed: each seed's success rate averaged over all its blocks.
    mean_sr: Option<Summary>,
    /// The last block's collision, captured, mine and timeout shares (NaN without blocks).
    outcomes: [f64; 4],
    demos: f64,
    tuples: f64,
    /// The navigators' own learning steps a mission, all navigators together (an action's
    /// outcome is learnt once: the steps they took), beside what they were given (`demos`,
    /// `tuples`): the experience each method learns from.
    own_steps: f64,
    codes: f64,
    wall: f64,
    prediction: Option<Prediction>,
    accuracy: Option<Value>,
}

/// Table 3's figures per navigator, mean over seeds.
struct Prediction {
    navigators: Vec<usize>,
    mt: Vec<f64>,
    pn: Vec<f64>,
    pt: Vec<f64>,
    hit: Vec<f64>,
    /// MT, PN and PT per seed (in the order of `seeds`), for the claims' intervals.
    by_seed: Costs<Vec<Vec<Figure>>>,
}

pub(crate) fn write_outputs(
    e: &Experiment,
    o: &Options,
    rs: &[RunDone],
    sets: &[PredatorSet],
    wall_s: f64,
) -> Result<Value, Failure> {
    let mut digest = memas_world::digest::RunDigest::new();
    // the predators are part of the result: their training and recording runs enter the digest
    let predators = predator_rows(sets, &mut digest);
    let mut steps = 0u64;
    for (ri, run) in e.runs.iter().enumerate() {
        for r in rs.iter().filter(|r| r.run == ri) {
            digest.absorb_bytes(run.name.as_bytes(), r.result.digest.as_bytes());
            steps += r.result.steps;
        }
    }
    let mut per_method: std::collections::HashMap<&str, SeedBlocks> = Default::default();
    let mut figures = Vec::new();
    for m in &e.methods {
        let ri = e.runs.iter().position(|r| r.name == m.run);
        let mine: Vec<&RunDone> = rs.iter().filter(|r| Some(r.run) == ri).collect();
        let per_seed = seed_blocks(o.block(), m, &mine, &per_method);
        per_method.insert(m.name.as_str(), per_seed.clone());
        figures.push(method_figures(m, mine, per_seed, o));
    }
    let by_method: serde_json::Map<String, Value> = figures
        .iter()
        .map(|f| (f.m.name.clone(), f.json()))
        .collect();
    let accuracy_rows: Vec<(&str, Value)> = figures
        .iter()
        .filter_map(|f| Some((f.m.label.as_str(), f.accuracy.clone()?)))
        .collect();
    let drift = e
        .switch
        .then(|| crate::experiments::opponents::drift_json(&by_method, switch_mission(o)));
    let pairs = paired::pairs(&e.compare, &figures);
    let mut md = report_md(
        e,
        o,
        rs,
        wall_s,
        &figures,
        &predators,
        &accuracy_rows,
        &drift,
    );
    md.push_str(&paired::markdown(&pairs));
    let series: Vec<Series> = figures.iter().map(MethodFigures::series).collect();
    let csv = blocks_csv(&figures, o);
    let mut summary = summary_json(e, o, rs, by_method, steps, digest, wall_s, predators, drift);
    summary["paired"] = paired::json(&pairs);
    let outputs = Outputs::new(summary)
        .file("blocks.csv", csv)
        .file("report.md", md);
    with_charts(outputs, e, o, series, &accuracy_rows).write(&o.out)
}

/// Each predator set's row (its training and recording runs), their digests absorbed.
fn predator_rows(sets: &[PredatorSet], digest: &mut memas_world::digest::RunDigest) -> Vec<Value> {
    let mut rows = Vec::new();
    for p in sets {
        let s = &p.summary;
        for phase in ["train", "record"] {
            digest.absorb_bytes(
                phase.as_bytes(),
                s[phase]["digest"].as_str().unwrap_or("").as_bytes(),
            );
        }
        rows.push(json!({
            "seed": s["seed"],
            "predator_f2_nodes": s["predator_f2_nodes"],
            "instances": s["instances"],
            "train_captured": s["train"]["final_captured"],
            "train_navigator_success": s["train"]["final_navigator_success"],
            "record_captured": s["record"]["final_captured"],
            "train_digest": s["train"]["digest"],
            "record_digest": s["record"]["digest"],
        }));
    }
    rows
}

/// A method's blocks per seed: its runs' own, or the mean of the methods it combines.
fn seed_blocks(
    block: u64,
    m: &Method,
    mine: &[&RunDone],
    per_method: &std::collections::HashMap<&str, SeedBlocks>,
) -> SeedBlocks {
    if m.combine.is_empty() {
        return mine
            .iter()
            .map(|r| blocks(&method_results(m, &r.result), block))
            .collect();
    }
    let parts: Vec<&SeedBlocks> = m
        .combine
        .iter()
        .filter_map(|c| per_method.get(c.as_str()))
        .collect();
    let n_seeds = parts.iter().map(|p| p.len()).min().unwrap_or(0);
    (0..n_seeds)
        .map(|k| {
            let nb = parts.iter().map(|p| p[k].len()).min().unwrap_or(0);
            (0..nb)
                .map(|b| {
                    let mut v = [0.0; 5];
                    for p in &parts {
                        for (j, x) in p[k][b].1.iter().enumerate() {
                            v[j] += x / parts.len() as f64;
                        }
                    }
                    (parts[0][k][b].0, v)
                })
                .collect()
        })
        .collect()
}

/// `blocks.csv`: every method's blocks, seed by seed.
fn blocks_csv(figures: &[MethodFigures], o: &Options) -> String {
    let mut csv = String::from("method,seed,block_end,success,collision,captured,mine,timeout\n");
    for f in figures {
        for (k, b) in f.per_seed.iter().enumerate() {
            let seed = f.mine.get(k).map_or(o.first_seed + k as u64, |r| r.seed);
            for (end, v) in b {
                csv.push_str(&format!(
                    "{},{},{end},{:.4},{:.4},{:.4},{:.4},{:.4}\n",
                    f.m.name, seed, v[0], v[1], v[2], v[3], v[4]
                ));
            }
        }
    }
    csv
}

/// Table 3's figures of a method's navigators, when they predicted.
fn prediction_figures(mine: &[&RunDone], navigators: &[usize]) -> Option<Prediction> {
    if !mine
        .iter()
        .any(|r| r.result.reports.iter().flatten().any(|x| x.predictions > 0))
    {
        return None;
    }
    type Field<'f> = &'f dyn Fn(&memas_bus::messages::Report) -> f64;
    let by_seed = |f: Field| -> Vec<Vec<Figure>> {
        mine.iter()
            .map(|r| figures(&per_navigator(&[*r], navigators, f)))
            .collect()
    };
    Some(Prediction {
        navigators: navigators.to_vec(),
        mt: per_navigator(mine, navigators, &|x| x.train_s),
        pn: per_navigator(mine, navigators, &|x| x.predictions as f64),
        pt: per_navigator(mine, navigators, &|x| x.prediction_s),
        hit: per_navigator(mine, navigators, &|x| {
            x.prediction_hits as f64 / (x.prediction_hits + x.prediction_misses).max(1) as f64
        }),
        by_seed: Costs {
            mt_s: by_seed(&|x| x.train_s),
            pn: by_seed(&|x| x.predictions as f64),
            pt_s: by_seed(&|x| x.prediction_s),
            hit_rate: None,
        },
    })
}

/// A method's figures from its runs and its blocks per seed.
fn method_figures<'a>(
    m: &'a Method,
    mine: Vec<&'a RunDone>,
    per_seed: SeedBlocks,
    o: &Options,
) -> MethodFigures<'a> {
    let navs: Vec<usize> = m.navigators.clone().unwrap_or_else(|| {
        (0..mine
            .first()
            .map_or(0, |r| r.result.results.first().map_or(0, |x| x.len())))
            .collect()
    });
    let nb = per_seed.iter().map(|b| b.len()).min().unwrap_or(0);
    let stat =
        |k: usize, b: usize| summarize(&per_seed.iter().map(|s| s[b].1[k]).collect::<Vec<_>>());
    let sr: Vec<_> = (0..nb).map(|b| stat(0, b)).collect();
    let x: Vec<f64> = (0..nb).map(|b| per_seed[0][b].0 as f64).collect();
    let last = nb.saturating_sub(1);
    let mean_sr = (nb > 0).then(|| {
        summarize(
            &per_seed
                .iter()
                .map(|s| s[..nb].iter().map(|b| b.1[0]).sum::<f64>() / nb as f64)
                .collect::<Vec<_>>(),
        )
    });
    let outcome = |k: usize| if nb > 0 { stat(k, last).mean } else { f64::NAN };
    // the method's own navigators' reports (a method may be some navigators of a run)
    let reports = |r: &'a RunDone| {
        navs.iter()
            .filter_map(|&k| r.result.reports.get(k)?.as_ref())
    };
    let per_mission = |f: &dyn Fn(&memas_bus::messages::Report) -> u64| -> f64 {
        let per_run: Vec<f64> = mine
            .iter()
            .map(|r| reports(r).map(f).sum::<u64>() as f64 / r.result.missions.max(1) as f64)
            .collect();
        summarize(&per_run).mean
    };
    let codes = mine
        .iter()
        .map(|r| {
            let codes: Vec<f64> = reports(r).map(|x| x.codes as f64).collect();
            codes.iter().sum::<f64>() / codes.len().max(1) as f64
        })
        .collect::<Vec<_>>();
    let accuracy: Vec<crate::report::accuracy::RunAccuracy> = mine
        .iter()
        .map(|r| crate::report::accuracy::RunAccuracy::of(&r.result, &navs, &r.models))
        .collect();
    let accuracy = (m.combine.is_empty() && accuracy.iter().any(|a| a.any())).then(|| {
        crate::report::accuracy::method_json(&accuracy, o.block() as usize, o.missions as usize / 3)
    });
    MethodFigures {
        m,
        final_sr: sr.last().copied(),
        mean_sr,
        outcomes: [outcome(1), outcome(2), outcome(3), outcome(4)],
        demos: per_mission(&|x| x.demos_received),
        tuples: per_mission(&|x| x.tuples_merged),
        own_steps: own_steps_per_mission(m, &mine),
        codes: summarize(&codes).mean,
        wall: summarize(&mine.iter().map(|r| r.wall_s).collect::<Vec<_>>()).mean,
        prediction: prediction_figures(&mine, &navs),
        accuracy,
        x,
        sr,
        per_seed,
        mine,
    }
}

/// The method's navigators' steps a mission, all of them together, mean over runs (NaN
/// without runs).
fn own_steps_per_mission(m: &Method, runs: &[&RunDone]) -> f64 {
    if runs.is_empty() {
        return f64::NAN;
    }
    let per_run: Vec<f64> = runs
        .iter()
        .map(|r| {
            let results = method_results(m, &r.result);
            let steps: u64 = results.iter().flatten().map(|n| n.steps as u64).sum();
            steps as f64 / results.len().max(1) as f64
        })
        .collect();
    summarize(&per_run).mean
}

impl MethodFigures<'_> {
    /// Its entry under `methods` in `summary.json`.
    fn json(&self) -> Value {
        let m = self.m;
        let mut entry = json!({
            "label": m.label,
            "block_end": self.x,
            "success_rate_by_block": self.sr.iter().map(|s| s.mean).collect::<Vec<_>>(),
            "ci95_by_block": self.sr.iter().map(|s| s.ci95).collect::<Vec<_>>(),
            "final_success_rate": self.final_sr.map(|s| s.mean),
            "mean_success_rate": self.mean_sr.map(|s| s.mean),
            "mean_success_rate_ci95": self.mean_sr.map(|s| s.ci95),
            "ci95": self.final_sr.map(|s| s.ci95),
            "final_collision": self.outcomes[0],
            "final_captured": self.outcomes[1],
            "final_mine": self.outcomes[2],
            "final_timeout": self.outcomes[3],
            "demonstrations_per_mission": self.demos,
            "tuples_merged_per_mission": self.tuples,
            "own_learning_steps_per_mission": self.own_steps,
            "f2_nodes": self.codes,
            "wall_s_per_run": self.wall,
            "run": m.run,
            "combine": m.combine,
            "prediction_accuracy": self.accuracy,
        });
        Evidence {
            digests: self.mine.iter().map(|r| r.result.digest.clone()).collect(),
            navigators: m.navigators.clone(),
            seeds: self.mine.iter().map(|r| r.seed).collect(),
            prediction_by_seed: self.prediction.as_ref().map(|p| p.by_seed.clone()),
            prediction_per_navigator: self.prediction.as_ref().map(|p| Costs {
                mt_s: figures(&p.mt),
                pn: figures(&p.pn),
                pt_s: figures(&p.pt),
                hit_rate: Some(figures(&p.hit)),
            }),
        }
        .put_into(&mut entry);
        entry
    }

    /// Its success curve with the 95 % band, clipped to [0, 100].
    fn series(&self) -> Series {
        Series {
            name: self.m.label.clone(),
            x: self.x.clone(),
            mean: self.sr.iter().map(|s| s.mean).collect(),
            lo: self.sr.iter().map(|s| (s.mean - s.ci95).max(0.0)).collect(),
            hi: self
                .sr
                .iter()
                .map(|s| (s.mean + s.ci95).min(100.0))
                .collect(),
        }
    }
}

/// `summary.json`: the experiment's figures by method and the figures side by side.
#[allow(clippy::too_many_arguments)]
fn summary_json(
    e: &Experiment,
    o: &Options,
    rs: &[RunDone],
    by_method: serde_json::Map<String, Value>,
    steps: u64,
    digest: memas_world::digest::RunDigest,
    wall_s: f64,
    predators: Vec<Value>,
    drift: Option<Value>,
) -> Value {
    let pick = |k: &str| {
        Value::Object(
            by_method
                .iter()
                .map(|(n, v)| (n.clone(), v[k].clone()))
                .collect(),
        )
    };
    // keyed like `final_success_rate`: the methods that predicted
    let accuracy_of = |k: &str| {
        Value::Object(
            by_method
                .iter()
                .filter(|(_, v)| !v["prediction_accuracy"].is_null())
                .map(|(n, v)| (n.clone(), v["prediction_accuracy"]["all"][k].clone()))
                .collect(),
        )
    };
    json!({
        "experiment": e.name,
        "transport": if o.in_process { "in-process" } else { "multi-process" },
        "seeds": (0..o.seeds).map(|k| o.first_seed + k).collect::<Vec<_>>(),
        "missions": o.missions,
        "block": o.block(),
        "config": {"base": e.base, "set": o.set, "runs": e.runs.iter().map(|m| json!({"name": m.name, "set": m.set})).collect::<Vec<_>>(),
                   "predators": e.predators.then(|| json!({"train_missions": o.train_missions, "record_missions": o.record_missions}))},
        "success_rate_by_block": pick("success_rate_by_block"),
        "final_success_rate": pick("final_success_rate"),
        "ci95": pick("ci95"),
        "f2_nodes": pick("f2_nodes"),
        "prediction_accuracy": accuracy_of("mean"),
        "prediction_accuracy_ci95": accuracy_of("ci95"),
        "drift": drift,
        "methods": by_method,
        "steps": steps,
        "digest": digest.finish_hex(),
        "wall_s": wall_s,
        "runs_wall_s_total": rs.iter().map(|r| r.wall_s).sum::<f64>(),
        "resumed_runs": rs.iter().filter(|r| r.resumed).count(),
        "predators": predators,
    })
}

/// The success chart, one per panel of methods, and the prediction accuracy's.
fn with_charts(
    mut outputs: Outputs,
    e: &Experiment,
    o: &Options,
    series: Vec<Series>,
    accuracy_rows: &[(&str, Value)],
) -> Outputs {
    let chart = Chart {
        title: format!("{} ({} seeds)", e.title, o.seeds),
        x_label: "missions".into(),
        y_label: format!(
            "success rate per {} missions (%), mean ± 95 % CI",
            o.block()
        ),
        y_range: (0.0, 100.0),
        series,
        log_x: false,
    };
    if let Some(c) = crate::report::accuracy::chart(
        &format!("{}: prediction accuracy ({} seeds)", e.name, o.seeds),
        accuracy_rows,
        o.block() as usize,
    ) {
        outputs = outputs.chart(format!("{}-accuracy", e.name), c);
    }
    for p in &e.panels {
        let series: Vec<Series> = p
            .methods
            .iter()
            .filter_map(|n| {
                let k = e.methods.iter().position(|m| m.name == *n)?;
                chart.series.get(k).cloned()
            })
            .collect();
        let c = Chart {
            title: format!("{} ({} seeds)", p.title, o.seeds),
            series,
            ..chart.clone()
        };
        outputs = outputs.chart(format!("{}-{}", e.name, p.suffix), c);
    }
    outputs.chart(e.name.clone(), chart)
}
