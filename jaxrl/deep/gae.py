"""Generalised advantage estimation that keeps truncation and termination apart."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp


def gae(reward: chex.Array, value: chex.Array, next_value: chex.Array,
        terminated: chex.Array, truncated: chex.Array, gamma: chex.Array,
        lam: chex.Array) -> tuple[chex.Array, chex.Array]:
  """GAE(lambda) advantages and value targets over a rollout [T, ...].

  delta_t = r_t + gamma (1 - terminated_t) V(x'_t) - V(x_t), where x'_t is the
  observation that step t really reached (the final observation of an episode
  that ended at t, not the next episode's first one). A time-limit truncation
  therefore bootstraps from V(x'_t); a termination does not. The lambda-trace is
  cut at every episode end (terminated or truncated).

  Args:
    reward, value, next_value, terminated, truncated: [T, ...].
    gamma, lam: discount and GAE lambda.
  Returns:
    (advantages, value targets = advantages + value), each [T, ...].
  """
  not_term = 1.0 - terminated.astype(value.dtype)
  not_done = not_term * (1.0 - truncated.astype(value.dtype))
  delta = reward + gamma * not_term * next_value - value

  def back(adv_next, x):
    d, nd = x
    adv = d + gamma * lam * nd * adv_next
    return adv, adv

  _, adv = jax.lax.scan(back, jnp.zeros_like(delta[0]), (delta, not_done), reverse=True)
  return adv, adv + value
