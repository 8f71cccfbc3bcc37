//! The agents' part of a scenario file: `[navigator]` and `[predator]`, plus the population and
//! field they need. Other keys belong to the world and are ignored here; `memas` validates the
//! whole file strictly.

use memas_world::scenario::FieldSpec;
use serde::{Deserialize, Serialize};

use crate::falcon::FalconParams;
use crate::learner::LearnerKind;
use crate::mlp::MlpParams;
use crate::td::TdParams;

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
    /// Probability that a demonstrated action is replaced by a uniform valid one (spec §4).
    pub variation_prob: f64,
    /// Missions in the fitness window (spec §4: success rate over the last 100).
    pub fitness_window: usize,
    pub ae: AeSpec,
    pub td: TdParams,
    pub falcon: FalconParams,
    pub mlp: MlpParams,
}

impl Default for NavigatorSpec {
    fn default() -> Self {
        NavigatorSpec {
            learner: LearnerKind::Falcon,
            social: Social::Memas,
            variation_prob: 0.1,
            fitness_window: 100,
            ae: AeSpec::default(),
            td: TdParams::default(),
            falcon: FalconParams::default(),
            mlp: MlpParams::default(),
        }
    }
}

/// How predators act.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PredatorPolicy {
    /// Scripted: turn towards the nearest active navigator's bearing (a stand-in until the
    /// pre-trained FALCON predators of issue 5 exist).
    #[default]
    Chase,
}

/// `[predator]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct PredatorSpec {
    pub policy: PredatorPolicy,
}

/// What an agent reads of a scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AgentScenario {
    pub seed: u64,
    pub navigators: usize,
    pub predators: usize,
    pub field: FieldSpec,
    pub navigator: NavigatorSpec,
    pub predator: PredatorSpec,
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
        }
    }
}

impl AgentScenario {
    pub fn agents(&self) -> usize {
        self.navigators + self.predators
    }
}
