"""Regression test for the JAX pin: a vmapped multi-seed training loop must finish.

jaxlib 0.10.0 and 0.10.2 hang forever (0% CPU, threads parked in
block_until_ready) on this program shape with 2, 4 or 16 seeds; the program runs in
a subprocess so that a hang fails this test after the timeout instead of blocking
the whole run.
"""

import os
import subprocess
import sys

import jax
import pytest

PROGRAM = os.path.join(os.path.dirname(__file__), "_vmapped_training_program.py")


def test_installed_jax_is_in_the_pinned_range():
  major, minor = (int(p) for p in jax.__version__.split(".")[:2])
  assert (major, minor) >= (0, 9) and (major, minor) < (0, 10), jax.__version__


@pytest.mark.parametrize("num_seeds", [2, 4])
def test_vmapped_multi_seed_training_finishes(num_seeds):
  try:
    proc = subprocess.run([sys.executable, PROGRAM, str(num_seeds)], capture_output=True,
                          text=True, timeout=240)
  except subprocess.TimeoutExpired:
    pytest.fail(f"vmapped {num_seeds}-seed training hung for 240 s on jax "
                f"{jax.__version__} (the deadlock the pin avoids)")
  assert proc.returncode == 0, proc.stderr[-2000:]
  assert proc.stdout.startswith(f"ok {num_seeds} seeds")
