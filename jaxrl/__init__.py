"""jaxrl: JAX-accelerated, vectorized reinforcement learning.

Exact dynamic programming over batched tabular MDPs, tabular Q-learning (the
lecture notes' Algorithm 4, and online with epsilon-greedy exploration) and one
`train` entry point, `sweep` for configs x seeds in one sharded program, built on
the environment layer `envs`.
"""

import os as _os
import sys as _sys
import typing as _typing

from envs import lazy as _lazy

if _os.path.basename(_sys.argv[0] if _sys.argv else "") == "jaxrl":
  # The `jaxrl` command only: XLA:CPU logs an error-level line for every program
  # it loads from the persistent compilation cache ("Target machine feature
  # +prefer-no-gather is not supported": a tuning flag, not an instruction set).
  # XLA reads this before JAX loads, so it is set here, not in jaxrl.cli.
  _os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "3")

# Where each public name lives. They are imported on first use (PEP 562): `import
# jaxrl` loads no JAX, so the `jaxrl` command's --help answers at once and a name
# costs only what it imports.
_EXPORTS = {
    "jaxrl.planning": ("DPResult", "finite_horizon", "gauss_seidel_value_iteration",
                       "greedy", "lp_solve", "modified_policy_iteration",
                       "policy_evaluation", "policy_iteration", "q_value_iteration",
                       "relative_value_iteration", "value_iteration"),
    "jaxrl.schedules": ("Schedule",),
    "jaxrl.actions": ("epsilon_greedy", "epsilon_greedy_probs"),
    "jaxrl.tabular.q_learning": ("Transitions", "q_learning_from_samples",
                                 "q_learning_update", "sample_transitions"),
    "jaxrl.algorithms": ("ALGORITHMS",),
    "jaxrl.result": ("DivergenceWarning", "TrainResult"),
    "jaxrl.training": ("train",),
    "jaxrl.functional": ("TrainFunctions", "make_train"),
    "jaxrl.policy_io.saving": ("load",),
    "jaxrl.sweeps": ("Choice", "LogUniform", "SweepResult", "Uniform", "sweep"),
    "jaxrl.sweeps.schedulers": ("PBT", "Halving"),
    "jaxrl.policy_io.export": ("export_policy", "load_policy"),
}
_WHERE = {name: module for module, names in _EXPORTS.items() for name in names}
# Submodules public under a short name: `jaxrl.compiled.clear()`, `jaxrl.video`.
_MODULES = {"compiled": "jaxrl.runtime.compiled", "video": "jaxrl.policy_io.video"}

if _typing.TYPE_CHECKING:  # the same names, for type checkers and the API docs
  from jaxrl.planning import (DPResult, finite_horizon, gauss_seidel_value_iteration,
                              greedy, lp_solve, modified_policy_iteration,
                              policy_evaluation, policy_iteration, q_value_iteration,
                              relative_value_iteration, value_iteration)
  from jaxrl.schedules import Schedule
  from jaxrl.actions import epsilon_greedy, epsilon_greedy_probs
  from jaxrl.tabular.q_learning import (Transitions, q_learning_from_samples,
                                        q_learning_update, sample_transitions)
  from jaxrl.algorithms import ALGORITHMS
  from jaxrl.result import DivergenceWarning, TrainResult
  from jaxrl.training import train
  from jaxrl.functional import TrainFunctions, make_train
  from jaxrl.policy_io.saving import load
  from jaxrl.sweeps import Choice, LogUniform, SweepResult, Uniform, sweep
  from jaxrl.sweeps.schedulers import PBT, Halving
  from jaxrl.policy_io.export import export_policy, load_policy
  from jaxrl.runtime import compiled  # compiled.clear(), .set_size(n), .info()
  from jaxrl.policy_io import video


__version__ = "0.1.0"

__all__ = [
    "ALGORITHMS", "Choice", "DPResult", "DivergenceWarning", "Halving", "LogUniform",
    "PBT", "Schedule", "SweepResult", "TrainFunctions", "TrainResult", "Transitions", "Uniform",
    "compiled", "epsilon_greedy", "epsilon_greedy_probs", "export_policy",
    "finite_horizon", "gauss_seidel_value_iteration", "greedy", "load", "load_policy",
    "lp_solve", "make_train", "modified_policy_iteration", "policy_evaluation", "policy_iteration",
    "q_learning_from_samples", "q_learning_update", "q_value_iteration",
    "relative_value_iteration", "sample_transitions", "sweep", "train",
    "value_iteration", "video",
]

__getattr__, __dir__ = _lazy.attach(__name__, _EXPORTS, __all__, _MODULES)
