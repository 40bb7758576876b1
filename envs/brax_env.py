"""Brax environments (every pipeline: generalized, positional, spring, mjx)."""

from __future__ import annotations

import contextlib
import io
import re
import sys
import warnings
from typing import Iterator, NamedTuple

import jax
import jax.numpy as jnp

from envs.catalog import BACKENDS
from envs.core import Environment, Step, observation_size
from envs.spaces import Box

# What Brax says on every import and environment that tells a jaxrl user nothing:
# MJX's optional Warp backend, absent unless installed, is announced on stdout by
# mujoco/mjx/warp/__init__.py (mujoco 3.17); brax.io.mjcf.load_model warns that Brax
# is not actively maintained (brax 0.14.2; jaxrl runs Brax's pipelines on purpose).
_WARP_ABSENT = re.compile(r"Failed to import (warp|mujoco_warp): No module named 'warp'")
_UNMAINTAINED = (r"Brax System, piplines and environments are not actively being "
                 r"maintained")


@contextlib.contextmanager
def quiet_brax() -> Iterator[None]:
  """A block that imports Brax or builds its environments without those two known
  messages; anything else it prints or warns passes through."""
  if "mujoco.mjx.warp" not in sys.modules:
    _import_mjx_quietly()
  with warnings.catch_warnings():
    warnings.filterwarnings("ignore", message=_UNMAINTAINED, category=UserWarning,
                            module=r"brax\.io\.mjcf")
    yield


def _import_mjx_quietly() -> None:
  """Imports mujoco.mjx (which Brax imports) with the Warp lines taken out of what
  it prints; an import error is left to the Brax import that follows."""
  printed = io.StringIO()
  try:
    with contextlib.redirect_stdout(printed):
      import mujoco.mjx  # noqa: F401  pylint: disable=import-outside-toplevel
  except ImportError:
    pass
  finally:
    kept = [l for l in printed.getvalue().splitlines(keepends=True)
            if not _WARP_ABSENT.fullmatch(l.rstrip("\n"))]
    sys.stdout.write("".join(kept))


class NoParams(NamedTuple):
  """Brax environments keep their constants in the env object: no params leaves."""


class BraxEnv(Environment):
  """Adapts a `brax.envs.Env`: the state is Brax's own `State`.

  Brax's ``done`` is termination; Brax environments have no time limit of their
  own, so `truncated` is always False here (wrap with `TimeLimit`, which
  `envs.make` does with ``episode_length=1000``). Actions are Box [-1, 1].
  """

  def __init__(self, env, name: str = "custom"):
    for attr in ("reset", "step", "observation_size", "action_size"):
      # On the class: Brax's observation_size is a property that runs a reset eagerly.
      if not hasattr(type(env), attr):
        raise TypeError(f"from_brax expects a brax.envs.Env, got {type(env).__name__} "
                        f"(no attribute {attr!r})")
    self.brax_env = env
    self._name = name
    self._obs_size = None

  @property
  def name(self) -> str:
    return f"brax/{self._name}"

  def default_params(self) -> NoParams:
    return NoParams()

  def observation_space(self, params):
    if self._obs_size is None:
      # Brax's observation_size runs reset op by op (8 s on generalized here): the
      # shape alone, traced once (per process and build: `observation_size`),
      # costs a fraction of that.
      reset = getattr(self.brax_env, "unwrapped", self.brax_env).reset
      self._obs_size = observation_size(self, lambda: int(
          jax.eval_shape(reset, jax.random.PRNGKey(0)).obs.shape[-1]))
    return Box(-jnp.inf, jnp.inf, (self._obs_size,))

  def action_space(self, params):
    return Box(-1.0, 1.0, (int(self.brax_env.action_size),))

  def _reset(self, key, params):
    state = strong_state(self.brax_env.reset(key))
    return state.obs, state

  def _step(self, key, state, action, params):
    s = strong_state(self.brax_env.step(state, action))
    return Step(s.obs, s, s.reward, s.done > 0, jnp.bool_(False), {})


def strong_state(state):
  """A Brax or Playground state with float32 array reward and done.

  Some Brax envs return Python floats for reward/done: made float32 arrays here,
  so reset and step states have one type (a scan carry needs that). Leaves are
  made strongly typed: hopper's and walker2d's `reward_healthy` metric is a weakly
  typed Python float after a step and not after reset, which compiled a jitted
  step twice in a host loop (its first call on reset's state, then on its own)."""
  state = state.replace(reward=jnp.asarray(state.reward, jnp.float32),
                        done=jnp.asarray(state.done, jnp.float32))
  return jax.tree.map(lambda x: jax.lax.convert_element_type(x, jnp.result_type(x)),
                      state)
