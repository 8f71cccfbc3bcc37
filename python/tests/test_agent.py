"""Python agents in live runs (`memas launch` with `external.*`): the examples, `memas ps`,
kill -9, a policy that raises, an action outside the valid set, checkpoints and restarts."""

import json
import os
import pathlib
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from conftest import ROOT, run

EXAMPLES = ROOT / "python" / "examples"


def command(script: pathlib.Path) -> str:
    return f"{sys.executable} {script}"


def launch(memas_bin, out, missions, navigator=None, predator=None, extra=()):
    cmd = [memas_bin, "launch", "--missions", str(missions), "--out", str(out)]
    if navigator:
        cmd += ["--set", f"external.navigators={json.dumps([navigator])}"]
    if predator:
        cmd += ["--set", f"external.predators={json.dumps([predator])}"]
    return cmd + list(extra)


def summary(out) -> dict:
    return json.loads((pathlib.Path(out) / "summary.json").read_text())


def policy_script(tmp_path, name, body) -> pathlib.Path:
    p = tmp_path / f"{name}.py"
    p.write_text("import memas.agent\n" + textwrap.dedent(body))
    return p


def test_a_seeded_random_navigator_gives_the_same_digest_twice(memas_bin, tmp_path):
    agent = command(EXAMPLES / "random_agent.py")
    digests = []
    for k in range(2):
        run(launch(memas_bin, tmp_path / f"r{k}", 40, navigator=agent))
        s = summary(tmp_path / f"r{k}")
        assert s["complete"] and s["missions"] == 40
        assert s["agents"][0]["external"] == agent
        digests.append(s["digest"])
    assert digests[0] == digests[1]
    # the command's own arguments come before the launcher's
    run(launch(memas_bin, tmp_path / "args", 40, navigator=agent + " --its-own 'flag value'"))
    assert summary(tmp_path / "args")["digest"] == digests[0]
    # and a Python predator too
    run(launch(memas_bin, tmp_path / "p", 20, predator=agent))
    assert summary(tmp_path / "p")["agents"][3]["external"] == agent


def test_a_student_policy_asks_is_taught_and_never_teaches(memas_bin, tmp_path):
    log = tmp_path / "demos.txt"
    student = policy_script(tmp_path, "student", f"""
        class Student:
            def __init__(self):
                self.log = open({str(log)!r}, "w")
            def act(self, obs):
                return obs["valid"][0]
            def on_demo(self, action, obs):
                assert action in obs["valid"], (action, obs["valid"])
                self.log.write(f"{{obs['mission']}} {{obs['step']}} {{action}}\\n")
                self.log.flush()
        memas.agent.run(Student())
    """)
    out = tmp_path / "s"
    run(launch(memas_bin, out, 150, navigator=command(student)))
    agents = summary(out)["agents"]
    assert agents[0]["demos_received"] > 0 and agents[0]["demos_served"] == 0, agents[0]
    told = log.read_text().splitlines()
    assert len(told) == agents[0]["demos_received"]
    # the FALCON navigators teach each other, never asking navigator 0
    assert agents[1]["demos_served"] + agents[2]["demos_served"] >= len(told)


def test_tabular_q_learns_beside_two_falcon_navigators(memas_bin, tmp_path):
    out = tmp_path / "q"
    run(launch(memas_bin, out, 3000, navigator=command(EXAMPLES / "tabular_q.py")))
    curve = summary(out)["agents"][0]["success_rate_by_block"]
    assert len(curve) == 30
    first, last = sum(curve[:5]) / 5, sum(curve[25:]) / 5
    print(f"tabular Q navigator: missions 1–500 {first:.1f} %, 2501–3000 {last:.1f} %")
    assert last >= first + 10, (first, last, curve)


def ps_rows(memas_bin, out):
    p = subprocess.run([memas_bin, "ps", str(out), "--json"], capture_output=True, text=True)
    return json.loads(p.stdout) if p.returncode == 0 and p.stdout.strip() else []


def running(memas_bin, out, p, at_mission, timeout=120):
    """navigator-0's pid once `memas ps` shows it running at `at_mission` or later."""
    deadline = time.time() + timeout
    while time.time() < deadline and p.poll() is None:
        for r in ps_rows(memas_bin, out):
            if r["name"] == "navigator-0" and r["state"] == "running" and (r["mission"] or 0) >= at_mission:
                return r["pid"]
        time.sleep(0.1)
    raise AssertionError(f"memas ps never showed navigator-0 running at mission {at_mission}")


def slow_policy(tmp_path, seconds):
    """A policy that takes `seconds` for each action: a run long enough to watch."""
    return policy_script(tmp_path, "slow", f"""
        import time
        class Slow:
            def act(self, obs):
                time.sleep({seconds})
                return obs["valid"][0]
        memas.agent.run(Slow())
    """)


def test_ps_shows_the_python_process_and_kill_9_is_exit_3_naming_it(memas_bin, tmp_path):
    out = tmp_path / "k"
    slow = slow_policy(tmp_path, 0.002)
    p = subprocess.Popen(launch(memas_bin, out, 100000, navigator=command(slow)),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        pid = running(memas_bin, out, p, 1, timeout=60)
        cmdline = pathlib.Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        assert cmdline[0] == sys.executable.encode() and cmdline[1] == str(slow).encode()
        os.kill(pid, signal.SIGKILL)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 3, err
    assert f"navigator 0 (pid {pid}) died: signal 9" in err, err


@pytest.mark.parametrize(
    "body, words",
    [
        ("""
        class Raises:
            def act(self, obs):
                if obs["mission"] == 2:
                    return {}["no such key"]
                return obs["valid"][0]
        memas.agent.run(Raises())
        """, ["navigator 0 (pid", "mission 2", "act raised KeyError: 'no such key'"]),
        ("""
        class Invalid:
            def act(self, obs):
                if obs["mission"] == 1 and obs["step"] == 0:
                    return 7
                return obs["valid"][0]
        memas.agent.run(Invalid())
        """, ["navigator 0 (pid", "mission 1, step 0", "act returned action 7"]),
    ],
    ids=["raises", "invalid-action"],
)
def test_a_failing_policy_ends_the_run_with_its_words(memas_bin, tmp_path, body, words):
    script = policy_script(tmp_path, "bad", body)
    p = subprocess.run(launch(memas_bin, tmp_path / "b", 50, navigator=command(script)),
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 3, p.stderr
    for w in words:
        assert w in p.stderr, p.stderr


def test_a_policy_outside_a_launch_says_so():
    p = subprocess.run([sys.executable, str(EXAMPLES / "random_agent.py")],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode != 0
    assert "not started by `memas launch`" in p.stderr, p.stderr


def kill_when(memas_bin, out, p, at_mission):
    """kill -9 navigator-0 once `memas ps` shows it at `at_mission` or later; its pid."""
    pid = running(memas_bin, out, p, at_mission)
    os.kill(pid, signal.SIGKILL)
    return pid


RESTART = ["--set", 'on_agent_crash="restart"', "--set", "runtime.checkpoint_every=20"]


def test_a_restart_goes_on_from_the_policys_checkpoint_with_the_same_digest(memas_bin, tmp_path):
    agent = command(EXAMPLES / "tabular_q.py")
    run(launch(memas_bin, tmp_path / "whole", 1500, navigator=agent, extra=RESTART))
    whole = summary(tmp_path / "whole")["digest"]
    out = tmp_path / "crash"
    p = subprocess.Popen(launch(memas_bin, out, 1500, navigator=agent, extra=RESTART),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        pid = kill_when(memas_bin, out, p, 50)
        _, err = p.communicate(timeout=300)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err
    assert f"navigator 0 (pid {pid}) died" in err and "restarting every process from the checkpoint" in err, err
    assert summary(out)["digest"] == whole


def test_a_restart_of_a_policy_without_checkpoints_is_refused_saying_why(memas_bin, tmp_path):
    out = tmp_path / "r"
    slow = slow_policy(tmp_path, 0.001)
    p = subprocess.Popen(launch(memas_bin, out, 100000, navigator=command(slow),
                                extra=RESTART + ["--set", "max_restarts=1"]),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        kill_when(memas_bin, out, p, 25)
        _, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 3, err
    print(err)
    assert "policy keeps no state (it has no checkpoint() and restore())" in err, err


def test_the_bench_measures_both_figures_beside_their_baselines(memas_bin, monkeypatch):
    import memas.bench

    monkeypatch.setenv("MEMAS_BIN", memas_bin)
    out = memas.bench.main(["--steps", "3000", "--launches", "1", "--missions", "20", "--json"])
    env, live = out["env"], out["live"]
    assert env["steps_per_s"] > 0 and env["rules_steps_per_s"] > 0
    assert live["python_step_p50_us"] > 0 and live["rust_step_p50_us"] > 0
    assert live["python_vs_rust"] == live["python_step_p50_us"] / live["rust_step_p50_us"]
