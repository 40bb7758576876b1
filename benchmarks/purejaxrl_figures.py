"""PureJaxRL's figures that the learners suite compares against: the older reference
file, the same-day runs (`benchmarks/reference/run_purejaxrl.py` writes them) and its
ppo.py settings as a user passes them to jaxrl."""

from __future__ import annotations

import json
import os

REFERENCE = os.path.join(os.path.dirname(__file__), "reference",
                         "purejaxrl_ppo_cartpole.json")
SAME_DAY = os.path.join(os.path.dirname(__file__), "reference",
                        "purejaxrl_same_day.json")
SAME_DAY_DQN = os.path.join(os.path.dirname(__file__), "reference",
                            "purejaxrl_dqn_same_day.json")
# PureJaxRL's ppo.py settings as a user passes them (jaxrl's PPO defaults too).
PUREJAXRL_SETTINGS = {"num_envs": 4, "num_steps": 128, "total_steps": 500_000}
# Training's evaluation cut to one point of one episode: the call trains only.
MINIMAL_EVAL = {"num_evals": 1, "eval_episodes": 1}



def same_day(view: str, seeds: int, algo: str = "ppo"):
  """PureJaxRL's same-day figures of `algo` ("ppo": ppo.py, "dqn": dqn.py) for
  `view` ("compiled_program", "repeated_call") and `seeds`, or None where
  benchmarks/reference/ holds none."""
  path = {"ppo": SAME_DAY, "dqn": SAME_DAY_DQN}.get(algo)
  if path is None:
    return None
  try:
    with open(path) as f:
      return (json.load(f).get(view) or {}).get(f"seeds_{seeds}")
  except (OSError, ValueError):
    return None

