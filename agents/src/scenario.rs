//! The agents' part of a scenario file: `[navigator]` and `[predator]`, plus the population and
//! field they need. Other keys belong to the world and are ignored here; `memas` validates the
//! whole file strictly.

use memas_world::mission::ConfigError;
use memas_world::scenario::{ChangedDefault, WorldScenario};
use serde::{Deserialize, Serialize};

use crate::falcon::FalconParams;
use crate::learner::LearnerKind;
use crate::mlp::MlpParams;
use crate::td::TdParams;

mod prediction;

pub use prediction::{
    AfterEnd, ModelFiles, OnlineFallback, OnlineForget, Opponents, PredictionScore, PredictionSpec,
    Readout, TeacherChoice, RATE_WINDOW,
};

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

/// Which of its learning tuples a PTL navigator shares (`[navigator.ptl] share`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PtlShare {
    /// Every tuple it learns, at every step (spec §7's reading).
    #[default]
    Every,
    /// Only the tuples whose target came from the mission's outcome (a success or a failure:
    /// it reads no Q(s′) of the sender), at most one a mission — spec §7's
    /// option, read as Taylor et al.'s "what to transfer" chosen by the sender's confidence.
    Terminal,
}

/// `[navigator.ptl]`: Parallel Transfer Learning's what and when (spec §7; the papers' text
/// was not found: docs/readings.md "PTL").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PtlSpec {
    pub share: PtlShare,
    /// Tuples are shared in missions before this one only (0: the whole run): a transfer
    /// period, for PTL's lead is in learning speed.
    pub until: u64,
}

impl Default for PtlSpec {
    fn default() -> Self {
        PtlSpec {
            share: PtlShare::Every,
            until: 0,
        }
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
    pub ptl: PtlSpec,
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
            ptl: PtlSpec::default(),
            td: TdParams::default(),
            falcon: FalconParams::default(),
            mlp: MlpParams::default(),
            prediction: PredictionSpec::default(),
        }
    }
}

impl NavigatorSpec {
    /// The keys of this section whose default changed after runs were stored (see
    /// [`ChangedDefault`]).
    pub const CHANGED_DEFAULTS: &'static [ChangedDefault] = &[
        // meme variation hands the step to the student's own choice (was spec §4's uniform
        // draw)
        ChangedDefault {
            key: "navigator.variation",
            was: "uniform",
        },
    ];

    /// Check the section and the tables in it; errors name the key.
    pub fn validate(&self, navigators: usize) -> Result<(), ConfigError> {
        if !(0.0..=1.0).contains(&self.variation_prob) {
            return Err(ConfigError::new(
                "navigator.variation_prob",
                "must be within [0, 1]",
            ));
        }
        self.prediction.validate(navigators)
    }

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
        if self.social != Social::Ptl {
            self.ptl = d.ptl;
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
            self.prediction.online_prime = d.prediction.online_prime;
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

impl PredatorSpec {
    /// Check the section: the settings that only some policies have; errors name the key.
    /// (The files it names are checked by the launcher before anything is written.)
    pub fn validate(&self) -> Result<(), ConfigError> {
        let frozen = self.policy == PredatorPolicy::Frozen;
        if self.policy == PredatorPolicy::Learn && self.checkpoints.is_empty() {
            return Err(ConfigError::new(
                "predator.checkpoints",
                "learning predators need a folder to save their checkpoints in",
            ));
        }
        if !self.record.is_empty() && !frozen {
            return Err(ConfigError::new(
                "predator.record",
                "only frozen predators record their instances",
            ));
        }
        if self.switch_at > 0 && !frozen {
            return Err(ConfigError::new(
                "predator.switch_at",
                "only frozen predators switch to another policy",
            ));
        }
        if self.keep_learning && !frozen {
            return Err(ConfigError::new(
                "predator.keep_learning",
                "only pre-trained (frozen) predators go on learning",
            ));
        }
        if self.keep_learning && !self.record.is_empty() {
            return Err(ConfigError::new(
                "predator.keep_learning",
                "a learning predator records nothing (predator.record)",
            ));
        }
        Ok(())
    }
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

/// `[evaluate]` (`memas evaluate`): the navigators start as a run's were at one of its
/// checkpoints, and play greedily, learning nothing, asking and teaching no one.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvaluateSpec {
    /// A run's checkpoint folder (`RUN_DIR/ckpt`); empty: the navigators learn from scratch.
    pub from: String,
    /// The mission of its checkpoints to start from (`navigator-<i>-<mission>.ckpt`).
    pub mission: u64,
}

impl EvaluateSpec {
    pub fn is_empty(&self) -> bool {
        self.from.is_empty()
    }
}

/// What an agent reads of a scenario: the world's part (the population, the field, the
/// runtime), read as the world reads it, and the agents' own sections.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
pub struct AgentScenario {
    #[serde(flatten)]
    pub world: WorldScenario,
    pub navigator: NavigatorSpec,
    pub predator: PredatorSpec,
    pub evaluate: EvaluateSpec,
}

impl AgentScenario {
    pub fn agents(&self) -> usize {
        self.world.agents()
    }

    /// Check the agents' sections and what they need of the world's; errors name the key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.navigator.validate(self.world.navigators)?;
        self.predator.validate()?;
        if self.navigator.social == Social::Ptl
            && self.world.field.max_steps > memas_bus::topic::PTL_MAX_STEPS
        {
            return Err(ConfigError::new(
                "field.max_steps",
                format!(
                    "at most {} with navigator.social = \"ptl\" (its per-connection queue \
                     holds one mission's tuples), not {}",
                    memas_bus::topic::PTL_MAX_STEPS,
                    self.world.field.max_steps
                ),
            ));
        }
        Ok(())
    }

    /// Every key of the agents' sections whose default changed after runs were stored.
    pub fn changed_defaults() -> impl Iterator<Item = &'static ChangedDefault> {
        NavigatorSpec::CHANGED_DEFAULTS
            .iter()
            .chain(PredictionSpec::CHANGED_DEFAULTS)
    }
}
