"""Speed of the Python package, each figure beside its baseline measured in the same run.

    python -m memas.bench [--steps 200000] [--launches 3] [--missions 300] [--json]

- ``env``: ``memas.parallel_env`` (the default scenario: 3 navigators, 3 scripted chase
  predators) stepped with random valid actions — env steps a second, beside ``memas bench
  world``'s figure for the rules alone on the same scenario;
- ``live``: ``memas launch`` with navigator 0 a Python process (the seeded random policy of
  examples/random_agent.py) against the same launch with our FALCON navigator — each run's
  step time p50 (``runtime.measure_steps``), launches alternated, medians compared.

The ``memas`` command is ``$MEMAS_BIN``, else ``memas`` on the PATH.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import random
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import memas

# examples/random_agent.py, written where the launch can run it
RANDOM_AGENT = "import memas.agent\nmemas.agent.run(memas.agent.RandomPolicy.for_slot())\n"


def memas_bin() -> str:
    b = os.environ.get("MEMAS_BIN") or shutil.which("memas")
    if not b:
        sys.exit("memas.bench: set MEMAS_BIN to the memas command (target/release/memas)")
    return b


def env_steps_per_s(steps: int, seed: int = 1) -> float:
    env = memas.parallel_env(seed=seed)
    rng = random.Random(seed)
    obs, _ = env.reset(seed=seed)
    t0 = time.perf_counter()
    for _ in range(steps):
        if not env.agents:
            obs, _ = env.reset()
        actions = {}
        for a in env.agents:
            mask = obs[a]["action_mask"].tolist()
            actions[a] = rng.choice([k for k in range(5) if mask[k]])
        obs, _, _, _, _ = env.step(actions)
    return steps / (time.perf_counter() - t0)


def rules_steps_per_s(bin_: str) -> float:
    p = subprocess.run([bin_, "bench", "world", "--json"], capture_output=True, text=True, check=True)
    points = json.loads(p.stdout)["points"]
    default = next(pt for pt in points if pt["task"].startswith("default"))
    return default["rules_steps_per_s"]


def launch_step_p50(bin_: str, missions: int, python_navigator: bool, where: pathlib.Path) -> float:
    out = where / f"{'py' if python_navigator else 'rust'}-{time.monotonic_ns()}"
    cmd = [bin_, "launch", "--missions", str(missions), "--out", str(out),
           "--set", "runtime.measure_steps=true"]
    if python_navigator:
        agent = where / "random_agent.py"
        agent.write_text(RANDOM_AGENT)
        cmd += ["--set", "external.navigators=" + json.dumps([f"{sys.executable} {agent}"])]
    subprocess.run(cmd, capture_output=True, text=True, check=True)
    s = json.loads((out / "summary.json").read_text())
    shutil.rmtree(out, ignore_errors=True)
    return s["step_us"]["p50"]


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200_000)
    ap.add_argument("--launches", type=int, default=3)
    ap.add_argument("--missions", type=int, default=300)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    bin_ = memas_bin()
    env = env_steps_per_s(args.steps)
    rules = rules_steps_per_s(bin_)
    py, rust = [], []
    with tempfile.TemporaryDirectory(prefix="memas-bench-") as d:
        for _ in range(args.launches):
            rust.append(launch_step_p50(bin_, args.missions, False, pathlib.Path(d)))
            py.append(launch_step_p50(bin_, args.missions, True, pathlib.Path(d)))
    out = {
        "benchmark": "python",
        "env": {"steps_per_s": env, "rules_steps_per_s": rules, "rules_vs_env": rules / env,
                "target_steps_per_s": 20_000},
        "live": {"python_step_p50_us": statistics.median(py), "rust_step_p50_us": statistics.median(rust),
                 "python_vs_rust": statistics.median(py) / statistics.median(rust),
                 "launches": args.launches, "missions": args.missions,
                 "python_runs_us": py, "rust_runs_us": rust, "target_ratio": 1.5},
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        e, l = out["env"], out["live"]
        print(f"parallel_env, random actions: {e['steps_per_s']:,.0f} env steps/s "
              f"(the rules alone: {e['rules_steps_per_s']:,.0f}/s, {e['rules_vs_env']:.1f}× as fast); "
              f"target ≥ 20,000")
        print(f"live launch, step p50: {l['python_step_p50_us']:.1f} µs with a Python navigator, "
              f"{l['rust_step_p50_us']:.1f} µs all Rust: {l['python_vs_rust']:.2f}× "
              f"(median of {l['launches']} launches each); target ≤ 1.5×")
    return out


if __name__ == "__main__":
    main()
