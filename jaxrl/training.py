"""`jaxrl.train`: one entry point for every learner.

    result = jaxrl.train("q_learning", "tabular/frozen_lake", seed=0, total_steps=2e5)
    result.q, result.metrics, result.policy(obs), result.evaluate(100)

`train` looks the algorithm up in `jaxrl.algorithms.ALGORITHMS`, validates every
setting eagerly, vmaps the learner's pure `train(key, hparams)` over seeds and
jits it once. (This module is `jaxrl.training`, so that the name `jaxrl.train` is
only ever the function.)
"""

from __future__ import annotations

import dataclasses
import warnings
from typing import Any, Optional, Union

import jax
import jax.numpy as jnp
import numpy as np

import envs
from envs import checks
from jaxrl.algorithms import ALGORITHMS, AlgoSpec, as_leaves, resolve_env, split_settings
from jaxrl.evaluation import evaluate_policy


class DivergenceWarning(RuntimeWarning):
  """A run's loss or parameters became non-finite; updates stopped there."""


@dataclasses.dataclass
class TrainResult:
  """What `jaxrl.train` returns. With num_seeds > 1 every array has a leading seed axis.

  Attributes:
    algo, env_name, config, hparams: what was run.
    state: the final train state (a pytree of jax arrays).
    metrics: the learning curve, numpy arrays [num_evals] ([num_seeds, num_evals]).
    num_seeds: 1, or the size of the leading seed axis.
  """
  algo: str
  env_name: str
  config: Any
  hparams: Any
  state: Any
  metrics: dict
  num_seeds: int
  env: Any = dataclasses.field(repr=False, default=None)
  env_params: Any = dataclasses.field(repr=False, default=None)
  spec: AlgoSpec = dataclasses.field(repr=False, default=None)

  @property
  def diverged_at(self) -> Optional[int]:
    """Env step of the first non-finite update (the largest over seeds), or None."""
    d = self.metrics.get("diverged_at")
    if d is None or int(np.max(d)) < 0:
      return None
    return int(np.max(d))

  @property
  def params(self) -> Any:
    """The learned parameters (a Q table for tabular learners)."""
    return self.spec.learned(self.state)

  @property
  def q(self) -> np.ndarray:
    """The learned Q table [S, A] ([num_seeds, S, A]) of a tabular learner."""
    if not hasattr(self.state, "q"):
      raise AttributeError(f"{self.algo} learns no Q table")
    return np.asarray(self.state.q)

  def policy(self, obs: Any) -> np.ndarray:
    """Deterministic (greedy) actions for raw observations as the env emits them.

    numpy in, numpy out; any leading batch axes. With num_seeds > 1 the result
    gains a leading seed axis: every seed's policy acts on the same observations.
    """
    obs = np.asarray(obs)
    space = self.env.observation_space(self.env_params)
    if isinstance(space, envs.Discrete):
      if obs.dtype.kind not in "iu" or (obs.size and (obs.min() < 0 or obs.max() >= space.n)):
        raise ValueError(f"observations of {self.env_name} are state indices in "
                         f"[0, {space.n}), got {obs.dtype} values")
    elif obs.shape[-len(space.shape):] != space.shape:
      raise ValueError(f"observations of {self.env_name} have shape {space.shape}, got "
                       f"{obs.shape}")
    fn = self._policy_fn()
    return np.asarray(fn(self.state, jnp.asarray(obs)))

  def _policy(self):
    return self.spec.make_policy(self.config, self.env, self.env_params)

  def _policy_fn(self):
    fn = self._policy()
    if self.num_seeds > 1:
      fn = jax.vmap(fn, in_axes=(0, None))
    return jax.jit(fn)

  def evaluate(self, episodes: int = 100, seed: int = 0) -> np.ndarray:
    """Mean undiscounted return of the deterministic policy over `episodes` episodes
    (per seed with num_seeds > 1)."""
    episodes = checks.int_at_least(episodes, "episodes", 1)
    policy = self._policy()
    run = jax.jit(lambda state, key: evaluate_policy(
        self.env, self.env_params, episodes, lambda obs: policy(state, obs), key))
    key = jax.random.PRNGKey(seed)
    if self.num_seeds > 1:
      return np.asarray(jax.vmap(run, in_axes=(0, None))(self.state, key))
    return np.asarray(run(self.state, key))


def train(algo: str, env: Union[str, tuple], *, seed: int = 0, num_seeds: int = 1,
          total_steps: Optional[int] = None, env_kwargs: Optional[dict] = None,
          **settings: Any) -> TrainResult:
  """Trains `algo` on `env` and returns a `TrainResult`.

  Args:
    algo: one of `jaxrl.ALGORITHMS` ("q_learning", "sarsa", ...).
    env: a registry name (e.g. "tabular/frozen_lake") or an (env, params) pair.
    seed: PRNG seed; seeds seed, seed+1, ... with num_seeds > 1 (vmapped).
    num_seeds: independent runs in one vmapped program.
    total_steps: env steps per seed (all envs together).
    env_kwargs: arguments for `envs.make`.
    **settings: the algorithm's static config and traced hyperparameters by name
      (e.g. num_envs, alpha, epsilon, epsilon_schedule, gamma).
  """
  checks.one_of(algo, "algorithm", ALGORITHMS)
  spec = ALGORITHMS[algo]
  checks.int_at_least(seed, "seed", 0)
  num_seeds = checks.int_at_least(num_seeds, "num_seeds", 1)
  env_name, env_obj, params = resolve_env(env, env_kwargs)
  defaults = spec.defaults(env_name)
  if total_steps is not None:
    settings["total_steps"] = total_steps
  config, hparams = split_settings(spec, {**defaults, **settings})
  spec.validate(config, hparams, env_obj, params)
  state, metrics = run(spec, config, as_leaves(hparams), env_obj, params, seed, num_seeds)
  result = TrainResult(algo, env_name, config, hparams, state, metrics, num_seeds,
                       env_obj, params, spec)
  if result.diverged_at is not None:
    warnings.warn(DivergenceWarning(
        f"{algo} on {env_name}: the loss or parameters became non-finite at env step "
        f"{result.diverged_at}; updates stopped there and the result holds the last "
        "finite parameters and the metrics so far"), stacklevel=2)
  return result


def run(spec, config, hparams, env, params, seed: int, num_seeds: int):
  """Runs the jitted (seed-vmapped) program; metrics come back as numpy."""
  fn = spec.make_train(config, env, params)
  keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(seed, seed + num_seeds))
  if num_seeds == 1:
    state, metrics = jax.jit(fn)(keys[0], hparams)
  else:
    state, metrics = jax.jit(jax.vmap(fn, in_axes=(0, None)))(keys, hparams)
  return state, jax.tree.map(np.asarray, metrics)
