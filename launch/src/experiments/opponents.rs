//! What the opponent-model experiments (issue 14; defined in `launch/experiments.toml`) add to
//! an experiment's report: `opponents` puts the ways a navigator can model the predators side
//! by side — the predators' own networks, the spec's offline candidates, the behavioural
//! (supervised-ART) candidates, the online model, both, and none — each without and with
//! demonstrations; `drift` lets the predators change half-way through (each switches to the
//! policy another seed's pre-training gave it), and [`drift_json`] compares frozen offline
//! models with online ones around the switch.

use serde_json::{json, Value};

/// Around the switch of a `drift` experiment, per method (`methods`: the summary's per-method
/// objects): the success rate before it (mean of the last three blocks that end by
/// `switch_at`), in the first block after it, and the missions after the switch until the
/// first block within 3 points of the level before; the prediction accuracy likewise.
pub fn drift_json(methods: &serde_json::Map<String, Value>, switch_at: u64) -> Value {
    let mut out = serde_json::Map::new();
    for (name, m) in methods {
        let ends: Vec<u64> = m["block_end"]
            .as_array()
            .into_iter()
            .flatten()
            .filter_map(|v| v.as_f64().map(|x| x as u64))
            .collect();
        let series = |v: &Value| -> Vec<Option<f64>> {
            v.as_array()
                .into_iter()
                .flatten()
                .map(|x| x.as_f64().or_else(|| x["mean"].as_f64()))
                .collect()
        };
        let success = series(&m["success_rate_by_block"]);
        let accuracy = series(&m["prediction_accuracy"]["by_block"]);
        let before: Vec<usize> = (0..ends.len()).filter(|&b| ends[b] <= switch_at).collect();
        let last3 = &before[before.len().saturating_sub(3)..];
        let after = before.last().map_or(0, |b| b + 1);
        let level = |s: &[Option<f64>]| {
            let v: Vec<f64> = last3
                .iter()
                .filter_map(|&b| s.get(b).copied().flatten())
                .collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        };
        let recover = |s: &[Option<f64>], pre: Option<f64>| {
            let pre = pre?;
            (after..ends.len())
                .find(|&b| s.get(b).copied().flatten().is_some_and(|x| x >= pre - 3.0))
                .map(|b| ends[b] - switch_at)
        };
        let (sp, ap) = (level(&success), level(&accuracy));
        out.insert(
            name.clone(),
            json!({
                "label": m["label"],
                "success_before": sp,
                "success_first_block_after": success.get(after).copied().flatten(),
                "success_recovered_after_missions": recover(&success, sp),
                "success_last": success.last().copied().flatten(),
                "accuracy_before": ap,
                "accuracy_first_block_after": accuracy.get(after).copied().flatten(),
                "accuracy_recovered_after_missions": recover(&accuracy, ap),
                "accuracy_last": accuracy.last().copied().flatten(),
            }),
        );
    }
    json!({"switch_at": switch_at, "methods": out})
}

/// The report's table of [`drift_json`].
pub fn drift_section(d: &Value) -> String {
    let f = |v: &Value| v.as_f64().map_or("-".to_string(), |x| format!("{x:.1}"));
    let n = |v: &Value| {
        v.as_u64()
            .map_or("not within the run".to_string(), |x| x.to_string())
    };
    let mut md = format!(
        "\nAround the switch at mission {} (each predator plays another seed's pre-trained policy from then on): *before* is the mean of the three blocks before the switch, *after* the first block after it, *recovered* the missions after the switch until the first block within 3 points of *before*.\n\n| method | success before % | after % | recovered after | last % | accuracy before % | after % | recovered after | last % |\n|---|---|---|---|---|---|---|---|---|\n",
        d["switch_at"]
    );
    for (_, m) in d["methods"].as_object().into_iter().flatten() {
        md.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            m["label"].as_str().unwrap_or(""),
            f(&m["success_before"]),
            f(&m["success_first_block_after"]),
            n(&m["success_recovered_after_missions"]),
            f(&m["success_last"]),
            f(&m["accuracy_before"]),
            f(&m["accuracy_first_block_after"]),
            n(&m["accuracy_recovered_after_missions"]),
            f(&m["accuracy_last"]),
        ));
    }
    md
}
