//! What `memas experiment` writes from its finished runs: `summary.json` (per method the
//! success curve with its intervals, the outcomes, the prediction figures and accuracy, the
//! digests), `blocks.csv`, `report.md` and the plots.

use memas_world::process::WorldResult;
use serde_json::{json, Value};

use crate::experiments::experiment::{switch_mission, Experiment, Method, Options, RunDone};
use crate::experiments::predators::PredatorSet;
use crate::report::blocks::blocks;
use crate::report::outputs::Outputs;
use crate::report::plot::{Chart, Series};
use crate::report::stats::summarize;
use crate::Failure;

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

pub(crate) fn write_outputs(
    e: &Experiment,
    o: &Options,
    rs: &[RunDone],
    sets: &[PredatorSet],
    wall_s: f64,
) -> Result<Value, Failure> {
    let mut by_method = serde_json::Map::new();
    let mut digest = memas_world::digest::RunDigest::new();
    // the predators are part of the result: their training and recording runs enter the digest
    let mut predator_rows = Vec::new();
    for p in sets {
        let s = &p.summary;
        for phase in ["train", "record"] {
            digest.absorb_bytes(
                phase.as_bytes(),
                s[phase]["digest"].as_str().unwrap_or("").as_bytes(),
            );
        }
        predator_rows.push(json!({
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
    let mut series = Vec::new();
    let mut csv = String::from("method,seed,block_end,success,collision,captured,mine,timeout\n");
    let mut steps = 0u64;
    let mut rows = Vec::new();
    for (ri, run) in e.runs.iter().enumerate() {
        for r in rs.iter().filter(|r| r.run == ri) {
            digest.absorb_bytes(run.name.as_bytes(), r.result.digest.as_bytes());
            steps += r.result.steps;
        }
    }
    let mut per_method: std::collections::HashMap<&str, SeedBlocks> = Default::default();
    let mut prediction_rows = Vec::new();
    let mut accuracy_rows: Vec<(&str, Value)> = Vec::new();
    for m in e.methods.iter() {
        let ri = e.runs.iter().position(|r| r.name == m.run);
        let mine: Vec<&RunDone> = rs.iter().filter(|r| Some(r.run) == ri).collect();
        let per_seed: Vec<Vec<(usize, [f64; 5])>> = if m.combine.is_empty() {
            mine.iter()
                .map(|r| blocks(&method_results(m, &r.result)))
                .collect()
        } else {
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
        };
        for (k, b) in per_seed.iter().enumerate() {
            let seed = mine.get(k).map_or(o.first_seed + k as u64, |r| r.seed);
            for (end, v) in b {
                csv.push_str(&format!(
                    "{},{},{end},{:.4},{:.4},{:.4},{:.4},{:.4}\n",
                    m.name, seed, v[0], v[1], v[2], v[3], v[4]
                ));
            }
        }
        let navs: Vec<usize> = m.navigators.clone().unwrap_or_else(|| {
            (0..mine
                .first()
                .map_or(0, |r| r.result.results.first().map_or(0, |x| x.len())))
                .collect()
        });
        let prediction = if mine
            .iter()
            .any(|r| r.result.reports.iter().flatten().any(|x| x.predictions > 0))
        {
            let pn = per_navigator(&mine, &navs, &|x| x.predictions as f64);
            let pt = per_navigator(&mine, &navs, &|x| x.prediction_s);
            let mt = per_navigator(&mine, &navs, &|x| x.train_s);
            let hit = per_navigator(&mine, &navs, &|x| {
                x.prediction_hits as f64 / (x.prediction_hits + x.prediction_misses).max(1) as f64
            });
            prediction_rows.push((
                m.label.clone(),
                navs.clone(),
                mt.clone(),
                pn.clone(),
                pt.clone(),
                hit.clone(),
            ));
            json!({"mt_s": mt, "pn": pn, "pt_s": pt, "hit_rate": hit})
        } else {
            Value::Null
        };
        // the same figures per seed (in the order of `seeds`), for the claims' intervals
        let prediction_by_seed = (!prediction.is_null()).then(|| {
            let by_seed = |f: &dyn Fn(&memas_bus::messages::Report) -> f64| -> Vec<Vec<f64>> {
                mine.iter()
                    .map(|r| per_navigator(&[*r], &navs, f))
                    .collect()
            };
            json!({
                "mt_s": by_seed(&|x| x.train_s),
                "pn": by_seed(&|x| x.predictions as f64),
                "pt_s": by_seed(&|x| x.prediction_s),
            })
        });
        let nb = per_seed.iter().map(|b| b.len()).min().unwrap_or(0);
        let stat =
            |k: usize, b: usize| summarize(&per_seed.iter().map(|s| s[b].1[k]).collect::<Vec<_>>());
        let sr: Vec<_> = (0..nb).map(|b| stat(0, b)).collect();
        let x: Vec<f64> = (0..nb).map(|b| per_seed[0][b].0 as f64).collect();
        series.push(Series {
            name: m.label.clone(),
            x: x.clone(),
            mean: sr.iter().map(|s| s.mean).collect(),
            lo: sr.iter().map(|s| (s.mean - s.ci95).max(0.0)).collect(),
            hi: sr.iter().map(|s| (s.mean + s.ci95).min(100.0)).collect(),
        });
        let last = nb.saturating_sub(1);
        let final_sr = sr.last().copied();
        // learning speed: each seed's success rate averaged over all its blocks
        let mean_sr = (nb > 0).then(|| {
            summarize(
                &per_seed
                    .iter()
                    .map(|s| s[..nb].iter().map(|b| b.1[0]).sum::<f64>() / nb as f64)
                    .collect::<Vec<_>>(),
            )
        });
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
        let accuracy: Vec<crate::report::accuracy::RunAccuracy> = mine
            .iter()
            .map(|r| crate::report::accuracy::RunAccuracy::of(&r.result, &navs, &r.models))
            .collect();
        let accuracy = (m.combine.is_empty() && accuracy.iter().any(|a| a.any())).then(|| {
            crate::report::accuracy::method_json(
                &accuracy,
                crate::report::blocks::BLOCK,
                o.missions as usize / 3,
            )
        });
        if let Some(a) = &accuracy {
            accuracy_rows.push((m.label.as_str(), a.clone()));
        }
        by_method.insert(
            m.name.clone(),
            json!({
                "label": m.label,
                "block_end": x,
                "success_rate_by_block": sr.iter().map(|s| s.mean).collect::<Vec<_>>(),
                "ci95_by_block": sr.iter().map(|s| s.ci95).collect::<Vec<_>>(),
                "final_success_rate": final_sr.map(|s| s.mean),
                "mean_success_rate": mean_sr.map(|s| s.mean),
                "mean_success_rate_ci95": mean_sr.map(|s| s.ci95),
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
                "run": m.run,
                "navigators": m.navigators,
                "combine": m.combine,
                "prediction_per_navigator": prediction,
                "prediction_by_seed": prediction_by_seed,
                "prediction_accuracy": accuracy,
            }),
        );
        per_method.insert(m.name.as_str(), per_seed.clone());
        rows.push((
            m,
            final_sr,
            mean_sr,
            outcome(1),
            outcome(2),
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
    let drift = e
        .switch
        .then(|| crate::experiments::opponents::drift_json(&by_method, switch_mission(o)));
    let summary = json!({
        "experiment": e.name,
        "transport": if o.in_process { "in-process" } else { "multi-process" },
        "seeds": (0..o.seeds).map(|k| o.first_seed + k).collect::<Vec<_>>(),
        "missions": o.missions,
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
        "predators": predator_rows,
    });
    let mut md = format!(
        "# {}\n\n{} seeds × {} missions per method, {} transport; the runs took {:.0} s of wall time added up ({} resumed from an earlier invocation, this one took {:.0} s).\n\n| method | final success % (± 95 % CI) | mean over all missions % | collision % | captured % | mine % | timeout % | demonstrations / mission | tuples merged / mission | wall s / run |\n|---|---|---|---|---|---|---|---|---|---|\n",
        e.title,
        o.seeds,
        o.missions,
        if o.in_process { "in-process" } else { "multi-process" },
        rs.iter().map(|r| r.wall_s).sum::<f64>(),
        rs.iter().filter(|r| r.resumed).count(),
        wall_s
    );
    // a derived method (AVG) has no runs of its own: no counts, no wall time
    let num = |x: f64, digits: usize| {
        if x.is_finite() {
            format!("{x:.digits$}")
        } else {
            "-".to_string()
        }
    };
    let pm = |f: Option<crate::report::stats::Summary>| {
        f.map_or("-".into(), |s| format!("{:.1} ± {:.1}", s.mean, s.ci95))
    };
    for (m, f, avg, col, cap, mine, to, demos, tuples, wall) in rows {
        md.push_str(&format!(
            "| {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {} | {} | {} |\n",
            m.label,
            pm(f),
            pm(avg),
            col,
            cap,
            mine,
            to,
            num(demos, 2),
            num(tuples, 2),
            num(wall, 1)
        ));
    }
    if !predator_rows.is_empty() {
        let mean = |k: &str| {
            summarize(
                &predator_rows
                    .iter()
                    .filter_map(|r| r[k].as_f64())
                    .collect::<Vec<_>>(),
            )
        };
        let nodes = summarize(
            &predator_rows
                .iter()
                .flat_map(|r| {
                    r["predator_f2_nodes"]
                        .as_array()
                        .cloned()
                        .unwrap_or_default()
                })
                .filter_map(|v| v.as_f64())
                .collect::<Vec<_>>(),
        );
        let (tc, ts, rc, inst) = (
            mean("train_captured"),
            mean("train_navigator_success"),
            mean("record_captured"),
            mean("instances"),
        );
        md.push_str(&format!(
            "\nPredators (one set per seed, {} training + {} recording missions): {:.0} ± {:.0} F2 nodes each; in the last 100 training missions they caught {:.1} % of the conventional navigators (which succeeded {:.1} %); {:.1} % while recording against fresh navigators; D holds {:.0} instances.\n",
            o.train_missions, o.record_missions, nodes.mean, nodes.ci95, tc.mean, ts.mean, rc.mean, inst.mean
        ));
    }
    if !prediction_rows.is_empty() {
        md.push_str("\nBehaviour prediction per simulation, per navigator (mean over seeds): MT = candidate training s, PN = prediction events (own and as a teacher), PT = s in the prediction loop, hit = share of scored predictions that came true (`navigator.prediction.score`: with `survival` the navigator was not caught at the next step, with `cell` the predator went to the predicted cell).\n\n| method | navigator | MT s | PN | PT s | hit % |\n|---|---|---|---|---|---|\n");
        for (label, navs, mt, pn, pt, hit) in &prediction_rows {
            for k in 0..mt.len() {
                md.push_str(&format!(
                    "| {label} | {} | {:.3} | {:.0} | {:.3} | {:.1} |\n",
                    navs[k],
                    mt[k],
                    pn[k],
                    pt[k],
                    100.0 * hit[k]
                ));
            }
        }
    }
    md.push_str(&crate::report::accuracy::report_section(&accuracy_rows));
    if !accuracy_rows.is_empty() {
        md.push_str(&format!(
            "\n![prediction accuracy]({}-accuracy.png)\n",
            e.name
        ));
    }
    if let Some(d) = &drift {
        md.push_str(&crate::experiments::opponents::drift_section(d));
    }
    md.push_str(&format!("\nSuccess rate per {} missions, mean over the navigators and seeds; the interval is the 95 % interval of the mean over seeds (Student t). *Final* is the last block; *mean over all missions* averages every block of a seed (the area under its learning curve: learning speed) before taking the mean over seeds. The outcome columns are the last block's.\n\n![{}]({}.png)\n", crate::report::blocks::BLOCK, e.name, e.name));
    let mut outputs = Outputs::new(summary)
        .file("blocks.csv", csv)
        .file("report.md", md);
    let chart = Chart {
        title: format!("{} ({} seeds)", e.title, o.seeds),
        x_label: "missions".into(),
        y_label: format!(
            "success rate per {} missions (%), mean ± 95 % CI",
            crate::report::blocks::BLOCK
        ),
        y_range: (0.0, 100.0),
        series,
        log_x: false,
    };
    if let Some(c) = crate::report::accuracy::chart(
        &format!("{}: prediction accuracy ({} seeds)", e.name, o.seeds),
        &accuracy_rows,
        crate::report::blocks::BLOCK,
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
    outputs.chart(e.name.clone(), chart).write(&o.out)
}
