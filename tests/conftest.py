import os

# Tests run on the CPU; keep XLA from grabbing every core's worth of threads per
# process beyond what this 2-core machine has.
os.environ.setdefault("JAX_PLATFORMS", "cpu")

# Tests check behaviour, not speed, and most of their time is XLA compiling: a lower
# LLVM optimisation level than XLA's default -O3 compiles jaxrl's programs far
# faster and runs them a little slower (README, "Compile time on CPU";
# tests/_scripts.py gives the level and its figures). Set before JAX starts; a
# caller's own choice in XLA_FLAGS is kept. Scripts that tests run in a fresh Python
# set their own flags.
from _scripts import FAST_COMPILE, SCRIPT_XLA_FLAGS  # noqa: E402  (the one place the flag is written)

_flags = os.environ.get("XLA_FLAGS", "")
if "xla_backend_optimization_level" not in _flags:
  os.environ["XLA_FLAGS"] = (_flags + " " + SCRIPT_XLA_FLAGS).strip()

# jaxrl's own compile cache (`jaxrl.sweep`'s default, ~/.cache/jaxrl/xla) stays out
# of the user's home: a test that wants it passes its own folder. A persistent XLA
# cache shared by the workers and their scripts for the whole run was tried (issue
# 40): 1183 s of pytest against 1207 s without it, alone on this machine on
# 2026-12-24 (within the host's drift), so it is not kept.
os.environ.setdefault("JAXRL_CACHE_DIR", "off")


# XLA's quick compile (tests/_scripts.py, FAST_COMPILE, says what and why) for every
# test but those marked `optimized`, set before each test's fixtures. Programs
# compiled in the other mode are dropped when the mode changes, so that a learning
# test never runs a program compiled for a quick test. A caller's own
# $JAX_DISABLE_MOST_OPTIMIZATIONS holds for the whole run.
_CALLER_CHOSE = FAST_COMPILE in os.environ
_mode = {"fast": None}


def pytest_configure(config):
  config.addinivalue_line(
      "markers", "optimized: a learning run, compiled with XLA's full optimisation "
      "(its programs run long enough to pay for it)")


def pytest_runtest_setup(item):
  if _CALLER_CHOSE:
    return
  import jax  # pylint: disable=import-outside-toplevel
  from jaxrl.runtime import compiled  # pylint: disable=import-outside-toplevel
  fast = item.get_closest_marker("optimized") is None
  if _mode["fast"] is not None and fast != _mode["fast"]:
    jax.clear_caches()
    compiled.clear()
  jax.config.update("jax_disable_most_optimizations", fast)
  _mode["fast"] = fast
