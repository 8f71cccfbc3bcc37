//! BP-Q: a multi-layer perceptron trained by online backpropagation towards Q targets, as in
//! the 2008 simulator's `BP.java` (spec/algorithms.md §2.1).
//!
//! Inputs: the raw sonar readings (not complement coded), the bearing one-hot and the action
//! one-hot, plus a bias unit feeding each layer. One hidden layer of sigmoid units, one sigmoid
//! output = Q(s, a).

use memas_world::{Action, StateLayout, ACTIONS};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// BP-Q parameters (spec §2.1 defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MlpParams {
    pub hidden: usize,
    /// η.
    pub learning_rate: f64,
    /// μ.
    pub momentum: f64,
    /// Initial weights are uniform in [−init_range, init_range].
    pub init_range: f64,
}

impl Default for MlpParams {
    fn default() -> Self {
        MlpParams {
            hidden: 36,
            learning_rate: 0.25,
            momentum: 0.5,
            init_range: 0.5,
        }
    }
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// The network.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BpQ {
    params: MlpParams,
    layout: StateLayout,
    /// Raw state inputs (sonar + bearing).
    n_state: usize,
    /// Inputs per hidden unit: raw state + 5 action bits + bias.
    fan_in: usize,
    /// hidden × fan_in, row per hidden unit.
    w_ih: Vec<f64>,
    /// hidden + 1 (bias last).
    w_ho: Vec<f64>,
    /// The previous update's η·δ·input, the momentum term of `BP.java`.
    prev_ih: Vec<f64>,
    prev_ho: Vec<f64>,
}

/// Largest raw state input handled without allocation.
const MAX_RAW: usize = 64;

impl BpQ {
    /// A network for states of `layout`, weights drawn from `rng`.
    pub fn new(layout: StateLayout, params: MlpParams, rng: &mut impl Rng) -> BpQ {
        let n_state = layout.raw_len();
        assert!(n_state <= MAX_RAW, "state too large for BP-Q");
        let fan_in = n_state + ACTIONS + 1;
        let r = params.init_range;
        let w_ih = (0..params.hidden * fan_in)
            .map(|_| rng.random_range(-r..=r))
            .collect();
        let w_ho = (0..params.hidden + 1)
            .map(|_| rng.random_range(-r..=r))
            .collect();
        BpQ {
            prev_ih: vec![0.0; params.hidden * fan_in],
            prev_ho: vec![0.0; params.hidden + 1],
            params,
            layout,
            n_state,
            fan_in,
            w_ih,
            w_ho,
        }
    }

    pub fn hidden(&self) -> usize {
        self.params.hidden
    }

    fn raw(&self, state: &[f64]) -> ([f64; MAX_RAW], usize) {
        let mut raw = [0.0; MAX_RAW];
        let g = self.layout.sonars.len();
        let mut k = 0;
        for grp in 0..g {
            for i in 0..5 {
                raw[k] = state[grp * 10 + i];
                k += 1;
            }
        }
        for i in 0..8 {
            raw[k] = state[g * 10 + i];
            k += 1;
        }
        (raw, k)
    }

    /// Hidden pre-activations without the action inputs, one per hidden unit.
    fn base(&self, raw: &[f64], out: &mut Vec<f64>) {
        out.clear();
        for h in 0..self.params.hidden {
            let w = &self.w_ih[h * self.fan_in..(h + 1) * self.fan_in];
            let mut net = w[self.fan_in - 1]; // bias
            for (wi, xi) in w[..self.n_state].iter().zip(raw) {
                net += wi * xi;
            }
            out.push(net);
        }
    }

    fn output(&self, base: &[f64], a: usize, hid: &mut [f64]) -> f64 {
        let mut net = self.w_ho[self.params.hidden];
        for (h, b) in base.iter().enumerate() {
            let x = sigmoid(b + self.w_ih[h * self.fan_in + self.n_state + a]);
            hid[h] = x;
            net += self.w_ho[h] * x;
        }
        sigmoid(net)
    }

    /// Q(s, a) for the five actions; the state part of the hidden sums is shared.
    pub fn q_values(&self, state: &[f64], out: &mut [f64; ACTIONS]) {
        let (raw, n) = self.raw(state);
        let mut base = Vec::with_capacity(self.params.hidden);
        self.base(&raw[..n], &mut base);
        let mut hid = vec![0.0; self.params.hidden];
        for (a, o) in out.iter_mut().enumerate() {
            *o = self.output(&base, a, &mut hid);
        }
    }

    /// One online backpropagation step towards `target` for (s, a) (spec §2.1):
    /// δ_o = o(1−o)(t−o), δ_h = h(1−h)·w_oh·δ_o, Δw = η·δ·input + μ·Δw_prev, where the stored
    /// previous delta is η·δ·input only, as `BP.java` keeps it.
    pub fn learn(&mut self, state: &[f64], action: Action, target: f64) {
        let (raw, n) = self.raw(state);
        let mut base = Vec::with_capacity(self.params.hidden);
        self.base(&raw[..n], &mut base);
        let mut hid = vec![0.0; self.params.hidden];
        let a = action.index();
        let o = self.output(&base, a, &mut hid);
        let d_o = o * (1.0 - o) * (target - o);
        let (eta, mu) = (self.params.learning_rate, self.params.momentum);
        let nh = self.params.hidden;
        for h in 0..nh {
            let d_h = hid[h] * (1.0 - hid[h]) * self.w_ho[h] * d_o;
            let row = h * self.fan_in;
            for i in 0..self.fan_in {
                let x = if i < self.n_state {
                    raw[i]
                } else if i < self.n_state + ACTIONS {
                    if i - self.n_state == a {
                        1.0
                    } else {
                        0.0
                    }
                } else {
                    1.0
                };
                let step = eta * d_h * x;
                self.w_ih[row + i] += step + mu * self.prev_ih[row + i];
                self.prev_ih[row + i] = step;
            }
        }
        for h in 0..=nh {
            let x = if h < nh { hid[h] } else { 1.0 };
            let step = eta * d_o * x;
            self.w_ho[h] += step + mu * self.prev_ho[h];
            self.prev_ho[h] = step;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn net() -> BpQ {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        BpQ::new(StateLayout::classic(), MlpParams::default(), &mut rng)
    }

    fn s() -> Vec<f64> {
        let mut v = vec![0.5, 1.0, 0.25, 0.2, 0.1];
        v.extend(v.clone().iter().map(|x| 1.0 - x));
        let mut b = vec![0.0; 8];
        b[3] = 1.0;
        v.extend(b);
        v
    }

    #[test]
    fn outputs_are_probabilities_and_learning_moves_towards_the_target() {
        let mut m = net();
        let mut q = [0.0; 5];
        m.q_values(&s(), &mut q);
        assert!(q.iter().all(|v| (0.0..=1.0).contains(v)));
        let before = (q[1] - 0.95).abs();
        for _ in 0..200 {
            m.learn(&s(), Action::LEFT_FRONT, 0.95);
        }
        m.q_values(&s(), &mut q);
        assert!((q[1] - 0.95).abs() < before.min(0.05), "{q:?}");
    }

    #[test]
    fn one_pass_equals_per_action_forward() {
        let m = net();
        let mut q = [0.0; 5];
        m.q_values(&s(), &mut q);
        let (raw, n) = m.raw(&s());
        for a in 0..5 {
            // the plain forward pass over the full input vector
            let mut x: Vec<f64> = raw[..n].to_vec();
            x.extend((0..5).map(|k| if k == a { 1.0 } else { 0.0 }));
            x.push(1.0);
            let mut net_o = m.w_ho[m.params.hidden];
            for h in 0..m.params.hidden {
                let w = &m.w_ih[h * m.fan_in..(h + 1) * m.fan_in];
                let net_h: f64 = w.iter().zip(&x).map(|(w, x)| w * x).sum();
                net_o += m.w_ho[h] * sigmoid(net_h);
            }
            assert!((sigmoid(net_o) - q[a]).abs() < 1e-12);
        }
    }
}
