//! Candidate opponent models (spec §5.1): the models a navigator holds (their trait and names
//! are in [`crate::model`]) — FALCON
//! candidates trained on the recorded opponent data D with Table 2's vigilances, read out by
//! value (spec §5.2's Q readout), by direct code access, or as supervised ART (ARAM), the BP-Q
//! candidate, and the predators' own networks (the actual model). A candidate models all
//! predators with one network (`pooled`, the spec's reading) or each predator with its own,
//! trained on that predator's instances only (`apart`).

use std::time::{Duration, Instant};

use memas_world::rng::stream;
use memas_world::{Action, ActionSet, StateLayout, ACTIONS};
use rand::Rng;

use crate::falcon::{Falcon, FalconParams};
use crate::mlp::{BpQ, MlpParams};
use crate::model::{ModelName, OpponentModel};
use crate::online::OnlineModel;
use crate::predator::Instance;
use crate::scenario::{OnlineFallback, Readout};
use crate::td::greedy;

/// A FALCON candidate: one LEARN-mode presentation of every ⟨S, A, R⟩ with its own vigilance.
pub struct FalconModel {
    name: String,
    falcon: Falcon,
    readout: Readout,
}

impl FalconModel {
    /// Trained on the instances of `data` whose state has `state_len` entries (the others
    /// cannot be the predators' views of this layout, and are left out).
    pub fn train(
        name: &str,
        vigilance: [f64; 3],
        data: &[Instance],
        readout: Readout,
        state_len: usize,
    ) -> FalconModel {
        let params = FalconParams {
            vigilance: match readout {
                // supervised ART: a category's action label must match (match tracking raises
                // the state vigilance on a label conflict); the reward channel plays no part
                Readout::Aram => [vigilance[0], 1.0, 0.0],
                Readout::Q | Readout::Direct => vigilance,
            },
            ..FalconParams::default()
        };
        let mut falcon = Falcon::new(state_len, params);
        for d in data.iter().filter(|d| d.state.len() == state_len) {
            if let Some(a) = Action::new(d.action) {
                falcon.learn(&d.state, a, d.q);
            }
        }
        FalconModel {
            name: name.into(),
            falcon,
            readout,
        }
    }
}

impl OpponentModel for FalconModel {
    fn name(&self) -> &str {
        &self.name
    }
    fn predict(&self, _opponent: usize, state: &[f64], valid: ActionSet) -> Option<Action> {
        if self.readout == Readout::Aram {
            return self.falcon.label_within(state, valid);
        }
        if self.readout == Readout::Direct {
            if let Some(a) = self
                .falcon
                .direct_access(state)
                .filter(|a| valid.contains(*a))
            {
                return Some(a);
            }
        }
        let mut q = [0.0; ACTIONS];
        self.falcon.q_values(state, &mut q);
        greedy(&q, valid)
    }
    fn codes(&self) -> usize {
        self.falcon.committed()
    }
}

/// The BP-Q candidate: `epochs` online passes of backpropagation over D.
pub struct MlpModel {
    net: BpQ,
}

impl MlpModel {
    pub fn train(
        params: MlpParams,
        data: &[Instance],
        epochs: usize,
        rng: &mut impl Rng,
    ) -> MlpModel {
        let mut net = BpQ::new(StateLayout::adapted(), params, rng);
        for _ in 0..epochs {
            for d in data {
                if let Some(a) = Action::new(d.action) {
                    net.learn(&d.state, a, d.q);
                }
            }
        }
        MlpModel { net }
    }
}

impl OpponentModel for MlpModel {
    fn name(&self) -> &str {
        "mlp"
    }
    fn predict(&self, _opponent: usize, state: &[f64], valid: ActionSet) -> Option<Action> {
        let mut q = [0.0; ACTIONS];
        self.net.q_values(state, &mut q);
        greedy(&q, valid)
    }
    fn codes(&self) -> usize {
        self.net.hidden()
    }
}

/// The actual model: each predator's own frozen network, played exactly as the predator plays
/// it (greedy, ties to the lowest index).
pub struct ActualModel {
    predators: Vec<Falcon>,
}

impl ActualModel {
    pub fn new(predators: Vec<Falcon>) -> ActualModel {
        ActualModel { predators }
    }
}

impl OpponentModel for ActualModel {
    fn name(&self) -> &str {
        "actual"
    }
    fn predict(&self, opponent: usize, state: &[f64], valid: ActionSet) -> Option<Action> {
        let f = self.predators.get(opponent)?;
        let mut q = [0.0; ACTIONS];
        f.q_values(state, &mut q);
        greedy(&q, valid)
    }
    fn codes(&self) -> usize {
        self.predators.iter().map(|f| f.committed()).sum()
    }
}

/// One model per predator, each trained on that predator's instances only and asked about that
/// predator only (`navigator.prediction.opponents = "apart"`).
pub struct Apart {
    models: Vec<Box<dyn OpponentModel>>,
}

impl OpponentModel for Apart {
    fn name(&self) -> &str {
        self.models.first().map_or("", |m| m.name())
    }
    fn predict(&self, opponent: usize, state: &[f64], valid: ActionSet) -> Option<Action> {
        self.models.get(opponent)?.predict(0, state, valid)
    }
    fn codes(&self) -> usize {
        self.models.iter().map(|m| m.codes()).sum()
    }
}

/// One model for all predators with the predator's index in its input: each instance's state
/// is the predator's view followed by a one-hot of its index among the `predators`
/// (`navigator.prediction.opponents = "indexed"`).
pub struct Indexed {
    model: Box<dyn OpponentModel>,
    predators: usize,
}

impl Indexed {
    /// `state` with predator `opponent`'s one-hot index appended.
    fn input(state: &[f64], opponent: usize, predators: usize) -> Vec<f64> {
        let mut v = Vec::with_capacity(state.len() + predators);
        v.extend_from_slice(state);
        v.extend((0..predators).map(|k| f64::from(u8::from(k == opponent))));
        v
    }
}

impl OpponentModel for Indexed {
    fn name(&self) -> &str {
        self.model.name()
    }
    fn predict(&self, opponent: usize, state: &[f64], valid: ActionSet) -> Option<Action> {
        if opponent >= self.predators {
            return None;
        }
        let x = Indexed::input(state, opponent, self.predators);
        self.model.predict(0, &x, valid)
    }
    fn codes(&self) -> usize {
        self.model.codes()
    }
}

/// The `table` candidate: the online model's structure trained on D, frozen.
pub struct TableModel {
    model: OnlineModel,
}

impl TableModel {
    /// Every instance of `data` learnt in order (plain counts: D does not change).
    pub fn train(data: &[Instance], vigilance: f64) -> TableModel {
        let mut model = OnlineModel::new(
            &StateLayout::adapted(),
            1.0,
            vigilance,
            OnlineFallback::Aram,
        );
        for d in data {
            if let Some(a) = Action::new(d.action) {
                model.learn(0, &d.state, a, true);
            }
        }
        TableModel { model }
    }
}

impl OpponentModel for TableModel {
    fn name(&self) -> &str {
        "table"
    }
    fn predict(&self, _opponent: usize, state: &[f64], valid: ActionSet) -> Option<Action> {
        self.model.predict(0, state, valid)
    }
    fn codes(&self) -> usize {
        self.model.codes()
    }
}

/// What candidate models are trained from.
pub struct Training<'a> {
    /// D as one slice for all predators (`pooled`), or one slice per predator (`apart`,
    /// `indexed`).
    pub segments: Vec<&'a [Instance]>,
    /// FALCON candidates learn all predators' slices in one network, the predator's index
    /// appended to its view (`indexed`).
    pub indexed: bool,
    pub readout: Readout,
    /// The predators' own networks (the `actual` model).
    pub actual: Option<&'a [Falcon]>,
    pub mlp: &'a MlpParams,
    pub mlp_epochs: usize,
    pub seed: u64,
    /// State vigilance of the `table` candidate's ART (`navigator.prediction.online_vigilance`).
    pub table_vigilance: f64,
}

impl Training<'_> {
    /// Model `name` trained on segment `k` of D (for navigator `index`).
    fn one(
        &self,
        name: ModelName,
        data: &[Instance],
        k: usize,
        index: usize,
    ) -> Box<dyn OpponentModel> {
        self.one_of(name, data, k, index, StateLayout::adapted().len())
    }

    /// [`Training::one`] for FALCON inputs of `state_len` entries (the view, and the
    /// predator's index when `indexed`).
    fn one_of(
        &self,
        name: ModelName,
        data: &[Instance],
        k: usize,
        index: usize,
        state_len: usize,
    ) -> Box<dyn OpponentModel> {
        match name {
            ModelName::Falcon(n, v) => {
                Box::new(FalconModel::train(n, v, data, self.readout, state_len))
            }
            ModelName::Mlp => {
                // the pooled candidate keeps the stream it always had
                let s = if k == 0 {
                    "candidate-mlp".to_string()
                } else {
                    format!("candidate-mlp/{k}")
                };
                Box::new(MlpModel::train(
                    self.mlp.clone(),
                    data,
                    self.mlp_epochs,
                    &mut stream(self.seed, "navigator", index as u64, &s),
                ))
            }
            ModelName::Table => Box::new(TableModel::train(data, self.table_vigilance)),
            ModelName::Actual => unreachable!("the actual model is not trained"),
        }
    }
}

/// Build navigator `index`'s candidate models from their names, training each on `t`; returns
/// the models and the training wall time (MT, Table 3).
pub fn build_models(
    names: &[String],
    t: &Training,
    index: usize,
) -> Result<(Vec<Box<dyn OpponentModel>>, Duration), String> {
    let t0 = Instant::now();
    let mut out: Vec<Box<dyn OpponentModel>> = Vec::new();
    for n in names {
        let m: Box<dyn OpponentModel> = match ModelName::parse(n) {
            Some(ModelName::Actual) => Box::new(ActualModel::new(
                t.actual
                    .ok_or("the `actual` model needs predator.checkpoints")?
                    .to_vec(),
            )),
            Some(name @ ModelName::Falcon(..)) if t.indexed => {
                let predators = t.segments.len();
                let data: Vec<Instance> = t
                    .segments
                    .iter()
                    .enumerate()
                    .flat_map(|(k, seg)| {
                        seg.iter().map(move |d| Instance {
                            state: Indexed::input(&d.state, k, predators),
                            ..d.clone()
                        })
                    })
                    .collect();
                Box::new(Indexed {
                    model: t.one_of(
                        name,
                        &data,
                        0,
                        index,
                        StateLayout::adapted().len() + predators,
                    ),
                    predators,
                })
            }
            Some(name) => match t.segments.as_slice() {
                [all] => t.one(name, all, 0, index),
                parts => Box::new(Apart {
                    models: parts
                        .iter()
                        .enumerate()
                        .map(|(k, d)| t.one(name, d, k, index))
                        .collect(),
                }),
            },
            None => return Err(format!("unknown model `{n}`")),
        };
        out.push(m);
    }
    Ok((out, t0.elapsed()))
}

/// The share of `data` — instances of predator `opponent` — whose recorded action `model`
/// predicts (every action taken as valid; meaningful for data recorded with
/// `record_actions = "chosen"`).
pub fn accuracy(model: &dyn OpponentModel, opponent: usize, data: &[Instance]) -> f64 {
    if data.is_empty() {
        return f64::NAN;
    }
    let hits = data
        .iter()
        .filter(|d| {
            model
                .predict(opponent, &d.state, ActionSet::ALL)
                .map(|a| a.index() as u8)
                == Some(d.action)
        })
        .count();
    hits as f64 / data.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two predators that answer one view with different moves: one network pooled over both
    /// can give only one answer; one per predator, or one with the predator's index in its
    /// input, gives each its own.
    #[test]
    fn a_candidate_with_the_predators_index_tells_two_policies_apart() {
        let n = StateLayout::adapted().len();
        let view: Vec<f64> = (0..n).map(|i| (i % 3) as f64 / 2.0).collect();
        let moves = [Action::LEFT, Action::RIGHT];
        let d: Vec<Vec<Instance>> = moves
            .iter()
            .map(|a| {
                (0..5)
                    .map(|_| Instance {
                        state: view.clone(),
                        action: a.index() as u8,
                        q: 0.5,
                    })
                    .collect()
            })
            .collect();
        let all: Vec<Instance> = d.concat();
        let mlp = MlpParams::default();
        let answers = |segments: Vec<&[Instance]>, indexed: bool| {
            let t = Training {
                segments,
                indexed,
                readout: Readout::Aram,
                actual: None,
                mlp: &mlp,
                mlp_epochs: 1,
                seed: 1,
                table_vigilance: 0.95,
            };
            let (m, _) = build_models(&["H2".to_string()], &t, 0).unwrap();
            [0, 1].map(|k| m[0].predict(k, &view, ActionSet::ALL))
        };
        let pooled = answers(vec![&all[..]], false);
        assert_eq!(pooled[0], pooled[1], "{pooled:?}");
        let want = moves.map(Some);
        assert_eq!(answers(vec![&d[0][..], &d[1][..]], false), want);
        assert_eq!(answers(vec![&d[0][..], &d[1][..]], true), want);
        // the index goes in as a one-hot after the view
        assert_eq!(Indexed::input(&view, 1, 2)[n..], [0.0, 1.0]);
    }
}
