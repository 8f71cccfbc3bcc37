//! FALCON, the three-channel fusion-ART network, exactly as the 2008 NTU simulator runs it
//! (spec/algorithms.md §1).
//!
//! Layout: the committed F2 nodes are rows of one contiguous `Vec<f64>`
//! (`[state | action | reward]`, stride `state_len + 5 + 2`) with their channel norms cached
//! beside them, so a decision scores all five actions in **one pass** over the nodes
//! ([`Falcon::q_values`]). The uncommitted node (all weights 1) is not stored: it is the
//! virtual last node, index `committed()`, and it takes part in every competition (§1.3).

use memas_world::{Action, ActionSet, ACTIONS};
use serde::{Deserialize, Serialize};

mod memo;
mod search;

use memo::Memo;
use search::Search;

/// Entries of the action channel (one-hot over the 5 actions).
pub const ACTION_LEN: usize = ACTIONS;
/// Entries of the reward channel (Q, 1 − Q).
pub const REWARD_LEN: usize = 2;

/// FALCON parameters, Table 1 of the seed by default. Channel index 0 = state, 1 = action,
/// 2 = reward.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FalconParams {
    /// Choice parameters α^k (§1.3).
    pub choice: [f64; 3],
    /// Learning rates β^k (§1.6); 1 = fast learning.
    pub learning_rate: [f64; 3],
    /// Contribution parameters γ^k (§1.3). Code selection uses the state and action channels
    /// only (the 2008 code's `computeChoice(type, 2)`), so `contribution[2]` never enters it.
    pub contribution: [f64; 3],
    /// Baseline vigilance ρ^k of LEARN mode (§1.5).
    pub vigilance: [f64; 3],
    /// Match-tracking step ψ (§1.5).
    pub match_tracking: f64,
    /// Q returned when the uncommitted node wins a prediction (§1.7).
    pub q_init: f64,
    /// Capacity cap of F2 (committed nodes).
    pub max_nodes: usize,
    /// The "perfect mismatch" overwrite of §1.5 (on in the reference behaviour).
    pub perfect_mismatch_overwrite: bool,
}

impl Default for FalconParams {
    fn default() -> Self {
        FalconParams {
            choice: [0.1, 0.1, 0.1],
            learning_rate: [1.0, 1.0, 1.0],
            contribution: [0.5, 0.5, 0.0],
            vigilance: [0.2, 0.2, 0.5],
            match_tracking: 0.001,
            q_init: 0.5,
            max_nodes: 9999,
            perfect_mismatch_overwrite: true,
        }
    }
}

/// What a learning presentation did to F2.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LearnOutcome {
    /// The uncommitted node won and was committed as node `j`.
    Committed(usize),
    /// Node `j` resonated and was updated by the learning rule.
    Resonance(usize),
    /// Node `j` was a perfect mismatch and was overwritten with the input.
    Overwritten(usize),
    /// F2 is full and no committed node resonated: nothing was learned.
    Full,
}

/// A read-only view of one committed node's weights.
#[derive(Debug, Clone, Copy)]
pub struct NodeView<'a> {
    pub state: &'a [f64],
    pub action: &'a [f64],
    pub reward: &'a [f64],
}

/// A FALCON network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Falcon {
    params: FalconParams,
    state_len: usize,
    stride: usize,
    /// Committed nodes, row-major.
    weights: Vec<f64>,
    /// Cached |w^k| per committed node.
    norms: Vec<[f64; 3]>,
    /// The learning search's candidates, kept between presentations so that a presentation
    /// allocates nothing.
    #[serde(skip)]
    scratch: Transient<Search>,
    /// The overlaps of the states this network read last (`q_values_memo`), kept up to date
    /// as it learns.
    #[serde(skip)]
    memo: Transient<Memo>,
}

/// What a network keeps beside its weights to go faster, and nothing of what it is: never
/// stored (`serde(skip)`), equal to any other, cloned empty — so a network's equality, its
/// clones and its files are its weights alone.
#[derive(Debug, Default)]
struct Transient<T>(T);

impl<T: Default> Clone for Transient<T> {
    fn clone(&self) -> Self {
        Transient::default()
    }
}

impl<T> PartialEq for Transient<T> {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

impl<T> std::ops::Deref for Transient<T> {
    type Target = T;
    fn deref(&self) -> &T {
        &self.0
    }
}

impl<T> std::ops::DerefMut for Transient<T> {
    fn deref_mut(&mut self) -> &mut T {
        &mut self.0
    }
}

/// Vigilance tests compare with this tolerance, so that a match that is exactly ρ in exact
/// arithmetic (spec §11: 0.3 against the interval [0.6, 0.8] gives 0.5) passes although
/// 1 − 0.8 is 0.19999999999999996 in f64. Sonar values are discrete, Q values continuous: only
/// boundary cases are affected.
pub const MATCH_TOLERANCE: f64 = 1e-9;

/// Σ_i min(x_i, w_i) — the fuzzy AND's norm |x ∧ w|.
#[inline(always)]
fn overlap(x: &[f64], w: &[f64]) -> f64 {
    // `if a < b` (not f64::min, whose NaN rule blocks vectorisation); inputs are never NaN.
    // Four partial sums let the compiler keep several lanes busy.
    let mut acc = [0.0f64; 4];
    let n = x.len().min(w.len());
    let (xc, xr) = x[..n].split_at(n - n % 4);
    let (wc, wr) = w[..n].split_at(n - n % 4);
    for (xs, ws) in xc.chunks_exact(4).zip(wc.chunks_exact(4)) {
        for k in 0..4 {
            acc[k] += if xs[k] < ws[k] { xs[k] } else { ws[k] };
        }
    }
    let mut tail = 0.0;
    for (a, b) in xr.iter().zip(wr) {
        tail += if a < b { *a } else { *b };
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// The scan of [`Falcon::q_values`], an opponent model's readout: compiled also for AVX2 and
/// chosen at run time, the same sums in the same order either way, so the same bits (as
/// `memo::overlap_terms`).
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn q_values_scan(f: &Falcon, state: &[f64], out: &mut [f64; ACTIONS]) {
    f.q_values_inline(state, out)
}

/// The scan of [`Falcon::label_within`] (ARAM's readout of an opponent model), compiled as
/// [`q_values_scan`] is: the winning node, if any.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn label_within_scan(f: &Falcon, state: &[f64], valid: ActionSet) -> Option<usize> {
    let valid_label = |act: &[f64]| label(act).is_some_and(|a| valid.contains(a));
    f.best_state_choice(state, valid_label).map(|(win, _)| win)
}

/// The action a node's action weights stand for: the largest entry (ties to the first), `None`
/// for an all-zero channel.
fn label(act: &[f64]) -> Option<Action> {
    let mut k = 0;
    for i in 1..act.len() {
        if act[i] > act[k] {
            k = i;
        }
    }
    (act[k] > 0.0).then(|| Action::new(k as u8)).flatten()
}

impl Falcon {
    /// An empty network (one uncommitted node) for states of `state_len` entries.
    pub fn new(state_len: usize, params: FalconParams) -> Falcon {
        Falcon {
            params,
            state_len,
            stride: state_len + ACTION_LEN + REWARD_LEN,
            weights: Vec::new(),
            norms: Vec::new(),
            scratch: Transient::default(),
            memo: Transient::default(),
        }
    }

    pub fn params(&self) -> &FalconParams {
        &self.params
    }

    pub fn state_len(&self) -> usize {
        self.state_len
    }

    /// Committed F2 nodes.
    pub fn committed(&self) -> usize {
        self.norms.len()
    }

    /// All F2 nodes, the uncommitted one included (always `committed() + 1`).
    pub fn node_count(&self) -> usize {
        self.committed() + 1
    }

    /// Node `j`'s weights; `j == committed()` is the uncommitted node (`None`: all ones).
    pub fn node(&self, j: usize) -> Option<NodeView<'_>> {
        (j < self.committed()).then(|| {
            let row = &self.weights[j * self.stride..(j + 1) * self.stride];
            let (s, rest) = row.split_at(self.state_len);
            let (a, r) = rest.split_at(ACTION_LEN);
            NodeView {
                state: s,
                action: a,
                reward: r,
            }
        })
    }

    #[inline]
    fn row(&self, j: usize) -> &[f64] {
        &self.weights[j * self.stride..(j + 1) * self.stride]
    }

    /// T of the uncommitted node for an input whose state norm is `nx1` and whose action input
    /// is one-hot (§1.3): γ¹·|x¹|/(α¹ + n1) + γ²·1/(α² + 5).
    fn uncommitted_choice(&self, nx1: f64) -> f64 {
        let p = &self.params;
        p.contribution[0] * nx1 / (p.choice[0] + self.state_len as f64)
            + p.contribution[1] / (p.choice[1] + ACTION_LEN as f64)
    }

    /// T_j of committed node `j` for a state whose overlap with its state weights is `s1`
    /// and the one-hot action `ai` (§1.3): γ¹·s1/(α¹ + |w¹|) + γ²·w²_a/(α² + |w²|). LEARN's
    /// code competition and the per-action readout use it; the one-pass readout multiplies
    /// [`Falcon::action_scale`] instead (its values may differ in the last bit; they are never
    /// mixed).
    #[inline]
    fn choice(&self, j: usize, s1: f64, ai: usize) -> f64 {
        self.state_term(j, s1) + self.action_term(j, self.row(j)[self.state_len + ai])
    }

    /// γ¹·s1/(α¹ + |w¹_j|): node `j`'s state term for overlap `s1` (§1.3). Every readout, the
    /// search and the memo take it from here, so that their values agree bit for bit.
    #[inline]
    fn state_term(&self, j: usize, s1: f64) -> f64 {
        self.params.contribution[0] * s1 / (self.params.choice[0] + self.norms[j][0])
    }

    /// γ²·w/(α² + |w²_j|): node `j`'s action term for action weight `w`, as code selection
    /// computes it.
    #[inline]
    fn action_term(&self, j: usize, w: f64) -> f64 {
        self.params.contribution[1] * w / (self.params.choice[1] + self.norms[j][1])
    }

    /// γ²/(α² + |w²_j|): node `j`'s action scale, which the one-pass readout multiplies by
    /// each action weight.
    #[inline]
    fn action_scale(&self, j: usize) -> f64 {
        self.params.contribution[1] / (self.params.choice[1] + self.norms[j][1])
    }

    /// Q(s, a) for all five actions in one pass over F2 (PERFORM mode, ρ = 0: the winner of
    /// the choice is accepted; §1.7). Ties go to the lowest node index (§1.4). Equal to
    /// calling [`Falcon::predict_q`] for each action.
    pub fn q_values(&self, state: &[f64], out: &mut [f64; ACTIONS]) {
        q_values_scan(self, state, out)
    }

    /// [`Falcon::q_values`]' pass, inlined into each version of [`q_values_scan`].
    #[inline(always)]
    fn q_values_inline(&self, state: &[f64], out: &mut [f64; ACTIONS]) {
        debug_assert_eq!(state.len(), self.state_len);
        let p = &self.params;
        let mut best = [-1.0f64; ACTIONS];
        let mut q = [p.q_init; ACTIONS];
        let sl = self.state_len;
        for j in 0..self.committed() {
            let row = self.row(j);
            let st = self.state_term(j, overlap(state, &row[..sl]));
            let scale = self.action_scale(j);
            let act = &row[sl..sl + ACTION_LEN];
            for k in 0..ACTIONS {
                let t = st + scale * act[k];
                if t > best[k] {
                    best[k] = t;
                    q[k] = row[sl + ACTION_LEN];
                }
            }
        }
        let tu = self.uncommitted_choice(overlap(state, state));
        for k in 0..ACTIONS {
            if tu > best[k] {
                q[k] = p.q_init;
            }
        }
        *out = q;
    }

    /// Q(s, a) for one action with its own scan over F2 — the 2008 code's way, kept as the
    /// baseline of the benchmarks and as the reference of the one-pass readout.
    pub fn predict_q(&self, state: &[f64], a: Action) -> f64 {
        let p = &self.params;
        let sl = self.state_len;
        let mut best = -1.0;
        let mut q = p.q_init;
        for j in 0..self.norms.len() {
            let row = self.row(j);
            let t = self.choice(j, overlap(state, &row[..sl]), a.index());
            if t > best {
                best = t;
                q = row[sl + ACTION_LEN];
            }
        }
        if self.uncommitted_choice(overlap(state, state)) > best {
            q = p.q_init;
        }
        q
    }

    /// Direct code access (§1.7): choice on the state alone; the winner's largest action
    /// weight is the action (ties to the first). `None` when the uncommitted node wins.
    pub fn direct_access(&self, state: &[f64]) -> Option<Action> {
        let p = &self.params;
        let sl = self.state_len;
        let (win, best) = self.best_state_choice(state, |_| true)?;
        let tu = p.contribution[0] * state.iter().sum::<f64>() / (p.choice[0] + sl as f64);
        if tu > best {
            return None;
        }
        // an all-zero action channel (never seen in a committed node) reads as the first action
        label(self.action_weights(win)).or(Action::new(0))
    }

    /// The readout of supervised ART (fuzzy ARTMAP / ARAM): the state is presented with the
    /// action channel as don't-care, the committed node of highest state choice whose action
    /// is in `valid` wins (ties to the lowest index; the uncommitted node predicts nothing),
    /// and its action is the answer. `None` when no committed node carries a valid action.
    pub fn label_within(&self, state: &[f64], valid: ActionSet) -> Option<Action> {
        let win = label_within_scan(self, state, valid)?;
        label(self.action_weights(win))
    }

    /// The committed node of highest choice on the state channel alone (direct access's T_j)
    /// among those whose action weights `keep` accepts, and its choice value; ties to the
    /// lowest index.
    #[inline(always)]
    fn best_state_choice(
        &self,
        state: &[f64],
        keep: impl Fn(&[f64]) -> bool,
    ) -> Option<(usize, f64)> {
        let sl = self.state_len;
        let (mut win, mut best) = (None, f64::NEG_INFINITY);
        for j in 0..self.committed() {
            if !keep(self.action_weights(j)) {
                continue;
            }
            let t = self.state_term(j, overlap(state, &self.row(j)[..sl]));
            if t > best {
                (win, best) = (Some(j), t);
            }
        }
        Some((win?, best))
    }

    /// Committed node `j`'s action weights.
    fn action_weights(&self, j: usize) -> &[f64] {
        &self.row(j)[self.state_len..self.state_len + ACTION_LEN]
    }

    /// Learn (s, a, Q) in LEARN mode with the baseline vigilance (§1.5–1.6).
    pub fn learn(&mut self, state: &[f64], a: Action, q: f64) -> LearnOutcome {
        let rho = self.params.vigilance;
        self.present(state, a, q, rho)
    }

    /// Insert (s, a, Q) as a rule, INSERT mode ρ = (1, 1, 1) (§1.5).
    pub fn insert(&mut self, state: &[f64], a: Action, q: f64) -> LearnOutcome {
        self.present(state, a, q, [1.0, 1.0, 1.0])
    }

    /// One presentation: code competition, template matching with resets, match tracking on
    /// the state channel only, the perfect-mismatch overwrite, and template learning.
    ///
    /// Match tracking never changes a choice value, so the search visits nodes in decreasing
    /// T order (ties by index). Only nodes with T ≥ T(uncommitted) can win before the
    /// uncommitted node, which always resonates, so only those are ranked — the first few as
    /// they are gathered, the rest, if the search goes deeper, through a heap.
    fn present(&mut self, state: &[f64], a: Action, q: f64, rho0: [f64; 3]) -> LearnOutcome {
        debug_assert_eq!(state.len(), self.state_len);
        let q = q.clamp(0.0, 1.0);
        let ai = a.index();
        let mut cands = std::mem::take(&mut self.scratch);
        cands.clear();
        self.memo_nodes();
        // the state's overlaps and state terms from the memo when it was read just before
        // (Q(s, a) in a TD step); otherwise computed here by the memo's own pass, into the
        // search's buffer (a merged tuple, a demonstration, model training)
        let mut own = std::mem::take(&mut cands.terms);
        let (nx1, terms) = match self.memo_terms(state) {
            Some(found) => found,
            None => {
                memo::overlap_terms(self, state, &mut own);
                // |x¹| summed like the overlaps: x ≤ w gives m¹ = 1 exactly
                (overlap(state, state), &own[..])
            }
        };
        let tu = self.uncommitted_choice(nx1);
        self.choices(terms, ai, &mut cands.ts);
        // then the candidates: those with T ≥ T(uncommitted), the largest kept aside
        cands.offer_all(tu);
        let x3 = [q, 1.0 - q];
        let found = self.search(&mut cands, terms, nx1, ai, x3, rho0);
        cands.terms = own;
        self.scratch = cands;
        match found {
            Some((j, true)) => {
                self.update(j, state, ai, x3);
                LearnOutcome::Resonance(j)
            }
            Some((j, false)) => {
                self.overwrite(j, state, ai, x3);
                LearnOutcome::Overwritten(j)
            }
            None if self.committed() >= self.params.max_nodes => LearnOutcome::Full,
            None => {
                let j = self.committed();
                self.weights.extend(std::iter::repeat_n(0.0, self.stride));
                self.norms.push([0.0; 3]);
                self.overwrite(j, state, ai, x3);
                LearnOutcome::Committed(j)
            }
        }
    }

    /// Every committed node's T for action `ai`, [`Falcon::choice`] bit for bit, from the
    /// state's `terms`, appended to `out`: one pass with no branch on the data, and a second
    /// one only if some node needs the division. For an action weight of 0 or 1 (fast
    /// learning makes no other) γ²·w/(α² + |w²|) is exactly w·γ²/(α² + |w²|), the node's
    /// scale times w, the zero with its sign included, taken without the division. Any other
    /// weight, and a scale that is no finite number (α² = 0 with an empty action channel: 0/0
    /// must stay NaN as `choice` makes it), takes the division in the second pass.
    fn choices(&self, terms: &[(f64, f64)], ai: usize, out: &mut Vec<f64>) {
        // an action's index is below ACTION_LEN; said once here, it is not checked per node
        assert!(ai < ACTION_LEN);
        let fast = |w: f64, scale: f64| ((w == 0.0) | (w == 1.0)) & scale.is_finite();
        let start = out.len();
        let mut all_fast = true;
        // a product and a flag, not a branch on the weight: which nodes carry the action is data
        out.extend(terms.iter().zip(self.hot_nodes()).map(|(&(_, st), h)| {
            let w = h.act[ai];
            all_fast &= fast(w, h.scale);
            st + h.scale * w
        }));
        if !all_fast {
            // slow learning's weights, or a scale that is no number: those nodes by the division
            let nodes = out[start..].iter_mut().zip(self.hot_nodes());
            for (j, (t, h)) in nodes.enumerate() {
                let w = h.act[ai];
                if !fast(w, h.scale) {
                    *t = terms[j].1 + self.action_term(j, w);
                }
            }
        }
    }

    fn overwrite(&mut self, j: usize, state: &[f64], ai: usize, x3: [f64; 2]) {
        let sl = self.state_len;
        let row = &mut self.weights[j * self.stride..(j + 1) * self.stride];
        row[..sl].copy_from_slice(state);
        for k in 0..ACTION_LEN {
            row[sl + k] = if k == ai { 1.0 } else { 0.0 };
        }
        row[sl + ACTION_LEN..].copy_from_slice(&x3);
        self.refresh_norms(j);
    }

    /// w^k := (1 − β^k)·w^k + β^k·(x^k ∧ w^k) (§1.6).
    fn update(&mut self, j: usize, state: &[f64], ai: usize, x3: [f64; 2]) {
        let sl = self.state_len;
        let beta = self.params.learning_rate;
        let row = &mut self.weights[j * self.stride..(j + 1) * self.stride];
        let blend = |w: &mut f64, x: f64, b: f64| *w = (1.0 - b) * *w + b * x.min(*w);
        for (w, &x) in row[..sl].iter_mut().zip(state) {
            blend(w, x, beta[0]);
        }
        for k in 0..ACTION_LEN {
            blend(&mut row[sl + k], if k == ai { 1.0 } else { 0.0 }, beta[1]);
        }
        for k in 0..REWARD_LEN {
            blend(&mut row[sl + ACTION_LEN + k], x3[k], beta[2]);
        }
        self.refresh_norms(j);
    }

    fn refresh_norms(&mut self, j: usize) {
        let sl = self.state_len;
        let row = self.row(j);
        let n = [
            row[..sl].iter().sum(),
            row[sl..sl + ACTION_LEN].iter().sum(),
            row[sl + ACTION_LEN..].iter().sum(),
        ];
        self.norms[j] = n;
        self.memo_follow(j);
    }
}

#[cfg(test)]
mod tests;
