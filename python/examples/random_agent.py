"""A seeded random policy: each action drawn from the valid ones by a generator seeded with the
run's seed and the slot, so two launches of the same scenario give the same digest.

    memas launch --set 'external.navigators=["python3 python/examples/random_agent.py"]'

(``memas.agent.RandomPolicy``; a policy of your own has ``act(obs)`` and the optional hooks of
docs/python.md.)
"""

import memas.agent

if __name__ == "__main__":
    memas.agent.run(memas.agent.RandomPolicy.for_slot())
