"""Running normalisers: Welford statistics merged across a batch, and the
observation and reward normalisation wrappers (SB3's VecNormalize, PureJaxRL's)."""

from __future__ import annotations

from typing import Any, NamedTuple, Optional

import chex
import jax.numpy as jnp

from envs import checks
from envs.core import Environment
from envs.wrappers import Wrapper


class RunningStats(NamedTuple):
  """Welford statistics: mean, M2 (sum of squared deviations), count (may be fractional:
  the prior's weight)."""
  mean: chex.Array
  m2: chex.Array
  count: chex.Array

  @property
  def var(self) -> chex.Array:
    return self.m2 / jnp.maximum(self.count, 1e-12)


PRIOR_COUNT = 1e-4  # SB3's VecNormalize and PureJaxRL start from mean 0, var 1 at this weight


def init_stats(shape: tuple, prior_count: float = PRIOR_COUNT) -> RunningStats:
  """Statistics of `prior_count` pseudo-observations with mean 0 and variance 1, as
  SB3's and PureJaxRL's normalisers start (so a first batch of nearly equal
  observations is not divided by a near-zero variance)."""
  count = jnp.asarray(prior_count, jnp.float32)
  return RunningStats(jnp.zeros(shape), jnp.full(shape, count), count)


def update_stats(stats: RunningStats, batch: chex.Array, num_batch_axes: int,
                 mask: Optional[chex.Array] = None) -> RunningStats:
  """Merges a batch into the statistics (Chan, Golub & LeVeque's parallel update).

  Args:
    stats: statistics of shape [...] (mean, m2) and [] (count).
    batch: samples [*batch_axes, ...]; the first `num_batch_axes` axes are samples.
    mask: optional bool [*batch_axes]: only samples where it is True count (a NaN in
      a masked-out sample does not leak in). All False leaves `stats` unchanged.
  """
  axes = tuple(range(num_batch_axes))
  x = batch.astype(jnp.float32)
  if mask is None:
    mask = jnp.ones(x.shape[:num_batch_axes], bool)
  m = jnp.reshape(mask, mask.shape + (1,) * (x.ndim - mask.ndim))
  n_b = jnp.sum(mask.astype(jnp.float32))
  safe_n = jnp.maximum(n_b, 1.0)
  mean_b = jnp.sum(jnp.where(m, x, 0.0), axis=axes) / safe_n
  m2_b = jnp.sum(jnp.where(m, (x - mean_b) ** 2, 0.0), axis=axes)
  n = stats.count + n_b
  delta = mean_b - stats.mean
  frac = n_b / jnp.maximum(n, 1e-12)
  mean = stats.mean + delta * frac
  m2 = stats.m2 + m2_b + delta ** 2 * stats.count * frac
  empty = n_b == 0
  return RunningStats(jnp.where(empty, stats.mean, mean), jnp.where(empty, stats.m2, m2),
                      jnp.where(empty, stats.count, n))


def normalize(obs: chex.Array, stats: RunningStats, clip: float = 10.0,
              eps: float = 1e-8) -> chex.Array:
  """(obs - mean) / sqrt(var + eps), clipped to [-clip, clip]."""
  z = (obs.astype(jnp.float32) - stats.mean) / jnp.sqrt(stats.var + eps)
  return jnp.clip(z, -clip, clip)


class NormalizeState(NamedTuple):
  inner: Any
  stats: RunningStats


class NormalizeObservation(Wrapper):
  """Normalises observations by running mean and variance, merged across the batch.

  The statistics are part of the state (a checkpoint carries them). They start as
  SB3's and PureJaxRL's do (mean 0, variance 1, weight `PRIOR_COUNT`) and merge
  every batch of observations the env steps to; the reset batch is not merged, so
  the nearly equal first states of a Brax batch (variance ~1e-5) do not blow the
  first observations up to the clip. ``info["final_obs"]`` is normalised with the
  same statistics. A policy applies them with `normalize(obs, state.stats)`.
  """

  def __init__(self, env: Environment, clip: float = 10.0, eps: float = 1e-8):
    super().__init__(env)
    self.clip = checks.positive_float(clip, "clip")
    self.eps = checks.positive_float(eps, "eps")

  def _reset(self, key, params):
    obs, inner = self.env.reset(key, params)
    stats = init_stats(self.observation_space(params).shape)
    return normalize(obs, stats, self.clip, self.eps), NormalizeState(inner, stats)

  def _step(self, key, state, action, params):
    out = self.env.step(key, state.inner, action, params)
    stats = update_stats(state.stats, out.obs, len(self.batch_shape))
    info = dict(out.info)
    if "final_obs" in info:
      info["final_obs"] = normalize(info["final_obs"], stats, self.clip, self.eps)
    return out._replace(obs=normalize(out.obs, stats, self.clip, self.eps),
                        state=NormalizeState(out.state, stats), info=info)


class NormalizeRewardState(NamedTuple):
  inner: Any
  discounted_return: chex.Array   # [*batch] running discounted return of each env
  stats: RunningStats             # scalar statistics of those returns


class NormalizeReward(Wrapper):
  """Scales rewards by the running standard deviation of the discounted return.

  As Gymnasium's and SB3's reward normalisers: every env keeps its discounted
  return R_t = gamma R_{t-1} + r_t (set back to 0 when its episode ends), the
  variance of R over all envs and steps so far is tracked, and the reward passed
  on is r_t / sqrt(var + eps), clipped to [-clip, clip]. The mean is not
  subtracted (that would change the optimal policy's incentives to live or
  die). The unscaled reward is in ``info["raw_reward"]``; wrap `EpisodeStats`
  inside this wrapper to report unscaled episode returns. `gamma` is a fixed
  constructor setting: it only sets the scale, not the learner's discount.
  """

  def __init__(self, env: Environment, gamma: float = 0.99, clip: float = 10.0,
               eps: float = 1e-8):
    super().__init__(env)
    gamma = float(gamma)
    if not 0.0 <= gamma < 1.0:
      raise ValueError(f"NormalizeReward needs gamma in [0, 1), got {gamma}")
    self.gamma = gamma
    self.clip = checks.positive_float(clip, "clip")
    self.eps = checks.positive_float(eps, "eps")

  def _reset(self, key, params):
    obs, inner = self.env.reset(key, params)
    zeros = jnp.zeros(self.batch_shape)
    return obs, NormalizeRewardState(inner, zeros, init_stats(()))

  def _step(self, key, state, action, params):
    out = self.env.step(key, state.inner, action, params)
    ret = self.gamma * state.discounted_return + out.reward
    stats = update_stats(state.stats, ret, len(self.batch_shape))
    reward = jnp.clip(out.reward / jnp.sqrt(stats.var + self.eps), -self.clip, self.clip)
    done = out.terminated | out.truncated
    new = NormalizeRewardState(out.state, jnp.where(done, 0.0, ret), stats)
    return out._replace(reward=reward, state=new,
                        info={**out.info, "raw_reward": out.reward})
