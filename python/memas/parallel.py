"""The minefield as a PettingZoo ``ParallelEnv``.

One environment episode is one mission. The agents are the navigators (``navigator_0`` …);
the predators play as the scenario says (scripted ``chase``, or the frozen FALCON predators
of a ``memas train-predators`` folder). Each step every acting navigator gives an action;
then the predators move on the field after the navigators' moves, as in every MeMAS-P run.

``reset(seed=s)`` starts the mission stream of seed ``s`` (mission 0, as ``memas run --seed
s``); ``reset()`` takes the next mission of the stream. So the same seed and the same actions
give the same missions, outcomes and digest as ``memas run``.
"""

from __future__ import annotations

import functools
from typing import Any, Mapping

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from memas import _memas

#: The five actions, relative to the heading (spec §1): index → name.
ACTIONS = ("left", "front-left", "front", "front-right", "right")


def _overrides(set: Mapping[str, Any] | None) -> list[str]:
    """``{"field.size": 9}`` → ``["field.size=9"]``, values written as TOML (``--set``)."""
    out = []
    for k, v in (set or {}).items():
        if isinstance(v, bool):
            v = "true" if v else "false"
        elif isinstance(v, str):
            v = '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        out.append(f"{k}={v}")
    return out


def unpack(env, names, steps):
    """The native step tuples as PettingZoo's dicts, keyed by agent name: observations,
    rewards, terminations, truncations, infos; and the agents that act next."""
    obs, rewards, terms, truncs, infos, acting = {}, {}, {}, {}, {}, []
    mission, step = env.mission, env.step_index
    for i, state, mask, reward, active, term, trunc, outcome, raw in steps:
        a = names[i]
        obs[a] = {"observation": state, "action_mask": mask}
        rewards[a] = reward
        terms[a] = term
        truncs[a] = trunc
        infos[a] = {"raw": raw, "mission": mission, "step": step, "outcome": outcome}
        if active:
            acting.append(a)
    return obs, rewards, terms, truncs, infos, acting


def record_run(missions: int, scenario: str | None = None, set: Mapping[str, Any] | None = None,
               seed: int | None = None, predators: str | None = None) -> tuple[list[dict], str]:
    """The first ``missions`` missions of ``memas run`` (in this process, the command's code):
    a list of missions, each a dict with ``frames`` (the field at the start and after each
    step) and ``actions`` (per step, per body, the action applied or None); and the run's
    digest. The arguments are ``parallel_env``'s."""
    return _memas.record_run(missions, scenario, _overrides(set), seed, predators)


class MinefieldEnv(ParallelEnv):
    """The minefield with navigators and predators (see the module's doc)."""

    metadata = {
        "name": "memas_minefield_v0",
        "render_modes": ["rgb_array", "ansi"],
        "render_fps": 4,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: str | None = None,
        set: Mapping[str, Any] | None = None,
        seed: int | None = None,
        predators: str | None = None,
        render_mode: str | None = None,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r}: one of {self.metadata['render_modes']} or None"
            )
        self._env = _memas.Env(scenario, _overrides(set), seed, predators)
        self.render_mode = render_mode
        self.possible_agents = [f"navigator_{i}" for i in range(self._env.navigators)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        n = self._env.state_size
        self._observation_space = spaces.Dict(
            {
                "observation": spaces.Box(0.0, 1.0, shape=(n,), dtype=np.float32),
                "action_mask": spaces.Box(0, 1, shape=(len(ACTIONS),), dtype=np.int8),
            }
        )
        self._action_space = spaces.Discrete(len(ACTIONS))
        g = self._env.global_state_size
        self.state_space = spaces.Box(0.0, 1.0, shape=(g,), dtype=np.float32)
        self._seeded = seed

    # -- spaces (the same object every call, as PettingZoo asks)
    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Space:
        return self._observation_space

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Space:
        return self._action_space

    # -- the loop
    def _split(self, steps):
        obs, rewards, terms, truncs, infos, self.agents = unpack(
            self._env, self.possible_agents, steps
        )
        return obs, rewards, terms, truncs, infos

    def reset(self, seed: int | None = None, options: dict | None = None):
        steps = self._env.reset(seed)
        obs, _, _, _, infos = self._split(steps)
        return obs, infos

    def step(self, actions: Mapping[str, Any]):
        try:
            acts = [(self._index[a], int(v)) for a, v in actions.items()]
        except KeyError as e:
            raise _memas.ActionError(f"no agent named {e.args[0]!r}: {self.possible_agents}") from None
        return self._split(self._env.step(acts))

    def state(self) -> np.ndarray:
        return self._env.state()

    def render(self):
        if self.render_mode == "rgb_array":
            return self._env.rgb()
        if self.render_mode == "ansi":
            return self._env.ansi()
        return None

    def close(self):
        pass

    # -- beyond PettingZoo
    def snapshot(self) -> dict | None:
        """The field now, as the acting navigators observe it (after any dead-end turn): width,
        height, mines, flag, and every body's role, cell, heading (0 = north, clockwise) and
        outcome (predators included)."""
        return self._env.snapshot()

    def mission_frames(self) -> list[dict]:
        """The field at the mission's start and after each step so far, as ``memas render``
        draws them and ``memas.record_run`` records them (before the next phase's dead-end
        turns)."""
        return self._env.frames()

    def digest(self) -> str:
        """The digest of the missions since the last seeding, as ``memas run`` computes it."""
        return self._env.digest()

    @property
    def mission(self) -> int:
        return self._env.mission

    @property
    def unwrapped(self):
        return self


def parallel_env(
    scenario: str | None = None,
    set: Mapping[str, Any] | None = None,
    seed: int | None = None,
    predators: str | None = None,
    render_mode: str | None = None,
) -> MinefieldEnv:
    """The minefield as a PettingZoo ``ParallelEnv``.

    - ``scenario``: a scenario file (TOML, as ``memas run`` takes); the default scenario when
      None.
    - ``set``: overrides, as ``--set`` takes them: ``{"navigators": 4, "field.size": 9}``.
    - ``seed``: the root seed (the scenario's when None); ``reset(seed=...)`` changes it.
    - ``predators``: a ``memas train-predators`` folder: its frozen FALCON predators play.
    - ``render_mode``: ``"rgb_array"`` (the picture ``memas render`` draws) or ``"ansi"``.
    """
    return MinefieldEnv(scenario, set, seed, predators, render_mode)
