"""The robots race's two trainers and its one evaluation protocol: a jaxrl run and a
Brax run, each chunk by chunk (or curve point by curve point) on a training clock,
every point evaluated by `Evaluator` on its own (`benchmarks.robots` runs the rungs,
`benchmarks.field` the field-scale runs)."""

from __future__ import annotations

import contextlib
import dataclasses
import time
import warnings
from typing import Callable, Optional

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks import common, race
from jaxrl import algorithms
from jaxrl.deep import networks as nets
from jaxrl.evaluation import evaluate_policy

BRAX_TRAINERS = {"ppo": "brax.training.agents.ppo.train",
                 "sac": "brax.training.agents.sac.train"}


class _Capped(Exception):
  """Raised from Brax's progress_fn to stop a run past its cap."""


def env_name(env: str) -> str:
  """A race env's registry name: a Brax robot's short name ("hopper") is
  "brax/hopper"; a full name ("playground/CartpoleBalance") stands."""
  return env if "/" in env else f"brax/{env}"


def backend_kwargs(backend: Optional[str]) -> dict:
  """env_kwargs of a rung's backend (None: the env has none, e.g. Playground's)."""
  return {} if backend is None else {"backend": backend}


# ------------------------------------------------------------------ evaluation
class Evaluator:
  """The race's one evaluation protocol: the deterministic policy over
  race.EVAL_EPISODES fresh episodes of jaxrl's env, every time from the same key
  (the same initial states for both trainers at every curve point), by
  `jaxrl.evaluation.evaluate_policy`. `seconds` sums the time it took."""

  def __init__(self, env: str, env_kwargs: dict, episodes: int = race.EVAL_EPISODES):
    _, self.env, self.params = algorithms.resolve_env(env_name(env), env_kwargs)
    self.episodes, self.seconds, self.calls = episodes, 0.0, 0
    self.key = jax.random.PRNGKey(race.EVAL_SEED)
    space = self.env.action_space(self.params)
    self.low, self.high = np.asarray(space.low), np.asarray(space.high)

  def build(self, act: Callable) -> Callable:
    """jitted f(p) -> mean return of act(p, raw_obs) -> actions."""
    return jax.jit(lambda p: evaluate_policy(self.env, self.params, self.episodes,
                                             lambda o: act(p, o), self.key))

  def brax_act(self, make_policy: Callable) -> Callable:
    """act(params, obs) of Brax's deterministic policy, onto the env's bounds as
    jaxrl's deterministic action is (clipped to [-1, 1], then scaled)."""
    def act(p, obs):
      a, _ = make_policy(p)(obs, jax.random.PRNGKey(0))
      return nets.to_bounds(a, self.low, self.high)
    return act

  def __call__(self, fn: Callable, p) -> float:
    t = time.perf_counter()
    ret = float(fn(p))
    self.seconds += time.perf_counter() - t
    self.calls += 1
    return ret


class _BraxEvaluator:
  """Stands in for brax.training.acting.Evaluator during a race run: Brax's trainer
  builds it with its deterministic policy factory and calls run_evaluation at each
  curve point; it evaluates with the race's Evaluator and tells the run."""

  def __init__(self, run: "_BraxRun", eval_policy_fn: Callable):
    self.run, self.fn = run, run.evaluator.build(run.evaluator.brax_act(eval_policy_fn))

  def run_evaluation(self, policy_params, training_metrics, aggregate_episodes=True):
    del aggregate_episodes
    if not training_metrics:     # Brax's untrained step-0 evaluation: jaxrl has none
      return {"eval/episode_reward": float("nan")}
    return {**training_metrics,
            "eval/episode_reward": self.run.evaluator(self.fn, policy_params)}


@contextlib.contextmanager
def _race_evaluator(run: "_BraxRun"):
  """brax.training.acting.Evaluator replaced by _BraxEvaluator, then restored."""
  from brax.training import acting  # pylint: disable=import-outside-toplevel
  original = acting.Evaluator
  acting.Evaluator = lambda env, eval_policy_fn, **kw: _BraxEvaluator(run, eval_policy_fn)
  try:
    yield
  finally:
    acting.Evaluator = original


# ------------------------------------------------------------------ the trainers
def new_curve() -> dict:
  return {"step": [], "eval_return": [], "seconds": []}


def jaxrl_settings(env: str, backend: Optional[str], settings: dict, algo: str = "ppo",
                   own_defaults: bool = True) -> dict:
  """Every setting a jaxrl run uses (Config and HParams by name, env_kwargs): the
  documented defaults updated by `settings`, or (own_defaults False: column c) the
  class defaults updated by them."""
  spec = algorithms.ALGORITHMS[algo]
  name = env_name(env)
  settings = dict(settings)
  env_kwargs = algorithms.env_arguments(
      spec, name, {**backend_kwargs(backend), **settings.pop("env_kwargs", {})})
  base = spec.defaults(name) if own_defaults else {}
  config, hp = algorithms.split_settings(spec, {**base, **settings})
  return {**dataclasses.asdict(config), **dataclasses.asdict(hp), "env_kwargs": env_kwargs}


def program_for(env: str, used: dict, algo: str):
  """(Program with no in-chunk evaluation, policy(state, obs), hparams leaves) for
  the settings `used` (from jaxrl_settings)."""
  spec = algorithms.ALGORITHMS[algo]
  s = {k: v for k, v in used.items() if k != "env_kwargs"}
  _, e, params = algorithms.resolve_env(env_name(env), used["env_kwargs"])
  config, hp = algorithms.split_settings(spec, {**s, "eval_episodes": 0})
  spec.validate(config, hp, e, params)
  return (spec.make_program(config, e, params), spec.make_policy(config, e, params),
          algorithms.as_leaves(hp))


def jaxrl_run(env: str, used: dict, seed: int, cap_s: Optional[float],
              evaluator: Evaluator, algo: str = "ppo") -> dict:
  """One jaxrl run with the settings `used`, chunk by chunk (the steps
  `jaxrl.train` runs under one scan, its key PRNGKey(seed)), the race's
  evaluation after each chunk on its own clock."""
  t0, eval0 = time.perf_counter(), evaluator.seconds
  program, policy, hp = program_for(env, used, algo)
  key = jax.random.PRNGKey(seed)
  init, _ = common.compile_timed(jax.jit(program.init), key, hp)
  state = init(key, hp)
  chunk, _ = common.compile_timed(jax.jit(program.chunk), state, hp, jnp.int32(0))
  compile_s = time.perf_counter() - t0
  evaluate = evaluator.build(policy)
  curve, stopped, train_s, m = new_curve(), None, compile_s, {}
  for c in range(program.num_evals):
    t = time.perf_counter()
    state, m = chunk(state, hp, jnp.int32(c))
    m = jax.tree.map(np.asarray, m)  # blocks until the chunk is done
    train_s += time.perf_counter() - t
    add_point(curve, m["step"], evaluator(evaluate, state), train_s)
    if train_s > (cap_s or np.inf) and c < program.num_evals - 1:
      stopped = f"capped at {cap_s:.0f} s"
      break
  diverged = int(m["diverged_at"]) if "diverged_at" in m else -1
  return _result("jaxrl", seed, curve, used, stopped, t0, evaluator.seconds - eval0,
                 compile_s=compile_s, diverged_at=diverged if diverged >= 0 else None,
                 grad_steps=int(m["updates"]) if "updates" in m else None)


def add_point(curve: dict, step, ret: float, seconds: float) -> None:
  curve["step"].append(int(step))
  curve["eval_return"].append(float(ret))
  curve["seconds"].append(float(seconds))


def _result(trainer, seed, curve, settings, stopped, t0, eval_s, **extra) -> dict:
  return {"trainer": trainer, "seed": seed, "curve": curve,
          "steps_per_s": steady_rate(curve), "train_s": curve["seconds"][-1]
          if curve["seconds"] else None, "eval_s": eval_s,
          "total_s": time.perf_counter() - t0, "stopped": stopped,
          "settings": jsonable(settings), **extra}


def steady_rate(curve: dict) -> Optional[float]:
  """Env steps per training second from the second curve point to the last: past
  every compile of either trainer (Brax compiles its epoch at the first and again
  at the second one on jax 0.9.2; jaxrl before the first), evaluation excluded."""
  s, t = curve["step"], curve["seconds"]
  if len(s) < 3 or t[-1] <= t[1]:
    return None
  return (s[-1] - s[1]) / (t[-1] - t[1])


class _BraxRun:
  """The clock of one Brax run: training seconds are wall seconds since t0 less
  the race evaluator's."""

  def __init__(self, evaluator: Evaluator, cap_s: Optional[float], repeat: int = 1):
    self.evaluator, self.cap_s, self.repeat = evaluator, cap_s, repeat
    self.t0, self.eval0, self.curve = time.perf_counter(), evaluator.seconds, new_curve()

  def train_seconds(self) -> float:
    return time.perf_counter() - self.t0 - (self.evaluator.seconds - self.eval0)

  def progress(self, step, metrics) -> None:
    ret = metrics.get("eval/episode_reward", float("nan"))
    if step == 0 or not np.isfinite(ret):
      return
    # Brax counts physics steps (actions x action_repeat); the curve counts actions,
    # as jaxrl's does.
    add_point(self.curve, step // self.repeat, ret, self.train_seconds())
    # Brax rounds its epochs up to whole updates, so its last point may lie past
    # num_timesteps: the cap holds until then too.
    if self.curve["seconds"][-1] > (self.cap_s or np.inf):
      raise _Capped


def brax_run(env: str, backend: Optional[str], seed: int, hyper: dict, cap_s: Optional[float],
             evaluator: Evaluator, algo: str = "ppo") -> dict:
  """One run of Brax's own trainer for `algo` with `hyper`, every curve point
  evaluated by the race's Evaluator (deterministic_eval), on the training clock."""
  # pylint: disable=import-outside-toplevel
  import importlib
  trainer = importlib.import_module(BRAX_TRAINERS[algo])
  run = _BraxRun(evaluator, cap_s, hyper.get("action_repeat", 1))
  kwargs = {k: v for k, v in hyper.items() if k != race.CLIP_ACTIONS}
  stopped = None
  with warnings.catch_warnings(record=True) as caught, _race_evaluator(run):
    warnings.simplefilter("always")
    environment, wrap = brax_environment(env, backend)
    if hyper.get(race.CLIP_ACTIONS):
      environment = _clip_actions(environment)
    try:
      trainer.train(environment=environment, progress_fn=run.progress, seed=seed,
                    **wrap, **{**kwargs, "deterministic_eval": True})
    except _Capped:
      stopped = f"capped at {cap_s:.0f} s"
  rate = steady_rate(run.curve)
  utd = brax_update_to_data(hyper)
  return _result("brax", seed, run.curve, hyper, stopped, run.t0,
                 evaluator.seconds - run.eval0,
                 grad_steps_per_s=rate * utd if rate and utd else None,
                 warnings=sorted({f"{w.category.__name__}: {str(w.message)[:200]}"
                                  for w in caught}))


def brax_environment(env: str, backend: Optional[str]) -> tuple:
  """(the env Brax's trainer is given, more train() arguments): a Brax robot by name
  and backend, or a Playground task ("playground/<Task>") built as jaxrl's is
  (`envs.playground_env.load`: impl "jax" on a CPU) and wrapped for training by
  Playground's own `wrapper.wrap_for_brax_training`, as its users train it."""
  # pylint: disable=import-outside-toplevel
  if env.startswith("playground/"):
    from envs import playground_env
    from mujoco_playground import wrapper
    task_env, _ = playground_env.load(env.split("/", 1)[1])
    return task_env, {"wrap_env_fn": wrapper.wrap_for_brax_training}
  from brax import envs as brax_envs
  return brax_envs.get_environment(env, backend=backend), {}


def _clip_actions(environment):
  """A Brax env whose step clips the action to [-1, 1] first (race.CLIP_ACTIONS)."""
  from brax.envs.base import Wrapper  # pylint: disable=import-outside-toplevel

  class ClipAction(Wrapper):
    def step(self, state, action):
      return self.env.step(state, jnp.clip(action, -1.0, 1.0))
  return ClipAction(environment)


def jsonable(settings: dict) -> dict:
  """Settings as JSON: a network factory by what it builds."""
  out = {}
  for k, v in settings.items():
    if callable(v):
      kw = getattr(v, "keywords", {})
      v = f"{getattr(getattr(v, 'func', v), '__name__', 'fn')}(" + ", ".join(
          f"{a}={getattr(b, '__name__', b)}" for a, b in kw.items()) + ")"
    elif isinstance(v, tuple):
      v = list(v)
    out[k] = v
  return out


def brax_update_to_data(hyper: dict) -> Optional[float]:
  """Brax SAC's gradient steps per action past its prefill (None for PPO): the
  curve counts actions, one per env per step."""
  if "grad_updates_per_step" not in hyper:
    return None
  return hyper["grad_updates_per_step"] / hyper["num_envs"]


def jaxrl_update_to_data(settings: dict) -> Optional[float]:
  """jaxrl's off-policy gradient steps per env step past its warm-up (None for PPO)."""
  if "updates_per_step" not in settings:
    return None
  return settings["updates_per_step"] / (settings["num_envs"] * settings["train_every"])
