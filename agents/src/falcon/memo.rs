//! FALCON's memo of recent states (issue 17): the readout and the learning search of a TD
//! step read the same overlaps several times; the memo keeps them, and follows every change
//! of a node, so that each is computed once. The values are the plain readout's, bit for bit.

use memas_world::ACTIONS;

use super::{overlap, Falcon, ACTION_LEN};

/// What the TD step reads again and again, kept so that it is computed once (issue 17): per
/// recent state, each committed node's overlap s1_j = |x¹ ∧ w¹_j| and state term
/// γ¹·s1_j/(α¹ + |w¹_j|); per node, the action scale γ²/(α² + |w²_j|). A TD step reads
/// Q(s) (chosen there at the last step, the network unchanged since), Q(s′), learns (s, a)
/// and then reads Q(s′) again to choose, one node changed: with the memo, one full pass of
/// overlaps instead of four. Every value is computed by the same expression in the same order
/// as without the memo, so the results are bit-identical (tested against the plain readout).
///
/// Architecture Invariant: every change of a node's weights goes through
/// [`Falcon::refresh_norms`], which brings the memo's entries for that node up to date.
#[derive(Debug, Default)]
pub(super) struct Memo {
    /// At most [`MEMO_STATES`] states, the most recently read last.
    entries: Vec<MemoEntry>,
    /// What the readout needs of each committed node, packed (as long as `committed()`, or
    /// empty: not built): a scan reads these few bytes per node, not its whole row.
    nodes: Vec<Hot>,
}

/// A committed node as the readout and the search read it: its action scale
/// γ²/(α² + |w²_j|), its action weights and its Q (the first reward weight).
#[derive(Debug, Clone, Copy)]
pub(super) struct Hot {
    pub scale: f64,
    pub act: [f64; ACTION_LEN],
    pub q: f64,
}

#[derive(Debug, Default)]
struct MemoEntry {
    state: Vec<f64>,
    /// |x¹| summed as the overlaps are (`overlap(x, x)`).
    nx1: f64,
    /// Per committed node: (s1_j, γ¹·s1_j/(α¹ + |w¹_j|)).
    terms: Vec<(f64, f64)>,
    /// The readout's winners for this state, kept while the nodes change (`None`: to be found
    /// by a scan).
    winners: Option<Winners>,
}

/// Per action, the committed node of highest T and its T (ties to the lowest index, as the
/// readout's scan finds them); `NONE` while F2 has no committed node.
#[derive(Debug, Clone, Copy)]
struct Winners {
    t: [f64; ACTIONS],
    j: [usize; ACTIONS],
}

const NONE: usize = usize::MAX;

/// The TD step alternates between two states (s and s′).
const MEMO_STATES: usize = 2;

impl Falcon {
    /// [`Falcon::q_values`] through the memo: the same values, bit for bit, with the
    /// overlaps of a state read before (and the nodes' action scales) not computed again.
    pub fn q_values_memo(&mut self, state: &[f64], out: &mut [f64; ACTIONS]) {
        let e = self.memo_entry(state);
        let w = match self.memo.entries[e].winners {
            Some(w) => w,
            None => {
                let w = self.scan(&self.memo.entries[e].terms);
                self.memo.entries[e].winners = Some(w);
                w
            }
        };
        let p = &self.params;
        let mut q = [p.q_init; ACTIONS];
        let tu = self.uncommitted_choice(self.memo.entries[e].nx1);
        for k in 0..ACTIONS {
            // the scan starts from T = −1 and the uncommitted node wins over a lower best
            let best = if w.j[k] == NONE { -1.0 } else { w.t[k] };
            if w.j[k] != NONE {
                q[k] = self.memo.nodes[w.j[k]].q;
            }
            if tu > best {
                q[k] = p.q_init;
            }
        }
        *out = q;
    }

    /// The readout's scan over the committed nodes, from their memo terms: per action the
    /// node of highest T = state term + scale·w²_a (the expression of [`Falcon::q_values`]).
    fn scan(&self, terms: &[(f64, f64)]) -> Winners {
        winners(terms, &self.memo.nodes)
    }

    /// Node `j` packed for the readout.
    fn hot(&self, j: usize) -> Hot {
        let row = &self.row(j)[self.state_len..];
        let mut act = [0.0; ACTION_LEN];
        act.copy_from_slice(&row[..ACTION_LEN]);
        Hot {
            scale: self.action_scale(j),
            act,
            q: row[ACTION_LEN],
        }
    }

    /// The committed nodes packed for the readout and the search (`memo.nodes`), built if
    /// they are not.
    pub(super) fn memo_nodes(&mut self) {
        if self.memo.nodes.len() != self.committed() {
            self.memo.nodes = (0..self.committed()).map(|j| self.hot(j)).collect();
        }
    }

    /// The nodes as [`Falcon::memo_nodes`] built them.
    pub(super) fn hot_nodes(&self) -> &[Hot] {
        &self.memo.nodes
    }

    /// |x¹| and the per-node (s1_j, state term) of `state`, if the memo has them.
    pub(super) fn memo_terms(&self, state: &[f64]) -> Option<(f64, &[(f64, f64)])> {
        let e = &self.memo.entries[self.memo_find(state)?];
        Some((e.nx1, &e.terms))
    }

    /// The memo's entry for `state`, if it has one (the same bits, every node in).
    fn memo_find(&self, state: &[f64]) -> Option<usize> {
        self.memo.entries.iter().position(|e| {
            e.terms.len() == self.committed()
                && e.state.len() == state.len()
                && e.state
                    .iter()
                    .zip(state)
                    .all(|(a, b)| a.to_bits() == b.to_bits())
        })
    }

    /// The memo's entry for `state` (its index), made if it is not there (replacing the one
    /// read least recently), and moved to the end as the most recent.
    fn memo_entry(&mut self, state: &[f64]) -> usize {
        debug_assert_eq!(state.len(), self.state_len);
        self.memo_nodes();
        let entry = match self.memo_find(state) {
            Some(k) => self.memo.entries.remove(k),
            None => {
                // the entry read least recently gives its buffers to the new one
                let mut e = if self.memo.entries.len() >= MEMO_STATES {
                    self.memo.entries.remove(0)
                } else {
                    MemoEntry::default()
                };
                e.state.clear();
                e.state.extend_from_slice(state);
                e.nx1 = overlap(state, state);
                e.terms.clear();
                e.terms.reserve(self.committed());
                overlap_terms(self, state, &mut e.terms);
                e.winners = None;
                e
            }
        };
        self.memo.entries.push(entry);
        self.memo.entries.len() - 1
    }

    /// Bring the memo up to date with node `j`, whose weights just changed (or which was
    /// just committed, as the last node).
    pub(super) fn memo_follow(&mut self, j: usize) {
        let sl = self.state_len;
        let hot = self.hot(j);
        if self.memo.nodes.len() + 1 == self.committed() && j == self.memo.nodes.len() {
            self.memo.nodes.push(hot);
        } else if j < self.memo.nodes.len() {
            self.memo.nodes[j] = hot;
        } else {
            self.memo.nodes.clear();
        }
        let mut entries = std::mem::take(&mut self.memo.entries);
        entries.retain_mut(|e| {
            let s1 = overlap(&e.state, &self.row(j)[..sl]);
            let term = (s1, self.state_term(j, s1));
            if j < e.terms.len() {
                e.terms[j] = term;
            } else if j == e.terms.len() {
                e.terms.push(term);
            } else {
                return false;
            }
            if let Some(w) = &mut e.winners {
                if !follow_winners(w, j, term.1, &hot) {
                    e.winners = None;
                }
            }
            true
        });
        self.memo.entries = entries;
    }
}

/// Node `j`'s T for each action changed to `st + scale·act[k]`: keep `w` what the readout's
/// scan would find (the highest T, ties to the lowest index) — unless `j` was a winner and fell,
/// when only a new scan can say who wins now (`false`).
fn follow_winners(w: &mut Winners, j: usize, st: f64, h: &Hot) -> bool {
    for k in 0..ACTIONS {
        let t = st + h.scale * h.act[k];
        if w.j[k] == j {
            // a fallen winner (or a T that is no number): only a scan can say who wins
            if t < w.t[k] || t.is_nan() {
                return false;
            }
            w.t[k] = t;
        } else if t > w.t[k] || (t == w.t[k] && w.j[k] != NONE && j < w.j[k]) {
            // (the scan starts from T = −1 with no winner and takes only a higher T)
            w.t[k] = t;
            w.j[k] = j;
        }
    }
    true
}

/// Per action, the node of highest T = state term + scale·w²_a over `terms` and `nodes`
/// (ties to the lowest index): the readout's scan, as selects with no branch on the data, so
/// that the five actions go in vector lanes. Compiled also for AVX2 and chosen at run time;
/// each T is the same product and sum either way, so the same winners.
#[multiversion::multiversion(targets("x86_64+avx2"))]
fn winners(terms: &[(f64, f64)], nodes: &[Hot]) -> Winners {
    let mut best = [-1.0f64; ACTIONS];
    let mut win = [NONE; ACTIONS];
    for (j, (&(_, st), h)) in terms.iter().zip(nodes).enumerate() {
        for k in 0..ACTIONS {
            let t = st + h.scale * h.act[k];
            let higher = t > best[k];
            best[k] = if higher { t } else { best[k] };
            win[k] = if higher { j } else { win[k] };
        }
    }
    Winners { t: best, j: win }
}

/// (s1_j, γ¹·s1_j/(α¹ + |w¹_j|)) of `state` with every committed node of `f`, appended to
/// `out` — the one full pass of a TD step, its state terms by [`Falcon::state_term`].
/// Compiled also for AVX2 and chosen at run time: the same sums in the same order either way
/// (Rust never reassociates floating point, and the four partial sums of [`overlap`] are four
/// lanes), so the same bits.
#[multiversion::multiversion(targets("x86_64+avx2"))]
pub(super) fn overlap_terms(f: &Falcon, state: &[f64], out: &mut Vec<(f64, f64)>) {
    // a plain loop, so that `overlap` and `state_term` are inlined into each version (an
    // iterator adapter would be one shared, baseline-compiled function)
    for (j, row) in f.weights.chunks_exact(f.stride).enumerate() {
        let s1 = overlap(state, &row[..state.len()]);
        out.push((s1, f.state_term(j, s1)));
    }
}
