"""What the two environments (``memas.parallel_env``, ``memas.env``) share: the actions, the
``set`` overrides, the native step tuples as PettingZoo's dicts, and ``Minefield``, their
spaces, renderings, global state and field."""

from __future__ import annotations

import functools
from typing import Any, Mapping

import numpy as np
from gymnasium import spaces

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


class Minefield:
    """The parts of a PettingZoo environment over the native ``memas._memas.Env``."""

    metadata: dict

    def _check_render_mode(self, render_mode: str | None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r}: one of {self.metadata['render_modes']} or None"
            )

    def _open(self, native, render_mode: str | None, agents: list[str]) -> None:
        """Take the native environment, its agents' names (in the native index order) and
        the spaces of its scenario."""
        self._env = native
        self.render_mode = render_mode
        self.possible_agents = agents
        self._index = {a: i for i, a in enumerate(agents)}
        self._observation_space = spaces.Dict(
            {
                "observation": spaces.Box(0.0, 1.0, shape=(native.state_size,), dtype=np.float32),
                "action_mask": spaces.Box(0, 1, shape=(len(ACTIONS),), dtype=np.int8),
            }
        )
        self._action_space = spaces.Discrete(len(ACTIONS))
        self.state_space = spaces.Box(
            0.0, 1.0, shape=(native.global_state_size,), dtype=np.float32
        )

    # the same object every call, as PettingZoo asks
    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Space:
        return self._observation_space

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Space:
        return self._action_space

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
        """The field now, as the acting agents observe it (after any dead-end turn): width,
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
