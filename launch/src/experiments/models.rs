//! `memas models`: how well each candidate opponent model predicts the predators' recorded
//! moves, per predator and pooled, trained on the first part of each predator's instances in
//! D and tested on the rest — for every readout (the spec's Q readout, direct access, supervised
//! ART), pooled or one network per predator, and the online model learning the same instances
//! in their recorded order (predict, then update).

use std::path::PathBuf;

use memas_agents::model::{ModelName, OpponentModel, ONLINE};
use memas_agents::online::OnlineModel;
use memas_agents::predator::Instance;
use memas_agents::prediction::{accuracy, build_models, Training};
use memas_agents::scenario::{OnlineFallback, OnlineForget, Opponents, Readout};
use memas_agents::store::{load_opponent_data, OpponentData};
use memas_world::{Action, ActionSet, StateLayout};
use serde_json::{json, Value};

use crate::Failure;

/// An online model's settings: decay, vigilance, fallback, forgetting.
pub type OnlineSetting = (f64, f64, OnlineFallback, OnlineForget);

/// What to evaluate.
pub struct Options {
    pub data: PathBuf,
    pub models: Vec<String>,
    pub readouts: Vec<Readout>,
    pub opponents: Vec<Opponents>,
    /// Share of each predator's instances (its last) held out of training.
    pub holdout: f64,
    /// Train on all of `data`, test on this file instead.
    pub test: Option<PathBuf>,
    /// The online model's (decay, vigilance, fallback, forgetting) settings to evaluate.
    pub online: Vec<OnlineSetting>,
}

/// Each predator's instances of `d` (all of D as one when the file does not say whose).
fn segments(d: &OpponentData) -> Vec<&[Instance]> {
    d.by_predator().unwrap_or_else(|| vec![&d.instances[..]])
}

/// The share of `test[k]` (predator k's instances) that `predict` names, per predator, and
/// over all of them.
fn scored(test: &[&[Instance]], mut predict: impl FnMut(usize, &Instance) -> bool) -> Value {
    let mut by = Vec::new();
    let (mut hits, mut n) = (0usize, 0usize);
    for (k, part) in test.iter().enumerate() {
        let h = part.iter().filter(|d| predict(k, d)).count();
        by.push(h as f64 / part.len().max(1) as f64);
        hits += h;
        n += part.len();
    }
    json!({"all": hits as f64 / n.max(1) as f64, "by_predator": by})
}

/// A scenario setting's value as a scenario file spells it (its serde name, e.g. `aram`).
pub fn spelled<T: serde::Serialize>(v: T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|x| x.as_str().map(String::from))
        .unwrap_or_default()
}

/// The scenario setting's value spelled `s` as in a scenario file, if it is one.
pub fn parse_spelled<T: serde::de::DeserializeOwned>(s: &str) -> Option<T> {
    serde_json::from_value(Value::String(s.into())).ok()
}

/// Evaluate every requested model; one JSON row each.
pub fn evaluate(o: &Options) -> Result<Value, Failure> {
    let d = load_opponent_data(&o.data).map_err(Failure::Config)?;
    let other = match &o.test {
        Some(p) => Some(load_opponent_data(p).map_err(Failure::Config)?),
        None => None,
    };
    let (train, test): (Vec<&[Instance]>, Vec<&[Instance]>) = match &other {
        Some(t) => (segments(&d), segments(t)),
        None => segments(&d)
            .into_iter()
            .map(|s| s.split_at(((1.0 - o.holdout) * s.len() as f64).round() as usize))
            .unzip(),
    };
    if train.len() != test.len() {
        return Err(Failure::Config(format!(
            "--test: {} predators, the data {}",
            test.len(),
            train.len()
        )));
    }
    let pooled: Vec<Instance> = train.iter().flat_map(|s| s.iter().cloned()).collect();
    let split = Split {
        train: &train,
        test: &test,
        pooled: &pooled,
        seed: d.seed,
    };
    let mut rows = Vec::new();
    for name in &o.models {
        let kind = model_name(name)?;
        for &readout in &o.readouts {
            // the MLP has one readout
            if matches!(kind, ModelName::Mlp | ModelName::Table) && readout != o.readouts[0] {
                continue;
            }
            for &opponents in &o.opponents {
                rows.push(split.offline(name, kind, readout, opponents)?);
            }
        }
    }
    for &(decay, vigilance, fallback, _) in &o.online {
        rows.extend(split.online(decay, vigilance, fallback));
    }
    Ok(json!({
        "data": o.data.display().to_string(),
        "instances": d.instances.len(),
        "predators": train.len(),
        "train_instances": pooled.len(),
        "test_instances": test.iter().map(|s| s.len()).sum::<usize>(),
        "told_apart": !d.per_predator.is_empty(),
        "rows": rows,
    }))
}

/// The instances a model is trained on (each predator's, and all of them pooled) and tested
/// on (each predator's).
struct Split<'a> {
    train: &'a [&'a [Instance]],
    test: &'a [&'a [Instance]],
    pooled: &'a [Instance],
    /// The data's seed, the models' training seed.
    seed: u64,
}

/// Candidate `name` trained on `train` (each predator's instances; `pooled`: all of them) with
/// this readout and these opponents, and its training time.
pub fn candidate(
    train: &[&[Instance]],
    pooled: &[Instance],
    seed: u64,
    name: &str,
    readout: Readout,
    opponents: Opponents,
) -> Result<(Box<dyn OpponentModel>, std::time::Duration), Failure> {
    let segments = match opponents {
        Opponents::Pooled => vec![pooled],
        Opponents::Apart | Opponents::Indexed => train.to_vec(),
    };
    let t = Training {
        segments,
        indexed: opponents == Opponents::Indexed,
        readout,
        actual: None,
        mlp: &memas_agents::MlpParams::default(),
        mlp_epochs: 1,
        seed,
        table_vigilance: 0.95,
    };
    let (mut models, mt) = build_models(&[name.to_string()], &t, 0).map_err(Failure::Config)?;
    Ok((models.remove(0), mt))
}

/// A model name of `--models`: a candidate trained on D.
pub fn model_name(name: &str) -> Result<ModelName, Failure> {
    ModelName::parse(name)
        .filter(|m| m.needs_data())
        .ok_or_else(|| {
            Failure::Config(format!(
                "--models: unknown model `{name}` (L1 L2 M1 M2 H1 H2 mlp table)"
            ))
        })
}

/// Each predator's instances of `d`, and all of them pooled.
pub fn training(d: &OpponentData) -> (Vec<&[Instance]>, Vec<Instance>) {
    let train = segments(d);
    let pooled = train.iter().flat_map(|s| s.iter().cloned()).collect();
    (train, pooled)
}

/// Does model `m` name the action of instance `d` of predator `k`?
fn names(m: &dyn OpponentModel, k: usize, d: &Instance) -> bool {
    m.predict(k, &d.state, ActionSet::ALL)
        .map(|a| a.index() as u8)
        == Some(d.action)
}

impl Split<'_> {
    /// A candidate trained on D with this readout and these opponents: its training time,
    /// size, and accuracy on its training instances and on the test.
    fn offline(
        &self,
        name: &str,
        kind: ModelName,
        readout: Readout,
        opponents: Opponents,
    ) -> Result<Value, Failure> {
        let (model, mt) = candidate(self.train, self.pooled, self.seed, name, readout, opponents)?;
        let m: &dyn OpponentModel = model.as_ref();
        let n: usize = self.train.iter().map(|s| s.len()).sum();
        let train_acc = self
            .train
            .iter()
            .enumerate()
            .map(|(k, s)| accuracy(m, k, s) * s.len() as f64)
            .sum::<f64>()
            / n.max(1) as f64;
        Ok(json!({
            "model": name,
            "readout": match kind {
                ModelName::Mlp => "q".to_string(),
                ModelName::Table => "table".to_string(),
                _ => spelled(readout),
            },
            "opponents": spelled(opponents),
            "mt_s": mt.as_secs_f64(),
            "codes": m.codes(),
            "train_accuracy": train_acc,
            "holdout": scored(self.test, |k, d| names(m, k, d)),
        }))
    }

    /// The online model with these settings, learning the training instances in their
    /// recorded order: tested as trained (`frozen`) and as a navigator uses it (`learning`:
    /// every move predicted, then learnt).
    fn online(&self, decay: f64, vigilance: f64, fallback: OnlineFallback) -> [Value; 2] {
        let t0 = std::time::Instant::now();
        let mut m = OnlineModel::new(&StateLayout::adapted(), decay, vigilance, fallback);
        for (k, s) in self.train.iter().enumerate() {
            for d in s.iter() {
                if let Some(a) = Action::new(d.action) {
                    m.learn(k, &d.state, a, true);
                }
            }
        }
        let mt = t0.elapsed().as_secs_f64();
        let codes = m.codes();
        // as trained, without learning the held-out part: an offline table + ART classifier
        let frozen = scored(self.test, |k, d| names(&m, k, d));
        let learning = scored(self.test, |k, d| {
            let hit = names(&m, k, d);
            if let Some(a) = Action::new(d.action) {
                m.learn(k, &d.state, a, true);
            }
            hit
        });
        [("frozen", frozen), ("learning", learning)].map(|(mode, acc)| {
            json!({
                "model": ONLINE,
                "readout": format!("{mode}: table + {}, decay {decay}, vigilance {vigilance}", spelled(fallback)),
                "opponents": "apart",
                "mt_s": mt,
                "codes": codes,
                "train_accuracy": Value::Null,
                "holdout": acc,
            })
        })
    }
}

/// A share as a table cell: in % to one decimal, `-` when there is none.
pub fn pct(x: &Value) -> String {
    x.as_f64()
        .map_or("-".to_string(), |f| format!("{:.1}", 100.0 * f))
}

/// The table `memas models` prints.
pub fn table(v: &Value) -> String {
    let mut s = format!(
        "{} instances of {} predator(s) ({} for training, {} held out: the last part of each predator's){}\n",
        v["instances"],
        v["predators"],
        v["train_instances"],
        v["test_instances"],
        if v["told_apart"].as_bool() == Some(true) {
            ""
        } else {
            "; the file does not say which instances are whose: one segment"
        }
    );
    s.push_str("model   readout  opponents    MT s     size  train %  held-out %  by predator %\n");
    for r in v["rows"].as_array().into_iter().flatten() {
        let by: Vec<String> = r["holdout"]["by_predator"]
            .as_array()
            .into_iter()
            .flatten()
            .map(pct)
            .collect();
        s.push_str(&format!(
            "{:<7} {:<8} {:<9} {:>7.3} {:>8} {:>8} {:>11}  {}\n",
            r["model"].as_str().unwrap_or(""),
            r["readout"]
                .as_str()
                .unwrap_or("")
                .split(':')
                .next()
                .unwrap_or(""),
            r["opponents"].as_str().unwrap_or(""),
            r["mt_s"].as_f64().unwrap_or(f64::NAN),
            r["codes"],
            pct(&r["train_accuracy"]),
            pct(&r["holdout"]["all"]),
            by.join(" / ")
        ));
        if r["model"] == ONLINE {
            s.push_str(&format!(
                "        ({})\n",
                r["readout"].as_str().unwrap_or("")
            ));
        }
    }
    s
}
