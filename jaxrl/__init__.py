"""jaxrl: JAX-accelerated, vectorized reinforcement learning.

Exact dynamic programming over batched tabular MDPs, tabular Q-learning (the
lecture notes' Algorithm 4, and online with epsilon-greedy exploration) and one
`train` entry point, `sweep` for configs x seeds in one sharded program, built on
the environment layer `envs`.
"""

import os as _os
import sys as _sys

if _os.path.basename(_sys.argv[0] if _sys.argv else "") == "jaxrl":
  # The `jaxrl` command only: XLA:CPU logs an error-level line for every program
  # it loads from the persistent compilation cache ("Target machine feature
  # +prefer-no-gather is not supported": a tuning flag, not an instruction set).
  # XLA reads this before JAX loads, so it is set here, not in jaxrl.cli.
  _os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

from jaxrl.planning import (DPResult, finite_horizon, gauss_seidel_value_iteration,
                            greedy, lp_solve, modified_policy_iteration,
                            policy_evaluation, policy_iteration, q_value_iteration,
                            relative_value_iteration, value_iteration)
from jaxrl.schedules import Schedule
from jaxrl.actions import epsilon_greedy, epsilon_greedy_probs
from jaxrl.tabular.q_learning import (Transitions, q_learning_from_samples,
                                      q_learning_update, sample_transitions)
from jaxrl.algorithms import ALGORITHMS
from jaxrl.training import DivergenceWarning, TrainResult, train
from jaxrl.sweeps import Choice, LogUniform, SweepResult, Uniform, sweep
from jaxrl.sweeps.schedulers import PBT, Halving
from jaxrl.export import export_policy, load_policy
from jaxrl import compiled, video  # compiled.clear(), .set_size(n), .info()

__version__ = "0.1.0"

__all__ = [
    "ALGORITHMS", "Choice", "DPResult", "DivergenceWarning", "Halving", "LogUniform",
    "PBT", "Schedule", "SweepResult", "TrainResult", "Transitions", "Uniform",
    "compiled", "epsilon_greedy", "epsilon_greedy_probs", "export_policy",
    "finite_horizon", "gauss_seidel_value_iteration", "greedy", "load_policy",
    "lp_solve", "modified_policy_iteration", "policy_evaluation", "policy_iteration",
    "q_learning_from_samples", "q_learning_update", "q_value_iteration",
    "relative_value_iteration", "sample_transitions", "sweep", "train",
    "value_iteration", "video",
]
