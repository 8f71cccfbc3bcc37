"""A seeded random policy: each action drawn from the valid ones by a generator seeded with the
run's seed and the slot, so two launches of the same scenario give the same digest.

    memas launch --set 'external.navigators=["python3 python/examples/random_agent.py"]'
"""

import random

import memas.agent


class RandomPolicy:
    def __init__(self, seed: int, slot_id: int, role: str):
        self.rng = random.Random(f"{seed}/{role}/{slot_id}")

    def act(self, obs):
        return self.rng.choice(obs["valid"])


if __name__ == "__main__":
    s = memas.agent.slot()
    memas.agent.run(RandomPolicy(s["seed"], s["id"], s["role"]))
