"""`make_train`: a learner's pure functions, for users to jit and vmap themselves
(PureJaxRL's `make_train(config)`), validated as `jaxrl.train` validates."""

from __future__ import annotations

from typing import Any, Callable, NamedTuple, Optional, Union

from envs import checks
from jaxrl.algorithms import ALGORITHMS, as_leaves
from jaxrl.training import _environment, _settings


class TrainFunctions(NamedTuple):
  """What `make_train` returns: a learner's pure functions and its settings.

  train(key, hparams) -> (final state, metrics stacked over [num_evals]);
  init(key, hparams) -> state; chunk(state, hparams, c) -> (state, metrics of
  learning-curve point c), c an int32 scalar; `train` is `init` then `chunk` for
  c = 0, ..., num_evals - 1 under one `lax.scan` (`jaxrl.program.Program`).
  """
  train: Callable
  init: Callable
  chunk: Callable
  num_evals: int
  hparams: Any     # the traced hyperparameters: the learner's HParams, float32 leaves
  config: Any      # the static Config (shapes and loop counts)


def make_train(algo: str, env: Union[str, tuple], *, total_steps: Optional[int] = None,
               env_kwargs: Optional[dict] = None, **settings: Any) -> TrainFunctions:
  """A learner's pure `train`, `init` and `chunk`, to jit and vmap in your own code
  (PureJaxRL's `make_train(config)`).

      fns = jaxrl.make_train("ppo", "gymnax/CartPole-v1", total_steps=100_000)
      keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(4))    # jaxrl.train's seeds 0..3
      state, metrics = jax.jit(jax.vmap(fns.train, in_axes=(0, None)))(keys, fns.hparams)
      # metrics["eval_return"]: [4, num_evals]; the same numbers as
      # jaxrl.train("ppo", "gymnax/CartPole-v1", total_steps=100_000, num_seeds=4)

      lrs = jax.tree.map(lambda x: jnp.full(3, x), fns.hparams).replace(
          lr=jnp.array([1e-4, 3e-4, 1e-3]))                   # vmap over hparams: a sweep
      state, metrics = jax.jit(jax.vmap(fns.train, in_axes=(None, 0)))(keys[0], lrs)

  The functions close over the env and the static Config; traced hyperparameters
  are an argument (`fns.hparams` holds the defaults and the ones given here as
  float32 leaves, so vmapping over them sweeps them). Everything is validated here,
  eagerly, as by `jaxrl.train`; nothing is traced or compiled until you do.

  Args:
    algo, env, total_steps, env_kwargs, **settings: as for `jaxrl.train`.
  Returns:
    TrainFunctions(train, init, chunk, num_evals, hparams, config).
  """
  checks.one_of(algo, "algorithm", ALGORITHMS)
  spec = ALGORITHMS[algo]
  env_name, env_obj, params, _, _ = _environment(spec, env, env_kwargs)
  config, hparams = _settings(spec, env_name, total_steps, settings, env_obj, params)
  program = spec.make_program(config, env_obj, params)
  return TrainFunctions(program.train, program.init, program.chunk, program.num_evals,
                        as_leaves(hparams), config)
