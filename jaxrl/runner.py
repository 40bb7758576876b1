"""The compiled runners behind `jaxrl.train`: a learner's (seed-vmapped) program,
jitted once per static setting and kept in `jaxrl.compiled`, run from the start or
from a saved state."""

from __future__ import annotations

from typing import Any, Optional, Union

import jax
import numpy as np

from jaxrl import compiled


def env_identity(env: Union[str, tuple], env_kwargs: Optional[dict], env_obj) -> Any:
  """The key of the env a program closes over: a registry name with its arguments
  (`envs.make` builds equal envs from equal arguments), else the env object's
  `compiled.fingerprint`."""
  if isinstance(env, str):
    return ("registry", env, compiled.fingerprint(dict(env_kwargs or {})))
  return compiled.fingerprint(env_obj)


def run(spec, config, hparams, env, params, seed: int, num_seeds: int,
        env_key: Any = None):
  """Runs the (seed-vmapped) program, jitted once per static setting and kept in
  `jaxrl.compiled`; metrics come back as numpy."""
  env_key = compiled.fingerprint(env) if env_key is None else env_key
  key = (spec.name, compiled.Identity(spec), env_key, compiled.fingerprint(config),
         num_seeds)

  def build(env_params):
    fn = spec.make_train(config, env, env_params)

    def train_seeds(seeds, hp):   # seeds: int32 [num_seeds]
      keys = jax.vmap(jax.random.PRNGKey)(seeds)
      if num_seeds == 1:
        return fn(keys[0], hp)
      return jax.vmap(fn, in_axes=(0, None))(keys, hp)
    return train_seeds

  seeds = np.arange(seed, seed + num_seeds, dtype=np.int32)
  state, metrics = compiled.Bound("train", key, build, params)(seeds, hparams)
  return state, jax.tree.map(np.asarray, metrics)


def run_on(spec, config, hparams, env, params, state, start: int, num_seeds: int,
           env_key: Any = None):
  """Runs points start, ..., config.num_evals - 1 of the (seed-vmapped) program from
  `state`, jitted once per static setting and start, kept in `jaxrl.compiled`."""
  env_key = compiled.fingerprint(env) if env_key is None else env_key
  key = (spec.name, compiled.Identity(spec), env_key, compiled.fingerprint(config),
         num_seeds, start)

  def build(env_params):
    program = spec.make_program(config, env, env_params)

    def train_on(state, hp):
      if num_seeds == 1:
        return program.run(state, hp, start)
      return jax.vmap(lambda s: program.run(s, hp, start))(state)
    return train_on

  state, metrics = compiled.Bound("train_on", key, build, params)(state, hparams)
  return state, jax.tree.map(np.asarray, metrics)
