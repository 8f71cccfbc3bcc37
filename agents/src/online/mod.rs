//! The online opponent model (the paper's future work, §6: "incremental approaches for
//! predicting opponents' behavior from online data"): a navigator learns each predator's policy
//! from the predator moves it observes — the predator's view when it decided and the move it
//! made, reconstructed from consecutive snapshots by [`memas_world::observed`] — never from the
//! predators' networks or D.
//!
//! Per predator it keeps
//! - an exact-state table of decayed action counts (a frozen predator's recorded behaviour is a
//!   function of its view: every view seen twice had one action), answering with the most
//!   counted valid action of the state;
//! - for states the table has not seen (`online_fallback`): supervised ART (ARAM: state and
//!   action channels, the action label must match, match tracking on a conflict) over the
//!   observed moves, read out as the label of the best committed node among the valid
//!   actions (`aram`); or tables of coarser views of the state, each leaving out one more
//!   sonar group, down to the bearing alone (`backoff`); or a classification tree over the raw
//!   inputs of the learnt views (`tree`), or a forest of them (`forest`; `tree.rs`);
//! - last, the predator's decayed action frequencies.
//!
//! Predict-then-update: a prediction made at a step uses only the moves observed before it.

use std::collections::BTreeMap;

use memas_world::snapshot::{BEARING_LEN, SONAR_GROUP_LEN};
use memas_world::{Action, ActionSet, SonarKind, StateLayout, ACTIONS};
use serde::{Deserialize, Serialize};

use crate::falcon::{Falcon, FalconParams};
use tree::Tree;

/// Trees of the `forest` fallback: on seed 1's query logs (missions 1000–3000) 9 trees gave
/// 71.2 %, 25 gave 72.6 % at 4.5× the cost of a prediction (docs/results/opponents.md).
const FOREST: usize = 25;

mod tree;
use crate::model::{OpponentModel, ONLINE};
use crate::scenario::{OnlineFallback, OnlineForget};

/// A stable 64-bit key of the entries `parts` of a state vector (FNV-1a over the values'
/// bits): a table compares states exactly. Two different states share a key with probability
/// ~n²/2⁶⁵ for n states (10⁻⁹ at 10⁵), and the key is the same on every machine and run.
fn state_key(state: &[f64], parts: &[(usize, usize)]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for &(from, to) in parts {
        for v in state.get(from..to).unwrap_or(&[]) {
            for b in v.to_bits().to_le_bytes() {
                h ^= b as u64;
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        }
    }
    h
}

/// The back-off levels of a layout's state: the whole state, then the state with sonar groups
/// left out one after another — mines, then the other predators, then any-agent sonar, then
/// the navigators — down to the bearing alone. Each level is the entry ranges it keeps.
fn levels(layout: &StateLayout) -> Vec<Vec<(usize, usize)>> {
    let groups: Vec<(SonarKind, (usize, usize))> = layout
        .sonars
        .iter()
        .enumerate()
        .map(|(g, k)| (*k, (g * SONAR_GROUP_LEN, (g + 1) * SONAR_GROUP_LEN)))
        .collect();
    let b = layout.sonars.len() * SONAR_GROUP_LEN;
    let bearing = (b, b + BEARING_LEN);
    let mut kept: Vec<SonarKind> = layout.sonars.clone();
    let mut out = vec![vec![(0, layout.len())]];
    for drop in [
        SonarKind::Mines,
        SonarKind::Predators,
        SonarKind::Agents,
        SonarKind::Navigators,
    ] {
        if !kept.contains(&drop) {
            continue;
        }
        kept.retain(|k| *k != drop);
        let mut level: Vec<(usize, usize)> = groups
            .iter()
            .filter(|(k, _)| kept.contains(k))
            .map(|(_, r)| *r)
            .collect();
        level.push(bearing);
        out.push(level);
    }
    out
}

/// The raw inputs of a complement-coded state (its sonar readings and bearing): the first
/// half of each sonar group, then the bearing, as [`StateLayout::raw_inputs`] for the state's
/// own number of groups.
fn raw_inputs(state: &[f64]) -> Vec<f64> {
    let groups = state.len().saturating_sub(BEARING_LEN) / SONAR_GROUP_LEN;
    let layout = StateLayout {
        sonars: vec![SonarKind::Mines; groups],
    };
    let mut out = Vec::with_capacity(layout.raw_len());
    layout.raw_inputs(state, &mut out);
    out
}

/// The valid action with the largest positive count (ties to the lowest index).
fn most_counted(counts: &[f64; ACTIONS], valid: ActionSet) -> Option<Action> {
    let mut best: Option<Action> = None;
    for a in valid.iter() {
        if counts[a.index()] > 0.0 && best.is_none_or(|b| counts[a.index()] > counts[b.index()]) {
            best = Some(a);
        }
    }
    best
}

/// One state of the exact table.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct Entry {
    counts: [f64; ACTIONS],
    taught: Option<Action>,
}

/// What the online model has of one predator.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Opponent {
    /// State key → decayed action counts, and the answer the ART fallback was taught for it.
    table: BTreeMap<u64, Entry>,
    /// Per back-off level after the whole state (`fallback = "backoff"`): key of the kept
    /// entries → decayed action counts.
    backoff: Vec<BTreeMap<u64, [f64; ACTIONS]>>,
    /// Supervised ART over the observed (state, action) pairs, for unseen states.
    fallback: Falcon,
    /// Decayed counts of all the predator's actions.
    prior: [f64; ACTIONS],
    /// The drift detector over its predict-then-update outcomes (`online_forget = "ddm"`).
    drift: Drift,
    /// The classification tree over the learnt views, for unseen states (`fallback = "tree"`).
    tree: Tree,
}

/// A drift detector over one predator's predict-then-update outcomes (DDM: Gama, Medas,
/// Castillo, Rodrigues 2004): the error rate p since the predator's model was last reset and
/// its deviation s = √(p(1 − p)/n); once n ≥ [`Drift::MIN_MOVES`], the lowest p + s so far is
/// kept, and a drift is when p + s exceeds that lowest p by three of its deviations.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
struct Drift {
    n: u64,
    errors: u64,
    /// (p, s) where p + s was lowest.
    lowest: Option<(f64, f64)>,
}

impl Drift {
    const MIN_MOVES: u64 = 30;

    /// Count one outcome; whether it completes a drift.
    fn push(&mut self, hit: bool) -> bool {
        self.n += 1;
        self.errors += u64::from(!hit);
        if self.n < Drift::MIN_MOVES {
            return false;
        }
        let n = self.n as f64;
        let p = self.errors as f64 / n;
        // a run of hits would give s = 0, and one miss a drift: p is kept off 0 and 1 by 1/n
        let q = p.clamp(1.0 / n, 1.0 - 1.0 / n);
        let s = (q * (1.0 - q) / n).sqrt();
        match self.lowest {
            Some((pm, sm)) if p + s > pm + 3.0 * sm => true,
            Some((pm, sm)) if p + s >= pm + sm => false,
            _ => {
                self.lowest = Some((p, s));
                false
            }
        }
    }
}

/// Which part of the online model answered a prediction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Part {
    /// The exact-state table: the state was seen before.
    Table = 0,
    /// The supervised-ART fallback: an unseen state.
    Fallback,
    /// The predator's action frequencies.
    Prior,
}

impl Part {
    pub const ALL: [Part; 3] = [Part::Table, Part::Fallback, Part::Prior];

    pub fn name(self) -> &'static str {
        match self {
            Part::Table => "table",
            Part::Fallback => "fallback",
            Part::Prior => "frequencies",
        }
    }
}

/// Counters of what the online model learned.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct OnlineCounters {
    /// Observed predator moves learned.
    pub updates: u64,
    /// Predator models reset by the drift detector.
    pub resets: u64,
}

/// A navigator's online model of the predators, one part per predator.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct OnlineModel {
    decay: f64,
    vigilance: f64,
    fallback: OnlineFallback,
    state_len: usize,
    /// The key ranges of each table level: the whole state first.
    levels: Vec<Vec<(usize, usize)>>,
    opponents: Vec<Opponent>,
    forget: OnlineForget,
    pub counters: OnlineCounters,
}

impl OnlineModel {
    /// An empty model of predators whose views have `layout`.
    pub fn new(
        layout: &StateLayout,
        decay: f64,
        vigilance: f64,
        fallback: OnlineFallback,
    ) -> OnlineModel {
        OnlineModel {
            decay,
            vigilance,
            fallback,
            state_len: layout.len(),
            levels: levels(layout),
            opponents: Vec::new(),
            forget: OnlineForget::None,
            counters: OnlineCounters::default(),
        }
    }

    /// The same model, forgetting a predator that changed as `forget` says.
    pub fn with_forget(mut self, forget: OnlineForget) -> OnlineModel {
        self.forget = forget;
        self
    }

    /// The outcome of predicting predator `opponent`'s observed move, before learning it
    /// (predict, then update): with `online_forget = "ddm"`, a drift resets what the model
    /// has of the predator, which then learns anew from this move on. Whether it was reset.
    pub fn track(&mut self, opponent: usize, hit: bool) -> bool {
        if self.forget != OnlineForget::Ddm {
            return false;
        }
        let Some(o) = self.opponents.get_mut(opponent) else {
            return false;
        };
        if !o.drift.push(hit) {
            return false;
        }
        self.opponents[opponent] = self.fresh();
        self.counters.resets += 1;
        true
    }

    /// What the model has of a predator it has not seen.
    fn fresh(&self) -> Opponent {
        let params = FalconParams {
            vigilance: [self.vigilance, 1.0, 0.0],
            ..FalconParams::default()
        };
        Opponent {
            table: BTreeMap::new(),
            backoff: match self.fallback {
                OnlineFallback::Aram | OnlineFallback::Tree | OnlineFallback::Forest => Vec::new(),
                OnlineFallback::Backoff => vec![BTreeMap::new(); self.levels.len() - 1],
            },
            fallback: Falcon::new(self.state_len, params),
            prior: [0.0; ACTIONS],
            drift: Drift::default(),
            tree: Tree::new(match self.fallback {
                OnlineFallback::Forest => FOREST,
                _ => 1,
            }),
        }
    }

    /// Learn that predator `opponent`, seeing `state`, made `action`; `near`: a navigator
    /// was close enough to the predator for its move to be asked about (only such moves
    /// train the ART fallback: predictions are only ever made near a navigator, and the
    /// fallback's cost grows with its nodes).
    pub fn learn(&mut self, opponent: usize, state: &[f64], action: Action, near: bool) {
        if state.len() != self.state_len {
            return;
        }
        while self.opponents.len() <= opponent {
            let o = self.fresh();
            self.opponents.push(o);
        }
        let decay = self.decay;
        let count = |counts: &mut [f64; ACTIONS]| {
            for c in counts.iter_mut() {
                *c *= decay;
            }
            counts[action.index()] += 1.0;
        };
        let o = &mut self.opponents[opponent];
        let key = state_key(state, &self.levels[0]);
        let e = o.table.entry(key).or_default();
        count(&mut e.counts);
        let answer = most_counted(&e.counts, ActionSet::ALL);
        match self.fallback {
            // the ART fallback answers for states the table has not seen: it learns a state
            // once its answer is new to it (or has changed), and only near a navigator
            OnlineFallback::Aram if near && e.taught != answer => {
                e.taught = answer;
                if let Some(a) = answer {
                    o.fallback.learn(state, a, 0.0);
                }
            }
            OnlineFallback::Aram => {}
            // the trees learn every state's new answer, near a navigator or not: the views
            // far from one teach how the predator reads its bearing and sonar too (+4 points
            // on the query benchmark over near ones alone, docs/results/opponents.md), and a
            // tree's cost grows slowly with its views
            OnlineFallback::Tree | OnlineFallback::Forest if e.taught != answer => {
                e.taught = answer;
                if let Some(a) = answer {
                    o.tree.learn(key, &raw_inputs(state), a);
                }
            }
            OnlineFallback::Tree | OnlineFallback::Forest => {}
            OnlineFallback::Backoff => {
                for (t, parts) in o.backoff.iter_mut().zip(&self.levels[1..]) {
                    count(t.entry(state_key(state, parts)).or_insert([0.0; ACTIONS]));
                }
            }
        }
        count(&mut o.prior);
        self.counters.updates += 1;
    }

    /// Learn each predator's recorded moves (D's instances, predator k's in `by_predator[k]`),
    /// in order, as if observed near a navigator (`online_prime`).
    pub fn prime(&mut self, by_predator: &[&[crate::predator::Instance]]) {
        for (k, segment) in by_predator.iter().enumerate() {
            for i in segment.iter() {
                if let Some(a) = Action::new(i.action) {
                    self.learn(k, &i.state, a, true);
                }
            }
        }
    }

    /// [`OpponentModel::predict`], with the part of the model that answered.
    pub fn predict_part(
        &self,
        opponent: usize,
        state: &[f64],
        valid: ActionSet,
    ) -> Option<(Action, Part)> {
        let o = self.opponents.get(opponent)?;
        if let Some(a) = o
            .table
            .get(&state_key(state, &self.levels[0]))
            .and_then(|e| most_counted(&e.counts, valid))
        {
            return Some((a, Part::Table));
        }
        for (t, parts) in o.backoff.iter().zip(&self.levels[1..]) {
            if let Some(a) = t
                .get(&state_key(state, parts))
                .and_then(|c| most_counted(c, valid))
            {
                return Some((a, Part::Fallback));
            }
        }
        let fallback = match self.fallback {
            OnlineFallback::Tree | OnlineFallback::Forest => {
                o.tree.predict(&raw_inputs(state), valid)
            }
            _ => o.fallback.label_within(state, valid),
        };
        if let Some(a) = fallback {
            return Some((a, Part::Fallback));
        }
        most_counted(&o.prior, valid).map(|a| (a, Part::Prior))
    }

    /// Distinct states in the tables.
    pub fn states(&self) -> usize {
        self.opponents.iter().map(|o| o.table.len()).sum()
    }
}

impl OpponentModel for OnlineModel {
    fn name(&self) -> &str {
        ONLINE
    }
    fn predict(&self, opponent: usize, state: &[f64], valid: ActionSet) -> Option<Action> {
        self.predict_part(opponent, state, valid).map(|(a, _)| a)
    }
    /// Table entries plus the fallback's committed nodes (or the tree's nodes).
    fn codes(&self) -> usize {
        self.states()
            + self
                .opponents
                .iter()
                .map(|o| o.fallback.committed() + o.tree.nodes())
                .sum::<usize>()
    }
}

#[cfg(test)]
mod tests;
