"""Wrappers, one concern each. They compose around any `Environment`:

    env = NormalizeObservation(EpisodeStats(AutoReset(VecEnv(TimeLimit(base, 1000), 256))))

`VecEnv` vmaps N copies; `AutoReset` and `NormalizeObservation` act on the whole
batch (a pool of fresh initial states redrawn by one batched reset, one set of
normaliser statistics merged across the batch).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import chex
import jax
import jax.numpy as jnp

from envs import checks
from envs.core import Environment, Step
from envs.spaces import Box


class Wrapper(Environment):
  """Delegates everything to `env`; subclasses override what they change."""

  def __init__(self, env: Environment):
    if not isinstance(env, Environment):
      raise TypeError(f"{type(self).__name__} wraps an envs.Environment, got "
                      f"{type(env).__name__}")
    self.env = env
    self.batch_shape = env.batch_shape

  @property
  def name(self) -> str:
    return f"{type(self).__name__}({self.env.name})"

  @property
  def unwrapped(self) -> Environment:
    return self.env.unwrapped if isinstance(self.env, Wrapper) else self.env

  def default_params(self):
    return self.env.default_params()

  def observation_space(self, params):
    return self.env.observation_space(params)

  def action_space(self, params):
    return self.env.action_space(params)

  def _reset(self, key, params):
    return self.env.reset(key, params)

  def _step(self, key, state, action, params):
    return self.env.step(key, state, action, params)


def _where(mask: chex.Array, a: Any, b: Any) -> Any:
  """Per-env select of pytrees whose leaves start with mask's batch shape."""
  def pick(x, y):
    m = jnp.reshape(mask, mask.shape + (1,) * (jnp.ndim(x) - mask.ndim))
    return jnp.where(m, x, y)
  return jax.tree.map(pick, a, b)


class VecEnv(Wrapper):
  """N independent copies under `jax.vmap`; params are shared (not batched)."""

  def __init__(self, env: Environment, num_envs: int):
    super().__init__(env)
    self.num_envs = checks.int_at_least(num_envs, "num_envs", 1)
    self.batch_shape = (self.num_envs,) + env.batch_shape

  def _reset(self, key, params):
    keys = jax.random.split(key, self.num_envs)
    return jax.vmap(self.env.reset, (0, None))(keys, params)

  def _step(self, key, state, action, params):
    keys = jax.random.split(key, self.num_envs)
    return Step(*jax.vmap(self.env.step, (0, 0, 0, None))(keys, state, action, params))


class TimeLimitState(NamedTuple):
  inner: Any
  t: chex.Array


class TimeLimit(Wrapper):
  """Sets `truncated` once `max_steps` steps have passed without termination."""

  def __init__(self, env: Environment, max_steps: int):
    super().__init__(env)
    self.max_steps = checks.int_at_least(max_steps, "max_steps", 1)

  def _reset(self, key, params):
    obs, inner = self.env.reset(key, params)
    return obs, TimeLimitState(inner, jnp.zeros(self.batch_shape, jnp.int32))

  def _step(self, key, state, action, params):
    out = self.env.step(key, state.inner, action, params)
    t = state.t + 1
    truncated = out.truncated | ((t >= self.max_steps) & ~out.terminated)
    return out._replace(state=TimeLimitState(out.state, t), truncated=truncated)


class AutoResetState(NamedTuple):
  """The env's state and, on a batch, a pool of fresh initial states [N, ...]."""
  inner: Any
  pool_obs: Any
  pool_state: Any
  pool_used: chex.Array   # how many pool states have been handed out


def cheap_reset(env: Environment) -> bool:
  """Whether `env` is a gymnax or tabular env (under any wrappers): a reset costs
  about a step, so an auto-reset may draw fresh initial states on every step
  (`AutoReset` mode "every_step": no branch, fuses with the step). Any other env
  (Brax, a user's own) keeps the pool, as its reset may be dear (Brax: a physics
  initialisation)."""
  from envs.gymnax_env import GymnaxEnv   # pylint: disable=import-outside-toplevel
  from envs.tabular_env import TabularEnv  # pylint: disable=import-outside-toplevel
  base = env.unwrapped if isinstance(env, Wrapper) else env
  return isinstance(base, (GymnaxEnv, TabularEnv))


def reset_mode(env: Environment) -> str:
  """The `AutoReset` mode a learner's training env uses for `env`: "every_step"
  where `cheap_reset(env)`, else "pool"."""
  return "every_step" if cheap_reset(env) else "pool"


def learner_env(env: Environment, num_envs: int) -> Environment:
  """The batch every learner trains on: `num_envs` auto-reset copies of `env` (reset
  as `reset_mode` says) with episode statistics,
  ``EpisodeStats(AutoReset(VecEnv(env, num_envs), reset_mode(env)))``."""
  return EpisodeStats(AutoReset(VecEnv(env, num_envs), reset_mode(env)))


class AutoReset(Wrapper):
  """Starts a new episode when one ends, from a freshly drawn initial state.

  The observation returned at the step that ends an episode is the first of the
  next one; the last observation of the finished episode is in
  ``info["final_obs"]`` (bootstrap from it on truncation). ``terminated`` and
  ``truncated`` describe the finished episode. Every episode starts from its own
  independent draw, never a cached state. Two ways to draw (`mode`, static):

  - ``"pool"`` (default): on a batch of N envs, new episodes start from a pool of
    N initial states drawn by one batched reset, each handed out once, in order,
    and the pool is redrawn (with a new key) when the next step's finished
    episodes would exhaust it (it starts exhausted: the first ended episode
    draws it). So the batched reset runs once per ~N finished episodes instead
    of on every step where any env finished (which, with many envs, is nearly
    every step). Unbatched, a finished episode is reset under one
    `lax.cond`. For envs whose reset is dear (Brax's physics initialisation).
  - ``"every_step"``: every step also draws a fresh initial state for every env
    (one batched reset) and a finished env takes its own. No branch and no
    bookkeeping: it fuses with the step, and under `vmap` (seeds) it does not
    turn a branch into running both sides on every step, as the pool's
    `lax.cond` does. For envs whose reset costs no more than a step (gymnax
    classic control, tabular MDPs). The draws differ from the pool's, so a run
    differs from a pooled one with the same key.
  """

  MODES = ("pool", "every_step")

  def __init__(self, env: Environment, mode: str = "pool"):
    super().__init__(env)
    self.mode = checks.one_of(mode, "AutoReset mode", self.MODES)

  def _pooled(self) -> bool:
    return self.mode == "pool" and bool(self.batch_shape)

  def _reset(self, key, params):
    obs, inner = self.env.reset(key, params)
    if not self._pooled():
      return obs, AutoResetState(inner, None, None, jnp.int32(0))
    # The pool starts spent (a copy of the first states, every entry used): the
    # first step where an episode ends draws it. One reset here instead of two
    # keeps a Brax program's physics initialisation compiled once less (inverted
    # pendulum, generalized: ~2 s of XLA per program).
    n = math.prod(self.batch_shape)
    return obs, AutoResetState(inner, obs, inner, jnp.int32(n))

  def _step(self, key, state, action, params):
    k_step, k_reset = jax.random.split(key)
    out = self.env.step(k_step, state.inner, action, params)
    done = out.terminated | out.truncated
    info = {**out.info, "final_obs": out.obs}
    if self.mode == "every_step":
      obs, inner = self.env.reset(k_reset, params)
      return out._replace(obs=_where(done, obs, out.obs),
                          state=state._replace(inner=_where(done, inner, out.state)),
                          info=info)
    if not self.batch_shape:
      obs, inner = jax.lax.cond(done, lambda _: self.env.reset(k_reset, params),
                                lambda _: (out.obs, out.state), None)
      return out._replace(obs=obs, state=state._replace(inner=inner), info=info)
    return self._step_pooled(k_reset, state, out, done, info, params)

  def _step_pooled(self, k_reset, state, out, done, info, params):
    flat = done.reshape(-1)
    n = flat.shape[0]
    finished = flat.sum(dtype=jnp.int32)

    def refill(_):
      return self.env.reset(k_reset, params) + (jnp.int32(0),)

    pool_obs, pool_state, used = jax.lax.cond(
        state.pool_used + finished > n, refill,
        lambda _: (state.pool_obs, state.pool_state, state.pool_used), None)
    # The k-th finished env (in batch order) takes pool entry used + k.
    take = jnp.clip(used + jnp.cumsum(flat) - 1, 0, n - 1)
    pick = lambda x: x.reshape((n,) + x.shape[len(self.batch_shape):])[take].reshape(x.shape)
    obs = _where(done, jax.tree.map(pick, pool_obs), out.obs)
    inner = _where(done, jax.tree.map(pick, pool_state), out.state)
    new = AutoResetState(inner, pool_obs, pool_state, used + finished)
    return out._replace(obs=obs, state=new, info=info)


class EpisodeStatsState(NamedTuple):
  inner: Any
  episode_return: chex.Array
  episode_length: chex.Array


class EpisodeStats(Wrapper):
  """Tracks the return and length of the running episode of every env.

  ``info["episode_return"]`` / ``["episode_length"]`` hold, at the step an
  episode ends, its undiscounted return and length (0 elsewhere);
  ``info["episode_done"]`` marks those steps.
  """

  def _reset(self, key, params):
    obs, inner = self.env.reset(key, params)
    zeros = jnp.zeros(self.batch_shape)
    return obs, EpisodeStatsState(inner, zeros, zeros.astype(jnp.int32))

  def _step(self, key, state, action, params):
    out = self.env.step(key, state.inner, action, params)
    ret = state.episode_return + out.reward
    length = state.episode_length + 1
    done = out.terminated | out.truncated
    info = {**out.info, "episode_return": jnp.where(done, ret, 0.0),
            "episode_length": jnp.where(done, length, 0), "episode_done": done}
    new = EpisodeStatsState(out.state, jnp.where(done, 0.0, ret), jnp.where(done, 0, length))
    return out._replace(state=new, info=info)


class ClipAction(Wrapper):
  """Clips Box actions to the action space's bounds."""

  def _step(self, key, state, action, params):
    space = self.env.action_space(params)
    return self.env.step(key, state, jnp.clip(action, space.low, space.high), params)


class RescaleAction(Wrapper):
  """Exposes a Box action space [low, high] mapped linearly onto the env's bounds."""

  def __init__(self, env: Environment, low: float = -1.0, high: float = 1.0):
    super().__init__(env)
    space = env.action_space(env.default_params())
    if not isinstance(space, Box) or not space.bounded:
      raise ValueError(f"RescaleAction needs a bounded Box action space, got {space}")
    if not low < high:
      raise ValueError(f"RescaleAction needs low < high, got {low}, {high}")
    self.low, self.high = float(low), float(high)

  def action_space(self, params):
    return Box(self.low, self.high, self.env.action_space(params).shape)

  def _step(self, key, state, action, params):
    inner = self.env.action_space(params)
    frac = (jnp.clip(action, self.low, self.high) - self.low) / (self.high - self.low)
    return self.env.step(key, state, inner.low + frac * (inner.high - inner.low), params)


class ActionRepeat(Wrapper):
  """Applies each action `repeat` times; the rewards of those steps are summed.

  As Brax's training wrapper (``action_repeat``), except that an episode ending
  inside the repeats stops there: the steps after it are computed (one `lax.scan`,
  no branch) but discarded, so the returned obs, state, flags and info are those
  of the ending step and the reward is summed up to it. Put it under `TimeLimit`
  (`envs.make` does, and divides Brax's ``episode_length`` by ``action_repeat``, as
  Brax counts its episode in inner steps)."""

  def __init__(self, env: Environment, repeat: int):
    super().__init__(env)
    self.repeat = checks.int_at_least(repeat, "action_repeat", 1)

  def _step(self, key, state, action, params):
    first = self.env.step(jax.random.fold_in(key, 0), state, action, params)
    if self.repeat == 1:
      return first

    def body(out, i):
      ended = out.terminated | out.truncated
      nxt = self.env.step(jax.random.fold_in(key, i), out.state, action, params)
      reward = out.reward + jnp.where(ended, 0.0, nxt.reward)
      kept = _where(ended, out, nxt)
      return kept._replace(reward=reward), None

    out, _ = jax.lax.scan(body, first, jnp.arange(1, self.repeat))
    return out


class MaskObservation(Wrapper):
  """Shows only the observation entries `keep` (indices into a 1-D observation): a
  partially observed task, e.g. positions without their velocities, which a
  feed-forward policy cannot act on and a recurrent one can. The state, rewards
  and episode ends are the env's own; an ``info["final_obs"]`` is masked too."""

  def __init__(self, env: Environment, keep: Any):
    super().__init__(env)
    space = env.observation_space(env.default_params())
    if not isinstance(space, Box) or len(space.shape) != 1:
      raise ValueError(f"MaskObservation needs a 1-D Box observation space; {env.name} "
                       f"has {space}")
    if isinstance(keep, (int, str)) or not hasattr(keep, "__iter__"):
      raise TypeError(f"keep must be a list of observation indices, got {keep!r}")
    keep = tuple(keep)
    n = space.shape[0]
    if not keep or any(isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < n
                       for i in keep) or len(set(keep)) != len(keep):
      raise ValueError(f"keep must be distinct indices in [0, {n}) of {env.name}'s "
                       f"observation, got {keep}")
    self.keep = keep

  @property
  def name(self) -> str:
    return f"MaskObservation({self.env.name}, keep={list(self.keep)})"

  def _mask(self, obs):
    return obs[..., jnp.asarray(self.keep)]

  def observation_space(self, params):
    space = self.env.observation_space(params)
    idx = jnp.asarray(self.keep)
    # a bound may be a scalar, and traced (gymnax's come from the env params)
    bound = lambda b: jnp.broadcast_to(jnp.asarray(b), space.shape)[idx]
    return Box(bound(space.low), bound(space.high), (len(idx),))

  def _reset(self, key, params):
    obs, state = self.env.reset(key, params)
    return self._mask(obs), state

  def _step(self, key, state, action, params):
    out = self.env.step(key, state, action, params)
    info = out.info
    if "final_obs" in info:
      info = {**info, "final_obs": self._mask(info["final_obs"])}
    return out._replace(obs=self._mask(out.obs), info=info)


def episode_limit(env: Environment, params: Any, default: int = 1000) -> int:
  """The longest episode `env` allows: its TimeLimit, gymnax's
  ``max_steps_in_episode``, else `default`. Evaluation loops run this many steps."""
  while isinstance(env, Wrapper):
    if isinstance(env, TimeLimit):
      return env.max_steps
    env = env.env
  limit = getattr(params, "max_steps_in_episode", None)
  return int(limit) if limit is not None and checks.is_concrete(limit) else default


# The normalisers live in envs.normalization (which imports Wrapper from here);
# their names stay reachable from this module, loaded on first use.
_NORMALIZATION = ("PRIOR_COUNT", "NormalizeObservation", "NormalizeReward",
                  "NormalizeRewardState", "NormalizeState", "RunningStats", "init_stats",
                  "normalize", "update_stats")


def __getattr__(name: str) -> Any:
  if name in _NORMALIZATION:
    from envs import normalization  # pylint: disable=import-outside-toplevel
    return getattr(normalization, name)
  raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ActionRepeat", "AutoReset", "AutoResetState", "ClipAction", "EpisodeStats",
           "EpisodeStatsState", "MaskObservation", "RescaleAction", "TimeLimit",
           "TimeLimitState", "VecEnv", "Wrapper", "cheap_reset", "episode_limit",
           "learner_env", "reset_mode"]
