"""Running a test script in a fresh Python (its own XLA flags, e.g. 4 CPU devices)."""

import json
import os
import subprocess
import sys


# LLVM's -O2, for the test processes (tests/conftest.py, which says why) and the
# scripts they run; a script that sets its own XLA_FLAGS (e.g. 4 CPU devices)
# appends to these.
SCRIPT_XLA_FLAGS = "--xla_backend_optimization_level=2"


def script_env() -> dict:
  """This process's environment for a fresh Python, with XLA_FLAGS reset to
  `SCRIPT_XLA_FLAGS` (not this process's, e.g. its device count)."""
  return {**{k: v for k, v in os.environ.items() if k != "XLA_FLAGS"},
          "XLA_FLAGS": SCRIPT_XLA_FLAGS}


def run_result(script: str, timeout: int) -> dict:
  """Runs `script` with ``python -c`` (XLA_FLAGS reset to `SCRIPT_XLA_FLAGS`) and
  returns the JSON it printed after "RESULT"; fails the test if it exited non-zero."""
  env = script_env()
  proc = subprocess.run([sys.executable, "-c", script], timeout=timeout,
                        capture_output=True, text=True, env=env)
  assert proc.returncode == 0, proc.stderr[-3000:]
  return json.loads(proc.stdout.split("RESULT", 1)[1])
