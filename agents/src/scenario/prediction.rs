//! The `[navigator.prediction]` table: behaviour prediction's settings — the confidence
//! score and its window, the readout, the teacher's choice of model, the online model and its
//! fallback, which opponents the models are of, and the model files.

use memas_world::mission::ConfigError;
use memas_world::scenario::ChangedDefault;
use serde::{Deserialize, Serialize};

use crate::td::EpsSchedule;

/// What a confidence update scores (spec §9 #2; docs/results/table3.md "The confidence score"
/// for the evidence behind the default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PredictionScore {
    /// The navigator survived the encounter (was not caught): the paper's "success
    /// interaction" (§4.2, eq. of line 25), the opposite of the "fail interaction" for which
    /// an action is discarded. A departure from spec §9 #2's default, which the spec keeps
    /// selectable.
    #[default]
    Survival,
    /// Spec §9 #2's default: the opponent's actual new cell equals the predicted one. No
    /// candidate is right half the time, so every confidence sinks to −conf_limit and the
    /// model choice degenerates to the lowest index.
    Cell,
    /// The predator made the predicted move (the exact-move hit of `prediction_accuracy`),
    /// scored only where that move is known: the navigator moved as the prediction assumed
    /// and the predator's move was reconstructed. A model right more often than not climbs;
    /// one right less often sinks. Not in the paper or the spec (docs/readings.md, "The
    /// confidence score").
    Move,
    /// The same checked moves as `move`, but the confidence follows the model's recent
    /// exact-move hit rate: each checked prediction moves it 1/[`RATE_WINDOW`] of the way
    /// towards +conf_limit on a hit and −conf_limit on a miss (in integer thousandths, rounded
    /// toward zero), so it settles near conf_limit·(2·rate − 1). Models are ranked by how often they are right
    /// even when none is right half the time — where `move`'s ±1 walk sinks every model to
    /// −conf_limit and the choice falls to the lowest index (after predators change,
    /// docs/readings.md). Not in the paper or the spec.
    Rate,
}

/// How many checked predictions the `rate` score averages over (the weight of one is
/// 1/RATE_WINDOW).
pub const RATE_WINDOW: i32 = 32;

/// How a FALCON candidate reads out the opponent's action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Readout {
    /// argmax over the opponent's valid actions of the model's Q(s, a) (spec §5.2): the
    /// recorded values hardly rank actions (docs/results/predators.md).
    Q,
    /// FALCON's direct code access (spec §1.7): the action of the node that best matches the
    /// state; the Q readout when the uncommitted node wins or the action is not valid.
    Direct,
    /// Supervised ART (ARAM / fuzzy ARTMAP): trained with the state and action channels, a
    /// category's action label must match (action vigilance 1, match tracking on a conflict;
    /// the state vigilance is the candidate's ρ^1), and read out by presenting the state with
    /// the action channel as don't-care: the label of the best committed node among the valid
    /// actions. Reads behaviour, not values (docs/results/opponents.md). FALCON candidates
    /// only; the MLP keeps its Q readout. A departure from the spec's readout, made with
    /// evidence (docs/readings.md).
    #[default]
    Aram,
}

/// How a teacher chooses the model it predicts with for a student (Alg. 3 line 9).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum TeacherChoice {
    /// As for itself: ε-greedy by confidence, with its own `eps_model` (spec §5.3 step 2),
    /// drawing from a stream named after (mission, step, student).
    #[default]
    Explore,
    /// Its most confident model, always.
    Greedy,
}

/// What becomes of a teacher's predictions for a student made after the teacher's own mission
/// ended (it then observes no more steps of the mission).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum AfterEnd {
    /// Scored at the teacher's next step, on the outcome the student's next request or its
    /// report carries (spec §5.3 step 6 scores every prediction made for a student).
    #[default]
    Score,
    /// Dropped unscored (the builds before).
    Drop,
}

/// What the online model answers for a state it has not seen.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum OnlineFallback {
    /// Supervised ART over every observed move (state vigilance `online_vigilance`).
    #[default]
    Aram,
    /// Tables of coarser views: the state without the mine sonar, then without the other
    /// predators' sonar, then the bearing alone.
    Backoff,
    /// A classification tree (CART, Gini) over the raw inputs of the learnt views, retrained
    /// as they grow.
    Tree,
    /// A forest of such trees, each on part of the views and of the inputs, by majority.
    Forest,
}

/// Whether the online model forgets a predator that changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum OnlineForget {
    /// Never: decayed table counts are all that follows a change.
    #[default]
    None,
    /// A drift detector (DDM) over each predator's predict-then-update outcomes: when the
    /// error rate since the predator's model was last reset rises well above its lowest
    /// level, the model of that predator is reset and learns anew.
    Ddm,
}

/// How a candidate models the several predators.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Opponents {
    /// One network for all predators, trained on all of D (the spec's reading of §5.1).
    Pooled,
    /// One network per predator, each trained on that predator's instances only, asked about
    /// that predator only: the predators learned different policies (a departure from the
    /// spec's reading, made with evidence: docs/readings.md).
    #[default]
    Apart,
    /// One network for all predators, trained on all of D with the predator's index appended
    /// to its view (one-hot), asked with the index of the predator it predicts. FALCON
    /// candidates only: `mlp` and `table` are one per predator under it, as with `apart`.
    Indexed,
}

/// Files candidate models are trained from ([`PredictionSpec::needs`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ModelFiles {
    /// The opponent data D (every model but `actual`).
    pub data: bool,
    /// The predators' checkpoints (the `actual` model).
    pub checkpoints: bool,
}

/// `[navigator.prediction]`: behaviour prediction (spec §5.2) and its candidate models (§5.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredictionSpec {
    pub enabled: bool,
    /// An opponent is detected within this Chebyshev distance (spec §9 #1).
    pub radius: i32,
    /// The opponent data D (written by `memas train-predators`); needed by every model but
    /// `actual`.
    pub data: String,
    /// Candidate models per navigator: one list for all navigators, or one list per navigator
    /// (partitioned model sets, spec §5.3). Names: `L1` ρ=(0.05,0.05,0.05), `L2`
    /// (0.05,0.05,0.1), `M1` (0.2,0.2,0.5), `M2` (0.5,0.5,0.5), `H1` (0.5,0.5,0.9), `H2`
    /// (0.9,0.9,0.9) — Table 2's FALCON candidates —, `mlp` (BP-Q, §2.1), `table` (the online
    /// model's structure trained on D), and `actual` (the predators' own checkpoints from
    /// `predator.checkpoints`).
    pub models: Vec<Vec<String>>,
    /// Model exploration `eps_model`: 1.0, −0.0005 per prediction, floor 0 (spec §9 #4).
    pub eps_model: EpsSchedule,
    /// Confidences are clamped to [−conf_limit, conf_limit] (spec §9 #3).
    pub conf_limit: i32,
    pub score: PredictionScore,
    /// Online passes over D when training the MLP candidate (spec §10 #17).
    pub mlp_epochs: usize,
    /// How FALCON candidates read out the predicted action.
    pub readout: Readout,
    /// One network for all predators (`pooled`) or one per predator (`apart`).
    pub opponents: Opponents,
    /// Add the online model ([`crate::online`]) to every navigator's candidates: learnt from
    /// the predator moves the navigator observes, alone when `models` is empty.
    pub online: bool,
    /// Per update, an online table entry's counts are multiplied by this before the observed
    /// action is counted (1 = plain counts; lower forgets faster, for predators that change).
    pub online_decay: f64,
    /// State vigilance of the online model's supervised-ART fallback for unseen states.
    pub online_vigilance: f64,
    /// What the online model answers for an unseen state.
    pub online_fallback: OnlineFallback,
    /// Whether the online model forgets a predator that changed.
    pub online_forget: OnlineForget,
    /// The online model first learns the opponent data D (`data`, each predator's recorded
    /// moves), then goes on learning online: D's views include the captures that navigators
    /// which predict rarely let the predators make.
    pub online_prime: bool,
    /// How a teacher chooses its model for a student's prediction.
    pub teacher_choice: TeacherChoice,
    /// A teacher's predictions for a student after its own mission ended: scored or dropped.
    pub after_end: AfterEnd,
    /// A teacher's demonstration also teaches the student's online model: the moves the
    /// teacher's model predicted for the detected predators after the demonstrated move go
    /// with the demonstration, and the student's online model learns them as if observed.
    pub teach_models: bool,
    /// Write each navigator's query log ([`crate::queries`]: every checked prediction's view,
    /// valid moves, answer and the predator's move, and every move the online model learnt)
    /// into this folder when the run ends, as `navigator-N.queries`; empty: none. `memas
    /// models --queries FILE` scores online models on it.
    pub queries: String,
}

impl Default for PredictionSpec {
    fn default() -> Self {
        PredictionSpec {
            enabled: false,
            radius: 2,
            data: String::new(),
            models: Vec::new(),
            eps_model: EpsSchedule::EPS_MODEL,
            conf_limit: 100,
            score: PredictionScore::Survival,
            mlp_epochs: 1,
            readout: Readout::Aram,
            opponents: Opponents::Apart,
            online: false,
            online_decay: 0.5,
            online_vigilance: 0.95,
            online_fallback: OnlineFallback::Aram,
            online_forget: OnlineForget::None,
            online_prime: false,
            teacher_choice: TeacherChoice::Explore,
            after_end: AfterEnd::Score,
            teach_models: false,
            queries: String::new(),
        }
    }
}

impl PredictionSpec {
    /// The model names navigator `i` of `n` holds.
    pub fn models_of(&self, i: usize) -> &[String] {
        match self.models.len() {
            0 => &[],
            1 => &self.models[0],
            _ => self.models.get(i).map_or(&[], |v| v.as_slice()),
        }
    }

    /// The names of navigator `i`'s candidates in the order its predictor holds them: its
    /// offline models, then the online model; empty when prediction is off.
    pub fn candidates_of(&self, i: usize) -> Vec<String> {
        if !self.enabled {
            return Vec::new();
        }
        let mut v = self.models_of(i).to_vec();
        if self.online {
            v.push(crate::model::ONLINE.to_string());
        }
        v
    }

    /// What navigators `navigators` need from disk for their models (unknown names are
    /// [`PredictionSpec::validate`]'s to report): nothing when prediction is off.
    pub fn needs(&self, navigators: impl IntoIterator<Item = usize>) -> ModelFiles {
        use crate::model::ModelName;
        let mut need = ModelFiles::default();
        if !self.enabled {
            return need;
        }
        need.data |= self.online && self.online_prime;
        for i in navigators {
            for m in self.models_of(i).iter().filter_map(|n| ModelName::parse(n)) {
                need.data |= m.needs_data();
                need.checkpoints |= m == ModelName::Actual;
            }
        }
        need
    }

    /// The opponent data file, or the error naming the key when it is not set.
    pub fn data_path(&self) -> Result<&std::path::Path, String> {
        if self.data.is_empty() {
            return Err(
                "navigator.prediction.data: the candidate models need opponent data".into(),
            );
        }
        Ok(std::path::Path::new(&self.data))
    }

    /// The keys of this section whose default changed after runs were stored (see
    /// [`ChangedDefault`]).
    pub const CHANGED_DEFAULTS: &'static [ChangedDefault] = &[
        // a prediction scores whether the navigator survived (was spec §9 #2's predicted
        // cell)
        ChangedDefault {
            key: "navigator.prediction.score",
            was: "cell",
        },
        // FALCON candidates read behaviour as supervised ART (was spec §5.2's Q readout) and
        // model each predator apart (was one network for all, the spec's reading of §5.1)
        ChangedDefault {
            key: "navigator.prediction.readout",
            was: "q",
        },
        ChangedDefault {
            key: "navigator.prediction.opponents",
            was: "pooled",
        },
        // a teacher's predictions for a student after its own mission ended are scored (were
        // dropped unscored)
        ChangedDefault {
            key: "navigator.prediction.after_end",
            was: "drop",
        },
    ];

    /// Check the section; errors name the key.
    pub fn validate(&self, navigators: usize) -> Result<(), ConfigError> {
        if !self.enabled {
            return Ok(());
        }
        let key = |k: &str| format!("navigator.prediction.{k}");
        if self.models.iter().all(|m| m.is_empty()) && !self.online {
            return Err(ConfigError::new(
                key("models"),
                "no candidate model (an empty list leaves that navigator without prediction)",
            ));
        }
        if self.models.len() > 1 && self.models.len() != navigators {
            return Err(ConfigError::new(
                key("models"),
                format!(
                    "{} lists for {navigators} navigators: give one list for all or one per navigator",
                    self.models.len()
                ),
            ));
        }
        // a report lists every model's confidence (and the online model's), a bounded list
        // (memas_bus::admit::MAX_MODELS)
        if let Some(m) = self
            .models
            .iter()
            .find(|m| m.len() + 1 > memas_bus::admit::MAX_MODELS)
        {
            return Err(ConfigError::new(
                key("models"),
                format!(
                    "{} models for one navigator: at most {}",
                    m.len(),
                    memas_bus::admit::MAX_MODELS - 1
                ),
            ));
        }
        for m in self.models.iter().flatten() {
            if crate::model::ModelName::parse(m).is_none() {
                return Err(ConfigError::new(
                    key("models"),
                    format!("unknown model `{m}` (L1 L2 M1 M2 H1 H2 mlp table actual)"),
                ));
            }
        }
        if self.radius < 0 {
            return Err(ConfigError::new(key("radius"), "must not be negative"));
        }
        if self.conf_limit < 0 {
            return Err(ConfigError::new(key("conf_limit"), "must not be negative"));
        }
        if !(self.online_decay > 0.0 && self.online_decay <= 1.0) {
            return Err(ConfigError::new(
                key("online_decay"),
                "must be within (0, 1]",
            ));
        }
        if !(0.0..=1.0).contains(&self.online_vigilance) {
            return Err(ConfigError::new(
                key("online_vigilance"),
                "must be within [0, 1]",
            ));
        }
        Ok(())
    }
}
