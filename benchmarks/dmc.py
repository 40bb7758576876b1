"""DMC suite (issue 37): MuJoCo Playground's DeepMind Control Suite on this machine.

    python -m benchmarks.dmc [--quick] [--out DIR]

1. Stepping: env steps/s of every task as jaxrl's learners step it,
   ``EpisodeStats(AutoReset(VecEnv(TimeLimit(playground task), N)))`` (fresh resets,
   `envs.make`'s CPU default impl "jax"), N = 256 envs, uniform random actions in a
   compiled scan; its compile seconds apart. Beside it, on the tasks the issue
   measured (CartpoleBalance, WalkerWalk, CheetahRun, HopperStand), Playground's own
   loop, ``jax.vmap(env.step)`` on its reset states with no wrappers: the wrappers'
   overhead. --quick: CartpoleBalance only. Writes dmc_steps.png.

    python -m benchmarks.dmc --readme FILE   # README's task table from a dmc.json
"""

from __future__ import annotations

import json
import os

import jax
import jax.numpy as jnp

import envs
from benchmarks import common
from envs import catalog, playground_env

README = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                      "README.md")
BEGIN, END = "<!-- dmc-tasks:begin -->", "<!-- dmc-tasks:end -->"

NUM_ENVS = 256
RAW_TASKS = ("CartpoleBalance", "WalkerWalk", "CheetahRun", "HopperStand")
QUICK_TASKS = ("CartpoleBalance",)
TARGET_S = 1.0   # one timed sample lasts about this long


def _loop(step_fn, init_fn, n, steps, action_size):
  """run(key): `steps` steps under uniform random actions; a scalar that depends on
  every step's physics (XLA cannot drop the simulation)."""
  def run(key):
    def body(carry, k):
      a = jax.random.uniform(k, (n, action_size), minval=-1.0, maxval=1.0)
      return step_fn(carry, k, a)
    final, outs = jax.lax.scan(body, init_fn(key), jax.random.split(key, steps))
    return outs.sum() + sum(jnp.sum(x) for x in jax.tree.leaves(final)
                            if jnp.issubdtype(x.dtype, jnp.floating))
  return run


def _wrapped(env, params, n, steps, act):
  venv = envs.learner_env(env, n)

  def step(state, k, a):
    out = venv.step(k, state, a, params)
    return out.state, out.reward.sum() + out.obs.sum()
  return _loop(step, lambda key: venv.reset(key, params)[1], n, steps, act)


def _raw(task_env, n, steps, act):
  def step(state, _, a):
    s = jax.vmap(task_env.step)(state, a)
    return s, s.reward.sum() + s.obs.sum()
  return _loop(step, lambda key: jax.vmap(task_env.reset)(jax.random.split(key, n)),
               n, steps, act)


def stepping(tasks, n: int = NUM_ENVS, reps: int = 3, steps: int = 20) -> list[dict]:
  """One row per task: steps/s of the learners' stack (and of Playground's bare
  vmap on RAW_TASKS), compile seconds, spread. Each timed sample is `calls`
  back-to-back calls of one compiled `steps`-step scan, `calls` set from a first
  call so that a sample lasts about TARGET_S; the loops are timed in turns."""
  rows = []
  for task in tasks:
    env, params = envs.make(f"playground/{task}")
    task_env = env.unwrapped.playground_env
    act = env.action_space(params).shape[0]
    key = jax.random.PRNGKey(0)
    loops = {"wrapped": _wrapped(env, params, n, steps, act)}
    if task in RAW_TASKS:
      loops["raw"] = _raw(task_env, n, steps, act)
    compiled, compile_s = {}, {}
    for k, fn in loops.items():
      compiled[k], compile_s[k] = common.compile_timed(jax.jit(fn), key)
    calls = max(1, round(TARGET_S / common.seconds(lambda: compiled["wrapped"](key))))
    t = common.timeit_interleaved(
        {k: (lambda c=c: [c(key) for _ in range(calls)][-1]) for k, c in compiled.items()},
        reps=reps)
    sps = {k: n * steps * calls / v["median_s"] for k, v in t.items()}
    row = {"task": task, "num_envs": n, "steps": steps, "calls": calls, "reps": reps,
           "impl": task_env.mjx_model.impl.value, "ctrl_dt": float(task_env.dt),
           "sim_dt": float(task_env.sim_dt), "obs_size": env.observation_space(
               params).shape[0], "action_size": act,
           "steps_per_s": sps["wrapped"], "compile_s": compile_s,
           "spread_s": [t["wrapped"]["min_s"], t["wrapped"]["max_s"]]}
    if "raw" in sps:
      row["raw_steps_per_s"] = sps["raw"]
      row["overhead"] = sps["raw"] / sps["wrapped"] - 1.0
    rows.append(row)
    extra = f", bare vmap {sps['raw']:,.0f}/s ({row['overhead']:+.1%})" if "raw" in sps else ""
    print(f"  {task}: {sps['wrapped']:,.0f} steps/s at N={n}{extra}; compile "
          f"{compile_s['wrapped']:.1f} s", flush=True)
  return rows


def plot(rows: list[dict], path: str) -> str:
  fig, ax = common.pyplot().subplots(figsize=(8, 6))
  rows = sorted(rows, key=lambda r: r["steps_per_s"])
  ax.barh([r["task"] for r in rows], [r["steps_per_s"] for r in rows])
  ax.set_xscale("log")
  ax.set_xlabel(f"env steps/s ({rows[0]['num_envs']} envs, learners' wrappers, CPU)")
  ax.set_title("MuJoCo Playground DM Control Suite on this machine")
  fig.tight_layout()
  return common.save_plot(fig, path)


def run(quick: bool, out: str) -> dict:
  tasks = QUICK_TASKS if quick else catalog.PLAYGROUND
  rows = stepping(tasks)
  return {"stepping": rows, "plots": [plot(rows, os.path.join(out, "dmc_steps.png"))],
          "playground": playground_env.EXTRA_HELP}


def task_table(rows: list[dict]) -> str:
  """The README's and the report's table: one row per task, fastest first."""
  out = []
  for r in sorted(rows, key=lambda r: -r["steps_per_s"]):
    c = r["compile_s"]["wrapped"]
    bare = f"{r['raw_steps_per_s']:,.0f}" if "raw_steps_per_s" in r else ""
    out.append({"task": r["task"], "steps/s": f"{r['steps_per_s']:,.0f}",
                "bare vmap steps/s": bare, "compile s": f"{c:.0f}",
                "obs": r["obs_size"], "actions": r["action_size"],
                "control step s": f"{r['ctrl_dt']:g}"})
  return common.table(out, ["task", "steps/s", "bare vmap steps/s", "compile s", "obs",
                            "actions", "control step s"])


def report(res: dict) -> str:
  rows = res["stepping"]
  n = rows[0]["num_envs"] if rows else NUM_ENVS
  return "\n".join([
      f"### Stepping: env steps/s at {n} envs (impl "
      f"{rows[0]['impl'] if rows else '?'!r}, random actions)", "",
      "Through the learners' stack (EpisodeStats(AutoReset(VecEnv(TimeLimit(task)))), "
      "fresh resets); *bare vmap* is Playground's own `jax.vmap(env.step)` with no "
      "wrappers, on the tasks issue 37 measured. Compile: the learners' stack's scan.",
      "", task_table(rows)])


def readme_block(res: dict) -> str:
  m, rows = res["machine"], res["stepping"]
  mode = ("`python -m benchmarks.dmc --quick`: CartpoleBalance only; every task's row "
          "comes with the full run" if res.get("quick") else "`python -m benchmarks.dmc`")
  return "\n".join([
      f"Env steps/s at {rows[0]['num_envs']} envs, as the learners step them (impl "
      f"{rows[0]['impl']!r}, random actions, fresh resets), and the compile seconds of "
      f"that program; measured by {mode}, on {m['cpu']} ({m['cores']} cores), "
      f"{m['date'][:10]}, commit {(m.get('commit') or '?')[:7]} "
      "(`benchmarks/results/example/dmc/dmc.json`):", "", task_table(rows)])


def write_readme(path: str) -> None:
  """`python -m benchmarks.dmc --readme FILE`: README's stepping block from FILE."""
  with open(path, encoding="utf-8") as f:
    print("wrote", common.replace_block(README, BEGIN, END, readme_block(json.load(f))))


if __name__ == "__main__":
  common.main("dmc", __doc__, run, report, commands={
      "--readme": (("FILE",), "write README's stepping block from a dmc.json",
                   write_readme)})
