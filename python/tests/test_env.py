"""memas.parallel_env: PettingZoo's API test, the missions of `memas run`, seeding, the
errors and the renderings."""

import json

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import memas
from conftest import run


def test_parallel_api_test_passes():
    parallel_api_test(memas.parallel_env(), num_cycles=1000)


def test_spaces_come_from_the_scenario():
    env = memas.parallel_env(set={"navigators": 4, "predators": 1})
    assert env.possible_agents == [f"navigator_{i}" for i in range(4)]
    obs, infos = env.reset(seed=3)
    space = env.observation_space("navigator_0")
    assert space["observation"].shape == (38,)
    assert env.action_space("navigator_2").n == 5
    for a, o in obs.items():
        assert space.contains(o), a
        assert o["action_mask"].dtype == np.int8 and o["action_mask"].any()
        assert infos[a]["raw"].shape == (23,)
        assert infos[a]["mission"] == 0 and infos[a]["step"] == 0
    assert env.state().shape == env.state_space.shape
    assert env.state_space.contains(env.state())


def play(env, mission, first):
    """Play one recorded mission's navigator actions; check every field on the way.
    (Checked against a mutation: comparing ``snapshot()``, the field after the next phase's
    dead-end turns, fails at seed 11's mission 4.)"""
    obs, _ = env.reset(seed=first)
    frames, actions = mission["frames"], mission["actions"]
    assert env.snapshot() == frames[0], "the layout"
    outcomes = {}
    for t, step in enumerate(actions):
        acts = {a: step[env._index[a]] for a in env.agents}
        # a navigator ended earlier in the phase (a collision, a capture) moved in vain: the
        # run recorded no move, any valid action does
        void = [a for a, v in acts.items() if v is None]
        for a in void:
            acts[a] = int(obs[a]["action_mask"].argmax())
        obs, rewards, terms, truncs, infos = env.step(acts)
        for a in void:
            assert terms[a], f"step {t}: {a} moved in vain but goes on"
        assert env.mission_frames()[-1] == frames[t + 1], f"step {t}: the field"
        for a in obs:
            if terms[a] or truncs[a]:
                outcomes[a] = infos[a]["outcome"]
    assert not env.agents, "the mission ends where the run's did"
    assert env.mission_frames() == frames
    return outcomes


@pytest.mark.parametrize(
    "settings",
    [{}, {"navigators": 4, "predators": 2, "field.size": 10, "field.reward": "immediate"}],
)
def test_the_same_seed_and_actions_give_memas_runs_missions(memas_bin, tmp_path, settings):
    seed, missions = 11, 15
    recorded, digest = memas.record_run(missions, set=settings, seed=seed)
    sets = memas.parallel._overrides(settings)
    # the `memas run` command itself gives that digest
    cmd = [memas_bin, "run", "--seed", str(seed), "--missions", str(missions), "--out", str(tmp_path / "r")]
    for s in sets:
        cmd += ["--set", s]
    run(cmd)
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary["digest"] == digest
    env = memas.parallel_env(set=settings, seed=seed)
    ends = {}
    for k, m in enumerate(recorded):
        outcomes = play(env, m, seed if k == 0 else None)
        last = m["frames"][-1]["bodies"]
        for a, o in outcomes.items():
            assert o == last[env._index[a]]["outcome"], f"mission {k}: {a}"
        ends.update(outcomes)
    assert env.digest() == digest
    assert set(ends.values()) - {None}, "missions end in outcomes"


def test_frozen_predators_of_a_train_predators_folder_play(predator_set):
    recorded, digest = memas.record_run(6, seed=4, predators=predator_set)
    env = memas.parallel_env(predators=predator_set, seed=4)
    for k, m in enumerate(recorded):
        play(env, m, 4 if k == 0 else None)
    assert env.digest() == digest
    # and they are not the scripted chase: the same actions give other fields
    chase = memas.parallel_env(seed=4)
    obs, _ = chase.reset()
    m = recorded[0]
    moved = []
    for t, step in enumerate(m["actions"]):
        if not chase.agents:
            break
        chase.step({a: step[chase._index[a]] for a in chase.agents})
        moved.append(chase.mission_frames()[-1] == m["frames"][t + 1])
    assert not all(moved), "chase predators played the frozen ones' moves"


def test_seeding_restarts_the_stream_and_reset_continues_it():
    env = memas.parallel_env()
    env.reset(seed=5)
    first = env.snapshot()
    env.reset()
    second = env.snapshot()
    assert second != first and env.mission == 1
    env.reset(seed=5)
    assert env.snapshot() == first and env.mission == 0
    other = memas.parallel_env(seed=5)
    other.reset()
    assert other.snapshot() == first, "the constructor's seed is the stream's"


def test_a_bad_setting_names_the_key():
    with pytest.raises(memas.ConfigError, match="feild.size"):
        memas.parallel_env(set={"feild.size": 9})
    with pytest.raises(memas.ConfigError, match="predator.checkpoints"):
        memas.parallel_env(predators="/nonexistent/predators")
    with pytest.raises(ValueError, match="render_mode"):
        memas.parallel_env(render_mode="human")


def test_a_refused_action_names_the_mission_step_and_navigator():
    env = memas.parallel_env()
    with pytest.raises(memas.ActionError, match="call reset"):
        env.step({})
    obs, _ = env.reset(seed=2)
    mask = obs["navigator_1"]["action_mask"]
    acts = {a: int(o["action_mask"].argmax()) for a, o in obs.items()}
    if mask.all():
        acts["navigator_1"] = 7
    else:
        acts["navigator_1"] = int(np.flatnonzero(mask == 0)[0])
    with pytest.raises(memas.ActionError, match="mission 0, step 0: navigator 1: action"):
        env.step(acts)
    with pytest.raises(memas.ActionError, match="no action for navigator 0"):
        env.step({"navigator_1": int(mask.argmax())})
    with pytest.raises(memas.ActionError, match="no agent named 'nav'"):
        env.step({"nav": 0})
    assert env._env.step_index == 0, "nothing moved"


def test_render_modes_draw_the_field():
    env = memas.parallel_env(render_mode="rgb_array")
    env.reset(seed=1)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.min() < 50 and img.max() > 200, "a picture, not a blank"
    text = memas.parallel_env(render_mode="ansi")
    text.reset(seed=1)
    lines = text.render().splitlines()
    assert lines[0].startswith("mission 0, step 0")
    assert len(lines) == 13 and all(len(l) == 12 for l in lines[1:])
    grid = "".join(lines[1:])
    assert grid.count("F") == 1 and grid.count("*") == 6
    assert memas.parallel_env().render() is None


def test_the_train_env_example_learns_and_prints_its_blocks(capsys):
    import importlib.util
    import pathlib

    path = pathlib.Path(__file__).resolve().parents[1] / "examples" / "train_env.py"
    spec = importlib.util.spec_from_file_location("train_env", path)
    train_env = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(train_env)
    rates = train_env.main(["--missions", "1500", "--block", "500"])
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("missions 1–500: success") and len(out) == 3
    assert len(rates) == 3 and rates[-1] > rates[0], rates
