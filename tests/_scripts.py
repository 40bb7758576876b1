"""Running a test script in a fresh Python (its own XLA flags, e.g. 4 CPU devices)."""

import json
import os
import subprocess
import sys


# XLA:CPU's backend optimisation level 1 (LLVM's -O1; XLA's default is -O3), for the
# test processes (tests/conftest.py, which says why) and the scripts they run; a
# script that sets its own XLA_FLAGS (e.g. 4 CPU devices) appends to these. It holds
# for the learning tests (marked `optimized`); the others compile quicker still
# (FAST_COMPILE, below). Level 1 against 2, alone, two interleaved rounds
# (2026-12-25): A2C's Brax pendulum test 44 / 51 s against 61 / 64 s, the Playground
# PPO sweep 111 / 132 s against 118 / 135 s; both still learn.
SCRIPT_XLA_FLAGS = "--xla_backend_optimization_level=1"

# JAX's switch for XLA's quick compile (backend optimisation level 0, LLVM's
# expensive passes off), read per compile. Most tests and every script they run
# compile far more than they compute, so they run with it on; a test marked
# `optimized` (a learning run: its programs run for seconds to minutes) runs with it
# off (conftest.py). Measured on a clean clone, 3 workers, 2026-12-25: the whole
# suite at level 0 took 965 s of pytest against 1051 s at -O2, but learning tests
# ran up to 4x slower (DQN CartPole 18 -> 74 s, the Playground sweep 208 -> 288 s).
FAST_COMPILE = "JAX_DISABLE_MOST_OPTIMIZATIONS"


def script_env() -> dict:
  """This process's environment for a fresh Python, with XLA_FLAGS reset to
  `SCRIPT_XLA_FLAGS` (not this process's, e.g. its device count) and XLA's quick
  compile on unless the caller chose (`FAST_COMPILE`)."""
  return {**{k: v for k, v in os.environ.items() if k != "XLA_FLAGS"},
          "XLA_FLAGS": SCRIPT_XLA_FLAGS, FAST_COMPILE: os.environ.get(FAST_COMPILE, "1")}


def run_result(script: str, timeout: int) -> dict:
  """Runs `script` with ``python -c`` (XLA_FLAGS reset to `SCRIPT_XLA_FLAGS`) and
  returns the JSON it printed after "RESULT"; fails the test if it exited non-zero."""
  env = script_env()
  proc = subprocess.run([sys.executable, "-c", script], timeout=timeout,
                        capture_output=True, text=True, env=env)
  assert proc.returncode == 0, proc.stderr[-3000:]
  return json.loads(proc.stdout.split("RESULT", 1)[1])
