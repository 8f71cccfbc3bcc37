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

from typing import Any, Mapping

from pettingzoo import ParallelEnv

from memas import _memas

from memas._minefield import ACTIONS, Minefield, _overrides, unpack


def record_run(missions: int, scenario: str | None = None, set: Mapping[str, Any] | None = None,
               seed: int | None = None, predators: str | None = None) -> tuple[list[dict], str]:
    """The first ``missions`` missions of ``memas run`` (in this process, the command's code):
    a list of missions, each a dict with ``frames`` (the field at the start and after each
    step) and ``actions`` (per step, per body, the action applied or None); and the run's
    digest. The arguments are ``parallel_env``'s."""
    return _memas.record_run(missions, scenario, _overrides(set), seed, predators)


class MinefieldEnv(Minefield, ParallelEnv):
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
        self._check_render_mode(render_mode)
        native = _memas.Env(scenario, _overrides(set), seed, predators)
        self._open(native, render_mode, [f"navigator_{i}" for i in range(native.navigators)])
        self.agents: list[str] = []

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
