//! Prediction accuracy in `summary.json` and `report.md`: how often a navigator's prediction
//! of a predator's move named the move the predator made (predict, then score; the exact
//! move, whatever `navigator.prediction.score` the confidences use). Counted by the navigators
//! (`Report::moves_checked`, per model and as a confusion table) and per mission by the world
//! (`WorldResult::moves`), so any window of missions can be scored.

use std::collections::BTreeMap;

use memas_agents::online::Part;
use memas_world::process::WorldResult;
use memas_world::ACTIONS;
use serde_json::{json, Value};

use crate::report::plot::{Chart, Series};
use crate::report::stats::summarize;

/// Action names in index order, for the confusion table.
pub const ACTION_NAMES: [&str; ACTIONS] = ["LEFT", "LEFT-FRONT", "FRONT", "RIGHT-FRONT", "RIGHT"];

/// `100 · hit / checked`, `None` when nothing was checked.
pub fn pct(hit: u64, checked: u64) -> Option<f64> {
    (checked > 0).then(|| 100.0 * hit as f64 / checked as f64)
}

/// (checked, hit) + (checked, hit), saturating: the counts come from other processes.
fn add(a: (u64, u64), b: (u64, u64)) -> (u64, u64) {
    (a.0.saturating_add(b.0), a.1.saturating_add(b.1))
}

/// The (checked, hit) pair `k` of two per-part lists of a report (0 where missing).
fn pair(checked: &[u64], hit: &[u64], k: usize) -> (u64, u64) {
    (
        checked.get(k).copied().unwrap_or(0),
        hit.get(k).copied().unwrap_or(0),
    )
}

/// What one run's navigators `navs` predicted.
#[derive(Debug, Clone, Default)]
pub struct RunAccuracy {
    /// Per navigator of `navs`: (checked, hit).
    pub by_navigator: Vec<(u64, u64)>,
    /// Per model name (summed over the navigators holding it): (checked, hit).
    pub by_model: BTreeMap<String, (u64, u64)>,
    /// `confusion[predicted][actual]`.
    pub confusion: [[u64; ACTIONS]; ACTIONS],
    /// Per mission, summed over `navs`: (checked, hit).
    pub by_mission: Vec<(u64, u64)>,
    /// The online models' predict-then-update accuracy over every observed move.
    pub online: (u64, u64),
    /// The online model's checked predictions by the part that answered (table, fallback,
    /// frequencies): (checked, hit).
    pub online_parts: [(u64, u64); 3],
    pub observed_moves: u64,
    pub skipped_moves: u64,
}

impl RunAccuracy {
    /// Navigators `navs` of run `r`, whose candidates are named `names[i]` for navigator i.
    pub fn of(r: &WorldResult, navs: &[usize], names: &[Vec<String>]) -> RunAccuracy {
        let mut a = RunAccuracy::default();
        for &i in navs {
            let Some(rep) = r.reports.get(i).and_then(|x| x.as_ref()) else {
                a.by_navigator.push((0, 0));
                continue;
            };
            a.by_navigator.push((rep.moves_checked, rep.moves_hit));
            let models = names.get(i).map_or(&[][..], |v| v.as_slice());
            for (k, n) in models.iter().enumerate() {
                let e = a.by_model.entry(n.clone()).or_default();
                *e = add(*e, pair(&rep.model_moves_checked, &rep.model_moves_hit, k));
            }
            for (k, c) in rep.confusion.iter().enumerate().take(ACTIONS * ACTIONS) {
                a.confusion[k / ACTIONS][k % ACTIONS] =
                    a.confusion[k / ACTIONS][k % ACTIONS].saturating_add(*c);
            }
            a.online = add(a.online, (rep.online_checked, rep.online_hits));
            for k in 0..3 {
                let p = pair(&rep.online_part_checked, &rep.online_part_hit, k);
                a.online_parts[k] = add(a.online_parts[k], p);
            }
            a.observed_moves = a.observed_moves.saturating_add(rep.observed_moves);
            a.skipped_moves = a.skipped_moves.saturating_add(rep.skipped_moves);
        }
        a.by_mission = r
            .moves
            .iter()
            .map(|m| {
                navs.iter()
                    .filter_map(|&i| m.get(i))
                    .fold((0, 0), |s, x| add(s, *x))
            })
            .collect();
        a
    }

    /// (checked, hit) over the navigators.
    pub fn total(&self) -> (u64, u64) {
        self.by_navigator.iter().fold((0, 0), |s, x| add(s, *x))
    }

    /// The accuracy over the navigators and the run, in percent.
    pub fn all(&self) -> Option<f64> {
        let (c, h) = self.total();
        pct(h, c)
    }

    /// Whether anything was predicted.
    pub fn any(&self) -> bool {
        self.total().0 > 0 || self.online.0 > 0
    }

    /// The accuracy over missions `from..to` (from the world's per-mission counts).
    pub fn window(&self, from: usize, to: usize) -> Option<f64> {
        let s = self
            .by_mission
            .iter()
            .take(to)
            .skip(from)
            .fold((0, 0), |s, x| add(s, *x));
        pct(s.1, s.0)
    }

    /// The accuracy per block of `block` missions.
    pub fn by_block(&self, block: usize) -> Vec<Option<f64>> {
        (0..self.by_mission.len().div_ceil(block.max(1)))
            .map(|b| self.window(b * block, (b + 1) * block))
            .collect()
    }

    /// The JSON of one run (`memas launch` / `memas run`).
    pub fn json(&self, block: usize) -> Value {
        json!({
            "all": self.all(),
            "checked": self.total().0,
            "hit": self.total().1,
            "by_navigator": self.by_navigator.iter().map(|x| pct(x.1, x.0)).collect::<Vec<_>>(),
            "by_model": self.by_model.iter().map(|(n, x)| (n.clone(), json!(pct(x.1, x.0)))).collect::<serde_json::Map<_, _>>(),
            "by_block": self.by_block(block),
            "confusion": self.confusion,
            "online_observed": pct(self.online.1, self.online.0),
            "online_parts": parts_json(&[self]),
            "observed_moves": self.observed_moves,
            "skipped_moves": self.skipped_moves,
        })
    }
}

/// The online model's checked predictions by the part that answered, summed over `runs`:
/// each part's share of the predictions and its accuracy, in percent.
fn parts_json(runs: &[&RunAccuracy]) -> Value {
    let mut sum = [(0u64, 0u64); 3];
    for r in runs {
        for k in 0..3 {
            sum[k] = add(sum[k], r.online_parts[k]);
        }
    }
    let total = sum.iter().fold(0u64, |t, x| t.saturating_add(x.0));
    if total == 0 {
        return Value::Null;
    }
    Part::ALL
        .iter()
        .map(|p| p.name())
        .zip(sum)
        .map(|(n, (c, h))| {
            (
                n.to_string(),
                json!({"share": pct(c, total), "accuracy": pct(h, c)}),
            )
        })
        .collect::<serde_json::Map<_, _>>()
        .into()
}

/// An experiment method's accuracy over its seeds: the mean of each seed's accuracy (seeds that
/// predicted nothing left out) with its 95 % interval, the same over the missions from `from`
/// on, per model and per block, and the confusion table summed over seeds.
pub fn method_json(runs: &[RunAccuracy], block: usize, from: usize) -> Value {
    let over = |f: &dyn Fn(&RunAccuracy) -> Option<f64>| {
        let v: Vec<f64> = runs.iter().filter_map(f).collect();
        let s = summarize(&v);
        (s.n > 0).then(|| json!({"mean": s.mean, "ci95": s.ci95, "seeds": s.n}))
    };
    let mut confusion = [[0u64; ACTIONS]; ACTIONS];
    let mut models: Vec<String> = Vec::new();
    for r in runs {
        for (p, row) in r.confusion.iter().enumerate() {
            for (a, c) in row.iter().enumerate() {
                confusion[p][a] = confusion[p][a].saturating_add(*c);
            }
        }
        for m in r.by_model.keys() {
            if !models.contains(m) {
                models.push(m.clone());
            }
        }
    }
    let blocks = runs.iter().map(|r| r.by_mission.len()).max().unwrap_or(0);
    let by_block: Vec<Value> = (0..blocks.div_ceil(block.max(1)))
        .map(|b| {
            over(&|r: &RunAccuracy| r.window(b * block, (b + 1) * block)).unwrap_or(Value::Null)
        })
        .collect();
    json!({
        "all": over(&|r: &RunAccuracy| r.all()),
        "from_mission": from,
        "late": over(&|r: &RunAccuracy| r.window(from, usize::MAX)),
        "by_model": models.iter().map(|m| {
            (m.clone(), over(&|r: &RunAccuracy| r.by_model.get(m).and_then(|x| pct(x.1, x.0))).unwrap_or(Value::Null))
        }).collect::<serde_json::Map<_, _>>(),
        "by_block": by_block,
        "online_observed": over(&|r: &RunAccuracy| pct(r.online.1, r.online.0)),
        "online_parts": parts_json(&runs.iter().collect::<Vec<_>>()),
        "confusion": confusion,
        "skipped_moves": runs.iter().map(|r| r.skipped_moves).sum::<u64>(),
        "observed_moves": runs.iter().map(|r| r.observed_moves).sum::<u64>(),
    })
}

/// The accuracy per block of each method that predicted, mean over seeds ± 95 % interval
/// (`rows` as in [`report_section`]); blocks without a checked prediction are left out.
pub fn chart(title: &str, rows: &[(&str, Value)], block: usize) -> Option<Chart> {
    let series: Vec<Series> = rows
        .iter()
        .map(|(label, v)| {
            let points: Vec<(f64, f64, f64)> = v["by_block"]
                .as_array()
                .into_iter()
                .flatten()
                .enumerate()
                .filter_map(|(b, x)| {
                    Some((
                        ((b + 1) * block) as f64,
                        x["mean"].as_f64()?,
                        x["ci95"].as_f64()?,
                    ))
                })
                .collect();
            Series {
                name: label.to_string(),
                x: points.iter().map(|p| p.0).collect(),
                mean: points.iter().map(|p| p.1).collect(),
                lo: points.iter().map(|p| (p.1 - p.2).max(0.0)).collect(),
                hi: points.iter().map(|p| (p.1 + p.2).min(100.0)).collect(),
            }
        })
        .filter(|s| !s.x.is_empty())
        .collect();
    (!series.is_empty()).then(|| Chart {
        title: title.to_string(),
        x_label: "missions".into(),
        y_label: format!("exact-move prediction accuracy per {block} missions (%)"),
        y_range: (0.0, 100.0),
        series,
        log_x: false,
    })
}

/// `mean ± ci95` of a [`method_json`] entry, or "-".
pub fn cell(v: &Value) -> String {
    match (v["mean"].as_f64(), v["ci95"].as_f64()) {
        (Some(m), Some(c)) => format!("{m:.1} ± {c:.1}"),
        _ => "-".into(),
    }
}

/// The report's section on prediction accuracy: one row per method that predicted, and each
/// method's confusion table. `rows` are (label, [`method_json`]).
pub fn report_section(rows: &[(&str, Value)]) -> String {
    if rows.is_empty() {
        return String::new();
    }
    let from = rows[0].1["from_mission"].as_u64().unwrap_or(0);
    let mut md = format!(
        "\nPrediction accuracy: the share of predictions of a predator's move that named the move it made (predict, then score: each prediction a navigator acted on, own or as a teacher, checked against the predator's move reconstructed from the next snapshot), in percent, mean over seeds ± 95 % interval; *late* counts missions {from} on; *online, every move* is the online model's predict-then-update accuracy over every predator move the navigator observed.\n\n| method | accuracy % | late % | per model % | online, every move % | online answered by: share % (accuracy %) |\n|---|---|---|---|---|---|\n"
    );
    for (label, v) in rows {
        let per_model: Vec<String> = v["by_model"]
            .as_object()
            .into_iter()
            .flatten()
            .map(|(n, x)| format!("{n} {}", cell(x)))
            .collect();
        let parts: Vec<String> = v["online_parts"]
            .as_object()
            .into_iter()
            .flatten()
            .map(|(n, x)| {
                format!(
                    "{n} {:.0} ({})",
                    x["share"].as_f64().unwrap_or(0.0),
                    x["accuracy"]
                        .as_f64()
                        .map_or("-".into(), |a| format!("{a:.0}"))
                )
            })
            .collect();
        md.push_str(&format!(
            "| {label} | {} | {} | {} | {} | {} |\n",
            cell(&v["all"]),
            cell(&v["late"]),
            per_model.join(", "),
            cell(&v["online_observed"]),
            if parts.is_empty() {
                "-".into()
            } else {
                parts.join(", ")
            },
        ));
    }
    md.push_str("\nConfusion of the checked predictions, summed over seeds (rows: predicted move, columns: the predator's move; % of all checked):\n");
    for (label, v) in rows {
        let c: Vec<Vec<u64>> = serde_json::from_value(v["confusion"].clone()).unwrap_or_default();
        let total: u64 = c.iter().flatten().sum();
        if total == 0 {
            continue;
        }
        md.push_str(&format!(
            "\n{label} ({total} predictions)\n\n| predicted \\ actual | {} |\n|---|{}\n",
            ACTION_NAMES.join(" | "),
            "---|".repeat(ACTIONS)
        ));
        for (p, row) in c.iter().enumerate() {
            let cells: Vec<String> = row
                .iter()
                .map(|x| format!("{:.1}", 100.0 * *x as f64 / total as f64))
                .collect();
            md.push_str(&format!(
                "| {} | {} |\n",
                ACTION_NAMES[p],
                cells.join(" | ")
            ));
        }
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use memas_bus::messages::Report;

    fn result(reports: Vec<Option<Report>>, moves: Vec<Vec<(u64, u64)>>) -> WorldResult {
        WorldResult {
            run_id: 0,
            seed: 1,
            missions: moves.len() as u64,
            steps: 0,
            digest: String::new(),
            results: Vec::new(),
            moves,
            reports,
            pids: Vec::new(),
            rejected: Default::default(),
            refused_actions: 0,
            agent_steps: 0,
            loop_s: 0.0,
            peak_rss_kib: 0,
            step_us: None,
        }
    }

    #[test]
    fn a_runs_accuracy_counts_its_navigators_models_and_missions() {
        let rep = |checked, hit, by_model: [u64; 2]| Report {
            moves_checked: checked,
            moves_hit: hit,
            model_moves_checked: vec![by_model[0], checked - by_model[0]],
            model_moves_hit: vec![by_model[1], hit - by_model[1]],
            confusion: (0..25).map(|k| (k == 12) as u64 * hit).collect(),
            ..Report::default()
        };
        let r = result(
            vec![Some(rep(10, 5, [4, 4])), Some(rep(30, 6, [0, 0])), None],
            vec![vec![(10, 1), (0, 0)], vec![(0, 0), (30, 10)]],
        );
        let names = vec![vec!["H2".to_string(), "online".into()]; 2];
        let a = RunAccuracy::of(&r, &[0, 1], &names);
        assert_eq!(a.total(), (40, 11));
        assert_eq!(a.by_model["H2"], (4, 4));
        assert_eq!(a.by_model["online"], (36, 7));
        assert_eq!(a.confusion[2][2], 11);
        assert_eq!(a.window(0, 1), Some(10.0));
        assert_eq!(a.window(1, 2), Some(100.0 * 10.0 / 30.0));
        assert_eq!(a.by_block(1).len(), 2);
        // navigator 1 alone
        let b = RunAccuracy::of(&r, &[1], &names);
        assert_eq!(b.window(0, 1), None, "nothing checked in its first mission");
        assert_eq!(b.all(), Some(20.0));
        let m = method_json(&[a, b], 1, 1);
        assert_eq!(m["all"]["seeds"], 2);
        assert!((m["all"]["mean"].as_f64().unwrap() - (27.5 + 20.0) / 2.0).abs() < 1e-9);
    }
}
