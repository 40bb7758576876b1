"""The algorithm registry: how `jaxrl.train` and `jaxrl.sweep` build each learner.

Each learner module (`jaxrl.deep.ppo`, `jaxrl.tabular.online`, ...) carries what
its spec needs: a static `Config` (shapes and loop counts), traced `HParams`
(pytree leaves, so `jax.vmap` over them is a sweep), `validate`, `make_program`
(-> `jaxrl.program.Program`), `make_policy`, `learned` and `defaults(env_name)`,
its tuned settings per env family. `from_module` reads them off the module.
"""

from __future__ import annotations

import dataclasses
import functools
from types import ModuleType
from typing import Any, Callable, Optional, Union

import jax
import jax.numpy as jnp
import numpy as np

import envs
from envs import checks
from jaxrl.deep import a2c, dqn, ppo, reinforce, sac, td3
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
  defaults: Callable = lambda env_name: {}   # tuned settings per env family
  # envs.make arguments per registry name (e.g. brax/reacher's action_repeat), under
  # the user's env_kwargs: part of how the tuned settings train that env
  env_defaults: Callable = lambda env_name: {}
  # (config, env, params) -> policy(train_state, hparams, raw_obs, key): an action
  # drawn from the policy the learner acts with (`TrainResult.policy(obs,
  # deterministic=False, key=...)`); None: the learner has none
  make_sample_policy: Optional[Callable] = None

  def make_train(self, config, env, params) -> Callable:
    """train(key, hparams) -> (final state, metrics [num_evals]), one pure function."""
    return self.make_program(config, env, params).train


def from_module(name: str, module: ModuleType, **overrides: Any) -> AlgoSpec:
  """The spec of the learner that `module` defines (see the module docstring)."""
  fields = {"config_cls": module.Config, "hparams_cls": module.HParams,
            "validate": module.validate, "make_program": module.make_program,
            "make_policy": module.make_policy, "learned": module.learned,
            "defaults": module.defaults}
  for field in ("env_defaults", "make_sample_policy"):
    if hasattr(module, field):
      fields[field] = getattr(module, field)
  return AlgoSpec(name, **{**fields, **overrides})


ALGORITHMS: dict[str, AlgoSpec] = {
    "q_learning": from_module("q_learning", online),
    "sarsa": from_module("sarsa", online, make_program=functools.partial(
        online.make_program, sarsa=True)),
    "ppo": from_module("ppo", ppo),
    "a2c": from_module("a2c", a2c),
    "dqn": from_module("dqn", dqn),
    "reinforce": from_module("reinforce", reinforce),
    "sac": from_module("sac", sac),
    "td3": from_module("td3", td3),
}


# Static settings that hold code, not data (a custom network's factory): runs that
# record their settings as JSON (sweeps, `TrainResult.save`) leave them out.
CODE_SETTINGS = ("network",)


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
    if k in traced and np.ndim(v) != 0:
      raise TypeError(f"{k} must be a scalar (one value per run; sweep several values "
                      f"with a space), got an array of shape {np.shape(v)}")
  budget = getattr(config, "total_steps", None)
  if isinstance(budget, int) and budget >= MAX_TOTAL_STEPS:
    raise ValueError(f"total_steps must be < {MAX_TOTAL_STEPS:,} (2**31 - 2**24: env "
                     f"steps are counted in int32 on device), got {budget:,}; split a "
                     "longer run into resumed parts or runs over several seeds")
  hparams = spec.hparams_cls(**{k: v for k, v in settings.items() if k in traced})
  return config, hparams


# Env-step counters (`step`, `diverged_at`) are int32 on device (JAX's default
# without x64): a run's budget leaves room for one update's rounding below 2**31.
MAX_TOTAL_STEPS = 2**31 - 2**24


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


def env_arguments(spec: AlgoSpec, env: Union[str, tuple],
                  env_kwargs: Optional[dict]) -> Optional[dict]:
  """The `envs.make` arguments a run of `spec` on `env` uses: the algorithm's
  per-env defaults (`spec.env_defaults`, e.g. PPO trains brax/reacher with
  action_repeat 4 as Brax's notebook does) updated by the user's `env_kwargs`.
  An (env, params) pair is taken as given."""
  if not isinstance(env, str):
    return env_kwargs
  if env_kwargs is not None and not isinstance(env_kwargs, dict):
    raise TypeError(f"env_kwargs must be a dict of envs.make arguments, got "
                    f"{type(env_kwargs).__name__}")
  merged = {**spec.env_defaults(env), **(env_kwargs or {})}
  return merged or None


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
