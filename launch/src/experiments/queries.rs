//! `memas models --queries FILE…`: opponent models scored on what navigators were asked in a
//! run (the query logs of `navigator.prediction.queries`, [`memas_agents::queries`]) rather
//! than on D's own distribution — the benchmark a fallback for unseen views must win on.
//!
//! Every online setting replays each log from nothing, as the live model learnt it (predict,
//! then update); every offline candidate is trained on D and asked the logs' queries, frozen.
//! The live model's own answers, kept in the logs, are the first row: an online setting equal
//! to the live one reproduces them exactly.

use std::path::PathBuf;

use memas_agents::model::OpponentModel;
use memas_agents::online::OnlineModel;
use memas_agents::predator::Instance;
use memas_agents::queries::{replay, Frozen, QueryEvent, QueryLog, Replay};
use memas_agents::scenario::{OnlineForget, Opponents, Readout};
use memas_agents::store::{load_opponent_data, load_queries};
use memas_world::StateLayout;
use serde_json::{json, Value};

use super::models::{candidate, model_name, pct, spelled, training, OnlineSetting};
use crate::Failure;

/// Most predators a log may name (a scenario's field holds far fewer).
const MAX_PREDATORS: usize = 1024;

/// What to score on the logs.
pub struct Options {
    pub logs: Vec<PathBuf>,
    /// D, for the offline candidates (`models`).
    pub data: Option<PathBuf>,
    pub models: Vec<String>,
    pub readouts: Vec<Readout>,
    pub opponents: Vec<Opponents>,
    /// Each online setting.
    pub online: Vec<OnlineSetting>,
    /// Score the queries of missions from this one on (every move is learnt from).
    pub from_mission: u64,
    /// Also each online setting primed with D: it learns D's moves before the log's.
    pub prime: bool,
}

/// One row: a model's hits on the queries, on the capture threats among them and on the
/// filter's virtual moves, and its cost.
fn row(name: String, r: &Replay, extra: Value) -> Value {
    // none: NaN, written as null and shown as -
    let share = |(n, h): (u64, u64)| h as f64 / n as f64;
    let predictions = r.asked + r.virtual_moves;
    json!({
        "model": name,
        "asked": r.asked,
        "hits": r.hits,
        "accuracy": share((r.asked, r.hits)),
        "threats": r.threats.0,
        "threat_accuracy": share(r.threats),
        "virtual_dangers": r.dangers.0,
        "danger_recall": share(r.dangers),
        "virtual_safe": r.safe.0,
        "false_alarms": 1.0 - share(r.safe),
        "us_per_prediction": 1e6 * r.predict.as_secs_f64() / predictions as f64,
        "detail": extra,
    })
}

/// The logs of `paths`, each checked.
fn load_logs(paths: &[PathBuf]) -> Result<Vec<QueryLog>, Failure> {
    let state_len = StateLayout::adapted().len();
    paths
        .iter()
        .map(|p| {
            let log = load_queries(p).map_err(Failure::Config)?;
            log.check(MAX_PREDATORS, state_len)
                .map_err(|e| Failure::Config(format!("{}: {e}", p.display())))?;
            Ok(log)
        })
        .collect()
}

/// The live answers' row: their hits on the queries of missions `from` on, and on the
/// capture threats among them.
fn live_row(logs: &[QueryLog], from: u64) -> Value {
    let asked = logs
        .iter()
        .map(|l| l.live(from))
        .fold((0, 0), |s, l| (s.0 + l.0, s.1 + l.1));
    let mut live = Replay {
        asked: asked.0,
        hits: asked.1,
        ..Replay::default()
    };
    let mut online = 0u64;
    for e in logs.iter().flat_map(|l| &l.events) {
        if let QueryEvent::Asked {
            mission,
            threat,
            answered,
            actual,
            online: by_online,
            ..
        } = e
        {
            if *mission < from {
                continue;
            }
            online += u64::from(*by_online);
            if *threat {
                live.threats.0 += 1;
                live.threats.1 += u64::from(*answered == Some(*actual));
            }
        }
    }
    let mut v = row("live".into(), &live, json!({"answered_by_online": online}));
    // the live answers were not timed
    v["us_per_prediction"] = Value::Null;
    v
}

/// Score every requested model on the logs; one JSON row each.
pub fn evaluate(o: &Options) -> Result<Value, Failure> {
    let logs = load_logs(&o.logs)?;
    let live = live_row(&logs, o.from_mission);
    let asked = live["asked"].clone();
    let mut rows = vec![live];
    let d = match &o.data {
        Some(p) => Some(load_opponent_data(p).map_err(Failure::Config)?),
        None if !o.models.is_empty() || o.prime => {
            return Err(Failure::Config(
                "--models or --prime with --queries: the candidates are trained on D, a primed model learns it; give DATA (or --models \"\")"
                    .into(),
            ))
        }
        None => None,
    };
    let primes: &[bool] = if o.prime { &[false, true] } else { &[false] };
    let by_predator = match &d {
        Some(d) if o.prime => Some(d.by_predator().ok_or_else(|| {
            Failure::Config(format!(
                "--prime: {} does not hold each predator's moves apart",
                o.data
                    .as_ref()
                    .map_or(String::new(), |p| p.display().to_string())
            ))
        })?),
        _ => None,
    };
    for &setting in &o.online {
        for &primed in primes {
            let prime = by_predator.as_deref().filter(|_| primed);
            rows.push(online_row(&logs, setting, prime, o.from_mission));
        }
    }
    if let Some(d) = d.as_ref().filter(|_| !o.models.is_empty()) {
        let (train, pooled) = training(d);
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
    (decay, vigilance, fallback, forget): OnlineSetting,
    prime: Option<&[&[Instance]]>,
    from: u64,
) -> Value {
    let mut r = Replay::default();
    for log in logs {
        let mut m = OnlineModel::new(&StateLayout::adapted(), decay, vigilance, fallback)
            .with_forget(forget);
        if let Some(by_predator) = prime {
            m.prime(by_predator);
        }
        r.add(&replay(log, &mut m, from));
    }
    let share = |(n, h): (u64, u64)| json!({"asked": n, "accuracy": h as f64 / n.max(1) as f64});
    let learn = r.learn.as_secs_f64();
    row(
        format!(
            "online {}, decay {decay}, vigilance {vigilance}{}{}",
            spelled(fallback),
            if forget == OnlineForget::None {
                ""
            } else {
                ", forgets"
            },
            if prime.is_some() {
                ", primed with D"
            } else {
                ""
            }
        ),
        &r,
        json!({
            "seen": share(r.parts[0]),
            "unseen": share(r.parts[1]),
            "frequencies": share(r.parts[2]),
            "us_per_learnt_move": 1e6 * learn / r.learnt.max(1) as f64,
            "learn_s": learn,
            "disagreements_with_live": r.disagreements,
        }),
    )
}

/// An offline candidate asked every query of the logs, frozen.
fn offline_row(
    logs: &[QueryLog],
    m: &dyn OpponentModel,
    (readout, opponents): (Readout, Opponents),
    from: u64,
) -> Value {
    let mut r = Replay::default();
    for log in logs {
        r.add(&replay(log, &mut Frozen(m), from));
    }
    row(
        format!("{} {} {}", m.name(), spelled(readout), spelled(opponents)),
        &r,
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
        "{:<44} {:>8} {:>7} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9}\n",
        "model",
        "asked",
        "hit %",
        "seen %",
        "unseen %",
        "threats %",
        "danger %",
        "alarm %",
        "µs/pred"
    ));
    for r in v["rows"].as_array().into_iter().flatten() {
        let d = &r["detail"];
        s.push_str(&format!(
            "{:<44} {:>8} {:>7} {:>7} {:>9} {:>9} {:>9} {:>9} {:>9}\n",
            r["model"].as_str().unwrap_or(""),
            r["asked"],
            pct(&r["accuracy"]),
            pct(&d["seen"]["accuracy"]),
            pct(&d["unseen"]["accuracy"]),
            pct(&r["threat_accuracy"]),
            pct(&r["danger_recall"]),
            pct(&r["false_alarms"]),
            r["us_per_prediction"]
                .as_f64()
                .map_or("-".into(), |u| format!("{u:.2}")),
        ));
    }
    s
}
