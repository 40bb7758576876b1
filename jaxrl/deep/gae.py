"""Generalised advantage estimation that keeps truncation and termination apart."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp


def gae(r_t: chex.Array, v_tm1: chex.Array, v_t: chex.Array, terminated_t: chex.Array,
        truncated_t: chex.Array, gamma: chex.Array,
        lam: chex.Array) -> tuple[chex.Array, chex.Array]:
  """GAE(lambda) advantages and value targets over a rollout (Schulman et al., 2016).

  Step t goes from x_t (value v_tm1[t] = V(x_t)) to x'_t (value v_t[t] = V(x'_t), the
  observation step t really reached: the final observation of an episode that
  ended at t, not the next episode's first one):

    delta_t = r_t + gamma [not terminated_t] V(x'_t) - V(x_t)
    A_t = delta_t + gamma lam [not done_t] A_{t+1},   done = terminated | truncated

  so a time-limit truncation bootstraps from V(x'_t), a termination does not, and
  the lambda-trace is cut at every episode end. The rollout's last step
  bootstraps from V(x'_{T-1}). Masks are selects (`jnp.where`), so a NaN value
  at a terminal observation does not leak into the advantages.

  Args:
    r_t, v_tm1, v_t, terminated_t, truncated_t: [T, ...] (any trailing batch axes).
    gamma, lam: discount and GAE lambda, [] or broadcastable to [...].
  Returns:
    (advantages, value targets = advantages + v_tm1), each [T, ...].
  """
  chex.assert_equal_shape([r_t, v_tm1, v_t, terminated_t, truncated_t])
  chex.assert_type([terminated_t, truncated_t], bool)
  not_term = 1.0 - terminated_t.astype(v_tm1.dtype)
  not_done = not_term * (1.0 - truncated_t.astype(v_tm1.dtype))
  # The select makes it NaN-safe; the product form is kept so XLA rounds as before.
  delta = r_t + gamma * not_term * jnp.where(terminated_t, 0.0, v_t) - v_tm1

  def back(adv_next, x):
    d, nd = x
    adv = d + gamma * lam * nd * adv_next
    return adv, adv

  _, adv = jax.lax.scan(back, jnp.zeros_like(delta[0]), (delta, not_done), reverse=True)
  return adv, adv + v_tm1
