"""Where a race's training time goes: the env alone against jaxrl's whole run, at a
rung's jaxrl settings (issue 36, section 2 (b); issue 37's same-settings column).

    python -m benchmarks.race_profile DIR [DIR ...] [--reps 3]

For every rung file under the race rules in each DIR (`robots_*.json`), one
invocation times, in turns (`common.timeit_interleaved`), on the settings its jaxrl
runs used:

- **jaxrl's training chunk:** the steps `jaxrl.train` runs under one scan (rollout,
  GAE, every epoch's minibatch updates), its in-chunk evaluation off, as the race
  ran it;
- **the env alone:** the same number of env steps of the batch every learner trains
  on (`envs.learner_env(env, num_envs)`: auto-reset, episode statistics, the rung's
  backend and action repeat) under uniform random actions, with no policy and no
  update.

The env alone is a ceiling on any trainer's env steps/s on this env stack at that
num_envs, where its episodes last as long as in training (not on envs whose robot
falls under random actions: `robots_report.EARLY_TERMINATION`); `env_share`
(jaxrl's rate over the env's) is the part of jaxrl's training time the env takes. Column (b)'s target asks jaxrl for 1.5x Brax's trainer's env
steps/s at the same settings; the most a trainer here could reach over Brax's there
is the race's jaxrl / Brax ratio divided by `env_share` (two ratios, each from one
invocation, so the day's drift cancels in each). Where that ceiling is under 1.5x,
the target is out of reach at those settings whatever the learner does.

The profile is written into the rung file under "profile", with its own date,
machine and commit: it is measured in a later invocation than the race, and says so.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

import envs
from benchmarks import common, robots_report, robots_trainers
from envs import checks
from jaxrl import algorithms

SPEED_TARGET = 1.5


def settings_of(rec: dict) -> dict:
  """The settings the rung's jaxrl runs used (the first seed's), as jaxrl takes them."""
  used = dict(rec["runs"]["jaxrl"][0]["settings"])
  return {k: (tuple(v) if isinstance(v, list) else v) for k, v in used.items()}


def env_alone(env, params, n: int, steps: int):
  """run(key): `steps` steps of `envs.learner_env(env, n)` under uniform random
  actions in the action box, drawn with the step keys in one batched draw before
  the scan (a draw per step would time jax's Threefry on CPU, which the learners
  avoid: `jaxrl.deep._xla`); a scalar that depends on every step's physics."""
  venv = envs.learner_env(env, n)
  space = env.action_space(params)
  if not (np.isfinite(np.asarray(space.low)).all() and
          np.isfinite(np.asarray(space.high)).all()):
    raise ValueError(f"{env}: the env alone draws actions in its action box, which is "
                     f"unbounded ({space.low} to {space.high})")
  low = jnp.broadcast_to(jnp.asarray(space.low, jnp.float32), space.shape)
  high = jnp.broadcast_to(jnp.asarray(space.high, jnp.float32), space.shape)

  def run(key):
    k_reset, k_steps, k_act = jax.random.split(key, 3)
    actions = jax.random.uniform(k_act, (steps, n) + space.shape, minval=low,
                                 maxval=high)

    def body(state, x):
      out = venv.step(x[0], state, x[1], params)
      return out.state, out.reward.sum() + out.obs.sum()
    final, outs = jax.lax.scan(body, venv.reset(k_reset, params)[1],
                               (jax.random.split(k_steps, steps), actions))
    return outs.sum() + sum(jnp.sum(x) for x in jax.tree.leaves(final)
                            if jnp.issubdtype(x.dtype, jnp.floating))
  return run


def profile(env: str, used: dict, algo: str = "ppo", reps: int = 3, seed: int = 0) -> dict:
  """Env steps/s of jaxrl's training chunk and of the env alone (module docstring),
  timed in turns, `reps` samples each, after compile and one warm-up call."""
  checks.int_at_least(reps, "reps", 1)
  program, _, hp = robots_trainers.program_for(env, used, algo)
  key = jax.random.PRNGKey(seed)
  state = jax.jit(program.init)(key, hp)
  chunk, chunk_compile_s = common.compile_timed(jax.jit(program.chunk), state, hp,
                                                jnp.int32(0))
  box = {"state": state, "c": 0}

  def train_chunk():
    box["state"], m = chunk(box["state"], hp, jnp.int32(box["c"] % program.num_evals))
    box["c"] += 1
    return jax.tree.map(np.asarray, m)

  before = int(train_chunk()["step"])
  chunk_steps = int(train_chunk()["step"]) - before
  _, e, params = algorithms.resolve_env(robots_trainers.env_name(env), used["env_kwargs"])
  n = int(used["num_envs"])
  per_env = max(1, chunk_steps // n)          # the env alone's scan length
  alone, env_compile_s = common.compile_timed(
      jax.jit(env_alone(e, params, n, per_env)), key)
  t = common.timeit_interleaved({"jaxrl": train_chunk,
                                 "env": lambda: np.asarray(alone(key))}, reps=reps)
  jaxrl_rate = chunk_steps / t["jaxrl"]["median_s"]
  env_rate = n * per_env / t["env"]["median_s"]
  return {"num_envs": n, "chunk_steps": chunk_steps, "reps": reps,
          "jaxrl_steps_per_s": jaxrl_rate, "env_only_steps_per_s": env_rate,
          "env_share": jaxrl_rate / env_rate,
          "spread_s": {k: [v["min_s"], v["max_s"]] for k, v in t.items()},
          "compile_s": {"jaxrl_chunk": chunk_compile_s, "env": env_compile_s},
          "machine": common.machine()}


def rung_files(folders: list) -> list:
  """The rung files under the race rules in `folders`, sorted by path."""
  out = []
  for folder in folders:
    for path in sorted(glob.glob(os.path.join(folder, "robots_*.json"))):
      with open(path) as f:
        rec = json.load(f)
      if "rules" in rec and rec.get("runs", {}).get("jaxrl"):
        out.append((path, rec))
  return out


def line(rec: dict) -> str:
  p, top = rec["profile"], robots_report.ceiling(rec)
  text = (f"{rec['env']} ({p['num_envs']} envs): jaxrl trains at "
          f"{p['jaxrl_steps_per_s']:,.0f} env steps/s, the env alone steps at "
          f"{p['env_only_steps_per_s']:,.0f}")
  if rec["env"] in robots_report.EARLY_TERMINATION:
    return text + ("; no share or ceiling claimed: random actions end its episodes "
                   "within tens of steps, so the env alone resets far more often than "
                   "training does")
  text += f": the env takes {p['env_share']:.0%} of jaxrl's training time"
  if top is not None:
    text += (f"; ceiling over Brax's trainer at the same settings {top:.2f}x "
             f"(race: {rec['column_b']['speedup']:.2f}x)"
             + (f": the {SPEED_TARGET:g}x target is out of reach there"
                if top < SPEED_TARGET else ""))
  m = p["machine"]
  return text + (f" (profiled {m['date'][:10]}, commit {(m.get('commit') or '?')[:10]}"
                 f"{' dirty' if m.get('dirty') else ''})")


def main(argv: Optional[list] = None) -> None:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("folders", nargs="+")
  p.add_argument("--reps", type=int, default=3)
  args = p.parse_args(argv)
  checks.int_at_least(args.reps, "--reps", 1)
  for folder in args.folders:
    if not os.path.isdir(folder):
      raise ValueError(f"no such folder: {folder!r}")
  files = rung_files(args.folders)
  if not files:
    raise ValueError(f"no rung file under the race rules in {args.folders}")
  # The checkout as the invocation found it: the profiles it writes into tracked
  # rung files would make every later record read "dirty".
  checkout = common.git_commit()
  for path, rec in files:
    rec["profile"] = profile(rec["env"], settings_of(rec), rec["algo"], args.reps)
    rec["profile"]["machine"].update(checkout)
    common.write_json(path, rec)
    print(" ", line(rec), flush=True)


if __name__ == "__main__":
  main(sys.argv[1:])
