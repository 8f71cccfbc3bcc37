"""Tabular Q-learning (NumPy) in a live navigator slot, beside MeMAS-P's FALCON navigators.

    memas launch --missions 3000 \\
        --set 'external.navigators=["python3 python/examples/tabular_q.py"]'

The state is coarsened to a table index: the relative bearing of the flag (8), and which of
the five mine and predator sonar readings are adjacent: 8 · 2⁵ · 2⁵ entries.
One-step Q-learning on the world's reward (delayed: 1 at the flag), ε-greedy over the valid
actions with ε decaying over the missions. It keeps its table in checkpoints, so a restart
goes on where it was, with the same digest.
"""

import pickle

import numpy as np

import memas.agent

# A sonar reading is 1/r for an obstacle r cells away: NEAR marks the adjacent ones. (Chosen,
# with gamma, from a small sweep on memas.parallel_env over 3000 missions, seed 1: adjacent
# readings and gamma 0.95 went from 4.3 % to 19.2 % success; "within two cells" to 12.1 %.)
NEAR = 0.99


def table_index(state: np.ndarray) -> int:
    """The table row of a state vector (mine sonar 0–4, predator sonar 20–24, bearing 30–37)."""
    mines = int(np.dot(state[0:5] >= NEAR, (1, 2, 4, 8, 16)))
    predators = int(np.dot(state[20:25] >= NEAR, (1, 2, 4, 8, 16)))
    bearing = int(np.argmax(state[30:38]))
    return (bearing * 32 + mines) * 32 + predators


class TabularQ:
    def __init__(self, seed: int, slot_id: int, alpha=0.2, gamma=0.95, eps=(0.3, 0.02, 1500)):
        self.q = np.zeros((8 * 32 * 32, 5))
        self.rng = np.random.default_rng([seed, slot_id])
        self.alpha, self.gamma = alpha, gamma
        self.eps0, self.eps1, self.eps_missions = eps
        self.last = None  # (row, action) of the previous step

    def eps(self, mission: int) -> float:
        f = min(mission / self.eps_missions, 1.0)
        return self.eps0 + f * (self.eps1 - self.eps0)

    def learn(self, obs, row, terminal: bool):
        if self.last is None or obs["executed"] is None:
            return
        prev, _ = self.last
        a = obs["executed"]  # ours, or a teacher's demonstration
        target = obs["reward"]
        if not terminal and row is not None:
            target += self.gamma * self.q[row, obs["valid"]].max()
        self.q[prev, a] += self.alpha * (target - self.q[prev, a])

    def act(self, obs):
        row = table_index(obs["state"])
        self.learn(obs, row, terminal=False)
        valid = obs["valid"]
        if self.rng.random() < self.eps(obs["mission"]):
            a = int(self.rng.choice(valid))
        else:
            q = self.q[row, valid]
            a = int(valid[int(np.argmax(q))])
        self.last = (row, a)
        return a

    def end_mission(self, obs):
        self.learn(obs, None, terminal=obs["transition"] != "continue")
        self.last = None

    # teaching: its greedy action (so MeMAS may choose it as a teacher when it is fittest)
    def demonstrate(self, obs):
        row = table_index(obs["state"])
        valid = obs["valid"]
        return int(valid[int(np.argmax(self.q[row, valid]))])

    # its whole learning state, the random generator's included: a run restarted from a
    # checkpoint goes on as if it had never stopped (the same digest)
    def checkpoint(self) -> bytes:
        return pickle.dumps((self.q, self.rng.bit_generator.state))

    def restore(self, data: bytes):
        self.q, state = pickle.loads(data)
        self.rng.bit_generator.state = state
        self.last = None


if __name__ == "__main__":
    s = memas.agent.slot()
    memas.agent.run(TabularQ(s["seed"], s["id"]))
