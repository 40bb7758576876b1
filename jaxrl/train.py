"""`jaxrl.train`: one entry point for every learner.

    result = jaxrl.train("q_learning", "tabular/frozen_lake", seed=0, total_steps=2e5)
    result.q, result.metrics, result.policy(obs), result.evaluate(100)

Each algorithm is a spec: a static `Config` (shapes and loop counts), traced
`HParams` (pytree leaves, so `jax.vmap` over them is a sweep), a validator and
`make_train(config, env, params) -> train(key, hparams)`, a pure function whose
whole loop is one `lax.scan`. `jaxrl.train` vmaps it over seeds and jits it once.
"""

from __future__ import annotations

import dataclasses
import functools
import warnings
from typing import Any, Callable, Optional, Union

import jax
import jax.numpy as jnp
import numpy as np

import envs
from envs import checks
from jaxrl.deep import a2c, dqn, ppo, reinforce
from jaxrl.evaluation import evaluate_policy
from jaxrl.tabular import online


@dataclasses.dataclass(frozen=True)
class AlgoSpec:
  """How `jaxrl.train` builds and runs one algorithm."""
  name: str
  config_cls: type
  hparams_cls: type
  validate: Callable            # (config, hparams, env, params), raises on bad input
  make_program: Callable        # (config, env, params) -> jaxrl.program.Program
  make_policy: Callable         # (config, env, params) -> policy(train_state, raw_obs)
  learned: Callable             # train_state -> what `.params` returns
  defaults: Callable = lambda env_name: {}   # tuned defaults per env family

  def make_train(self, config, env, params) -> Callable:
    """train(key, hparams) -> (final state, metrics [num_evals]), one pure function."""
    return self.make_program(config, env, params).train


def _ppo_defaults(env_name: str) -> dict:
  """PureJaxRL's CartPole settings for gymnax; a Brax-tuned set for Brax."""
  if env_name.startswith("brax/"):
    return {"total_steps": 1_000_000, "num_envs": 64, "num_steps": 32,
            "update_epochs": 4, "num_minibatches": 4, "normalize_obs": True,
            "lr": 1e-3, "ent_coef": 0.0, "gae_lambda": 0.95, "num_evals": 10}
  return {}


ALGORITHMS: dict[str, AlgoSpec] = {
    "q_learning": AlgoSpec("q_learning", online.Config, online.HParams, online.validate,
                           online.make_program, online.make_policy, lambda s: s.q),
    "sarsa": AlgoSpec("sarsa", online.Config, online.HParams, online.validate,
                      functools.partial(online.make_program, sarsa=True),
                      online.make_policy, lambda s: s.q),
    "ppo": AlgoSpec("ppo", ppo.Config, ppo.HParams, ppo.validate, ppo.make_program,
                    ppo.make_policy, lambda s: s.params, _ppo_defaults),
    "a2c": AlgoSpec("a2c", a2c.Config, a2c.HParams, a2c.validate, a2c.make_program,
                    a2c.make_policy, lambda s: s.params),
    "dqn": AlgoSpec("dqn", dqn.Config, dqn.HParams, dqn.validate, dqn.make_program,
                    dqn.make_policy, lambda s: s.params),
    "reinforce": AlgoSpec("reinforce", reinforce.Config, reinforce.HParams,
                          reinforce.validate, reinforce.make_program,
                          reinforce.make_policy, lambda s: s.params),
}


def field_names(cls) -> list[str]:
  return [f.name for f in dataclasses.fields(cls)]


def split_settings(spec: AlgoSpec, settings: dict) -> tuple[Any, Any]:
  """(Config, HParams) from flat keyword settings; unknown names are an error."""
  static, traced = field_names(spec.config_cls), field_names(spec.hparams_cls)
  for key in settings:
    if key not in static and key not in traced:
      raise ValueError(f"unknown setting {key!r} for {spec.name}"
                       f"{checks.suggest(key, static + traced)}")
  defaults = {f.name: f.default for f in dataclasses.fields(spec.config_cls)}
  config = spec.config_cls(**{k: _static(k, v, defaults[k])
                              for k, v in settings.items() if k in static})
  for k, v in settings.items():
    if k in traced and (isinstance(v, (bool, str)) or not _is_number(v)):
      raise TypeError(f"{k} must be a number, got {v!r}")
  hparams = spec.hparams_cls(**{k: v for k, v in settings.items() if k in traced})
  return config, hparams


def _is_number(v: Any) -> bool:
  if isinstance(v, (int, float, np.number)):
    return True
  return isinstance(v, (np.ndarray, jax.Array)) and np.issubdtype(v.dtype, np.number)


def _static(key: str, value: Any, default: Any) -> Any:
  """A static setting checked against the type of its default: integers given as
  whole floats (total_steps=2e5) become ints, lists (hidden=[64, 64]) tuples."""
  if isinstance(default, bool):
    if not isinstance(value, (bool, np.bool_)):
      raise TypeError(f"{key} must be true or false, got {value!r}")
    return bool(value)
  if isinstance(default, int):
    if isinstance(value, float) and value.is_integer():
      return int(value)
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
      raise TypeError(f"{key} must be an integer, got {value!r}")
    return int(value)
  if isinstance(default, str):
    if not isinstance(value, str):
      raise TypeError(f"{key} must be a string, got {value!r}")
    return value
  if isinstance(default, tuple):
    if not isinstance(value, (list, tuple)) or not all(
        isinstance(x, (int, np.integer)) and not isinstance(x, bool) for x in value):
      raise TypeError(f"{key} must be a list of integers like {list(default)}, got "
                      f"{value!r}")
    return tuple(int(x) for x in value)
  return value


def as_leaves(hparams: Any) -> Any:
  """Every traced hyperparameter as a float32 array (a pytree leaf)."""
  return jax.tree.map(lambda v: jnp.asarray(v, jnp.float32), hparams)


def resolve_env(env: Union[str, tuple], env_kwargs: Optional[dict]):
  """(name, env, params) from a registry name or an (env, params) pair."""
  if isinstance(env, str):
    e, p = envs.make(env, **(env_kwargs or {}))
    return env, e, p
  if isinstance(env, tuple) and len(env) == 2 and isinstance(env[0], envs.Environment):
    if env_kwargs:
      raise ValueError("env_kwargs only applies to a registry name")
    return env[0].name, env[0], env[1]
  raise TypeError(f"env must be a registry name (see envs.names()) or an (env, params) "
                  f"pair, got {type(env).__name__}")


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
