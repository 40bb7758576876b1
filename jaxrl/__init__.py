"""jaxrl: JAX-accelerated, vectorized reinforcement learning.

Exact dynamic programming over batched tabular MDPs (this module), built on the
environment layer `envs`.
"""

from jaxrl.planning import (DPResult, finite_horizon, greedy, policy_evaluation,
                            policy_iteration, q_value_iteration, value_iteration)

__version__ = "0.1.0"

__all__ = ["DPResult", "finite_horizon", "greedy", "policy_evaluation",
           "policy_iteration", "q_value_iteration", "value_iteration"]
