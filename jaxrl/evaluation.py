"""Running a deterministic policy for whole episodes: the evaluation every learner uses."""

from __future__ import annotations

from typing import Any, Callable

import chex
import jax
import jax.numpy as jnp

import envs


def evaluate_policy(env: envs.Environment, params: Any, episodes: int,
                    act: Callable[[chex.Array], chex.Array], key: chex.PRNGKey) -> chex.Array:
  """Mean undiscounted return of `act` (raw observations [episodes, ...] -> actions)
  over `episodes` episodes, each run to its end or the env's episode limit.

  Jittable; the env must not auto-reset (rewards after an episode's end are
  masked out).
  """
  venv = envs.VecEnv(env, episodes)
  horizon = envs.episode_limit(env, params)
  k_reset, key = jax.random.split(key)
  obs, state = venv.reset(k_reset, params)

  def step(carry, k):
    obs, state, alive, ret = carry
    out = venv.step(k, state, act(obs), params)
    ret = ret + jnp.where(alive, out.reward, 0.0)
    return (out.obs, out.state, alive & ~(out.terminated | out.truncated), ret), None

  init = (obs, state, jnp.ones(episodes, bool), jnp.zeros(episodes))
  (_, _, _, ret), _ = jax.lax.scan(step, init, jax.random.split(key, horizon))
  return ret.mean()
