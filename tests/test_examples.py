"""Every script in examples/ runs in its quick mode and does what it says.

Each runs as a user would run it (`python examples/X.py --quick`), in a fresh
process, with XLA's quick compile on (`_scripts.script_env`): the programs run a
little slower and compile about twice as fast, and compiling is nearly all a quick
example does (Brax's PPO program: ~13 s of XLA instead of ~30 s on 2 cores).
"""

import os
import subprocess
import sys

import pytest

from _scripts import script_env

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _run(name: str, tmp_path, *args: str, timeout: int = 300) -> str:
  env = {**script_env(), "JAX_PLATFORMS": "cpu", "MPLBACKEND": "Agg",
         "JAXRL_CACHE_DIR": "off"}
  proc = subprocess.run([sys.executable, os.path.join(ROOT, "examples", name), "--quick",
                         *args], cwd=tmp_path, env=env, capture_output=True, text=True,
                        timeout=timeout)
  assert proc.returncode == 0, f"{name} failed:\n{proc.stdout}\n{proc.stderr[-4000:]}"
  return proc.stdout


def test_inventory_dp_reproduces_the_lecture_and_plots(tmp_path):
  out = _run("inventory_dp.py", tmp_path, "--out", str(tmp_path / "o"))
  # the lecture's table (Bertsekas Ex. 1.3.2, N = 3): J_0 = 3.7, 2.7, 2.818
  assert "0 |  3.700   2.700   2.818 |      1       0       0" in out
  assert os.path.getsize(tmp_path / "o" / "inventory_dp.png") > 10_000


def test_own_learner_runs_and_is_graded_by_dp(tmp_path):
  out = _run("own_learner.py", tmp_path)
  assert "trained on 4000 env steps" in out
  assert "optimal 0.5420" in out   # V*(start) of the 4x4 slippery lake, gamma 0.99
  # 4,000 steps learn little: the output says it is a smoke run, first and last
  lines = out.strip().splitlines()
  assert lines[0].startswith("quick mode: a smoke run") and "smoke run" in lines[-1]


def test_make_train_by_hand_is_train_with_num_seeds(tmp_path):
  out = _run("make_train_by_hand.py", tmp_path)
  assert "hand-vmapped train == jaxrl.train(num_seeds=4): True" in out
  assert "lr sweep, final eval_return (mean of 4 seeds): lr 0.0001:" in out


def test_exported_policy_plays_in_gymnasium(tmp_path):
  pytest.importorskip("gymnasium")
  out = _run("export_to_gymnasium.py", tmp_path, "--out", str(tmp_path / "o"))
  assert "loaded policy == result.policy on a batch of 32 observations: True" in out
  assert "Gymnasium returns over 2 episodes" in out
  assert os.path.getsize(tmp_path / "o" / "cartpole.jaxpolicy") > 1000


def test_brax_ppo_sweep_writes_the_summary_and_plots(tmp_path):
  run = tmp_path / "sweep"
  out = _run("brax_ppo_sweep.py", tmp_path, "--out", str(run))
  assert "| rank | config | lr |" in out and "best: {'lr':" in out
  for name in ("curves.png", "sensitivity.png", "summary.md", "metrics.jsonl"):
    assert os.path.getsize(run / name) > 0, name
  lines = open(run / "metrics.jsonl").read().splitlines()
  assert len(lines) == 2 * 2 * 2   # 2 learning rates x 2 seeds x 2 points
