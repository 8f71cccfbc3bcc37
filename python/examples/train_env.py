"""An independent learner on ``memas.parallel_env``: every navigator its own tabular Q-learner
(the one of tabular_q.py), a few hundred missions, success printed per block.

    python3 python/examples/train_env.py [--missions 600] [--block 100] [--seed 1]
"""

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import memas  # noqa: E402
from tabular_q import TabularQ  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--missions", type=int, default=600)
    ap.add_argument("--block", type=int, default=100)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    settings = dict(kv.split("=", 1) for kv in args.set)
    env = memas.parallel_env(set=settings, seed=args.seed)
    learners = {a: TabularQ(args.seed, i, eps=(0.3, 0.02, args.missions // 2))
                for i, a in enumerate(env.possible_agents)}
    successes, block = [], []
    executed = {}
    for m in range(args.missions):
        obs, infos = env.reset(seed=args.seed if m == 0 else None)
        executed.clear()
        while env.agents:
            actions = {}
            for a in env.agents:
                o = {"state": obs[a]["observation"], "valid": [int(k) for k in
                     obs[a]["action_mask"].nonzero()[0]], "mission": m,
                     "reward": 0.0, "executed": executed.get(a)}
                actions[a] = executed[a] = learners[a].act(o)
            obs, rewards, terms, truncs, infos = env.step(actions)
            for a in obs:
                o = {"state": obs[a]["observation"], "mission": m, "reward": rewards[a],
                     "executed": executed.get(a), "valid": [int(k) for k in
                     obs[a]["action_mask"].nonzero()[0]] or [0]}
                if terms[a] or truncs[a]:
                    o["transition"] = "success" if infos[a]["outcome"] == "success" else (
                        "continue" if truncs[a] else "failure")
                    learners[a].end_mission(o)
                    block.append(infos[a]["outcome"] == "success")
                elif rewards[a]:
                    learners[a].learn(o, None, terminal=False)
        if (m + 1) % args.block == 0:
            rate = 100.0 * sum(block) / max(len(block), 1)
            successes.append(rate)
            print(f"missions {m + 2 - args.block}–{m + 1}: success {rate:.1f} %", flush=True)
            block.clear()
    return successes


if __name__ == "__main__":
    main()
