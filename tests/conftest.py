import os

# Tests run on the CPU; keep XLA from grabbing every core's worth of threads per
# process beyond what this 2-core machine has.
os.environ.setdefault("JAX_PLATFORMS", "cpu")

# Tests check behaviour, not speed, and most of their time is XLA compiling: LLVM's
# -O2 instead of its default -O3 compiles jaxrl's programs 23-43% faster here and
# runs them 0-14% slower (README, "Compile time on CPU"). Set before JAX starts; a
# caller's own choice in XLA_FLAGS is kept. Scripts that tests run in a fresh Python
# set their own flags.
from _scripts import SCRIPT_XLA_FLAGS  # noqa: E402  (the one place the flag is written)

_flags = os.environ.get("XLA_FLAGS", "")
if "xla_backend_optimization_level" not in _flags:
  os.environ["XLA_FLAGS"] = (_flags + " " + SCRIPT_XLA_FLAGS).strip()

# JAXRL_TEST_SHARED_CACHE=1 (a trial, issue 40): one persistent XLA compilation cache
# for the whole run, shared by the xdist workers and the scripts they start (which
# inherit the environment), so that a program compiled in one process loads in the
# others. Off by default: not measured yet against the plain run (issue 40's trial).
# Either way jaxrl's own cache (`jaxrl.sweep`'s default, ~/.cache/jaxrl/xla) is kept
# out of the user's home: the run's folder, or off.
if os.environ.get("JAXRL_TEST_SHARED_CACHE") == "1":
  import tempfile  # noqa: E402
  _run = os.environ.get("PYTEST_XDIST_TESTRUNUID") or f"pid{os.getppid()}"
  _cache = os.path.join(tempfile.gettempdir(), f"jaxrl-test-xla-{_run}")
  os.makedirs(_cache, mode=0o700, exist_ok=True)
  os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", _cache)
  os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
  os.environ.setdefault("JAXRL_CACHE_DIR", _cache)
else:
  os.environ.setdefault("JAXRL_CACHE_DIR", "off")
