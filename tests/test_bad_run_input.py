"""Inputs of train/sweep/eval and the CLI that used to fail late or silently: each is
one clear error before anything is written or compiled."""

import os

import numpy as np
import pytest

import envs
import jaxrl
from jaxrl import algorithms
from jaxrl.runtime import cache
from jaxrl.cli import main
from jaxrl.cli.runs import default_out
from jaxrl.sweeps import config as cfg, make_plan


def _cli_error(capsys, argv) -> str:
  assert main(argv) == 2
  err = capsys.readouterr().err.strip()
  assert "\n" not in err and "Traceback" not in err, err
  return err


@pytest.mark.parametrize("seeds, match", [
    ([0, 2**32], "must be < 2\\*\\*32"),
    ([-1], "seed must be >= 0"),
    (2**32 + 1, "largest seed"),
])
def test_seeds_outside_the_prng_range_are_refused_before_writing(tmp_path, seeds, match):
  out = tmp_path / "run"
  with pytest.raises(ValueError, match=match):
    jaxrl.sweep("q_learning", "tabular/frozen_lake", {}, seeds=seeds, out=str(out),
                progress=False, compile_cache=None)
  assert not out.exists()


def test_train_and_sweep_take_one_seed_range():
  # train took seeds < 2**31 and sweep < 2**32; both take checks.seed's [0, 2**32).
  # train's seeds go to the program as uint32: its keys are the PRNGKey(s) a sweep
  # makes on the host, bit for bit (a sweep's run is train's run)
  import jax
  from envs import checks
  top = checks.SEED_LIMIT - 1
  for s in (0, 2**31 - 1, 2**31 + 5, top):
    np.testing.assert_array_equal(
        jax.vmap(jax.random.PRNGKey)(np.array([s], np.uint32))[0], jax.random.PRNGKey(s))
  kw = dict(total_steps=2000, num_envs=4, num_evals=2, eval_episodes=4)
  res = jaxrl.train("q_learning", "tabular/frozen_lake", seed=top - 1, num_seeds=2, **kw)
  sw = jaxrl.sweep("q_learning", "tabular/frozen_lake", {}, seeds=[top - 1, top],
                   progress=False, compile_cache=None, **kw)
  for k in ("td_error", "eval_return"):
    np.testing.assert_array_equal(sw.metrics[k][0], res.metrics[k])
  assert not np.array_equal(*res.metrics["td_error"])   # two seeds, two runs
  with pytest.raises(ValueError, match=r"seed \+ num_seeds - 1 \(seed=4294967295, "
                     r"num_seeds=2\) must be < 2\*\*32"):
    jaxrl.train("q_learning", "tabular/frozen_lake", seed=top, num_seeds=2, **kw)
  with pytest.raises(ValueError, match=r"seed must be < 2\*\*32"):
    jaxrl.train("q_learning", "tabular/frozen_lake", seed=top + 1)
  with pytest.raises(ValueError, match=r"seed must be < 2\*\*32"):
    res.evaluate(4, seed=top + 1)


def test_booleans_given_as_text_are_refused(tmp_path, capsys):
  with pytest.raises(TypeError, match="slippery must be true or false"):
    envs.make("tabular/frozen_lake", slippery="false")
  err = _cli_error(capsys, ["solve", "--env", "frozen_lake", "--slippery", "no",
                            "--out", str(tmp_path)])
  assert "slippery must be true or false" in err
  err = _cli_error(capsys, ["train", "--algo", "q_learning", "--env",
                            "tabular/frozen_lake", "--set", "env.slippery=no",
                            "--out", str(tmp_path / "r")])
  assert "slippery must be true or false" in err
  assert not (tmp_path / "r").exists()


def test_yaml_reads_numbers_as_yaml_1_2_and_refuses_duplicate_keys(tmp_path):
  p = tmp_path / "s.yaml"
  p.write_text("algo: ppo\nenv: gymnax/CartPole-v1\nfixed:\n  lr: 1e-3\n"
               "  total_steps: 2E5\n")
  doc = cfg.load(str(p))
  assert doc["fixed"] == {"lr": 0.001, "total_steps": 200000.0}
  p.write_text("algo: ppo\nenv: gymnax/CartPole-v1\nspace:\n  lr: [1e-3]\n"
               "  lr: [3e-3]\n")
  with pytest.raises(ValueError, match="duplicate key 'lr'"):
    cfg.load(str(p))


@pytest.mark.parametrize("key", ["algo", "seeds", "space", "out", "resume",
                                 "num_samples"])
def test_set_keys_that_shadow_the_commands_own_arguments(tmp_path, capsys, key):
  err = _cli_error(capsys, ["train", "--algo", "q_learning", "--env",
                            "tabular/frozen_lake", "--set", f"{key}=1",
                            "--out", str(tmp_path / "r")])
  assert "is not a learner setting" in err
  if key in ("space", "num_samples"):   # train has no such flag: no --space hint
    assert "--" + key not in err.replace("--set", "") and "jaxrl sweep --config" in err
  else:
    assert "--" + key in err


def test_traced_hyperparameters_must_be_scalars():
  with pytest.raises(TypeError, match="alpha must be a scalar"):
    jaxrl.train("q_learning", "tabular/frozen_lake", alpha=np.array([0.1, 0.2]))


def test_a_budget_past_the_int32_step_counters_is_refused():
  with pytest.raises(ValueError, match="total_steps must be <"):
    make_plan("q_learning", "tabular/frozen_lake", {},
              total_steps=algorithms.MAX_TOTAL_STEPS)
  make_plan("q_learning", "tabular/frozen_lake", {},
            total_steps=algorithms.MAX_TOTAL_STEPS - 2**20)


def test_a_grid_too_large_to_build_is_refused_by_its_count():
  space = {f"x{i}": list(range(10)) for i in range(9)}
  with pytest.raises(ValueError, match="1,000,000,000 configs"):
    jaxrl.sweeps.expand(space)


@pytest.mark.parametrize("argv, match", [
    (["--out", ""], "out must be a directory path"),
    (["--out", "/proc/jaxrl-cannot-be-here"], "cannot create the run directory"),
])
def test_bad_run_directories_on_the_command_line(capsys, argv, match):
  err = _cli_error(capsys, ["train", "--algo", "q_learning", "--env",
                            "tabular/frozen_lake", "--no-progress", "--total-steps",
                            "2000", *argv])
  assert match in err


def test_the_compile_cache_must_be_a_private_folder(tmp_path, capsys, monkeypatch):
  a_file = tmp_path / "file"
  a_file.write_text("")
  with pytest.raises(ValueError, match="cannot be created"):
    cache._private_folder(str(a_file / "xla"))
  shared = tmp_path / "shared"
  shared.mkdir()
  shared.chmod(0o777)
  with pytest.raises(ValueError, match="writable by others"):
    cache._private_folder(str(shared))
  fresh = tmp_path / "fresh"
  cache._private_folder(str(fresh))
  assert fresh.stat().st_mode & 0o777 == 0o700
  monkeypatch.setenv("JAXRL_CACHE_DIR", str(a_file))   # a file, not a folder
  with pytest.raises(ValueError, match="compile cache folder .*file"):
    cache.enable(cache.default_dir())


def test_default_run_directories_are_unique_even_in_one_second(tmp_path, monkeypatch):
  monkeypatch.chdir(tmp_path)
  doc = {"algo": "ppo", "env": "brax/ant"}
  names = {default_out(doc) for _ in range(20)}
  assert len(names) == 20 and all(os.path.isdir(n) for n in names)
  assert all(os.path.basename(n).startswith("ppo-brax_ant-") for n in names)
