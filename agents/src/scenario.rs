//! The agents' part of a scenario file: `[navigator]` and `[predator]`, plus the population and
//! field they need. Other keys belong to the world and are ignored here; `memas` validates the
//! whole file strictly.

use memas_world::scenario::{FieldSpec, RuntimeSpec};
use serde::{Deserialize, Serialize};

use crate::falcon::FalconParams;
use crate::learner::LearnerKind;
use crate::mlp::MlpParams;
use crate::td::{EpsSchedule, TdParams};

/// How navigators learn from each other (spec §4, §6, §7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Social {
    /// Conventional MAS: self learning only.
    None,
    /// MeMAS: meme selection, expression, variation, transmission (spec §4).
    #[default]
    Memas,
    /// Advice Exchange (spec §6): an advisor per epoch, chosen by quality, advice every step.
    Ae,
    /// Parallel Transfer Learning (spec §7): every learning tuple broadcast and merged.
    Ptl,
}

/// What meme variation replaces a demonstrated action with (Alg. 1 line 8, Alg. 3 line 12;
/// docs/results/fig4.md "Meme variation" for the evidence behind the default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Variation {
    /// The student's own ε-greedy choice over the actions the teacher's prediction kept:
    /// Alg. 1 performs the student's internal evolution at every step (line 5) and Alg. 3
    /// line 13 names the student's own self-learning choice as the alternative to the
    /// teacher's action. A departure from spec §4's reading, made with evidence.
    #[default]
    Own,
    /// Spec §4's reading: an action drawn uniformly from the same actions. It keeps a random
    /// action on `variation_prob` of every demonstrated step for the whole run, long after
    /// ε has reached its floor.
    Uniform,
}

impl Social {
    pub fn name(self) -> &'static str {
        match self {
            Social::None => "none",
            Social::Memas => "memas",
            Social::Ae => "ae",
            Social::Ptl => "ptl",
        }
    }

    /// Does this mode ask other agents for actions?
    pub fn asks(self) -> bool {
        matches!(self, Social::Memas | Social::Ae)
    }
}

/// `[navigator.ae]`: Advice Exchange parameters (spec §6).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AeSpec {
    /// Missions per epoch E.
    pub epoch: u64,
    /// η of the average quality aq := η·aq + (1 − η)·cq.
    pub eta: f64,
    /// ρ_b of the best quality bq := max(cq, ρ_b·bq).
    pub best_decay: f64,
    /// δ of the acceptance rule cq_i < (1 − δ)·aq_j.
    pub delta: f64,
}

impl Default for AeSpec {
    fn default() -> Self {
        AeSpec {
            epoch: 10,
            eta: 0.7,
            best_decay: 0.99,
            delta: 0.3,
        }
    }
}

/// `[navigator]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NavigatorSpec {
    pub learner: LearnerKind,
    pub social: Social,
    /// Probability that a demonstrated action is varied (spec §4's γ; `variation` says how).
    pub variation_prob: f64,
    /// What a variation replaces the demonstrated action with (`own`; spec §4: `uniform`).
    pub variation: Variation,
    /// Missions in the fitness window (spec §4: success rate over the last 100).
    pub fitness_window: usize,
    /// A teacher must be fitter than the student by more than this (spec §4: 0, strictly
    /// fitter); a variant for when fitness differences are mostly sampling noise.
    pub teacher_margin: f64,
    pub ae: AeSpec,
    pub td: TdParams,
    pub falcon: FalconParams,
    pub mlp: MlpParams,
    pub prediction: PredictionSpec,
}

impl Default for NavigatorSpec {
    fn default() -> Self {
        NavigatorSpec {
            learner: LearnerKind::Falcon,
            social: Social::Memas,
            variation_prob: 0.1,
            variation: Variation::Own,
            fitness_window: 100,
            teacher_margin: 0.0,
            ae: AeSpec::default(),
            td: TdParams::default(),
            falcon: FalconParams::default(),
            mlp: MlpParams::default(),
            prediction: PredictionSpec::default(),
        }
    }
}

impl NavigatorSpec {
    /// This spec with the settings that cannot change what a navigator does reset to their
    /// defaults: meme variation and the teacher margin without MeMAS (only
    /// [`crate::machine::Navigator::on_demo`] and meme selection read them), the whole
    /// prediction section when prediction is off, the confidence score without candidate
    /// models. Two specs equal after this run the same.
    pub fn without_inert_settings(mut self) -> NavigatorSpec {
        let d = NavigatorSpec::default();
        // without prediction no navigator builds a predictor: the whole section is inert
        // (predator sets, trained and recorded without it, are the same under any of it)
        if !self.prediction.enabled {
            self.prediction = d.prediction.clone();
        }
        if self.social != Social::Memas {
            self.variation = d.variation;
            self.variation_prob = d.variation_prob;
            self.teacher_margin = d.teacher_margin;
        }
        let no_models = self.prediction.models.iter().all(Vec::is_empty) && !self.prediction.online;
        if no_models {
            self.prediction.score = d.prediction.score;
        }
        // how a teacher predicts for its students: only teachers that predict have students
        // (MeMAS and Advice Exchange both ask)
        if no_models || !self.prediction.enabled || !self.social.asks() {
            self.prediction.teacher_choice = d.prediction.teacher_choice;
            self.prediction.after_end = d.prediction.after_end;
        }
        // only an online model learns from what it is taught
        if !self.prediction.enabled || !self.prediction.online || !self.social.asks() {
            self.prediction.teach_models = d.prediction.teach_models;
        }
        // how candidates are trained on D matters only where one is; the readout only for
        // FALCON candidates
        use crate::model::ModelName;
        let named = |f: &dyn Fn(ModelName) -> bool| {
            self.prediction
                .models
                .iter()
                .flatten()
                .filter_map(|n| ModelName::parse(n))
                .any(f)
        };
        if !named(&|m| m.needs_data()) {
            self.prediction.opponents = d.prediction.opponents;
        }
        if !named(&|m| matches!(m, ModelName::Falcon(..))) {
            self.prediction.readout = d.prediction.readout;
        }
        if !self.prediction.online {
            self.prediction.online_decay = d.prediction.online_decay;
            self.prediction.online_fallback = d.prediction.online_fallback;
            self.prediction.online_forget = d.prediction.online_forget;
            // the `table` candidate's ART has the online model's vigilance
            if !named(&|m| m == ModelName::Table) {
                self.prediction.online_vigilance = d.prediction.online_vigilance;
            }
        }
        self
    }
}

/// How predators act (spec §3.6, §5.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PredatorPolicy {
    /// Scripted: turn towards the nearest active navigator's bearing.
    #[default]
    Chase,
    /// TD-FALCON learning (pre-training, `memas train-predators`); saves a checkpoint into
    /// `predator.checkpoints` at the end of the run.
    Learn,
    /// A pre-trained predator loaded from `predator.checkpoints`, greedy, ties to the lowest
    /// index, learning nothing.
    Frozen,
}

/// What a recording predator stores per decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum RecordActions {
    #[default]
    Chosen,
    Valid,
}

/// `[predator]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredatorSpec {
    pub policy: PredatorPolicy,
    /// Folder of the predators' checkpoints `predator-<k>.ckpt` (written by `learn`, read by
    /// `frozen` and by the navigators' `actual` model).
    pub checkpoints: String,
    /// Folder a frozen predator writes its recorded ⟨S, A, R⟩ instances to at the end of the
    /// run (`predator-<k>.instances`); empty = no recording.
    pub record: String,
    /// Which ⟨S, A, R⟩ a recording predator stores per decision: `chosen` — the action it
    /// took with its Q estimate (spec §5.1) — or `valid` — every valid action with its Q
    /// estimate (a variant: the candidates then see the predator's whole Q slice).
    pub record_actions: RecordActions,
    pub td: TdParams,
    /// FALCON of a learning predator: ρ = (0.2, 0.2, 0.5) (spec §5.1), Table 1 otherwise.
    pub falcon: FalconParams,
    /// A frozen predator keeps learning during the run (TD-FALCON from its checkpoint, with
    /// `td`, its exploration at the floor `td.eps_action.min`): an opponent that changes, which
    /// the paper never tested.
    pub keep_learning: bool,
    /// From mission `switch_at` on (0: never), each frozen predator plays another pre-trained
    /// policy: its own index's checkpoint in `switch_to` (e.g. another seed's predator set).
    pub switch_at: u64,
    pub switch_to: String,
}

impl Default for PredatorSpec {
    fn default() -> Self {
        PredatorSpec {
            policy: PredatorPolicy::Chase,
            checkpoints: String::new(),
            record: String::new(),
            record_actions: RecordActions::Chosen,
            td: TdParams::default(),
            falcon: FalconParams {
                vigilance: [0.2, 0.2, 0.5],
                ..FalconParams::default()
            },
            keep_learning: false,
            switch_at: 0,
            switch_to: String::new(),
        }
    }
}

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
    /// How a teacher chooses its model for a student's prediction.
    pub teacher_choice: TeacherChoice,
    /// A teacher's predictions for a student after its own mission ended: scored or dropped.
    pub after_end: AfterEnd,
    /// A teacher's demonstration also teaches the student's online model: the moves the
    /// teacher's model predicted for the detected predators after the demonstrated move go
    /// with the demonstration, and the student's online model learns them as if observed.
    pub teach_models: bool,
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
            teacher_choice: TeacherChoice::Explore,
            after_end: AfterEnd::Score,
            teach_models: false,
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

    /// Check the section; errors name the key.
    pub fn validate(&self, navigators: usize) -> Result<(), (String, String)> {
        if !self.enabled {
            return Ok(());
        }
        let key = |k: &str| format!("navigator.prediction.{k}");
        if self.models.iter().all(|m| m.is_empty()) && !self.online {
            return Err((
                key("models"),
                "no candidate model (an empty list leaves that navigator without prediction)"
                    .into(),
            ));
        }
        if self.models.len() > 1 && self.models.len() != navigators {
            return Err((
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
            return Err((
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
                return Err((
                    key("models"),
                    format!("unknown model `{m}` (L1 L2 M1 M2 H1 H2 mlp table actual)"),
                ));
            }
        }
        if self.radius < 0 {
            return Err((key("radius"), "must not be negative".into()));
        }
        if self.conf_limit < 0 {
            return Err((key("conf_limit"), "must not be negative".into()));
        }
        if !(self.online_decay > 0.0 && self.online_decay <= 1.0) {
            return Err((key("online_decay"), "must be within (0, 1]".into()));
        }
        if !(0.0..=1.0).contains(&self.online_vigilance) {
            return Err((key("online_vigilance"), "must be within [0, 1]".into()));
        }
        Ok(())
    }
}

/// What an agent reads of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AgentScenario {
    #[serde(with = "memas_bus::seed")]
    pub seed: u64,
    pub navigators: usize,
    pub predators: usize,
    pub field: FieldSpec,
    pub navigator: NavigatorSpec,
    pub predator: PredatorSpec,
    pub runtime: RuntimeSpec,
}

impl Default for AgentScenario {
    fn default() -> Self {
        AgentScenario {
            seed: 1,
            navigators: 3,
            predators: 3,
            field: FieldSpec::default(),
            navigator: NavigatorSpec::default(),
            predator: PredatorSpec::default(),
            runtime: RuntimeSpec::default(),
        }
    }
}

impl AgentScenario {
    pub fn agents(&self) -> usize {
        self.navigators + self.predators
    }
}
