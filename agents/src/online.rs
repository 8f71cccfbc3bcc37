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
//!   sonar group, down to the bearing alone (`backoff`);
//! - last, the predator's decayed action frequencies.
//!
//! Predict-then-update: a prediction made at a step uses only the moves observed before it.

use std::collections::BTreeMap;

use memas_world::snapshot::{BEARING_LEN, SONAR_GROUP_LEN};
use memas_world::{Action, ActionSet, SonarKind, StateLayout, ACTIONS};
use serde::{Deserialize, Serialize};

use crate::falcon::{Falcon, FalconParams};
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
                OnlineFallback::Aram => Vec::new(),
                OnlineFallback::Backoff => vec![BTreeMap::new(); self.levels.len() - 1],
            },
            fallback: Falcon::new(self.state_len, params),
            prior: [0.0; ACTIONS],
            drift: Drift::default(),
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
        let e = o
            .table
            .entry(state_key(state, &self.levels[0]))
            .or_default();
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
            OnlineFallback::Backoff => {
                for (t, parts) in o.backoff.iter_mut().zip(&self.levels[1..]) {
                    count(t.entry(state_key(state, parts)).or_insert([0.0; ACTIONS]));
                }
            }
        }
        count(&mut o.prior);
        self.counters.updates += 1;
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
        if let Some(a) = o.fallback.label_within(state, valid) {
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
    /// Table entries plus the fallback's committed nodes.
    fn codes(&self) -> usize {
        self.states()
            + self
                .opponents
                .iter()
                .map(|o| o.fallback.committed())
                .sum::<usize>()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(k: usize) -> Vec<f64> {
        let mut s = vec![0.0; 18];
        s[k % 5] = 1.0 / (1 + k) as f64;
        s[10 + k % 8] = 1.0;
        s
    }

    #[test]
    fn a_seen_state_is_answered_from_the_table_an_unseen_one_by_the_fallback() {
        let mut m = OnlineModel::new(&StateLayout::classic(), 0.5, 0.9, OnlineFallback::Aram);
        assert_eq!(
            m.predict(0, &state(1), ActionSet::ALL),
            None,
            "knows nothing yet"
        );
        m.learn(0, &state(1), Action::LEFT, true);
        m.learn(0, &state(2), Action::RIGHT, true);
        assert_eq!(
            m.predict_part(0, &state(1), ActionSet::ALL),
            Some((Action::LEFT, Part::Table))
        );
        assert_eq!(
            m.predict_part(0, &state(2), ActionSet::ALL),
            Some((Action::RIGHT, Part::Table))
        );
        // an unseen state: the fallback's nearest label
        assert_eq!(
            m.predict_part(0, &state(7), ActionSet::ALL).map(|x| x.1),
            Some(Part::Fallback)
        );
        // another predator is modelled apart
        assert_eq!(m.predict(1, &state(1), ActionSet::ALL), None);
        m.learn(1, &state(1), Action::FRONT, true);
        assert_eq!(m.predict(1, &state(1), ActionSet::ALL), Some(Action::FRONT));
        assert_eq!(m.predict(0, &state(1), ActionSet::ALL), Some(Action::LEFT));
    }

    #[test]
    fn only_valid_actions_are_answered() {
        let mut m = OnlineModel::new(&StateLayout::classic(), 1.0, 0.9, OnlineFallback::Aram);
        m.learn(0, &state(1), Action::LEFT, true);
        m.learn(0, &state(1), Action::LEFT, true);
        m.learn(0, &state(1), Action::FRONT, true);
        let no_left = ActionSet::from_bits(ActionSet::ALL.bits() & !1);
        assert_eq!(m.predict(0, &state(1), ActionSet::ALL), Some(Action::LEFT));
        assert_eq!(m.predict(0, &state(1), no_left), Some(Action::FRONT));
    }

    #[test]
    fn decayed_counts_follow_a_predator_that_changes() {
        // with plain counts three old moves outvote two new ones; decayed by 0.5 they do not
        for (decay, after_two) in [(1.0, Action::LEFT), (0.5, Action::RIGHT)] {
            let mut m = OnlineModel::new(&StateLayout::classic(), decay, 0.9, OnlineFallback::Aram);
            for _ in 0..3 {
                m.learn(0, &state(3), Action::LEFT, true);
            }
            m.learn(0, &state(3), Action::RIGHT, true);
            m.learn(0, &state(3), Action::RIGHT, true);
            assert_eq!(
                m.predict(0, &state(3), ActionSet::ALL),
                Some(after_two),
                "decay {decay}"
            );
        }
    }

    #[test]
    fn the_backoff_answers_an_unseen_state_from_a_coarser_view() {
        let layout = StateLayout::adapted();
        let mut m = OnlineModel::new(&layout, 1.0, 0.95, OnlineFallback::Backoff);
        let mut s = vec![0.0; layout.len()];
        s[0] = 0.5; // a mine reading
        s[layout.len() - 8] = 1.0; // bearing 0
        m.learn(0, &s, Action::RIGHT, true);
        // the same view but another mine reading: unseen, answered without the mine sonar
        let mut t = s.clone();
        t[0] = 0.25;
        assert_eq!(
            m.predict_part(0, &t, ActionSet::ALL),
            Some((Action::RIGHT, Part::Fallback))
        );
        // another bearing: nothing at any level but the frequencies
        let mut u = t.clone();
        u[layout.len() - 8] = 0.0;
        u[layout.len() - 7] = 1.0;
        assert_eq!(
            m.predict_part(0, &u, ActionSet::ALL),
            Some((Action::RIGHT, Part::Prior))
        );
    }

    #[test]
    fn a_state_of_the_wrong_length_is_ignored() {
        let mut m = OnlineModel::new(&StateLayout::classic(), 0.5, 0.9, OnlineFallback::Aram);
        m.learn(0, &[0.5; 7], Action::LEFT, true);
        assert_eq!(m.counters.updates, 0);
        assert_eq!(m.predict(0, &[0.5; 7], ActionSet::ALL), None);
    }

    /// A predator that answers 40 views one way, again and again, then the other way: the
    /// drift detector resets its model soon after the change (and never before it), after
    /// which the new answers are learnt; without forgetting, the old answers linger.
    #[test]
    fn a_predator_that_changes_is_forgotten_and_learnt_anew() {
        let run = |forget: OnlineForget| {
            let mut m = OnlineModel::new(&StateLayout::classic(), 1.0, 0.9, OnlineFallback::Aram)
                .with_forget(forget);
            let mut reset_at = Vec::new();
            let mut hits_late = 0;
            for t in 0..4000usize {
                let k = t % 40;
                let a = if t < 2000 {
                    Action::LEFT
                } else {
                    Action::RIGHT
                };
                let hit = m.predict(0, &state(k), ActionSet::ALL) == Some(a);
                if m.track(0, hit) {
                    reset_at.push(t);
                }
                if t >= 3000 {
                    hits_late += hit as usize;
                }
                m.learn(0, &state(k), a, true);
            }
            (reset_at, hits_late, m.counters.resets)
        };
        let (at, late, resets) = run(OnlineForget::Ddm);
        assert_eq!(at.len(), 1, "resets at {at:?}");
        assert!((2000..2100).contains(&at[0]), "reset at {}", at[0]);
        assert_eq!((late, resets), (1000, 1));
        // plain counts (decay 1) never forget 2000 LEFTs in 2000 RIGHTs
        let (at, late, _) = run(OnlineForget::None);
        assert!(at.is_empty());
        assert_eq!(late, 0);
    }
}
