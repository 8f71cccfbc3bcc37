//! The learning search's candidates (spec/algorithms.md §1.3): every node's choice value T,
//! the few largest of those with T at least the uncommitted node's, kept aside as they are
//! offered in node order, and the order the search visits them in — decreasing T, ties to the
//! lower index, as one number per node ([`rank`]) — and the search itself: template matching
//! of the candidates in that order, with resets and match tracking (§1.5).

use std::collections::BinaryHeap;

use super::{Falcon, ACTION_LEN, MATCH_TOLERANCE};

/// A node's place in the learning search as one number: higher T first, ties to the lower
/// index — `total_cmp`'s order of T in the high half, the index inverted in the low half, so
/// that a larger rank comes first. Every candidate ranks above 0 (a T that passed `t ≥ tu` is
/// no NaN), which marks an empty slot of the top.
#[inline(always)]
pub(super) fn rank(t: f64, j: usize) -> u128 {
    ((t_key(t) as u128) << 64) | !(j as u64) as u128
}

/// T as an unsigned key in `total_cmp`'s order (−0.0 below +0.0, NaNs at the ends).
#[inline(always)]
pub(super) fn t_key(t: f64) -> u64 {
    let b = t.to_bits() as i64;
    (b ^ ((((b >> 63) as u64) >> 1) as i64)) as u64 ^ (1 << 63)
}

/// The node index of a [`rank`].
#[inline(always)]
pub(super) fn node_of(r: u128) -> usize {
    !(r as u64) as usize
}

/// The learning search's candidates: every node's T, the [`TOP`] largest of those with
/// T ≥ T(uncommitted) by [`rank`], and how many there are. The buffers are reused by every
/// presentation (cleared at its start), so that a presentation allocates nothing.
#[derive(Debug, Default)]
pub(super) struct Search {
    /// Per node, its T, and the uncommitted node's T the candidates were offered against.
    pub(super) ts: Vec<f64>,
    pub(super) tu: f64,
    /// The largest ranks, in decreasing order (0: an empty slot).
    pub(super) top: [u128; TOP],
    /// Candidates offered (T ≥ T of the uncommitted node).
    pub(super) n: usize,
    /// Every candidate's rank, gathered from `ts` only by a search that goes past the top.
    pub(super) all: Vec<u128>,
    /// The state's (s1_j, state term) per node, when the memo does not have them.
    pub(super) terms: Vec<(f64, f64)>,
}

/// How many of the largest candidates the search keeps aside as it gathers them: it mostly
/// ends at the first or second, and only a deeper search heapifies the rest. Either way the
/// nodes come in the same order ([`rank`]: decreasing T, ties to the lower index).
pub(super) const TOP: usize = 4;

/// `offer_all` looks at this many nodes at a time with no branch, and goes through them one by
/// one only when one of them would enter the top.
pub(super) const OFFER_CHUNK: usize = 8;

impl Search {
    pub(super) fn clear(&mut self) {
        self.ts.clear();
        self.top = [0; TOP];
        self.n = 0;
        self.all.clear();
        self.terms.clear();
    }

    /// Offer every node of `ts` whose T is at least `tu` (the uncommitted node's), in node
    /// order: count it, and keep it aside if it is among the largest so far. A later node
    /// (higher index) enters the top only with a T above the last one's, so the bar is T's
    /// key alone; while the top is not full it is 0 and every candidate enters. A chunk of
    /// nodes none of which passes the bar is only counted, with one branch for the chunk.
    #[inline]
    pub(super) fn offer_all(&mut self, tu: f64) {
        self.tu = tu;
        let ts = std::mem::take(&mut self.ts);
        let mut n = 0;
        let mut bar = self.bar();
        for (c, chunk) in ts.chunks(OFFER_CHUNK).enumerate() {
            let mut enters = false;
            for &t in chunk {
                let pass = t >= tu;
                n += pass as usize;
                enters |= pass & (t_key(t) > bar);
            }
            if enters {
                for (k, &t) in chunk.iter().enumerate() {
                    if (t >= tu) & (t_key(t) > bar) {
                        self.keep(rank(t, c * OFFER_CHUNK + k));
                        bar = self.bar();
                    }
                }
            }
        }
        self.ts = ts;
        self.n += n;
    }

    /// The key a later node's T must pass to enter the top: the last one's (the high half of
    /// its rank), 0 while the top is not full.
    #[inline]
    pub(super) fn bar(&self) -> u64 {
        (self.top[TOP - 1] >> 64) as u64
    }

    /// Insert rank `r` into the top in order; the smallest falls off the end.
    #[inline]
    pub(super) fn keep(&mut self, mut r: u128) {
        for slot in &mut self.top {
            if r > *slot {
                std::mem::swap(slot, &mut r);
            }
        }
    }
}

impl Falcon {
    /// Template matching over `cands` in decreasing T (ties to the lowest index), with resets
    /// and match tracking on the state channel: the node that resonates (`true`) or is a
    /// perfect mismatch to overwrite (`false`), or `None` (the uncommitted node wins).
    #[allow(clippy::too_many_arguments)]
    pub(super) fn search(
        &self,
        cands: &mut Search,
        terms: &[(f64, f64)],
        nx1: f64,
        ai: usize,
        x3: [f64; 2],
        rho0: [f64; 3],
    ) -> Option<(usize, bool)> {
        let mut rho = rho0;
        let top = cands.top;
        let mut try_rank = |r: u128| {
            let j = node_of(r);
            self.test(j, terms[j].0, nx1, ai, x3, &mut rho)
        };
        for &r in top.iter().take_while(|&&r| r != 0) {
            if let Some(found) = try_rank(r) {
                return Some(found);
            }
        }
        let tried = top.iter().filter(|&&r| r != 0).count();
        if cands.n == tried {
            return None;
        }
        // gather every candidate from every node's T, in node order
        let tu = cands.tu;
        let Search { all, ts, .. } = cands;
        all.extend(
            ts.iter()
                .enumerate()
                .filter(|(_, &t)| t >= tu)
                .map(|(j, &t)| rank(t, j)),
        );
        // a deep search: heapify every candidate (O(n)), drop the ones tried (the largest,
        // so the first popped), and go on in order
        let mut heap = BinaryHeap::from(std::mem::take(&mut cands.all));
        for _ in 0..tried {
            heap.pop();
        }
        let mut found = None;
        while let Some(r) = heap.pop() {
            found = try_rank(r);
            if found.is_some() {
                break;
            }
        }
        cands.all = heap.into_vec();
        found
    }

    /// Template matching of one candidate (§1.5): resonance (`true`), a perfect mismatch to
    /// overwrite (`false`), or a reset, with match tracking raising `rho`'s state vigilance.
    pub(super) fn test(
        &self,
        j: usize,
        s1: f64,
        nx1: f64,
        ai: usize,
        x3: [f64; 2],
        rho: &mut [f64; 3],
    ) -> Option<(usize, bool)> {
        let sl = self.state_len;
        let row = self.row(j);
        let m1 = if nx1 == 0.0 { 1.0 } else { s1 / nx1 };
        let m2 = row[sl + ai]; // |onehot(a) ∧ w²| / |onehot(a)|
        let m3 = x3[0].min(row[sl + ACTION_LEN]) + x3[1].min(row[sl + ACTION_LEN + 1]);
        if m1 >= rho[0] - MATCH_TOLERANCE
            && m2 >= rho[1] - MATCH_TOLERANCE
            && m3 >= rho[2] - MATCH_TOLERANCE
        {
            return Some((j, true));
        }
        if m1 >= 1.0 - MATCH_TOLERANCE && self.params.perfect_mismatch_overwrite {
            return Some((j, false));
        }
        if m1 > rho[0] {
            rho[0] = (m1 + self.params.match_tracking).min(1.0);
        }
        None
    }
}
