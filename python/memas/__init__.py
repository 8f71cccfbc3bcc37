"""MeMAS-P from Python.

- ``memas.parallel_env(...)``: the minefield as a PettingZoo ``ParallelEnv`` (one process, the
  same rules, missions and digest as ``memas run``).
- ``memas.env(...)``: the same as a PettingZoo ``AECEnv`` in which the predators are agents too.
- ``memas.record_run(...)``: the missions of ``memas run`` with every step's actions.

The protocol, the rules and the predators stay in Rust (``memas._memas``); Python sees NumPy
arrays, dicts and strings. See docs/python.md.
"""

from memas._memas import ActionError, ConfigError
from memas import agent
from memas.aec import MinefieldAEC, env
from memas.parallel import ACTIONS, MinefieldEnv, parallel_env, record_run

__all__ = [
    "ACTIONS",
    "ActionError",
    "ConfigError",
    "MinefieldAEC",
    "MinefieldEnv",
    "agent",
    "env",
    "parallel_env",
    "record_run",
]
