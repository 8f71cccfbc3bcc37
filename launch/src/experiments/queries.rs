//! `memas models --queries FILE…`: opponent models scored on what navigators were asked in a
//! run (the query logs of `navigator.prediction.queries`, [`memas_agents::queries`]) rather
//! than on D's own distribution — the benchmark a fallback for unseen views must win on.
//!
//! Every online setting replays each log from nothing, as the live model learnt it (predict,
//! then update); every offline candidate is trained on D and asked the logs' queries, frozen.
//! The live model's own answers, kept in the logs, are the first row: an online setting equal
//! to the live one reproduces them exactly.

use std::path::PathBuf;
use std::time::Instant;

use memas_agents::model::OpponentModel;
use memas_agents::online::OnlineModel;
use memas_agents::queries::{replay, QueryEvent, QueryLog};
use memas_agents::scenario::{OnlineFallback, Opponents, Readout};
use memas_agents::store::{load_opponent_data, load_queries};
use memas_world::StateLayout;
use serde_json::{json, Value};

use super::models::{candidate, model_name, pct, spelled, training};
use crate::Failure;

/// What to score on the logs.
pub struct Options {
    pub logs: Vec<PathBuf>,
    /// D, for the offline candidates (`models`).
    pub data: Option<PathBuf>,
    pub models: Vec<String>,
    pub readouts: Vec<Readout>,
    pub opponents: Vec<Opponents>,
    /// (decay, vigilance, fallback) of each online setting.
    pub online: Vec<(f64, f64, OnlineFallback)>,
    /// Score the queries of missions from this one on (every move is learnt from).
    pub from_mission: u64,
}

/// One row: a model's hits on the queries, by whether the online table had seen the view
/// (online settings only), and its cost.
fn row(name: String, asked: u64, hits: u64, us: f64, extra: Value) -> Value {
    json!({
        "model": name,
        "asked": asked,
        "hits": hits,
        "accuracy": hits as f64 / asked.max(1) as f64,
        "us_per_prediction": us,
        "detail": extra,
    })
}

/// Score every requested model on the logs; one JSON row each.
pub fn evaluate(o: &Options) -> Result<Value, Failure> {
    let logs: Vec<QueryLog> = o
        .logs
        .iter()
        .map(|p| load_queries(p).map_err(Failure::Config))
        .collect::<Result<_, _>>()?;
    let (asked, hits) = logs
        .iter()
        .map(|l| l.live(o.from_mission))
        .fold((0, 0), |s, l| (s.0 + l.0, s.1 + l.1));
    let online_asked: u64 = logs
        .iter()
        .flat_map(|l| &l.events)
        .filter(|e| {
            matches!(e, QueryEvent::Asked { online: true, mission, .. } if *mission >= o.from_mission)
        })
        .count() as u64;
    let mut rows = vec![row(
        "live".into(),
        asked,
        hits,
        f64::NAN,
        json!({"answered_by_online": online_asked}),
    )];
    for &(decay, vigilance, fallback) in &o.online {
        rows.push(online_row(
            &logs,
            decay,
            vigilance,
            fallback,
            o.from_mission,
        ));
    }
    if !o.models.is_empty() {
        let Some(data) = &o.data else {
            return Err(Failure::Config(
                "--models with --queries: the candidates are trained on D; give DATA (or --models \"\")"
                    .into(),
            ));
        };
        let d = load_opponent_data(data).map_err(Failure::Config)?;
        let (train, pooled) = training(&d);
        for name in &o.models {
            model_name(name)?;
            for &readout in &o.readouts {
                for &opponents in &o.opponents {
                    let (m, _) = candidate(&train, &pooled, d.seed, name, readout, opponents)?;
                    rows.push(offline_row(
                        &logs,
                        m.as_ref(),
                        (readout, opponents),
                        o.from_mission,
                    ));
                }
            }
        }
    }
    Ok(json!({
        "logs": o.logs.iter().map(|p| p.display().to_string()).collect::<Vec<_>>(),
        "queries": asked,
        "from_mission": o.from_mission,
        "learnt": logs
            .iter()
            .flat_map(|l| &l.events)
            .filter(|e| matches!(e, QueryEvent::Learnt { .. }))
            .count(),
        "rows": rows,
    }))
}

/// An online setting replayed over every log, each from an empty model.
fn online_row(
    logs: &[QueryLog],
    decay: f64,
    vigilance: f64,
    fallback: OnlineFallback,
    from: u64,
) -> Value {
    let (mut asked, mut hits, mut parts) = (0, 0, [(0u64, 0u64); 3]);
    let (mut predict, mut learn, mut learnt) = (0.0, 0.0, 0u64);
    for log in logs {
        let mut m = OnlineModel::new(&StateLayout::adapted(), decay, vigilance, fallback);
        let r = replay(log, &mut m, from);
        asked += r.asked;
        hits += r.hits;
        for (p, q) in parts.iter_mut().zip(r.parts) {
            p.0 += q.0;
            p.1 += q.1;
        }
        predict += r.predict.as_secs_f64();
        learn += r.learn.as_secs_f64();
        learnt += r.learnt;
    }
    let share = |(n, h): (u64, u64)| json!({"asked": n, "accuracy": h as f64 / n.max(1) as f64});
    row(
        format!(
            "online {}, decay {decay}, vigilance {vigilance}",
            spelled(fallback)
        ),
        asked,
        hits,
        1e6 * predict / asked.max(1) as f64,
        json!({
            "seen": share(parts[0]),
            "unseen": share(parts[1]),
            "frequencies": share(parts[2]),
            "us_per_learnt_move": 1e6 * learn / learnt.max(1) as f64,
            "learn_s": learn,
        }),
    )
}

/// An offline candidate asked every query of the logs.
fn offline_row(
    logs: &[QueryLog],
    m: &dyn OpponentModel,
    (readout, opponents): (Readout, Opponents),
    from: u64,
) -> Value {
    let (mut asked, mut hits) = (0u64, 0u64);
    let t0 = Instant::now();
    for e in logs.iter().flat_map(|l| &l.events) {
        if let QueryEvent::Asked {
            mission,
            opponent,
            state,
            valid,
            actual,
            ..
        } = e
        {
            if *mission < from {
                continue;
            }
            asked += 1;
            hits += u64::from(m.predict(*opponent as usize, state, *valid) == Some(*actual));
        }
    }
    let us = 1e6 * t0.elapsed().as_secs_f64() / asked.max(1) as f64;
    row(
        format!("{} {} {}", m.name(), spelled(readout), spelled(opponents)),
        asked,
        hits,
        us,
        Value::Null,
    )
}

/// The table `memas models --queries` prints.
pub fn table(v: &Value) -> String {
    let mut s = format!(
        "{} queries of missions {} on, and {} learnt moves, in {} log(s)\n",
        v["queries"],
        v["from_mission"],
        v["learnt"],
        v["logs"].as_array().map_or(0, Vec::len)
    );
    s.push_str(&format!(
        "{:<44} {:>8} {:>7} {:>7} {:>9} {:>9}\n",
        "model", "asked", "hit %", "seen %", "unseen %", "µs/pred"
    ));
    for r in v["rows"].as_array().into_iter().flatten() {
        let d = &r["detail"];
        s.push_str(&format!(
            "{:<44} {:>8} {:>7} {:>7} {:>9} {:>9}\n",
            r["model"].as_str().unwrap_or(""),
            r["asked"],
            pct(&r["accuracy"]),
            pct(&d["seen"]["accuracy"]),
            pct(&d["unseen"]["accuracy"]),
            r["us_per_prediction"]
                .as_f64()
                .map_or("-".into(), |u| format!("{u:.2}")),
        ));
    }
    s
}
