"""A `TrainResult` saved whole and loaded back: `result.save(path)`, `jaxrl.load(path)`.

    result.save("runs/cartpole")                         # a folder
    result = jaxrl.load("runs/cartpole")                 # the env rebuilt by envs.make
    more = jaxrl.train("ppo", "gymnax/CartPole-v1", init=result, total_steps=100_000)

The folder is one orbax checkpoint (`jaxrl.runtime.checkpoint.Checkpoints`, written
atomically): the whole train state (parameters, optimiser state, env states and
normaliser statistics, PRNG keys, counters and any replay buffer), the learning
curve, and a JSON record of what ran: algorithm, env name and `envs.make`
arguments, every static setting and traced hyperparameter, the number of seeds.
`load` rebuilds the learner and env from the record with today's code and restores
the arrays into the structure they give, so a state that today's code would lay
out otherwise is refused rather than misread.

A run on a user-built (env, params) pair records only the env's name: pass the pair
to `load(path, env=...)`. A custom `network` factory is code, not data: the record
names it, and `load(path, network=...)` takes it again.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any, Callable, Optional, Union

import jax
import jax.numpy as jnp
import numpy as np

from envs import checks
from jaxrl.runtime import continuation
from jaxrl.algorithms import ALGORITHMS, CODE_SETTINGS, resolve_env, split_settings
from jaxrl.runtime.checkpoint import Checkpoints
from jaxrl.runtime.runner import env_identity
from jaxrl.result import TrainResult

FORMAT = "jaxrl-train-result"
VERSION = 1
_STEP = 0          # the folder's one checkpoint


def save(result: TrainResult, path: Union[str, os.PathLike]) -> str:
  """Writes `result` to the folder `path` (created; a folder that holds a saved
  result is replaced, atomically); returns the path. Raises before writing
  anything when `path` is a file or a folder with other contents."""
  if not isinstance(result, TrainResult):
    raise TypeError(f"save expects the TrainResult that jaxrl.train returns, got "
                    f"{type(result).__name__}")
  path = _folder(path)
  if os.path.exists(path):
    if not os.path.isdir(path):
      raise ValueError(f"{path} is a file; a TrainResult is saved as a folder")
    if os.listdir(path) and _record_or_none(path) is None:
      raise ValueError(f"{path} is not empty and holds no saved TrainResult: choose a "
                       "new or empty folder")
  meta = record(result)
  tree = {"state": jax.tree.map(np.asarray, result.state),
          "metrics": {k: np.asarray(v) for k, v in result.metrics.items()}}
  with Checkpoints(path, max_to_keep=1) as ck:
    ck.save(_STEP, tree, meta)
  return path


def record(result: TrainResult) -> dict:
  """The JSON record of a result: what `load` rebuilds it from."""
  config = result.config
  registry = _registry(result)
  network = getattr(config, "network", None)
  rec = {
      "format": FORMAT, "version": VERSION, "algo": result.algo, "env": result.env_name,
      "registry": registry, "env_kwargs": _jsonable(result.env_kwargs or {}, "env_kwargs"),
      "config": {f.name: _jsonable(getattr(config, f.name), f.name)
                 for f in dataclasses.fields(config) if f.name not in CODE_SETTINGS},
      "network": None if network is None else _code_name(network),
      "hparams": {f.name: float(np.asarray(getattr(result.hparams, f.name)))
                  for f in dataclasses.fields(result.hparams)},
      "num_seeds": int(result.num_seeds),
      "metrics": {k: [list(np.shape(v)), np.asarray(v).dtype.str]
                  for k, v in result.metrics.items()},
      "jax_version": jax.__version__,
  }
  return rec


def load(path: Union[str, os.PathLike], *, env: Optional[tuple] = None,
         network: Optional[Callable] = None) -> TrainResult:
  """The `TrainResult` saved in the folder `path`, with its state on device.

  Args:
    path: a folder `TrainResult.save` wrote.
    env: the (env, params) pair of a run on a user-built env (a registry env is
      rebuilt from its recorded name and `envs.make` arguments).
    network: the factory of a run with a custom `network` (the record names it).
  Raises:
    ValueError: no saved result there, another format, an env or network that is
      missing or does not match the record, or arrays that do not fit the learner
      as today's code builds it.
  """
  path = _folder(path)
  meta = _record_or_none(path)
  if meta is None:
    raise ValueError(f"{path} holds no saved TrainResult (written by "
                     "TrainResult.save)")
  if meta.get("version") != VERSION:
    raise ValueError(f"{path} is a saved TrainResult of format version "
                     f"{meta.get('version')}; this jaxrl reads version {VERSION}")
  algo = checks.one_of(meta["algo"], "algorithm", ALGORITHMS)
  spec = ALGORITHMS[algo]
  env_name, env_obj, params, env_key, env_kwargs = _env(path, meta, env)
  if (meta["network"] is None) != (network is None):
    raise ValueError(f"{path} was trained with the network {meta['network']}: pass it "
                     "as network=" if network is None else
                     f"network= is for a run with its own network; {path} was trained "
                     "with the built-in one")
  settings = {**meta["config"], **meta["hparams"]}
  if network is not None:
    settings["network"] = network
  config, hparams = split_settings(spec, settings)
  spec.validate(config, hparams, env_obj, params)
  num_seeds = int(meta["num_seeds"])
  like = {"state": continuation.states_like(spec, config, hparams, env_obj, params,
                                            num_seeds),
          "metrics": {k: jax.ShapeDtypeStruct(tuple(shape), np.dtype(dtype))
                      for k, (shape, dtype) in meta["metrics"].items()}}
  try:
    with Checkpoints(path, max_to_keep=1) as ck:
      tree, _ = ck.restore(_STEP, like)
  except Exception as e:  # orbax and tensorstore raise many kinds
    raise ValueError(f"{path}: its arrays do not fit {algo} on {env_name} as this "
                     f"jaxrl builds it ({type(e).__name__}: "
                     f"{str(e).splitlines()[0][:300]})") from None
  return TrainResult(algo, env_name, config, hparams,
                     jax.tree.map(jnp.asarray, tree["state"]),
                     {k: np.asarray(v) for k, v in tree["metrics"].items()}, num_seeds,
                     env_obj, params, spec, env_key, env_kwargs)


def _env(path: str, meta: dict, env: Optional[tuple]):
  """(name, env, params, compiled key, envs.make arguments) of the saved run."""
  if env is None:
    if not meta["registry"]:
      raise ValueError(f"{path} was trained on a user-built env ({meta['env']}): pass "
                       "its (env, params) pair as env=")
    kwargs = meta["env_kwargs"] or None
    name, env_obj, params = resolve_env(meta["env"], kwargs)
    return name, env_obj, params, env_identity(meta["env"], kwargs, env_obj), kwargs
  if isinstance(env, str):
    raise TypeError("env= is for a user-built env's (env, params) pair; a registry env "
                    "is rebuilt from the record")
  name, env_obj, params = resolve_env(env, None)
  if name != meta["env"]:
    raise ValueError(f"{path} was trained on {meta['env']!r}, not {name!r}")
  return name, env_obj, params, env_identity(env, None, env_obj), None


def _registry(result: TrainResult) -> bool:
  """Whether the result's env is a registry name (rebuilt by envs.make on load)."""
  k = result.env_key
  return isinstance(k, tuple) and len(k) == 3 and k[0] == "registry"


def _record_or_none(path: str) -> Optional[dict]:
  """The record of the result saved in `path`, or None when there is none."""
  if not os.path.isdir(path):
    return None
  try:
    with Checkpoints(path, max_to_keep=1) as ck:
      if _STEP not in ck.steps():
        return None
      meta = ck.meta(_STEP)
  except Exception:  # not an orbax folder, or a damaged one
    return None
  return meta if isinstance(meta, dict) and meta.get("format") == FORMAT else None


def _folder(path: Any) -> str:
  if not isinstance(path, (str, os.PathLike)) or not os.fspath(path):
    raise TypeError(f"path must be a folder name (str or os.PathLike), got {path!r}")
  return os.path.abspath(os.fspath(path))


def _jsonable(x: Any, name: str) -> Any:
  """`x` as JSON (tuples as lists, numpy scalars as numbers); an error naming the
  setting otherwise."""
  if isinstance(x, dict):
    return {k: _jsonable(v, f"{name}.{k}") for k, v in x.items()}
  if isinstance(x, (list, tuple)):
    return [_jsonable(v, name) for v in x]
  if isinstance(x, np.generic):
    return x.item()
  if x is None or isinstance(x, (bool, int, float, str)):
    return x
  raise ValueError(f"{name}={x!r} cannot be recorded as JSON, so this result cannot "
                   "be saved")


def _code_name(fn: Any) -> str:
  return f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', repr(fn))}"
