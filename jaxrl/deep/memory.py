"""Acting with a trained recurrent policy (PPO, A2C or REINFORCE with core "gru" or
"lstm"): the carry.

    carry = res.initial_carry((8,))                 # 8 episodes at their first step
    actions, carry = res.policy(obs, carry=carry)   # obs [8, ...]; then the next obs
    actions = res.policy_episode(episode_obs)       # [T, ...] -> [T, ...] from the start

A carry is (core, first): the core's hidden state per episode ([*batch, core_size];
an LSTM's is (c, h)) and whether the next observation starts its episode, where the
core starts from zeros again (writable numpy arrays; a leading seed axis with
num_seeds > 1). `res.policy(obs)` without a carry acts on first observations; where
some of a batch's episodes end and restart, set their flags:
`carry = (carry[0], done)`. `evaluate` and `render` carry it themselves; an
exported policy takes and returns it (`load_policy(path)(obs, carry)`).
"""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

from envs import checks
from jaxrl.runtime import compiled
from jaxrl.algorithms import as_leaves
from jaxrl.deep import common


def _shape(batch_shape: Any) -> tuple:
  if isinstance(batch_shape, (int, np.integer)) and not isinstance(batch_shape, bool):
    batch_shape = (batch_shape,)
  try:
    return tuple(checks.int_at_least(b, "batch_shape entry", 0) for b in batch_shape)
  except TypeError:
    raise TypeError(f"batch_shape must be a tuple of ints, got {batch_shape!r}") from None


def _carry_shapes(result: Any, batch: tuple) -> tuple:
  """(core shapes (a tuple of one, or of c and h), first's shape) for `batch`."""
  seeds = (result.num_seeds,) if result.num_seeds > 1 else ()
  core = seeds + tuple(batch) + (result.config.core_size,)
  return ((core, core) if result.config.core == "lstm" else (core,)), seeds + tuple(batch)


def initial_carry(result: Any, batch_shape: Any = ()) -> tuple:
  """The carry of `batch_shape` episodes at their first observation (numpy)."""
  cores, first = _carry_shapes(result, _shape(batch_shape))
  zeros = [np.zeros(c, np.float32) for c in cores]
  return (tuple(zeros) if len(zeros) == 2 else zeros[0]), np.ones(first, bool)


def _batch_shape(result: Any, obs: np.ndarray) -> tuple:
  space = result._observation_space()   # pylint: disable=protected-access
  return obs.shape[:obs.ndim - len(getattr(space, "shape", ()))]


def _checked_carry(result: Any, carry: Any, batch: tuple) -> Any:
  cores, first = _carry_shapes(result, batch)
  try:
    core, flags = carry
    leaves = list(core) if len(cores) == 2 else [core]
    leaves = [np.asarray(c, np.float32) for c in leaves] + [np.asarray(flags, bool)]
  except (TypeError, ValueError):
    leaves = None
  if leaves is None or [x.shape for x in leaves] != list(cores) + [first]:
    raise ValueError(f"carry must be (core, first) as initial_carry({batch}) makes it for "
                     f"these observations, shapes {cores} and {first}; got "
                     f"{[x.shape for x in leaves] if leaves else repr(carry)[:200]}")
  return (tuple(leaves[:2]) if len(cores) == 2 else leaves[0]), leaves[-1]


def policy(result: Any, obs: Any, deterministic: bool, key: Any, carry: Any) -> tuple:
  """(actions, carry) of `TrainResult.policy` for a recurrent result."""
  obs = result._checked_obs(obs)   # pylint: disable=protected-access
  batch = _batch_shape(result, obs)
  carry = initial_carry(result, batch) if carry is None else _checked_carry(result,
                                                                            carry, batch)
  spec, config, env, num_seeds = result.spec, result.config, result.env, result.num_seeds
  # pylint: disable=protected-access  (the result's kept programs, built once)
  if deterministic:
    def build(env_params):
      fn = spec.make_policy(config, env, env_params)
      return jax.vmap(fn, in_axes=(0, None, 0)) if num_seeds > 1 else fn
    if result._policy_fn is None:
      result._policy_fn = compiled.Bound("recurrent_policy", result._static_key(), build,
                                         result.env_params)
    a, carry = result._policy_fn(result.state, obs, carry)
  else:
    def build(env_params):
      fn = spec.make_sample_policy(config, env, env_params)
      if num_seeds == 1:
        return fn
      return lambda state, hp, obs, key, carry: jax.vmap(
          fn, in_axes=(0, None, None, 0, 0))(state, hp, obs,
                                             jax.random.split(key, num_seeds), carry)
    if result._sample_fn is None:
      result._sample_fn = (compiled.Bound("recurrent_sample_policy", result._static_key(),
                                          build, result.env_params),
                           as_leaves(result.hparams))
    fn, hp = result._sample_fn
    a, carry = fn(result.state, hp, obs, key, carry)
  return np.array(a), jax.tree.map(np.array, carry)     # writable copies


def policy_episode(result: Any, obs: Any) -> np.ndarray:
  """The deterministic actions [T, ...] for one episode's observations [T, ...] (or
  [T, B, ...]: B episodes), from its first step: the carry stays inside."""
  obs = result._checked_obs(obs)   # pylint: disable=protected-access
  if obs.ndim == 0 or obs.shape[0] == 0 or not _batch_shape(result, obs):
    raise ValueError(f"policy_episode takes one episode's observations [T, ...], T >= 1; "
                     f"got shape {obs.shape}")
  batch = _batch_shape(result, obs)[1:]
  spec, config, env, num_seeds = result.spec, result.config, result.env, result.num_seeds

  def build(env_params):
    fn = spec.make_policy(config, env, env_params)

    def one(state, seq, carry):
      def step(c, o):
        a, c = fn(state, o, c)
        return c, a
      return jax.lax.scan(step, carry, seq)[1]
    return jax.vmap(one, in_axes=(0, None, 0)) if num_seeds > 1 else one
  fn = compiled.Bound("recurrent_episode", result._static_key(), build,   # noqa
                      result.env_params)
  return np.asarray(fn(result.state, obs, initial_carry(result, batch)))


def evaluate_fn(spec: Any, config: Any, env: Any, env_params: Any, episodes: int):
  """run(state, seed) -> mean return of the deterministic recurrent policy over
  `episodes` fresh episodes (`TrainResult.evaluate`)."""
  from jaxrl.evaluation import evaluate_policy  # pylint: disable=import-outside-toplevel
  policy_fn = spec.make_policy(config, env, env_params)

  def run(state, seed):
    return evaluate_policy(env, env_params, episodes,
                           lambda c, o: policy_fn(state, o, c)[::-1],
                           jax.random.PRNGKey(seed),
                           carry=common.initial_carry(config, (episodes,)))
  return run
