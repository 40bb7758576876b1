"""Environment suite: wrapper overhead on Brax, and tabular Q-learning throughput.

    python -m benchmarks.envs [--quick] [--out DIR]

1. Env steps/s of the wrapped, vmapped env (EpisodeStats(AutoReset(VecEnv(
   TimeLimit(brax))))) against the raw ``lax.scan(vmap(brax_env.step))`` loop, for
   N = 64, 256, 1024, 4096 envs: brax/inverted_pendulum on all four backends, and
   brax/ant on positional and mjx at N = 64 and 256 (ant steps at ~1k/s here) (--quick: inverted_pendulum on spring, N = 1024). Random actions in both. Target: overhead <= 10%.
   Writes envs_steps.png (steps/s against N).
2. Tabular Q-learning env steps/s on tabular/frozen_lake vmapped over 1,024 seeds.
"""

from __future__ import annotations

import importlib
import os
import time

import jax
import jax.numpy as jnp

import envs
from benchmarks import common

# jaxrl.train is also the name of the function the package exports.
train_mod = importlib.import_module("jaxrl.train")

CASES = [("inverted_pendulum", b) for b in ("generalized", "positional", "spring", "mjx")]
CASES += [("ant", "positional"), ("ant", "mjx")]
# --quick: every compile of a Brax program costs 20-50 s here, so one case.
QUICK_CASES = [("inverted_pendulum", "spring")]


def _raw_loop(brax_env, n, steps, action_size):
  def run(key):
    state = jax.vmap(brax_env.reset)(jax.random.split(key, n))

    def step(state, k):
      a = jax.random.uniform(k, (n, action_size), minval=-1.0, maxval=1.0)
      s = jax.vmap(brax_env.step)(state, a)
      return s, s.reward.sum()
    final, rewards = jax.lax.scan(step, state, jax.random.split(key, steps))
    # Return what depends on the physics: inverted_pendulum's reward is a constant 1,
    # and XLA would otherwise drop the whole simulation as dead code.
    return rewards.sum() + final.obs.sum()
  return jax.jit(run)


def _wrapped_loop(env, params, n, steps, action_size):
  venv = envs.EpisodeStats(envs.AutoReset(envs.VecEnv(env, n)))

  def run(key):
    _, state = venv.reset(key, params)

    def step(state, k):
      a = jax.random.uniform(k, (n, action_size), minval=-1.0, maxval=1.0)
      out = venv.step(k, state, a, params)
      return out.state, out.reward.sum() + out.obs.sum()
    final, rewards = jax.lax.scan(step, state, jax.random.split(key, steps))
    # EpisodeStats > AutoReset > TimeLimit > the brax state
    return rewards.sum() + final.inner.inner.inner.obs.sum()
  return jax.jit(run)


def brax_overhead(quick: bool) -> list[dict]:
  rows = []
  for name, backend in (QUICK_CASES if quick else CASES):
    # ant steps at ~1k/s here: fewer sizes, steps and repetitions.
    reps = 3 if quick or name == "ant" else 7
    sizes = (1024,) if quick else (64, 256) if name == "ant" else \
        (64, 256, 1024, 4096)
    env, params = envs.make(f"brax/{name}", backend=backend)
    brax_env = env.unwrapped.brax_env
    act = env.action_space(params).shape[0]
    for n in sizes:
      # Enough env steps per timed call that dispatch and timer noise stay small.
      budget = 8_000 if name == "ant" else (100_000 if quick else 400_000)
      steps = max(10 if name == "ant" else 20, budget // n)
      key = jax.random.PRNGKey(0)
      f_raw = _raw_loop(brax_env, n, steps, act)
      f_wrap = _wrapped_loop(env, params, n, steps, act)
      t = common.timeit_interleaved({"raw": lambda: f_raw(key),
                                     "wrapped": lambda: f_wrap(key)}, reps=reps)
      t_raw, t_wrap = t["raw"], t["wrapped"]
      raw_sps = n * steps / t_raw["median_s"]
      wrap_sps = n * steps / t_wrap["median_s"]
      rows.append({"env": name, "backend": backend, "num_envs": n, "steps": steps,
                   "reps": reps, "raw_steps_per_s": raw_sps,
                   "wrapped_steps_per_s": wrap_sps,
                   "overhead": raw_sps / wrap_sps - 1.0,
                   "raw_spread_s": [t_raw["min_s"], t_raw["max_s"]],
                   "wrapped_spread_s": [t_wrap["min_s"], t_wrap["max_s"]]})
      print(f"  {name}/{backend} N={n}: raw {raw_sps:,.0f}/s wrapped {wrap_sps:,.0f}/s "
            f"overhead {rows[-1]['overhead']:+.1%}", flush=True)
  return rows


def q_learning_throughput(num_seeds: int, total_steps: int) -> dict:
  spec = train_mod.ALGORITHMS["q_learning"]
  env, params = envs.make("tabular/frozen_lake")
  config, hparams = train_mod.split_settings(spec, {"total_steps": total_steps,
                                                    "num_envs": 1, "num_evals": 4,
                                                    "eval_episodes": 10})
  fn = jax.jit(jax.vmap(spec.make_train(config, env, params), in_axes=(0, None)))
  keys = jax.random.split(jax.random.PRNGKey(0), num_seeds)
  hp = train_mod.as_leaves(hparams)
  t0 = time.perf_counter()
  compiled = fn.lower(keys, hp).compile()
  compile_s = time.perf_counter() - t0
  t = common.timeit(lambda: compiled(keys, hp), reps=3)
  steps = num_seeds * config.num_evals * -(-config.total_steps // config.num_evals)
  return {"num_seeds": num_seeds, "steps_per_seed": steps // num_seeds,
          "compile_s": compile_s, **t, "env_steps_per_s": steps / t["median_s"]}


def plot(rows: list[dict], path: str) -> str:
  import matplotlib  # pylint: disable=import-outside-toplevel
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt  # pylint: disable=import-outside-toplevel
  fig, ax = plt.subplots(figsize=(7, 4.5))
  for name, backend in CASES:
    sel = [r for r in rows if r["env"] == name and r["backend"] == backend]
    if not sel:
      continue
    ns = [r["num_envs"] for r in sel]
    line, = ax.plot(ns, [r["wrapped_steps_per_s"] for r in sel], "o-",
                    label=f"{name}/{backend} wrapped")
    ax.plot(ns, [r["raw_steps_per_s"] for r in sel], "x--", color=line.get_color(),
            alpha=0.6, label=f"{name}/{backend} raw")
  ax.set_xscale("log", base=2)
  ax.set_yscale("log")
  ax.set_xlabel("number of envs N")
  ax.set_ylabel("env steps / s")
  ax.set_title("Brax stepping: wrapped (solid) vs raw lax.scan(vmap(step)) (dashed)",
               fontsize=9)
  ax.legend(fontsize=6, ncol=2)
  fig.tight_layout()
  os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
  fig.savefig(path, dpi=120)
  plt.close(fig)
  return path


def run(quick: bool = False, out: str = ".") -> dict:
  rows = brax_overhead(quick)
  return {"brax": rows, "plot": plot(rows, os.path.join(out, "envs_steps.png")),
          "q_learning": q_learning_throughput(1024, 1_000 if quick else 10_000)}


def report(res: dict) -> str:
  lines = ["### Wrapper overhead on Brax (median of `reps` timed calls after a warm-up, "
           "raw and wrapped timed in turns; random actions)"]
  lines.append(common.table(
      [{**r, "overhead": f"{r['overhead']:+.1%}", "target": "<= +10%",
        "spread s (raw; wrapped)": "{:.3f}-{:.3f}; {:.3f}-{:.3f}".format(
            *r["raw_spread_s"], *r["wrapped_spread_s"])} for r in res["brax"]],
      ["env", "backend", "num_envs", "raw_steps_per_s", "wrapped_steps_per_s",
       "overhead", "target", "reps", "spread s (raw; wrapped)"]))
  q = res["q_learning"]
  lines += [f"\n### Tabular Q-learning on tabular/frozen_lake, {q['num_seeds']} seeds "
            f"vmapped ({q['steps_per_seed']:,} steps each, median of {q['reps']})",
            common.table([{"env steps/s": q["env_steps_per_s"], "compile s": q["compile_s"],
                           "run s": q["median_s"]}], ["env steps/s", "compile s", "run s"]),
            f"\nPlot: {res['plot']}"]
  return "\n".join(lines)


def main() -> None:
  common.main("envs", __doc__, run, report)


if __name__ == "__main__":
  main()
