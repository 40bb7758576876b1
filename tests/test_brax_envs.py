"""Every Brax environment at every backend resets and steps under jit + vmap.

Two steps on a batch of 2 with random actions; outputs must be finite.

Compiling Brax programs is slow on a 2-core machine (ant/humanoid: 15-25 s each),
so the whole matrix (every env at every backend Brax accepts for it, 45 programs,
about 25 minutes here) runs when JAXRL_TEST_ALL_BRAX=1; by default CI runs every
environment on its quickest backend (spring where offered) and every backend on
inverted_pendulum and fast.
"""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs import catalog
from envs.brax_env import BACKENDS
from envs.registry import brax_backends

# (a masked variant steps its env: envs.catalog.MASKED, tests/test_wrappers.py)
BRAX_NAMES = [n.split("/", 1)[1] for n in envs.names("brax")
              if catalog.masked_base(n) is None]
# The backend each env compiles quickest on (spring, where Brax offers it).
CHEAPEST = {n: ("spring" if "spring" in brax_backends(n) else brax_backends(n)[0])
            for n in BRAX_NAMES}
if os.environ.get("JAXRL_TEST_ALL_BRAX") == "1":
  CASES = [(n, b) for n in BRAX_NAMES for b in brax_backends(n)]
else:
  CASES = sorted(set(CHEAPEST.items()) |
                 {(n, b) for n in ("inverted_pendulum", "fast") for b in BACKENDS})


def test_every_brax_env_is_covered():
  assert {n for n, _ in CASES} == set(BRAX_NAMES) and len(BRAX_NAMES) >= 10
  assert {b for _, b in CASES} == set(BACKENDS)


def test_unsupported_backend_is_a_clear_error():
  with pytest.raises(ValueError, match="brax/swimmer does not support backend 'mjx'"):
    envs.make("brax/swimmer", backend="mjx")


@pytest.mark.parametrize("name, backend", CASES)
def test_brax_env_steps(name, backend):
  # Two small programs (vmapped reset, vmapped step) keep compilation short, and
  # XLA's quick compile (conftest.py) shorter still (2 steps: their run time does
  # not count); the
  # wrappers themselves are covered by test_wrappers.py and the benchmarks.
  env, params = envs.make(f"brax/{name}", backend=backend)
  venv = envs.VecEnv(env, 2)
  space = env.action_space(params)
  obs, state = jax.jit(venv.reset)(jax.random.PRNGKey(0), params)
  step = jax.jit(venv.step)
  assert obs.shape == (2,) + env.observation_space(params).shape
  for t in range(2):
    k = jax.random.PRNGKey(t + 1)
    a = jax.random.uniform(k, (2,) + space.shape, minval=-1.0, maxval=1.0)
    out = step(k, state, a, params)
    state = out.state
    assert out.obs.shape == obs.shape
    assert np.isfinite(np.asarray(out.obs)).all()
    assert np.isfinite(np.asarray(out.reward)).all()
    assert out.terminated.dtype == jnp.bool_ and not np.asarray(out.truncated).any()
  # reset's state and step's have one type (no weakly typed leaf on one side only):
  # a host loop compiles step once
  assert step._cache_size() == 1


def test_brax_import_noise_is_silenced_and_nothing_else():
  # MJX announces its absent Warp backend on stdout and Brax warns on every env
  # that it is unmaintained; envs takes out exactly those two messages.
  import subprocess
  import sys
  from _scripts import script_env
  quiet = """if True:
    import warnings
    import envs
    envs.make("brax/inverted_pendulum")
    warnings.warn("an unrelated warning")
    print("an unrelated line")
  """
  raw = """if True:
    from brax import envs
    envs.get_environment("inverted_pendulum")
  """
  runs = [subprocess.run([sys.executable, "-c", s], capture_output=True, text=True,
                         env=script_env(), timeout=300) for s in (quiet, raw)]
  for proc in runs:
    assert proc.returncode == 0, proc.stderr[-3000:]
  said = [proc.stdout + proc.stderr for proc in runs]
  # MJX announces Warp's absence only where warp-lang is not installed (the
  # playground extra, in the test extra, installs it)
  import importlib.util
  warp_absent = importlib.util.find_spec("warp") is None
  for message in ("Failed to import warp", "Failed to import mujoco_warp",
                  "not actively being maintained"):
    if warp_absent or "warp" not in message:
      assert message in said[1], message   # still what this Brax and MuJoCo say
    assert message not in said[0], message
  assert "UserWarning: an unrelated warning" in runs[0].stderr
  assert "an unrelated line" in runs[0].stdout


def test_a_build_with_the_same_arguments_takes_the_known_observation_size(monkeypatch):
  # A Brax env's observation size is a traced reset (seconds on a pipeline): once
  # per process for the registry's builds with the same arguments, not per build.
  monkeypatch.setattr(envs.core, "_BUILT_OBS_SIZES", {})   # none known yet
  def counted(env):
    brax = env.unwrapped.brax_env
    brax = getattr(brax, "unwrapped", brax)
    calls, reset = [], brax.reset
    brax.reset = lambda *a: calls.append(1) or reset(*a)
    return calls

  first, params = envs.make("brax/fast", backend="spring", episode_length=7)
  size = first.observation_space(params).shape
  again, _ = envs.make("brax/fast", backend="spring", episode_length=9)
  calls = counted(again)
  assert again.observation_space(params).shape == size and calls == []
  other, _ = envs.make("brax/fast", backend="positional")   # other arguments: traced
  calls = counted(other)
  assert other.observation_space(params).shape == size and calls == [1]
  mine = envs.from_brax(again.unwrapped.brax_env)[0]        # a user's own env: traced
  calls = counted(mine)
  assert mine.observation_space(params).shape == size and calls == [1]
