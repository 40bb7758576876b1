"""The public surface exists and is exported once."""

import envs
import envs.tabular
import jaxrl


def test_jaxrl_exports():
  for name in ["value_iteration", "q_value_iteration", "policy_evaluation",
               "policy_iteration", "finite_horizon", "DPResult", "greedy",
               "modified_policy_iteration", "gauss_seidel_value_iteration",
               "relative_value_iteration", "lp_solve", "export_policy", "load_policy",
               "PBT", "Halving"]:
    assert name in jaxrl.__all__
    assert callable(getattr(jaxrl, name))


def test_envs_exports():
  assert {"TabularMDP", "MDPMeta", "stack", "tabular", "to_gymnasium"} <= set(envs.__all__)
  for name in ["inventory", "gridworld", "frozen_lake", "garnet", "chain"]:
    assert callable(getattr(envs.tabular, name))
  assert callable(envs.TabularMDP.from_dense)
  assert callable(envs.TabularMDP.from_sparse)


def test_sweep_surface():
  import inspect
  for name in ["sweep", "SweepResult", "Uniform", "LogUniform", "Choice", "train",
               "TrainResult", "ALGORITHMS"]:
    assert name in jaxrl.__all__ and hasattr(jaxrl, name)
  params = inspect.signature(jaxrl.sweep).parameters
  assert list(params)[:3] == ["algo", "env", "space"]
  for kw in ("seeds", "total_steps", "out", "resume", "devices"):
    assert params[kw].kind is inspect.Parameter.KEYWORD_ONLY
  assert any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
  for algo, spec in jaxrl.ALGORITHMS.items():
    assert callable(spec.make_program) and callable(spec.make_train), algo
