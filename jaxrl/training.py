"""`jaxrl.train`: one entry point for every learner.

    result = jaxrl.train("q_learning", "tabular/frozen_lake", seed=0, total_steps=2e5)
    result.q, result.metrics, result.policy(obs), result.evaluate(100)
    result.save("lake"); more = jaxrl.train("q_learning", "tabular/frozen_lake",
                                            init=jaxrl.load("lake"), total_steps=1e5)
    fns = jaxrl.make_train("ppo", "gymnax/CartPole-v1")   # pure functions to jit yourself

`train` looks the algorithm up in `jaxrl.algorithms.ALGORITHMS`, validates every
setting eagerly, vmaps the learner's pure `train(key, hparams)` over seeds and
jits it. The jitted program is kept in process (`jaxrl.runtime.compiled`), keyed by
everything static, so a later call that changes only traced hyperparameters (lr,
gamma, ...) or the seed runs it again without a trace or a compile; so are the
policy and evaluation programs of `TrainResult`. (This module is
`jaxrl.training`, so that the name `jaxrl.train` is only ever the function.)
"""

from __future__ import annotations

import warnings
from typing import Any, Callable, Optional, Union

from envs import checks
from jaxrl.algorithms import (ALGORITHMS, AlgoSpec, as_leaves, env_arguments, resolve_env,
                              split_settings)
from jaxrl.runtime import continuation
from jaxrl.runtime.runner import env_identity, run, run_on
from jaxrl.runtime.progress import progress_listener
# The result type lives in jaxrl.result; its names stay importable from here.
from jaxrl.result import DivergenceWarning, TrainResult, _check_seed  # noqa: F401


def train(algo: str, env: Union[str, tuple], *, seed: Optional[int] = None,
          num_seeds: Optional[int] = None, total_steps: Optional[int] = None,
          env_kwargs: Optional[dict] = None, init: Optional[TrainResult] = None,
          progress: Optional[bool] = None, callback: Optional[Callable] = None,
          **settings: Any) -> TrainResult:
  """Trains `algo` on `env` and returns a `TrainResult`.

  Args:
    algo: one of `jaxrl.ALGORITHMS` ("q_learning", "sarsa", ...).
    env: a registry name (e.g. "tabular/frozen_lake") or an (env, params) pair.
    seed: PRNG seed (default 0); seeds seed, seed+1, ... with num_seeds > 1 (vmapped).
    num_seeds: independent runs in one vmapped program (default 1).
    total_steps: env steps per seed (all envs together); with `init`, the env steps
      to train on beyond init's (required).
    env_kwargs: arguments for `envs.make`, over the algorithm's own for that env
      (`AlgoSpec.env_defaults`: PPO on brax/reacher uses action_repeat=4).
    init: a `TrainResult` (of `train` or `jaxrl.load`) of `algo` on this env to
      train on from its full state: parameters, optimiser, env and normaliser
      states, PRNG keys, counters and replay buffer. Settings default to init's
      (any given here override them; those that fix the state's shapes must
      agree), seeds are init's (seed cannot be given), and the learning curve keeps
      init's spacing (num_evals cannot be given). The result holds the whole run:
      its metrics are init's points followed by the new ones, its config the longer
      run's. Bit for bit the one longer run where that run's schedule does not
      depend on its length (not with an annealed lr: see `jaxrl.runtime.continuation`).
    progress: a progress bar on stderr, moved at each learning-curve point (env
      steps over all seeds, steps/s, ETA), after a line saying what runs and, when
      total_steps is rounded up to whole iterations, to what. None (the default):
      on a terminal only; True: also elsewhere (a plain line at most every 10 s);
      False: none.
    callback: callback(point, metrics), called on the host at each learning-curve
      point as the run reaches it: point is its index (continuing init's with
      init=), metrics the learning curve's values there, numpy scalars (arrays
      [num_seeds] with several seeds), e.g. metrics["eval_return"]. It observes: the
      compiled run goes on regardless; an exception it raises stops later calls and
      is raised by `train` when the run is done.
    **settings: the algorithm's static config and traced hyperparameters by name
      (e.g. num_envs, alpha, epsilon, epsilon_schedule, gamma; `network`, a factory
      of your own flax module, for PPO, A2C, REINFORCE and DQN).

  The first call of a static setting (algorithm, env, static config, num_seeds,
  env params' structure) traces and compiles; later calls that differ only in
  traced hyperparameters, seed or env param arrays of the same shapes reuse that
  executable (`jaxrl.runtime.compiled`: size, clearing).
  """
  checks.one_of(algo, "algorithm", ALGORITHMS)
  spec = ALGORITHMS[algo]
  listen = progress_listener(progress, callback)
  if init is not None:
    return _train_on(spec, env, init, seed, num_seeds, total_steps, env_kwargs, settings,
                     listen)
  num_seeds = checks.int_at_least(1 if num_seeds is None else num_seeds, "num_seeds", 1)
  seed = _check_seed(0 if seed is None else seed, num_seeds)
  env_name, env_obj, params, env_key, env_kwargs = _environment(spec, env, env_kwargs)
  config, hparams = _settings(spec, env_name, total_steps, settings, env_obj, params)
  state, metrics = _listened(listen(f"{algo} on {env_name}", config, num_seeds, 0), run,
                             spec, config, as_leaves(hparams), env_obj, params, seed,
                             num_seeds, env_key)
  return _checked(TrainResult(algo, env_name, config, hparams, state, metrics, num_seeds,
                              env_obj, params, spec, env_key, env_kwargs))


def _listened(listener, fn: Callable, *args: Any):
  """fn(*args, listener), the listener (progress, callback) closed however it ends."""
  try:
    return fn(*args, listener)
  finally:
    if listener is not None:
      listener.close()


def _environment(spec: AlgoSpec, env: Union[str, tuple], env_kwargs: Optional[dict]):
  """(name, env, params, key for compiled programs, envs.make arguments)."""
  env_kwargs = env_arguments(spec, env, env_kwargs)
  env_name, env_obj, params = resolve_env(env, env_kwargs)
  return env_name, env_obj, params, env_identity(env, env_kwargs, env_obj), env_kwargs


def _settings(spec: AlgoSpec, env_name: str, total_steps: Any, settings: dict, env,
              params) -> tuple[Any, Any]:
  """(Config, HParams): the algorithm's defaults for the env updated by `settings`,
  validated."""
  settings = {**spec.defaults(env_name), **settings}
  if total_steps is not None:
    settings["total_steps"] = total_steps
  config, hparams = split_settings(spec, settings)
  spec.validate(config, hparams, env, params)
  return config, hparams


def _train_on(spec: AlgoSpec, env, init, seed, num_seeds, total_steps, env_kwargs,
              settings, listen) -> TrainResult:
  """`train(..., init=init)`: init's run planned longer (see `jaxrl.runtime.continuation`)."""
  if not isinstance(init, TrainResult):
    raise TypeError(f"init must be a TrainResult (what jaxrl.train and jaxrl.load "
                    f"return), got {type(init).__name__}")
  continuation.check_init(init, spec.name, seed, num_seeds)
  env_name, env_obj, params, env_key, env_kwargs = _environment(spec, env, env_kwargs)
  continuation.check_env(init, env_name, env_key, env_kwargs, env_obj, params)
  config, hparams, start = continuation.plan(spec, init, total_steps, settings, env_obj,
                                             params)
  state = continuation.fit_state(spec, config, hparams, env_obj, params, init.state,
                                 init.num_seeds, init.config)
  state, metrics = _listened(
      listen(f"{spec.name} on {env_name}, trained on", config, init.num_seeds, start),
      run_on, spec, config, as_leaves(hparams), env_obj, params, state, start,
      init.num_seeds, env_key)
  return _checked(TrainResult(spec.name, env_name, config, hparams, state,
                              continuation.joined(init.metrics, metrics), init.num_seeds, env_obj,
                              params, spec, env_key, env_kwargs), stacklevel=4)


def _checked(result: TrainResult, stacklevel: int = 3) -> TrainResult:
  """The result, with a DivergenceWarning (at the caller of `train`) if it diverged."""
  if result.diverged_at is not None:
    warnings.warn(DivergenceWarning(
        f"{result.algo} on {result.env_name}: the loss or parameters became non-finite "
        f"at env step {result.diverged_at}; updates stopped there and the result holds "
        "the last finite parameters and the metrics so far"), stacklevel=stacklevel)
  return result
