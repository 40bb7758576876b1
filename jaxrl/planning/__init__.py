"""Exact dynamic programming over (batched) tabular MDPs."""

from jaxrl.actions import greedy
from jaxrl.planning.finite_horizon import finite_horizon
from jaxrl.planning.policy_iteration import policy_evaluation, policy_iteration
from jaxrl.planning.result import DPResult
from jaxrl.planning.value_iteration import q_value_iteration, value_iteration

__all__ = ["DPResult", "finite_horizon", "greedy", "policy_evaluation",
           "policy_iteration", "q_value_iteration", "value_iteration"]
