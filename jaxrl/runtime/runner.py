"""The compiled runners behind `jaxrl.train`: a learner's (seed-vmapped) program,
jitted once per static setting and kept in `jaxrl.runtime.compiled`, run from the start or
from a saved state.

Each learning-curve point reports to the host as it is reached (one
`jax.debug.callback` per point, with every seed's metrics): `jaxrl.train`'s progress
bar and `callback=` listen there. The program takes the listener's number as a
traced argument and the callback looks it up, so one executable serves every call
(with or without a listener, from any thread); a point nobody listens to costs one
host call.
"""

from __future__ import annotations

import itertools
import threading
from typing import Any, Callable, Optional, Union

import jax
import numpy as np

from jaxrl.runtime import compiled
from jaxrl.program import Program

# listener number -> listener(point, metrics); 0 is nobody
_listeners: dict[int, Callable] = {}
_numbers = itertools.count(1)
_lock = threading.Lock()


class Listening:
  """`with Listening(fn) as number:` fn(point, metrics) hears the points of the
  programs run with `number` (metrics: numpy, [num_seeds] with several seeds). An
  exception fn raises stops its later calls and is raised here on leaving, once
  the program is done (not from inside XLA's callback)."""

  def __init__(self, fn: Optional[Callable]):
    self.fn, self.number, self.error = fn, 0, None

  def _hear(self, point: int, metrics: dict) -> None:
    if self.error is None:
      try:
        self.fn(point, metrics)
      except Exception as e:   # noqa: BLE001  (raised again in __exit__)
        self.error = e

  def __enter__(self) -> np.int32:
    if self.fn is not None:
      with _lock:
        self.number = next(_numbers) % (2**31 - 2) + 1
        _listeners[self.number] = self._hear
    return np.int32(self.number)

  def __exit__(self, kind, *exc) -> None:
    if self.fn is None:
      return
    jax.effects_barrier()   # every point's callback has run
    with _lock:
      _listeners.pop(self.number, None)
    if self.error is not None and kind is None:
      raise self.error


def _report(number, point, metrics) -> None:
  fn = _listeners.get(int(number))
  if fn is not None:
    fn(int(point), {k: np.asarray(v) for k, v in metrics.items()})


def _reporting(program: Program, num_seeds: int, number) -> Program:
  """The program over all seeds (vmapped inside each chunk), each chunk ending
  with a report of its point."""
  init, chunk = program.init, program.chunk
  if num_seeds > 1:
    init = jax.vmap(init, in_axes=(0, None))
    chunk = jax.vmap(chunk, in_axes=(0, None, None))

  def reported(state, hp, c):
    state, metrics = chunk(state, hp, c)
    jax.debug.callback(_report, number, c, metrics)
    return state, metrics
  return Program(init, reported, program.num_evals)


def env_identity(env: Union[str, tuple], env_kwargs: Optional[dict], env_obj) -> Any:
  """The key of the env a program closes over: a registry name with its arguments
  (`envs.make` builds equal envs from equal arguments), else the env object's
  `compiled.fingerprint`."""
  if isinstance(env, str):
    return ("registry", env, compiled.fingerprint(dict(env_kwargs or {})))
  return compiled.fingerprint(env_obj)


def _seeds_first(num_seeds: int, state, metrics):
  """(state, metrics [num_seeds, points]): the scan stacks points first."""
  if num_seeds > 1:
    metrics = jax.tree.map(lambda x: jax.numpy.swapaxes(x, 0, 1), metrics)
  return state, metrics


def run(spec, config, hparams, env, params, seed: int, num_seeds: int,
        env_key: Any = None, listener: Optional[Callable] = None):
  """Runs the (seed-vmapped) program, jitted once per static setting and kept in
  `jaxrl.runtime.compiled`; metrics come back as numpy. listener(point, metrics) hears each
  learning-curve point as it is reached."""
  env_key = compiled.fingerprint(env) if env_key is None else env_key
  key = (spec.name, compiled.Identity(spec), env_key, compiled.fingerprint(config),
         num_seeds)

  def build(env_params):
    program = spec.make_program(config, env, env_params)

    def train_seeds(seeds, hp, number):   # seeds: uint32 [num_seeds]
      keys = jax.vmap(jax.random.PRNGKey)(seeds)
      return _seeds_first(num_seeds, *_reporting(program, num_seeds, number).train(
          keys[0] if num_seeds == 1 else keys, hp))
    return train_seeds

  # uint32: every seed checks.seed takes (< 2**32), as sweeps' keys, bit for bit
  seeds = np.arange(seed, seed + num_seeds, dtype=np.uint32)
  with Listening(listener) as number:
    state, metrics = compiled.Bound("train", key, build, params)(seeds, hparams, number)
    metrics = jax.tree.map(np.asarray, metrics)
  return state, metrics


def run_on(spec, config, hparams, env, params, state, start: int, num_seeds: int,
           env_key: Any = None, listener: Optional[Callable] = None):
  """Runs points start, ..., config.num_evals - 1 of the (seed-vmapped) program from
  `state`, jitted once per static setting and start, kept in `jaxrl.runtime.compiled`;
  listener as for `run`."""
  env_key = compiled.fingerprint(env) if env_key is None else env_key
  key = (spec.name, compiled.Identity(spec), env_key, compiled.fingerprint(config),
         num_seeds, start)

  def build(env_params):
    program = spec.make_program(config, env, env_params)

    def train_on(state, hp, number):
      return _seeds_first(num_seeds,
                          *_reporting(program, num_seeds, number).run(state, hp, start))
    return train_on

  with Listening(listener) as number:
    state, metrics = compiled.Bound("train_on", key, build, params)(state, hparams, number)
    metrics = jax.tree.map(np.asarray, metrics)
  return state, metrics
