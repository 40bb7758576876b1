"""Brax environments (every pipeline: generalized, positional, spring, mjx)."""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from envs.core import Environment, Step
from envs.spaces import Box

BACKENDS = ("generalized", "positional", "spring", "mjx")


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
      # shape alone, traced once, costs a fraction of that.
      reset = getattr(self.brax_env, "unwrapped", self.brax_env).reset
      obs = jax.eval_shape(reset, jax.random.PRNGKey(0)).obs
      self._obs_size = int(obs.shape[-1])
    return Box(-jnp.inf, jnp.inf, (self._obs_size,))

  def action_space(self, params):
    return Box(-1.0, 1.0, (int(self.brax_env.action_size),))

  def _reset(self, key, params):
    state = _as_arrays(self.brax_env.reset(key))
    return state.obs, state

  def _step(self, key, state, action, params):
    s = _as_arrays(self.brax_env.step(state, action))
    return Step(s.obs, s, s.reward, s.done > 0, jnp.bool_(False), {})


def _as_arrays(state):
  """Some Brax envs return Python floats for reward/done: make them float32 arrays
  so reset and step states have one type (a scan carry needs that)."""
  return state.replace(reward=jnp.asarray(state.reward, jnp.float32),
                       done=jnp.asarray(state.done, jnp.float32))
