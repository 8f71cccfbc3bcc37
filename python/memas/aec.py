"""The minefield as a PettingZoo ``AECEnv`` with every agent, predators included.

A world step has two phases — every navigator acts on one field, then every predator acts on
the field after the navigators' moves — so a step in which predators and navigators act at once
(a ``ParallelEnv``) would change the rules. Here the agents act in turn, as PettingZoo's AEC
API has them: the acting navigators in index order, then the predators; a phase's moves are
applied when its last agent has acted, so every agent of a phase decides on the same field.

``reset(seed=s)`` and ``reset()`` take missions of the run's mission stream as
``memas.parallel_env`` does (one episode, one mission). A navigator's end is a termination (a
timeout a truncation); a predator's end, at the mission's end, a truncation. An action the
rules refuse (``memas.ActionError``, naming the mission, step and agent) is found when the
phase's last agent has acted; nothing moves and the phase starts again from its first agent.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np
from pettingzoo import AECEnv

from memas import _memas
from memas._minefield import ACTIONS, Minefield, _overrides, unpack


class MinefieldAEC(Minefield, AECEnv):
    """Navigators and predators, in turn (see the module's doc)."""

    metadata = {
        "name": "memas_minefield_aec_v0",
        "render_modes": ["rgb_array", "ansi"],
        "render_fps": 4,
        "is_parallelizable": False,
    }

    def __init__(
        self,
        scenario: str | None = None,
        set: Mapping[str, Any] | None = None,
        seed: int | None = None,
        render_mode: str | None = None,
    ):
        super().__init__()
        self._check_render_mode(render_mode)
        native = _memas.Env(scenario, _overrides(set), seed, None, True)
        self._open(
            native,
            render_mode,
            [f"navigator_{i}" for i in range(native.navigators)]
            + [f"predator_{i}" for i in range(native.predators)],
        )
        self._none = {
            "observation": np.zeros(native.state_size, dtype=np.float32),
            "action_mask": np.zeros(len(ACTIONS), dtype=np.int8),
        }

    def _take(self, steps) -> None:
        """The observations of the agents acting next (and the last of those that ended)."""
        obs, rewards, terms, truncs, infos, self._turn = unpack(
            self._env, self.possible_agents, steps
        )
        self._obs.update(obs)
        self.rewards.update(rewards)
        self.terminations.update(terms)
        self.truncations.update(truncs)
        self.infos.update(infos)
        self._actions = []

    def reset(self, seed: int | None = None, options: dict | None = None):
        self.agents = self.possible_agents[:]
        self.rewards = {a: 0.0 for a in self.agents}
        self._cumulative_rewards = {a: 0.0 for a in self.agents}
        self.terminations = {a: False for a in self.agents}
        self.truncations = {a: False for a in self.agents}
        self.infos = {a: {} for a in self.agents}
        self._obs = {}
        self._take(self._env.reset(seed))
        self.agent_selection = self._turn[0]

    def observe(self, agent: str):
        return self._obs.get(agent, self._none)

    def step(self, action):
        agent = self.agent_selection
        if self.terminations[agent] or self.truncations[agent]:
            self._was_dead_step(action)
            return
        self._cumulative_rewards[agent] = 0.0
        self._actions.append((self._index[agent], int(action)))
        k = self._turn.index(agent)
        if k + 1 < len(self._turn):
            self.agent_selection = self._turn[k + 1]
            self._clear_rewards()
            return
        # the phase's last action: its moves, then the next phase's observations
        try:
            steps = self._env.step(self._actions)
        except _memas.ActionError:
            # nothing moved: the phase starts again from its first agent
            self._actions = []
            self.agent_selection = self._turn[0]
            raise
        for a in self.rewards:
            self.rewards[a] = 0.0
        self._take(steps)
        self._accumulate_rewards()
        if self._turn:
            self.agent_selection = self._turn[0]
        self._deads_step_first()


def env(
    scenario: str | None = None,
    set: Mapping[str, Any] | None = None,
    seed: int | None = None,
    render_mode: str | None = None,
) -> MinefieldAEC:
    """The minefield as a PettingZoo ``AECEnv`` in which the predators are agents too
    (``predator_0`` …), acting after the navigators on the field after their moves."""
    return MinefieldAEC(scenario, set, seed, render_mode)
