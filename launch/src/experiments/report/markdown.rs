//! An experiment's `report.md`: the methods' table (final and mean success with their
//! intervals, the last block's outcomes, own learning steps, demonstrations and tuples per mission, wall time),
//! the predator sets in a sentence, Table 3's figures, the prediction accuracy, the drift,
//! and the plot.

use serde_json::Value;

use super::{MethodFigures, Prediction};
use crate::experiments::experiment::{Experiment, Options, RunDone};
use crate::report::stats::{summarize, Summary};

/// `report.md`: the methods' table, the predators, Table 3's figures, the prediction
/// accuracy, the drift, and the plot.
#[allow(clippy::too_many_arguments)]
pub(super) fn report_md(
    e: &Experiment,
    o: &Options,
    rs: &[RunDone],
    wall_s: f64,
    figures: &[MethodFigures],
    predators: &[Value],
    accuracy_rows: &[(&str, Value)],
    drift: &Option<Value>,
) -> String {
    let mut md = format!(
        "# {}\n\n{} seeds × {} missions per method, {} transport; the runs took {:.0} s of wall time added up ({} resumed from an earlier invocation, this one took {:.0} s).\n\n| method | final success % (± 95 % CI) | mean over all missions % | collision % | captured % | mine % | timeout % | own learning steps / mission | demonstrations / mission | tuples merged / mission | wall s / run |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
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
    let mean_ci =
        |f: Option<Summary>| f.map_or("-".into(), |s| format!("{:.1} ± {:.1}", s.mean, s.ci95));
    for f in figures {
        let [col, cap, mine, to] = f.outcomes;
        md.push_str(&format!(
            "| {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {} | {} | {} | {} |\n",
            f.m.label,
            mean_ci(f.final_sr),
            mean_ci(f.mean_sr),
            col,
            cap,
            mine,
            to,
            num(f.own_steps, 1),
            num(f.demos, 2),
            num(f.tuples, 2),
            num(f.wall, 1)
        ));
    }
    md.push_str(&predators_paragraph(o, predators));
    md.push_str(&prediction_table(figures));
    md.push_str(&crate::report::accuracy::report_section(accuracy_rows));
    if !accuracy_rows.is_empty() {
        md.push_str(&format!(
            "\n![prediction accuracy]({}-accuracy.png)\n",
            e.name
        ));
    }
    if let Some(d) = drift {
        md.push_str(&crate::experiments::opponents::drift_section(d));
    }
    md.push_str(&format!("\nSuccess rate per {} missions, mean over the navigators and seeds; the interval is the 95 % interval of the mean over seeds (Student t). *Final* is the last block; *mean over all missions* averages every block of a seed (the area under its learning curve: learning speed) before taking the mean over seeds. The outcome columns are the last block's.\n\n![{}]({}.png)\n", o.block(), e.name, e.name));
    md
}

/// The predator sets in a sentence (empty without predators).
fn predators_paragraph(o: &Options, predators: &[Value]) -> String {
    if predators.is_empty() {
        return String::new();
    }
    let mean = |k: &str| {
        summarize(
            &predators
                .iter()
                .filter_map(|r| r[k].as_f64())
                .collect::<Vec<_>>(),
        )
    };
    let nodes = summarize(
        &predators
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
    format!(
        "\nPredators (one set per seed, {} training + {} recording missions): {:.0} ± {:.0} F2 nodes each; in the last 100 training missions they caught {:.1} % of the conventional navigators (which succeeded {:.1} %); {:.1} % while recording against fresh navigators; D holds {:.0} instances.\n",
        o.train_missions, o.record_missions, nodes.mean, nodes.ci95, tc.mean, ts.mean, rc.mean, inst.mean
    )
}

/// Table 3's figures per method and navigator (empty when no method predicted).
fn prediction_table(figures: &[MethodFigures]) -> String {
    let rows: Vec<(&str, &Prediction)> = figures
        .iter()
        .filter_map(|f| Some((f.m.label.as_str(), f.prediction.as_ref()?)))
        .collect();
    if rows.is_empty() {
        return String::new();
    }
    let mut md = String::from("\nBehaviour prediction per simulation, per navigator (mean over seeds): MT = candidate training s, PN = prediction events (own and as a teacher), PT = s in the prediction loop, hit = share of scored predictions that came true (`navigator.prediction.score`: with `survival` the navigator was not caught at the next step, with `cell` the predator went to the predicted cell).\n\n| method | navigator | MT s | PN | PT s | hit % |\n|---|---|---|---|---|---|\n");
    for (label, p) in rows {
        for k in 0..p.mt.len() {
            md.push_str(&format!(
                "| {label} | {} | {:.3} | {:.0} | {:.3} | {:.1} |\n",
                p.navigators[k],
                p.mt[k],
                p.pn[k],
                p.pt[k],
                100.0 * p.hit[k]
            ));
        }
    }
    md
}
