"""The last loose inputs (issue 41, section 5): each refused with a one-line error
naming the value, before anything is traced or written."""

import json
import os

import numpy as np
import pytest

import envs
import jaxrl
from envs import checks
from jaxrl.runtime import cache
from jaxrl.sweeps import rundir


@pytest.mark.parametrize("count", [2**31, 3_000_000_000])
def test_loop_counts_that_do_not_fit_int32_are_refused_naming_the_argument(count):
  mdp = envs.tabular.chain()
  with pytest.raises(ValueError, match=f"max_iters={count} does not fit the int32"):
    jaxrl.value_iteration(mdp, max_iters=count)
  with pytest.raises(ValueError, match="max_iters=.*int32"):
    jaxrl.policy_iteration(mdp, max_iters=count)
  with pytest.raises(ValueError, match="check_every=.*int32"):
    jaxrl.value_iteration(mdp, check_every=count)
  assert checks.loop_count(2**31 - 1, "n") == 2**31 - 1    # the largest that fits
  assert jaxrl.value_iteration(mdp, max_iters=2**31 - 1).converged


CHAIN_POLICY = np.zeros(6, np.int32)   # envs.tabular.chain()'s 6 states


@pytest.mark.parametrize("arg, solve", [
    ("max_iters", lambda m, n: jaxrl.q_value_iteration(m, max_iters=n)),
    ("check_every", lambda m, n: jaxrl.q_value_iteration(m, check_every=n)),
    ("max_iters", lambda m, n: jaxrl.relative_value_iteration(m, max_iters=n)),
    ("max_iters", lambda m, n: jaxrl.modified_policy_iteration(m, max_iters=n)),
    ("m", lambda m, n: jaxrl.modified_policy_iteration(m, m=n)),
    ("max_iters", lambda m, n: jaxrl.gauss_seidel_value_iteration(m, max_iters=n)),
    ("max_iters", lambda m, n: jaxrl.policy_evaluation(m, CHAIN_POLICY,
                                                       method="iterative", max_iters=n)),
    ("eval_max_iters", lambda m, n: jaxrl.policy_iteration(m, eval_max_iters=n)),
    ("horizon", lambda m, n: jaxrl.finite_horizon(m, n)),
])
def test_every_planning_count_past_int32_is_refused_naming_it(arg, solve):
  # policy_iteration's eval_max_iters was named max_iters; a horizon of 2**31
  # overflowed jnp.int32(horizon) after its tables were allocated
  with pytest.raises(ValueError, match=f"^{arg}=2147483648 does not fit the int32"):
    solve(envs.tabular.chain(), 2**31)


def test_a_horizon_whose_tables_do_not_fit_memory_is_refused(monkeypatch, tmp_path,
                                                             capsys):
  from jaxrl.runtime import devices
  from jaxrl.cli import main
  from jaxrl.planning.finite_horizon import result_bytes
  mdp = envs.tabular.inventory()                 # S = A = 3, float32
  # Q [N, 3, 3] + V [N+1, 3] twice + int32 policy [N, 3]: 72 N + 24 bytes, so
  # N = 1e8 needs 7.2e9 bytes = 6.7 GiB (`jaxrl solve --horizon 1e8` grew to 8 GB)
  assert result_bytes(mdp, 10**8) == 72 * 10**8 + 24
  monkeypatch.setattr(devices, "available_memory", lambda devs: 2**30)   # 1 GiB free
  with pytest.raises(ValueError, match=r"^horizon=100000000 needs about 6\.7 GiB .*"
                     r"more than 80% of the 1\.0 GiB free on cpu") as e:
    jaxrl.finite_horizon(mdp, 10**8)
  largest = int(str(e.value).rsplit("at most ", 1)[1].replace(",", ""))
  assert result_bytes(mdp, largest) <= 0.8 * 2**30 < result_bytes(mdp, largest + 1)
  assert jaxrl.finite_horizon(mdp, 3).converged
  assert main(["solve", "--horizon", "100000000", "--out", str(tmp_path)]) == 2
  err = capsys.readouterr().err.strip()
  assert err.startswith("jaxrl solve: error: --horizon=100000000 needs about 6.7 GiB")
  assert "\n" not in err and os.listdir(tmp_path) == []


@pytest.mark.parametrize("off", ["false", "FALSE", "no", "0", "off", "none", " Off "])
def test_cache_dir_spellings_of_off_turn_the_cache_off(monkeypatch, off):
  monkeypatch.setenv("JAXRL_CACHE_DIR", off)
  assert cache.default_dir() is None


def test_a_cache_dir_that_is_a_path_stays_a_path(monkeypatch, tmp_path):
  monkeypatch.setenv("JAXRL_CACHE_DIR", str(tmp_path / "xla"))
  assert cache.default_dir() == str(tmp_path / "xla")


def test_a_low_precision_row_that_does_not_sum_to_one_is_refused():
  # float16 rows 6% off (0.94) passed the old float16 tolerance (64 eps log2 n);
  # a row rounded honestly from an exact one is off by at most eps/2 = 4.9e-4.
  P = np.zeros((2, 1, 2), np.float16)
  P[:, 0, 0] = 0.47
  P[:, 0, 1] = 0.47
  with pytest.raises(ValueError, match="sums to 0.9399"):   # 0.47 in float16
    envs.TabularMDP.from_dense(P, np.zeros((2, 1)), 0.9)
  with pytest.raises(ValueError, match="sums to 0.9399"):
    envs.TabularMDP.from_dense(P.astype(np.float32), np.zeros((2, 1)), 0.9)
  exact = np.full((3, 1, 3), 1 / 3)
  honest = exact.astype(np.float16)            # each entry rounded: 0.33325
  assert abs(honest.astype(np.float64).sum(-1) - 1).max() > 1e-4
  envs.TabularMDP.from_dense(honest, np.zeros((3, 1)), 0.9)   # accepted


def _record():
  return {"algo": "ppo", "env": "gymnax/CartPole-v1", "seeds": [0]}


def test_a_refused_run_leaves_no_folder_and_no_lock(tmp_path):
  new = tmp_path / "new"
  with pytest.raises(ValueError, match="nothing to resume"):
    rundir.open_run(str(new), _record(), resume=True, writer=True)
  assert not new.exists()                      # the folder it made is gone
  other = tmp_path / "photos"
  other.mkdir()
  (other / "cat.png").write_text("x")
  with pytest.raises(ValueError, match="holds no jaxrl run"):
    rundir.open_run(str(other), _record(), resume=False, writer=True)
  assert sorted(os.listdir(other)) == ["cat.png"]   # no .jaxrl.lock left behind


def test_a_resume_removes_the_temporaries_an_interrupted_write_left(tmp_path):
  out = tmp_path / "run"
  lock = rundir.open_run(str(out), _record(), resume=False, writer=True)
  lock.release()
  (out / "layout.json.tmp-12345").write_text("{")   # a kill before the rename
  (out / "best").mkdir()
  (out / "best" / "summary.json.tmp-99").write_text("{")
  (out / "notes.tmp-draft").write_text("mine")       # not a jaxrl temporary
  lock = rundir.open_run(str(out), _record(), resume=True, writer=True)
  lock.release()
  names = {p.name for p in out.rglob("*")}
  assert "layout.json.tmp-12345" not in names and "summary.json.tmp-99" not in names
  assert "notes.tmp-draft" in names
  with open(out / "config.json") as f:
    assert json.load(f) == _record()


def test_results_print_as_one_short_line(tmp_path):
  # a SAC result's default dataclass repr was 372 KB (it holds the replay buffer)
  res = jaxrl.train("q_learning", "tabular/frozen_lake", num_seeds=2, total_steps=4000,
                    num_envs=4, num_evals=2)
  text = repr(res)
  assert len(text) < 300 and "\n" not in text
  assert "q_learning" in text and "tabular/frozen_lake" in text and "seeds=2" in text
  assert f"{int(res.metrics['step'][..., -1].max()):,}" in text
  assert res.state is not None and res.metrics["eval_return"].shape == (2, 2)
  sw = jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.1, 0.5]}, seeds=2,
                   total_steps=4000, num_envs=4, num_evals=2, out=str(tmp_path / "s"),
                   progress=False, compile_cache=None)
  text = repr(sw)
  assert len(text) < 400 and "configs=2" in text and str(tmp_path / "s") in text
  assert sw.ranking and sw.plan.configs == [{"alpha": 0.1}, {"alpha": 0.5}]
