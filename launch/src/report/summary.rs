//! What a run writes from the world's result, however it ran (one process or many) and
//! however it ended: `summary.json`, `blocks.csv` and the success plot.

use std::path::Path;

use memas_world::process::{agent_label, WorldResult};
use serde_json::json;

use crate::report::blocks::blocks;
use crate::report::outputs::Outputs;
use crate::report::plot::{Chart, Series};
use crate::scenario::Scenario;
use crate::Failure;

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
    // a run stopped early reports the blocks it finished, not a part of one
    let size = sc.block as usize;
    let done = match stopped_by {
        Some(_) => r.results.len() / size * size,
        None => r.results.len(),
    };
    let bl = blocks(&r.results[..done], sc.block);
    let sr: Vec<f64> = bl.iter().map(|(_, v)| v[0]).collect();
    let nav_reports: Vec<&memas_bus::messages::Report> =
        r.reports[..sc.navigators].iter().flatten().collect();
    let f2 =
        nav_reports.iter().map(|x| x.codes as f64).sum::<f64>() / nav_reports.len().max(1) as f64;
    let per_agent = per_agent(sc, r, done);
    let last = bl.last().map(|(_, v)| *v).unwrap_or([f64::NAN; 5]);
    let names: Vec<Vec<String>> = (0..sc.navigators)
        .map(|i| sc.navigator.prediction.candidates_of(i))
        .collect();
    let accuracy = crate::report::accuracy::RunAccuracy::of(
        r,
        &(0..sc.navigators).collect::<Vec<_>>(),
        &names,
    );
    let summary = json!({
        "command": transport,
        "complete": stopped_by.is_none(),
        "stopped_by": stopped_by,
        "seed": r.seed,
        "missions": r.missions,
        "config": sc,
        "success_rate_by_block": sr,
        "block": sc.block,
        "final_success_rate": last[0],
        "ci95": serde_json::Value::Null,
        "final_outcomes": {
            "success": last[0], "collision": last[1], "captured": last[2], "mine": last[3], "timeout": last[4],
        },
        "f2_nodes": f2,
        "prediction_accuracy": accuracy.all(),
        "prediction": accuracy.any().then(|| accuracy.json(size)),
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
    let mut csv = String::from(crate::report::blocks::HEADER);
    for (end, v) in &bl {
        csv.push_str(&crate::report::blocks::line(r.seed, *end, v));
    }
    let chart = success_chart(sc, &bl);
    Outputs::new(summary)
        .file("blocks.csv", csv)
        .chart("success", chart)
        .write(dir)
}

/// Each agent's entry of `summary.json`: its last report, and a navigator's own success per
/// block over the first `done` missions (an external one's learning curve).
fn per_agent(sc: &Scenario, r: &WorldResult, done: usize) -> Vec<serde_json::Value> {
    // each navigator's own success per block (an external one's learning curve)
    let own_blocks = |i: usize| -> Vec<f64> {
        let own: Vec<Vec<memas_world::NavigatorResult>> = r.results[..done]
            .iter()
            .map(|m| m[i..=i].to_vec())
            .collect();
        blocks(&own, sc.block).iter().map(|(_, v)| v[0]).collect()
    };
    let external = sc.external.commands(sc.navigators, sc.predators);
    r.reports
        .iter()
        .enumerate()
        .map(|(i, rep)| {
            let rep = rep.as_ref();
            json!({
                "agent": agent_label(sc.navigators, i),
                "external": external.get(i).cloned().flatten().map(|w| w.join(" ")),
                "success_rate_by_block": (i < sc.navigators).then(|| own_blocks(i)),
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
        .collect()
}

/// The run's success per block, one curve.
fn success_chart(sc: &Scenario, bl: &[(usize, [f64; 5])]) -> Chart {
    let sr: Vec<f64> = bl.iter().map(|(_, v)| v[0]).collect();
    Chart {
        title: format!(
            "{}: {} navigators vs {} predators, {}×{}, seed {}",
            sc.name, sc.navigators, sc.predators, sc.field.size, sc.field.size, sc.seed
        ),
        x_label: "missions".into(),
        y_label: match bl.last().map_or(0, |(end, _)| *end as u64 % sc.block) {
            0 => format!("navigator success rate per {} missions (%)", sc.block),
            part => format!(
                "navigator success rate per {} missions (%; the last: {part})",
                sc.block
            ),
        },
        y_range: (0.0, 100.0),
        series: vec![Series {
            name: "navigators".into(),
            x: bl.iter().map(|(e, _)| *e as f64).collect(),
            mean: sr.clone(),
            lo: sr.clone(),
            hi: sr.clone(),
        }],
        log_x: false,
    }
}
