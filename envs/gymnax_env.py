"""gymnax environments (gymnax >= 1.0)."""

from __future__ import annotations

import jax.numpy as jnp

from envs.core import Environment, Step
from envs.spaces import Box, Discrete


def convert_space(space):
  """A gymnax space as an envs space."""
  kind = type(space).__name__
  if kind == "Discrete":
    return Discrete(int(space.n))
  if kind == "Box":
    shape = tuple(space.shape)
    return Box(jnp.broadcast_to(space.low, shape), jnp.broadcast_to(space.high, shape),
               shape)
  raise TypeError(f"gymnax space {kind} is not supported (Discrete and Box are)")


class GymnaxEnv(Environment):
  """Adapts a gymnax environment without its built-in auto-reset.

  It calls gymnax's ``step_env`` (terminated) and ``is_truncated`` (its time limit,
  ``params.max_steps_in_episode``); resets are left to `AutoReset`, so the final
  observation of an episode is never lost.
  """

  def __init__(self, env, params=None, name: str = None):
    for attr in ("step_env", "reset_env", "is_truncated", "default_params"):
      if not hasattr(env, attr):
        raise TypeError(f"from_gymnax expects a gymnax environment, got "
                        f"{type(env).__name__} (no attribute {attr!r})")
    self.gymnax_env = env
    self.params = env.default_params if params is None else params
    self._name = name or type(env).__name__

  @property
  def name(self) -> str:
    return f"gymnax/{self._name}"

  def default_params(self):
    return self.params

  def observation_space(self, params):
    return convert_space(self.gymnax_env.observation_space(params))

  def action_space(self, params):
    return convert_space(self.gymnax_env.action_space(params))

  def _reset(self, key, params):
    return self.gymnax_env.reset_env(key, params)

  def _step(self, key, state, action, params):
    obs, state, reward, terminated, info = self.gymnax_env.step_env(key, state, action,
                                                                    params)
    terminated = jnp.asarray(terminated, bool)
    truncated = jnp.asarray(self.gymnax_env.is_truncated(state, params), bool) & ~terminated
    return Step(obs, state, jnp.asarray(reward, jnp.float32), terminated, truncated,
                dict(info))
