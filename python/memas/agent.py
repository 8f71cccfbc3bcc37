"""A Python policy in a navigator's or a predator's slot of a live ``memas launch`` run.

Name a command for the slot in the scenario (or with ``--set``)::

    memas launch --set 'external.navigators=["python3 my_agent.py"]'

and in ``my_agent.py`` call ``memas.agent.run(MyPolicy())``. The launcher starts the command
like every agent process (the run key on its standard input, the same supervision); the
process, the protocol, admission and deadlines are MeMAS-P's own, in Rust: the policy only
decides. A policy has

- ``act(obs) -> int`` (required): an action 0–4 among ``obs["valid"]``;
- ``end_mission(obs)``: the agent's last observation of a mission (its outcome, reward);
- ``demonstrate(obs) -> int``: teach a student (MeMAS, AE); without it the navigator is
  never chosen as a teacher;
- ``on_demo(action, obs)``: a teacher's demonstration for ``obs`` (the observation it asked
  on, which ``act`` is not called for), the action executed at this step; without it the
  navigator never asks for one;
- ``checkpoint() -> bytes`` and ``restore(bytes)``: its learning state, so that
  ``on_agent_crash = "restart"`` and ``--resume`` can go on from a checkpoint (without them
  they are refused with a message saying so).

``obs`` is a dict: ``role``, ``id``, ``mission``, ``step``, ``state`` (float32 array),
``valid`` (list of actions), ``action_mask`` (int8[5]), ``reward`` (since the last
observation), ``transition`` (``"continue"``, ``"success"``, ``"failure"``), ``active``,
``outcome`` (None while the mission goes on), ``executed`` (the action executed at the
previous step: the policy's own or a demonstration; None at a mission's first), and
``snapshot`` (the field: mines, flag, bodies; None for predators).

A policy that raises ends the run: the launcher's message has the Python error's last line,
the agent's log its traceback. An action outside ``obs["valid"]`` is an error naming the
mission and the step.
"""

from __future__ import annotations

import sys
from typing import Any

from memas import _memas


def _launch_args(argv: list[str] | None) -> list[str]:
    """The arguments ``memas launch`` gave this process: from its ``--role`` on (the command's
    own arguments, from the scenario, come before it)."""
    args = sys.argv[1:] if argv is None else list(argv)
    if "--role" in args:
        args = args[len(args) - 1 - args[::-1].index("--role"):]
    return ["memas-agent", *args]


def slot(argv: list[str] | None = None) -> dict[str, Any]:
    """The slot this process serves, before the run starts: ``role``, ``id``, ``seed`` (the
    run's root seed), ``navigators``, ``predators``, ``max_steps``, ``state_size``."""
    return _memas.agent_slot(_launch_args(argv))


def run(policy: Any, argv: list[str] | None = None) -> None:
    """Serve this process's slot with ``policy`` until the run is over; exits the process with
    the agent's exit code when it fails (1) or is stopped (130)."""
    code = _memas.serve_agent(_launch_args(argv), policy)
    if code:
        sys.exit(code)


class RandomPolicy:
    """Uniform over the valid actions, seeded with the run's seed and the slot: the same
    scenario gives the same digest (examples/random_agent.py)."""

    def __init__(self, seed: int, role: str, slot_id: int):
        import random

        self.rng = random.Random(f"{seed}/{role}/{slot_id}")

    @classmethod
    def for_slot(cls, argv: list[str] | None = None) -> "RandomPolicy":
        s = slot(argv)
        return cls(s["seed"], s["role"], s["id"])

    def act(self, obs):
        return self.rng.choice(obs["valid"])
