//! A classification tree over the views the online model has learnt, for the views it has not
//! seen (`online_fallback = "tree"`): CART with the Gini impurity (Breiman et al. 1984) on the
//! raw inputs of a view (the sonar readings and the bearing, not their complements), grown
//! until its leaves are pure, retrained from all the learnt views whenever they have grown or
//! changed by a quarter since the last training (so its cost over a run is a small multiple of
//! one training on everything learnt).
//!
//! Unlike the ART fallback, whose nearest box weighs every input alike, a tree asks only about
//! the inputs that separate the predator's moves — the bearing and the nearby navigator, not a
//! far mine reading — which is what an unseen view needs.
//!
//! A split's threshold is the largest value of its left side (an unseen value between the two
//! sides goes right). Deterministic: a split is the first best over the inputs in order and
//! their thresholds in ascending order (ties kept by the earlier), and a leaf answers the most counted valid move
//! (ties to the lowest index), so every build and host grows and reads the same tree.

use std::collections::BTreeMap;

use memas_world::{Action, ActionSet, ACTIONS};
use serde::{Deserialize, Serialize};

/// Deepest a tree grows (a safeguard: pure leaves come far sooner on these views).
const MAX_DEPTH: usize = 40;
/// Fewest learnt views before a first tree.
const MIN_SAMPLES: usize = 8;

/// One node: a split (`left` ≠ 0: inputs `x[feature] <= threshold` go left, others right), or
/// a leaf; either way the moves of the training views that reached it.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Node {
    feature: u16,
    threshold: f32,
    left: u32,
    right: u32,
    parent: u32,
    counts: [u32; ACTIONS],
}

/// The learnt views (one per distinct state, with the table's answer for it) and the trees
/// grown on them: one (`size` 1: CART) or a forest of `size` (each on about two thirds of the
/// views and a third of the inputs at each split, both chosen by a hash of the state key, the
/// tree and the node, so the forest is the same on every run; it answers by majority).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub(super) struct Tree {
    size: usize,
    /// State key → its row in `keys`, `views` and `labels`.
    rows: BTreeMap<u64, u32>,
    keys: Vec<u64>,
    views: Vec<Vec<f32>>,
    labels: Vec<u8>,
    trees: Vec<Vec<Node>>,
    /// Rows added or relabelled since the last training, and the rows it was trained on.
    changed: usize,
    trained_on: usize,
}

/// A 64-bit mix of three numbers (SplitMix64's finaliser over their combination).
fn mix(a: u64, b: u64, c: u64) -> u64 {
    let mut z = a ^ b.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ c.wrapping_mul(0xc2b2_ae3d_27d4_eb4f);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

impl Tree {
    /// An empty tree (`size` 1) or forest.
    pub(super) fn new(size: usize) -> Tree {
        Tree {
            size: size.max(1),
            ..Tree::default()
        }
    }

    /// Learn that the view `raw` (state key `key`) is answered by `action`; retrain when due.
    pub(super) fn learn(&mut self, key: u64, raw: &[f64], action: Action) {
        let label = action.index() as u8;
        match self.rows.get(&key) {
            Some(&r) if self.labels[r as usize] == label => return,
            Some(&r) => self.labels[r as usize] = label,
            None => {
                self.rows.insert(key, self.views.len() as u32);
                self.keys.push(key);
                self.views.push(raw.iter().map(|v| *v as f32).collect());
                self.labels.push(label);
            }
        }
        self.changed += 1;
        let due = self.views.len() >= MIN_SAMPLES && self.changed * 4 >= self.trained_on.max(4);
        if due {
            self.train();
        }
    }

    /// The move most trees answer (ties to the lowest index), each tree answering the most
    /// counted valid move of the leaf `raw` reaches, or of the nearest node above it that has
    /// one; `None` before a first training.
    pub(super) fn predict(&self, raw: &[f64], valid: ActionSet) -> Option<Action> {
        let mut votes = [0u32; ACTIONS];
        for nodes in &self.trees {
            if let Some(a) = answer(nodes, raw, valid) {
                votes[a.index()] += 1;
            }
        }
        valid
            .iter()
            .filter(|a| votes[a.index()] > 0)
            .max_by_key(|a| (votes[a.index()], std::cmp::Reverse(a.index())))
    }

    /// Nodes of the trees (their size).
    pub(super) fn nodes(&self) -> usize {
        self.trees.iter().map(Vec::len).sum()
    }

    /// Grow the trees anew on every learnt view.
    fn train(&mut self) {
        self.changed = 0;
        self.trained_on = self.views.len();
        self.trees = (0..self.size).map(|j| self.grow(j as u64)).collect();
    }

    /// Tree `j`: on every view when it is alone, else on the views its hash keeps.
    fn grow(&self, j: u64) -> Vec<Node> {
        let alone = self.size == 1;
        let mut rows: Vec<u32> = (0..self.views.len() as u32)
            .filter(|&r| alone || !mix(self.keys[r as usize], j, 0).is_multiple_of(3))
            .collect();
        let mut nodes = Vec::new();
        // (node, its rows' span in `rows`, depth)
        let mut open = vec![(self.leaf(&mut nodes, 0, &rows), 0..rows.len(), 0usize)];
        while let Some((k, span, depth)) = open.pop() {
            let here = &mut rows[span.clone()];
            if depth >= MAX_DEPTH || nodes[k].counts.iter().filter(|c| **c > 0).count() < 2 {
                continue;
            }
            let inputs = |f: usize| alone || mix(j, k as u64, f as u64 + 1).is_multiple_of(3);
            let Some((feature, threshold)) = self
                .best_split(here, &inputs)
                .or_else(|| self.best_split(here, &|_| true))
            else {
                continue;
            };
            let f = feature as usize;
            here.sort_by_key(|r| self.views[*r as usize][f] > threshold);
            let mid =
                span.start + here.partition_point(|r| self.views[*r as usize][f] <= threshold);
            let left = self.leaf(&mut nodes, k as u32, &rows[span.start..mid]);
            let right = self.leaf(&mut nodes, k as u32, &rows[mid..span.end]);
            let n = &mut nodes[k];
            (n.feature, n.threshold, n.left, n.right) =
                (feature, threshold, left as u32, right as u32);
            open.push((right, mid..span.end, depth + 1));
            open.push((left, span.start..mid, depth + 1));
        }
        nodes
    }

    /// A new leaf under `parent` holding `rows`; its index.
    fn leaf(&self, nodes: &mut Vec<Node>, parent: u32, rows: &[u32]) -> usize {
        let mut counts = [0u32; ACTIONS];
        for r in rows {
            counts[self.labels[*r as usize] as usize] += 1;
        }
        nodes.push(Node {
            feature: 0,
            threshold: 0.0,
            left: 0,
            right: 0,
            parent,
            counts,
        });
        nodes.len() - 1
    }

    /// The split of `rows` over the inputs `inputs` admits with the lowest Gini impurity (the
    /// highest Σ c²/n over its two sides), if any of them separates them.
    fn best_split(&self, rows: &[u32], inputs: &dyn Fn(usize) -> bool) -> Option<(u16, f32)> {
        let features = self.views.first().map_or(0, Vec::len);
        let mut total = [0u32; ACTIONS];
        for r in rows {
            total[self.labels[*r as usize] as usize] += 1;
        }
        let purity = |c: &[u32; ACTIONS], n: u32| {
            c.iter().map(|&x| (x as f64) * (x as f64)).sum::<f64>() / n.max(1) as f64
        };
        let mut best: Option<(f64, u16, f32)> = None;
        let mut column: Vec<(f32, u8)> = Vec::with_capacity(rows.len());
        for f in (0..features).filter(|f| inputs(*f)) {
            column.clear();
            column.extend(
                rows.iter()
                    .map(|r| (self.views[*r as usize][f], self.labels[*r as usize])),
            );
            column.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mut left = [0u32; ACTIONS];
            for i in 0..column.len() - 1 {
                left[column[i].1 as usize] += 1;
                if column[i].0 == column[i + 1].0 {
                    continue;
                }
                let nl = i as u32 + 1;
                let mut right = total;
                for (r, l) in right.iter_mut().zip(left) {
                    *r -= l;
                }
                let score = purity(&left, nl) + purity(&right, rows.len() as u32 - nl);
                if best.is_none_or(|b| score > b.0 + 1e-12) {
                    best = Some((score, f as u16, column[i].0));
                }
            }
        }
        // a split that separates nothing (every side as mixed as the whole) is no split
        best.filter(|b| b.0 > purity(&total, rows.len() as u32) + 1e-12)
            .map(|b| (b.1, b.2))
    }
}

/// One tree's answer for `raw`: the most counted valid move of the leaf it reaches, or of the
/// nearest node above it that has one.
fn answer(nodes: &[Node], raw: &[f64], valid: ActionSet) -> Option<Action> {
    let mut k = 0usize;
    while let Some(n) = nodes.get(k).filter(|n| n.left != 0) {
        let x = raw.get(n.feature as usize).map_or(0.0, |v| *v as f32);
        k = if x <= n.threshold { n.left } else { n.right } as usize;
    }
    loop {
        let n = nodes.get(k)?;
        let best = valid
            .iter()
            .filter(|a| n.counts[a.index()] > 0)
            .max_by_key(|a| (n.counts[a.index()], std::cmp::Reverse(a.index())));
        if best.is_some() || k == 0 {
            return best;
        }
        k = n.parent as usize;
    }
}
