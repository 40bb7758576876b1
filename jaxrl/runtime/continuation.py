"""Training on from a result: `jaxrl.train(algo, env, init=result, total_steps=M)`.

A continuation is the run `result` came from, planned longer. That run reached its
`num_evals` learning-curve points, `s` env steps apart (every learner runs whole
iterations: `steps_per_point`); the continuation keeps that spacing, adds
ceil(M / s) points and runs them with the program of the longer run, whose Config
is init's with total_steps = (points so far + new points) * s and num_evals = all
points, from init's full state (parameters, optimiser, env and normaliser states,
PRNG keys, counters, replay buffer). Its chunks are called with their index in the
longer run, so counters keyed by the loop index (DQN's warm-up and target syncs,
SAC's and TD3's delays) go on where they were.

So `train(N steps, E1 points)` then `train(init=, total_steps=M)` is bit for bit the
run `train(N + M steps, E1 + E2 points)` whenever that run has the same spacing and
its first N steps do not depend on its length. One thing in jaxrl does depend on it:
an annealed learning rate (PPO's default `anneal_lr`, lr (1 - k / K) over the run's K
updates). A continuation anneals on the longer run's schedule from update k on (as
SB3's `learn(reset_num_timesteps=False)`): the lr steps back up from ~0 to
lr M / (N + M) and falls to 0 again, where the (N + M) run had annealed more slowly
from the start. DQN, SAC and TD3 size their buffer by the run's steps (at most
buffer_size): a continuation grows it (`replay.grow`), which keeps every transition
where the longer run has it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import numpy as np

from envs import checks
from jaxrl.runtime import compiled
from jaxrl.algorithms import MAX_TOTAL_STEPS, as_leaves, field_names, split_settings
from jaxrl.deep import replay
from jaxrl.program import ceil_div

# Settings a continuation derives from init's (its spacing and how far it got).
_DERIVED = ("total_steps", "num_evals")


def steps_per_point(config: Any) -> int:
  """Env steps between learning-curve points of a Config: whole iterations of
  num_envs env steps (num_envs x num_steps for the rollout learners), ceil(
  total_steps / (iteration x num_evals)) of them per point."""
  unit = config.num_envs * getattr(config, "num_steps", 1)
  return ceil_div(config.total_steps, unit * config.num_evals) * unit


def steps_per_run(config: Any) -> int:
  """The env steps a run of `config` takes: total_steps rounded up to whole
  iterations, `steps_per_point` at each of its num_evals points."""
  return steps_per_point(config) * config.num_evals


def check_init(init: Any, algo: str, seed: Any, num_seeds: Any) -> None:
  """The algorithm, seed and num_seeds of a continuation of `init`."""
  if init.algo != algo:
    raise ValueError(f"init= is a {init.algo} result; it cannot be trained on as {algo}")
  if seed is not None:
    raise ValueError(f"seed={seed!r} cannot be given with init=: the run goes on from "
                     "init's PRNG keys")
  if num_seeds is not None and num_seeds != init.num_seeds:
    raise ValueError(f"num_seeds={num_seeds!r} differs from init's {init.num_seeds} "
                     "seeds: a continuation trains on every run of init")


def check_env(init: Any, env_name: str, env_key: Any, env_kwargs: Any, env: Any,
              params: Any) -> None:
  """The env of a continuation is init's: the same registry name and `envs.make`
  arguments, or a user-built env of the same name and spaces."""
  if env_name != init.env_name:
    raise ValueError(f"init= was trained on {init.env_name!r}, not {env_name!r}")
  registry = lambda k: isinstance(k, tuple) and len(k) == 3 and k[0] == "registry"
  if registry(env_key) and registry(init.env_key) and env_key != init.env_key:
    raise ValueError(f"init= was trained on {env_name} with env_kwargs="
                     f"{init.env_kwargs or {}}, got env_kwargs={env_kwargs or {}}")
  for what in ("observation_space", "action_space"):
    mine = getattr(init.env, what)(init.env_params)
    given = getattr(env, what)(params)
    if compiled.fingerprint(mine) != compiled.fingerprint(given):
      raise ValueError(f"init= was trained with {what} {mine}; this {env_name} has "
                       f"{given}")


def plan(spec: Any, init: Any, total_steps: Any, settings: dict, env: Any,
         params: Any) -> tuple[Any, Any, int]:
  """(Config of the longer run, its HParams, init's points done): init's settings,
  updated by the user's, for `total_steps` more env steps (see the module docstring)."""
  spacing = steps_per_point(init.config)
  if "num_evals" in settings:
    raise ValueError(f"num_evals cannot be set with init=: the run keeps init's "
                     f"{spacing:,} env steps per learning-curve point; total_steps sets "
                     "how many points it adds")
  if total_steps is None:
    raise ValueError("init= needs total_steps: the env steps to train on beyond init's")
  if isinstance(total_steps, float) and total_steps.is_integer():
    total_steps = int(total_steps)
  more = checks.int_at_least(total_steps, "total_steps", 1)
  start = init.config.num_evals
  done = int(np.max(np.asarray(init.metrics["step"])[..., -1]))
  if done != start * spacing:
    raise ValueError(f"init= has trained {done:,} env steps, not its {start} learning-"
                     f"curve points of {spacing:,} steps: it cannot be continued")
  points = start + ceil_div(more, spacing)
  if points * spacing >= MAX_TOTAL_STEPS:
    raise ValueError(f"init= has trained {done:,} env steps; {more:,} more make "
                     f"{points * spacing:,}, not below {MAX_TOTAL_STEPS:,} (int32 step "
                     "counters)")
  base = {name: getattr(init.config, name) for name in field_names(spec.config_cls)
          if name not in _DERIVED}
  base.update({name: getattr(init.hparams, name) for name in field_names(spec.hparams_cls)})
  config, hparams = split_settings(spec, {**base, **settings,
                                          "total_steps": points * spacing,
                                          "num_evals": points})
  if steps_per_point(config) != spacing:
    changed = ", ".join(_changed(init.config, config)) or "these settings"
    raise ValueError(f"with init=, {changed} change the env steps "
                     f"per learning-curve point from init's {spacing:,} to "
                     f"{steps_per_point(config):,}; keep init's")
  spec.validate(config, hparams, env, params)
  return config, hparams, start


def states_like(spec: Any, config: Any, hparams: Any, env: Any, params: Any,
                num_seeds: int) -> Any:
  """ShapeDtypeStructs of the train state of `config` ([num_seeds, ...] leaves with
  several seeds, as `jaxrl.train` returns it); nothing is computed."""
  program = spec.make_program(config, env, params)
  keys = jax.vmap(jax.random.PRNGKey)(np.arange(num_seeds, dtype=np.int32))
  hp = as_leaves(hparams)
  if num_seeds == 1:
    return jax.eval_shape(program.init, keys[0], hp)
  return jax.eval_shape(jax.vmap(program.init, in_axes=(0, None)), keys, hp)


def fit_state(spec: Any, config: Any, hparams: Any, env: Any, params: Any, state: Any,
              num_seeds: int, init_config: Any) -> Any:
  """init's state as the longer run's program takes it: replay buffers grown to its
  capacity; any other difference of structure, shape or dtype is an error naming
  the part of the state and the settings that differ from init's."""
  like = states_like(spec, config, hparams, env, params, num_seeds)
  changed = _changed(init_config, config)
  why = f" ({', '.join(changed)} differ from init's)" if changed else ""
  mine = dict(_paths(state))
  want = dict(_paths(like))
  if jax.tree.structure(like) != jax.tree.structure(state):
    parts = ", ".join("state" + p for p in sorted(set(want) ^ set(mine))[:3])
    raise ValueError(f"init='s train state has another structure than {spec.name}'s "
                     f"with these settings{why}: {parts or 'its nodes'} differ")
  is_buffer = lambda x: isinstance(x, replay.Buffer)
  state = jax.tree.map(lambda l, s: _grown(l, s, num_seeds) if is_buffer(s) else s,
                       like, state, is_leaf=is_buffer)
  for path, x in _paths(state):
    s = want[path]
    if tuple(np.shape(x)) != tuple(s.shape) or np.dtype(x.dtype) != np.dtype(s.dtype):
      raise ValueError(f"init='s train state does not fit {spec.name} with these "
                       f"settings{why}: state{path} is {np.dtype(x.dtype).name}"
                       f"{list(np.shape(x))}, the settings give "
                       f"{np.dtype(s.dtype).name}{list(s.shape)}")
  return state


def _grown(like: Any, buf: Any, num_seeds: int) -> Any:
  """`buf` grown to the capacity of `like` (both replay.Buffer; a seed axis first
  with several seeds), or as it is when that is not larger."""
  axis = 1 if num_seeds == 1 else 2
  new = jax.tree.leaves(like.experience)[0].shape[axis]
  if new <= jax.tree.leaves(buf.experience)[0].shape[axis]:
    return buf
  grow = lambda b: replay.grow(b, new)
  return jax.jit(grow if num_seeds == 1 else jax.vmap(grow))(buf)


def _paths(tree: Any) -> list:
  return [(jax.tree_util.keystr(p), x) for p, x in
          jax.tree_util.tree_flatten_with_path(tree)[0]]


def _changed(old: Any, new: Any) -> list:
  """The static settings of `new` that differ from `old` (but the derived ones), as
  "name=new (init: old)"."""
  return [f"{f.name}={getattr(new, f.name)!r} (init: {getattr(old, f.name)!r})"
          for f in dataclasses.fields(new)
          if f.name not in _DERIVED and getattr(new, f.name) != getattr(old, f.name)]


def joined(old: dict, new: dict) -> dict:
  """init's learning curve followed by the new points ([..., E1 + E2]; NaN where
  one part lacks a metric)."""
  lead = np.shape(new["step"])[:-1]

  def part(metrics: dict, k: str) -> np.ndarray:
    if k in metrics:
      return np.asarray(metrics[k])
    return np.full(lead + np.shape(metrics["step"])[-1:], np.nan)
  names = list(new) + [k for k in old if k not in new]
  return {k: np.concatenate([part(old, k), part(new, k)], axis=-1) for k in names}
