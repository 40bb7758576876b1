"""Running a deterministic policy for whole episodes: the evaluation every learner uses."""

from __future__ import annotations

from typing import Any, Callable

import chex
import jax
import jax.numpy as jnp

import envs


def evaluate_policy(env: envs.Environment, params: Any, episodes: int,
                    act: Callable, key: chex.PRNGKey, carry: Any = None) -> chex.Array:
  """Mean undiscounted return of `act` (raw observations [episodes, ...] -> actions)
  over `episodes` episodes, each run to its end or the env's episode limit. With
  `carry` (a recurrent policy's state for the `episodes` envs at their first
  observation), act(carry, obs) -> (carry, actions).

  Jittable; the env must not auto-reset (rewards after an episode's end are
  masked out). The loop stops once every episode has ended (at the latest after
  the episode limit): early in training most episodes are short, and the steps
  after the last end would only be masked. Step t uses the t-th of `horizon` keys
  split up front, so the result does not depend on where the loop stops.
  `episodes=0` evaluates nothing and returns NaN (a learner's `eval_episodes=0`:
  the caller evaluates outside training).
  """
  if episodes == 0:
    return jnp.float32(jnp.nan)
  venv = envs.VecEnv(env, episodes)
  horizon = envs.episode_limit(env, params)
  k_reset, key = jax.random.split(key)
  obs, state = venv.reset(k_reset, params)
  keys = jax.random.split(key, horizon)

  def running(loop):
    t, _, _, alive, _, _ = loop
    return (t < horizon) & alive.any()

  def step(loop):
    t, obs, state, alive, ret, h = loop
    if carry is None:
      a = act(obs)
    else:
      h, a = act(h, obs)
    out = venv.step(keys[t], state, a, params)
    ret = ret + jnp.where(alive, out.reward, 0.0)
    return t + 1, out.obs, out.state, alive & ~(out.terminated | out.truncated), ret, h

  init = (jnp.int32(0), obs, state, jnp.ones(episodes, bool), jnp.zeros(episodes), carry)
  _, _, _, _, ret, _ = jax.lax.while_loop(running, step, init)
  return ret.mean()
