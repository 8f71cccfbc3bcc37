//! What a model of the predators is, to the rest of the crate: its name as a scenario writes it
//! (`navigator.prediction.models`: Table 2's FALCON candidates, `mlp`, `actual`, `table`, and
//! the online model) and what it answers ([`OpponentModel`]). A leaf: the scenario, the
//! candidates, the online model and the predictor all use it, and it uses none of them.

use memas_world::{Action, ActionSet};

/// A candidate model's name, as written in `navigator.prediction.models`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ModelName {
    /// A FALCON candidate trained on D with this vigilance (Table 2).
    Falcon(&'static str, [f64; 3]),
    /// The BP-Q candidate (spec §2.1).
    Mlp,
    /// The predators' own pre-trained networks (Fig. 5's "actual model").
    Actual,
    /// The online model's structure (an exact-state table of D's recorded moves, supervised ART
    /// for unseen views) trained on D and frozen: what D can teach at best
    /// (docs/results/opponents.md).
    Table,
}

/// Table 2's six FALCON candidates: Low, Medium and High pairs.
pub const FALCON_CANDIDATES: [(&str, [f64; 3]); 6] = [
    ("L1", [0.05, 0.05, 0.05]),
    ("L2", [0.05, 0.05, 0.1]),
    ("M1", [0.2, 0.2, 0.5]),
    ("M2", [0.5, 0.5, 0.5]),
    ("H1", [0.5, 0.5, 0.9]),
    ("H2", [0.9, 0.9, 0.9]),
];

impl ModelName {
    pub fn parse(s: &str) -> Option<ModelName> {
        match s {
            "mlp" => Some(ModelName::Mlp),
            "actual" => Some(ModelName::Actual),
            "table" => Some(ModelName::Table),
            _ => FALCON_CANDIDATES
                .iter()
                .find(|(n, _)| *n == s)
                .map(|(n, v)| ModelName::Falcon(n, *v)),
        }
    }

    /// Does this model need the opponent data D?
    pub fn needs_data(self) -> bool {
        !matches!(self, ModelName::Actual)
    }
}

/// A model of the opponents' policy (spec §5.1).
pub trait OpponentModel: Send {
    fn name(&self) -> &str;
    /// The action predator `opponent` (its index among the predators) takes in `state` among
    /// `valid`: the model's greedy choice, ties to the lowest index.
    fn predict(&self, opponent: usize, state: &[f64], valid: ActionSet) -> Option<Action>;
    /// The model's size (committed F2 nodes, or hidden units).
    fn codes(&self) -> usize;
}

/// The name the online model goes by among a navigator's candidates.
pub const ONLINE: &str = "online";
