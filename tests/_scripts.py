"""Running a test script in a fresh Python (its own XLA flags, e.g. 4 CPU devices)."""

import json
import os
import subprocess
import sys


def run_result(script: str, timeout: int) -> dict:
  """Runs `script` with ``python -c`` (XLA_FLAGS of this process removed) and
  returns the JSON it printed after "RESULT"; fails the test if it exited non-zero."""
  env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
  proc = subprocess.run([sys.executable, "-c", script], timeout=timeout,
                        capture_output=True, text=True, env=env)
  assert proc.returncode == 0, proc.stderr[-3000:]
  return json.loads(proc.stdout.split("RESULT", 1)[1])
