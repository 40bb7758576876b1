"""The public surface exists and is exported once."""

import pytest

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


def _type_checking_imports(module) -> dict:
  """name -> module of the `if TYPE_CHECKING:` imports in `module`'s __init__.py."""
  import ast
  tree = ast.parse(open(module.__file__).read())
  block = next(n for n in tree.body if isinstance(n, ast.If)
               and "TYPE_CHECKING" in ast.unparse(n.test))
  found = {}
  for node in block.body:
    for alias in node.names:
      found[alias.name] = node.module if node.module != module.__name__ else \
          f"{module.__name__}.{alias.name}"
  return found


def test_the_lazy_exports_are_the_declared_ones():
  # Names load on first use (PEP 562); the table that finds them, the
  # TYPE_CHECKING imports (type checkers, the API docs) and __all__ must agree.
  for module in (jaxrl, envs):
    declared = _type_checking_imports(module)
    lazy = dict(module._WHERE)
    # submodules public under a short name (jaxrl.compiled): the package they are in
    lazy.update({n: m.rsplit(".", 1)[0] for n, m in getattr(module, "_MODULES", {}).items()})
    for name, where in declared.items():
      assert lazy.get(name, f"{module.__name__}.{name}") == where, name
    own = {n for n in module.__all__ if n not in declared}
    assert own <= {"to_gymnasium"}, own   # defined in envs/__init__.py itself
    assert set(declared) | own == set(module.__all__)
    assert set(module.__all__) <= set(dir(module))
    for name in module.__all__:
      assert getattr(module, name) is not None
  assert jaxrl.compiled.__name__ == "jaxrl.runtime.compiled"   # public short names
  assert jaxrl.video.__name__ == "jaxrl.policy_io.video"
  from jaxrl import compiled
  assert compiled is jaxrl.runtime.compiled
  assert jaxrl.sweeps.expand is not None   # any submodule, as when all were imported
  with pytest.raises(AttributeError, match="has no attribute 'nope'"):
    jaxrl.nope


def test_save_load_train_on_and_make_train_surface():
  import inspect
  from jaxrl import functional
  from jaxrl.policy_io import saving
  assert inspect.signature(jaxrl.train).parameters["init"].kind is \
      inspect.Parameter.KEYWORD_ONLY
  assert list(inspect.signature(jaxrl.TrainResult.policy).parameters) == [
      "self", "obs", "deterministic", "key", "carry"]   # carry: recurrent policies
  assert callable(jaxrl.TrainResult.save) and callable(saving.load)
  assert functional.make_train("q_learning", "tabular/chain").num_evals >= 1
  for algo, spec in jaxrl.ALGORITHMS.items():
    assert callable(spec.make_sample_policy), algo


def test_register_gymnasium_is_exported_without_importing_gymnasium():
  import os
  import subprocess
  import sys
  assert "register_gymnasium" in envs.__all__ and callable(envs.register_gymnasium)
  code = ("import sys, envs; envs.register_gymnasium; "
          "print(sorted(m for m in ('gymnasium', 'jax') if m in sys.modules))")
  out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=120, check=True,
                       cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
  assert out.stdout.strip() == "[]"
