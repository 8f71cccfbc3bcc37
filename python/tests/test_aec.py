"""memas.env: the AEC environment with the predators as agents — PettingZoo's API test, and
`memas run`'s missions played agent by agent."""

import numpy as np
import pytest
from pettingzoo.test import api_test

import memas


def test_api_test_passes():
    api_test(memas.env(), num_cycles=2000)


def test_the_agents_take_turns_by_phase_and_play_memas_runs_missions():
    seed, missions = 9, 8
    recorded, digest = memas.record_run(missions, seed=seed)
    env = memas.env(seed=seed)
    assert env.possible_agents[3:] == ["predator_0", "predator_1", "predator_2"]
    for k, m in enumerate(recorded):
        env.reset(seed=seed if k == 0 else None)
        assert env.snapshot() == m["frames"][0]
        t, order = 0, []
        for agent in env.agent_iter():
            obs, reward, term, trunc, info = env.last()
            if term or trunc:
                env.step(None)
                continue
            i = env._index[agent]
            order.append(i)
            phase_done = env._env.phase == "predators" and agent == env._turn[-1]
            a = m["actions"][t][i]
            if a is None:  # moved in vain (ended earlier in the phase): any valid action
                a = int(np.flatnonzero(obs["action_mask"])[0])
            env.step(a)
            if phase_done:
                assert env.mission_frames()[-1] == m["frames"][t + 1], f"mission {k}, step {t}"
                assert order == sorted(order) and order[-1] >= 3, order
                t, order = t + 1, []
        assert t == len(m["actions"]), f"mission {k} ends where the run's did"
    assert env.digest() == digest


def test_a_predators_bad_action_names_it():
    env = memas.env(seed=1)
    env.reset()
    while env.agent_selection.startswith("navigator"):
        obs = env.observe(env.agent_selection)
        env.step(int(np.flatnonzero(obs["action_mask"])[0]))
    agent = env.agent_selection
    mask = env.observe(agent)["action_mask"]
    bad = int(np.flatnonzero(mask == 0)[0]) if not mask.all() else 9
    with pytest.raises(memas.ActionError, match=r"mission 0, step 0: predator \d: action"):
        for a in env._turn:
            env.step(bad if a == agent else int(np.flatnonzero(env.observe(a)["action_mask"])[0]))
    # nothing moved: the phase starts again, and valid actions go on
    assert env.agent_selection == env._turn[0] and env._env.step_index == 0
    for a in list(env._turn):
        env.step(int(np.flatnonzero(env.observe(a)["action_mask"])[0]))
    assert env._env.step_index == 1
