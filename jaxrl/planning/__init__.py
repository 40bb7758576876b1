"""Exact dynamic programming over (batched) tabular MDPs."""

from jaxrl.actions import greedy
from jaxrl.planning.average_reward import relative_value_iteration
from jaxrl.planning.finite_horizon import finite_horizon
from jaxrl.planning.linear_program import lp_solve
from jaxrl.planning.modified_pi import (gauss_seidel_value_iteration,
                                        modified_policy_iteration)
from jaxrl.planning.policy_iteration import policy_evaluation, policy_iteration
from jaxrl.planning.result import DPResult
from jaxrl.planning.value_iteration import q_value_iteration, value_iteration

__all__ = ["DPResult", "finite_horizon", "gauss_seidel_value_iteration", "greedy",
           "lp_solve", "modified_policy_iteration", "policy_evaluation",
           "policy_iteration", "q_value_iteration", "relative_value_iteration",
           "value_iteration"]
