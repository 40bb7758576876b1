"""The public surface exists and is exported once."""

import envs
import envs.tabular
import jaxrl


def test_jaxrl_exports():
  for name in ["value_iteration", "q_value_iteration", "policy_evaluation",
               "policy_iteration", "finite_horizon", "DPResult", "greedy"]:
    assert name in jaxrl.__all__
    assert callable(getattr(jaxrl, name))


def test_envs_exports():
  assert {"TabularMDP", "MDPMeta", "stack", "tabular"} <= set(envs.__all__)
  for name in ["inventory", "gridworld", "frozen_lake", "garnet", "chain"]:
    assert callable(getattr(envs.tabular, name))
  assert callable(envs.TabularMDP.from_dense)
  assert callable(envs.TabularMDP.from_sparse)
