"""The learners' pure ops, in rlax's shape: each a function of arrays, unbatched
where natural (shapes in its docstring, checked with chex), with no learner state.

    gae                    GAE(lambda) advantages and value targets (PPO, A2C)
    reward_to_go           Monte-Carlo returns, bootstrapped where cut (REINFORCE)
    clipped_surrogate      PPO's clipped policy objective
    value_loss             (clipped) squared value error
    policy_gradient_loss   -E[log pi (A - b)], A and b held constant (A2C, REINFORCE)
    normalized             advantages scaled to mean 0, std 1
    td_targets             (double) DQN targets
    polyak                 target <- tau online + (1 - tau) target (DQN, SAC, TD3)
"""

from __future__ import annotations

from typing import Any, Optional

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


def reward_to_go(r_t: chex.Array, discount_t: chex.Array, v_t: chex.Array,
                 cut_t: chex.Array) -> chex.Array:
  """Monte-Carlo returns of one env's rollout, bootstrapped only where cut.

  G_t = r_t + discount_t (v_t if cut_t else G_{t+1}); the last step must be cut.

  Args:
    r_t: rewards [T]; discount_t: gamma, or 0 where the episode terminated [T];
    v_t: V(x'_t) of the observation step t reached [T] (ignored where not cut or
      where discount_t is 0, so a NaN there does not leak in); cut_t: bool [T].
  Returns:
    G_t [T].
  """
  chex.assert_rank([r_t, discount_t, v_t, cut_t], 1)
  chex.assert_type(cut_t, bool)

  def back(g_next, x):
    r, d, v, cut = x
    tail = jnp.where(cut, v, g_next)
    g = r + jnp.where(d == 0.0, 0.0, d * tail)
    return g, g

  _, g = jax.lax.scan(back, jnp.zeros_like(r_t[0]), (r_t, discount_t, v_t, cut_t),
                      reverse=True)
  return g


def clipped_surrogate(logp: chex.Array, logp_old: chex.Array, adv: chex.Array,
                      clip_eps: chex.Array) -> chex.Array:
  """-E[min(rho A, clip(rho, 1 - eps, 1 + eps) A)], rho = pi/pi_old (PPO eq. 7).

  logp, logp_old, adv: [B]; clip_eps: [].
  """
  chex.assert_rank([logp, logp_old, adv], 1)
  ratio = jnp.exp(logp - logp_old)
  clipped = jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps)
  return -jnp.mean(jnp.minimum(ratio * adv, clipped * adv))


def value_loss(v: chex.Array, v_old: chex.Array, target: chex.Array,
               clip_eps: chex.Array, clip: bool) -> chex.Array:
  """0.5 E[(V - target)^2], or PPO2's clipped form max of both errors. All [B]."""
  chex.assert_rank([v, v_old, target], 1)
  err = (v - target) ** 2
  if clip:
    v_clip = v_old + jnp.clip(v - v_old, -clip_eps, clip_eps)
    err = jnp.maximum(err, (v_clip - target) ** 2)
  return 0.5 * jnp.mean(err)


def normalized(adv: chex.Array) -> chex.Array:
  """Advantages scaled to mean 0, std 1 over the batch."""
  return (adv - adv.mean()) / (adv.std() + 1e-8)


def policy_gradient_loss(logp: chex.Array, adv: chex.Array,
                         baseline: Optional[chex.Array] = None) -> chex.Array:
  """-E[log pi(u_t | x_t) (A_t - b_t)] with A_t and b_t held constant (b: None, 0).
  logp, adv, baseline: [B]."""
  chex.assert_rank([logp, adv], 1)
  w = adv if baseline is None else adv - baseline
  return -jnp.mean(logp * jax.lax.stop_gradient(w))


def td_targets(q_next_target: chex.Array, q_next_online: chex.Array, reward: chex.Array,
               terminated: chex.Array, gamma: chex.Array, double: bool) -> chex.Array:
  """r_t + gamma [not terminated_t] Q_target(x_t+1, u*), u* = argmax Q_target (DQN)
  or argmax Q_online (double DQN).  q_next_*: [B, A]; reward, terminated: [B]."""
  chex.assert_rank([q_next_target, q_next_online, reward, terminated], [2, 2, 1, 1])
  best = jnp.argmax(q_next_online if double else q_next_target, axis=-1)
  bootstrap = jnp.take_along_axis(q_next_target, best[:, None], -1)[:, 0]
  return reward + gamma * jnp.where(terminated, 0.0, bootstrap)


def n_step_return(reward: chex.Array, terminated: chex.Array, done: chex.Array,
                  gamma: chex.Array) -> tuple:
  """The n-step return of n consecutive steps of one env (oldest first), cut at the
  first episode end among them: (R, gamma^m, last, terminated[last]) with
  R = sum_{k<m} gamma^k r_k, m the steps up to and including the first `done`
  (terminated or truncated), else n, and last = m - 1. The TD target is then
  R + gamma^m [not terminated[last]] bootstrap(x'_last): a time-limit cut
  bootstraps from its final observation, as a one-step target does.
  reward, terminated, done: [n]."""
  chex.assert_rank([reward, terminated, done], 1)
  n = reward.shape[0]
  alive = (jnp.cumsum(done) - done) == 0       # no episode end before step k
  powers = gamma ** jnp.arange(n, dtype=jnp.float32)
  ret = jnp.sum(jnp.where(alive, powers * reward, 0.0))
  m = jnp.sum(alive).astype(jnp.int32)         # 1..n
  return ret, gamma ** m.astype(jnp.float32), m - 1, terminated[m - 1]


def polyak(target: Any, online: Any, tau: chex.Array) -> Any:
  """target <- tau online + (1 - tau) target."""
  return jax.tree.map(lambda t, o: tau * o + (1.0 - tau) * t, target, online)
