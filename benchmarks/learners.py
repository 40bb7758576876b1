"""Deep-learner suite: PPO throughput against PureJaxRL, Brax wall time, curves.

    python -m benchmarks.learners [--quick] [--out DIR]

1. PPO on gymnax/CartPole-v1 with PureJaxRL's reference settings, two views:
   (a) the compiled program only: compile time, env steps/s for 1 seed and 16
   seeds vmapped, final return; (b) the repeated user call: `jaxrl.train` called
   as a user calls it (num_envs=4, num_steps=128, 500k steps), the first call and
   the median of 3 repeated calls with new seeds (0 traces expected: the program
   is kept in process), once with training's evaluation minimal and once as
   called, evaluation episodes reported on their own line. Baseline: PureJaxRL's
   ppo.py run the same day (benchmarks/reference/run_purejaxrl.py writes
   benchmarks/reference/purejaxrl_same_day.json), else the older reference
   figures in benchmarks/reference/purejaxrl_ppo_cartpole.json (PureJaxRL cannot
   be installed beside jaxrl). Target: >= 1.5x its throughput in both views.
2. PPO on brax/inverted_pendulum: wall time (compile included) to an evaluation
   return of 950, tuned default and 2,048 envs. Target: <= 1/4 of Brax's own PPO
   (~160 s to 1,000 here).
3. Learning curves of every algorithm on CartPole and inverted_pendulum (PNG).
4. Throughput of DQN (gymnax/CartPole-v1, PureJaxRL's dqn.py settings as jaxrl's
   defaults hold them; 1 and 16 seeds) and tabular Q-learning (tabular/frozen_lake,
   1 and 1,024 seeds): the compiled program only, training's evaluation cut to one
   point of one episode, env steps/s summed over seeds; and DQN as a repeated user
   call, as PPO in 1(b). Baseline: PureJaxRL's dqn.py run the same day
   (`run_purejaxrl.py --algo dqn` writes
   benchmarks/reference/purejaxrl_dqn_same_day.json).
5. The cost of a recurrent core (`recurrent_cost`): PPO on gymnax/CartPole-v1 at
   PureJaxRL's ppo_rnn settings (a GRU 128 between a 128 torso and 128 heads) beside
   the same settings feed-forward (two 128 layers), 1 and 16 seeds, the compiled
   program only, env steps/s and their ratio.
6. PPO's minibatch gradient steps alone (`ppo_gradient_floor`): the bound that
   the dots of those steps put on any PPO's throughput ratio over PureJaxRL here,
   and with a bare rollout beside them; DQN's gradient steps alone
   (`dqn_gradient_floor`), the same kind of bound for DQN.
"""

from __future__ import annotations

import datetime
import json
import os
import time

import jax
import numpy as np

import envs
from benchmarks import common
from envs import checks
import jaxrl
from jaxrl import algorithms
from jaxrl.runtime import compiled
# The suite's cost floors, report and PureJaxRL figures live beside it (names kept
# here: `learners.ppo_gradient_floor`, `learners.report`, ...).
from benchmarks.learners_floors import dqn_gradient_floor, ppo_gradient_floor
from benchmarks.learners_report import plot_curves, report
from benchmarks.purejaxrl_figures import MINIMAL_EVAL, PUREJAXRL_SETTINGS, REFERENCE
from benchmarks.purejaxrl_figures import same_day

def _compiled(algo, env_name, num_seeds, settings):
  """(compiled program, args, config) of jaxrl.train's program, compiled apart."""
  spec = algorithms.ALGORITHMS[algo]
  _, env, params = algorithms.resolve_env(env_name, None)
  config, hp = algorithms.split_settings(spec, {**spec.defaults(env_name), **settings})
  spec.validate(config, hp, env, params)
  fn = spec.make_train(config, env, params)
  keys = jax.random.split(jax.random.PRNGKey(0), num_seeds)
  hp = algorithms.as_leaves(hp)
  prog = jax.jit(jax.vmap(fn, in_axes=(0, None))) if num_seeds > 1 else jax.jit(fn)
  args = (keys, hp) if num_seeds > 1 else (keys[0], hp)
  compiled, compile_s = common.compile_timed(prog, *args)
  return compiled, args, config, compile_s


def ppo_cartpole(reps: int, total_steps=None, total_steps_16=None) -> dict:
  ref = json.load(open(REFERENCE))
  out = {"reference": ref}
  # Evaluation kept to one point of one episode so the figure is training throughput.
  settings = {"num_evals": 1, "eval_episodes": 1}
  if total_steps:  # --quick: fewer steps, same per-step work (steady-state steps/s)
    settings["total_steps"] = total_steps
  for label, seeds, ref_key in (("one_seed", 1, "one_seed"), ("sixteen_seeds", 16,
                                                               "sixteen_seeds")):
    if seeds > 1 and total_steps_16:
      settings = {**settings, "total_steps": total_steps_16}
    compiled, args, config, compile_s = _compiled("ppo", "gymnax/CartPole-v1", seeds,
                                                  settings)
    t = common.timeit(lambda: compiled(*args), reps=reps)
    _, metrics = compiled(*args)
    steps = int(np.max(np.asarray(metrics["step"]))) * seeds
    sps = steps / t["median_s"]
    out[label] = {"seeds": seeds, "compile_s": compile_s, **t, "env_steps_per_s": sps,
                  "final_train_return": float(np.mean(np.asarray(metrics["train_return"])[..., -1])),
                  "ratio_throughput": sps / ref[ref_key]["env_steps_per_s"],
                  "ratio_compile": compile_s / ref[ref_key]["compile_s"]}
    print(f"  ppo cartpole {seeds} seed(s): {sps:,.0f} steps/s, compile {compile_s:.1f}s",
          flush=True)
  return out


# (algo, env, seed counts, settings, quick settings): the throughput rows.
THROUGHPUT = (
    ("dqn", "gymnax/CartPole-v1", (1, 16), {"total_steps": 500_000},
     {"total_steps": 50_000}),
    ("q_learning", "tabular/frozen_lake", (1, 1024), {"total_steps": 1_000_000},
     {"total_steps": 100_000}),
)


def throughput(reps: int, quick: bool) -> list[dict]:
  """Env steps/s of each THROUGHPUT program, compiled apart, median of `reps` runs
  after a warm-up run whose metrics give the step count (the 1,024-seed Q-learning
  rows run 1/8 of the steps per seed)."""
  rows = []
  for algo, env, seed_counts, settings, quick_settings in THROUGHPUT:
    for seeds in seed_counts:
      st = {**MINIMAL_EVAL, **(quick_settings if quick else settings)}
      if seeds > 64:
        st["total_steps"] = max(st["total_steps"] // 8, 10_000)
      compiled, args, _, compile_s = _compiled(algo, env, seeds, st)
      _, metrics = compiled(*args)   # the warm-up run, read for its step count
      steps = int(np.max(np.asarray(metrics["step"]))) * seeds
      t = common.timeit(lambda: compiled(*args), reps=reps, warmup=0)
      row = {"algo": algo, "env": env, "seeds": seeds,
             "steps per seed": steps // seeds, "compile s": compile_s,
             "run s (median)": t["median_s"], "env steps/s": steps / t["median_s"],
             "spread s": f"{t['min_s']:.2f}-{t['max_s']:.2f} ({t['reps']} reps)"}
      pjr = same_day("compiled_program", seeds, algo)
      if pjr:   # its steps/s at its own budget (steady state; --quick runs fewer)
        row["PureJaxRL same day steps/s"] = pjr["env_steps_per_s"]
        row["ratio"] = f"{row['env steps/s'] / pjr['env_steps_per_s']:.2f}x"
      rows.append(row)
      print(f"  {algo} {env} {seeds} seed(s): {steps / t['median_s']:,.0f} steps/s, "
            f"compile {compile_s:.1f}s", flush=True)
  return rows


# (env, total steps, quick total steps): the recurrent-cost rows' task and budget.
RECURRENT_COST = ("gymnax/CartPole-v1", 204_800, 65_536)


def recurrent_cost(reps: int, quick: bool, seeds_list=(1, 16)) -> list[dict]:
  """PPO's env steps/s with a GRU core (benchmarks.memory.RNN, PureJaxRL's ppo_rnn
  settings) and without (memory.FEED_FORWARD, the same settings), compiled apart,
  median of `reps` runs after a warm-up run, training's evaluation minimal."""
  from benchmarks import memory  # pylint: disable=import-outside-toplevel
  env, steps, quick_steps = RECURRENT_COST
  rows = []
  for seeds in seeds_list:
    pair = {}
    for policy, settings in (("feed-forward", memory.FEED_FORWARD), ("GRU", memory.RNN)):
      st = {**settings, **MINIMAL_EVAL, "total_steps": quick_steps if quick else steps}
      prog, args, _, compile_s = _compiled("ppo", env, seeds, st)
      _, metrics = prog(*args)   # the warm-up run, read for its step count
      ran = int(np.max(np.asarray(metrics["step"]))) * seeds
      t = common.timeit(lambda: prog(*args), reps=reps, warmup=0)
      pair[policy] = {"policy": policy, "env": env, "seeds": seeds,
                      "steps per seed": ran // seeds, "compile s": compile_s,
                      "run s (median)": t["median_s"], "env steps/s": ran / t["median_s"]}
      print(f"  ppo {policy} {env} {seeds} seed(s): {pair[policy]['env steps/s']:,.0f} "
            f"steps/s, compile {compile_s:.1f}s", flush=True)
    pair["GRU"]["x feed-forward"] = (pair["GRU"]["env steps/s"]
                                     / pair["feed-forward"]["env steps/s"])
    rows += [pair["feed-forward"], pair["GRU"]]
  return rows


def ppo_cartpole_repeated(reps: int, total_steps=None, seeds_list=(1, 16)) -> dict:
  """PPO on CartPole with PureJaxRL's ppo.py settings, as `repeated_call` times it."""
  return repeated_call("ppo", PUREJAXRL_SETTINGS, reps, total_steps, seeds_list)


def repeated_call(algo: str, settings: dict, reps: int, total_steps=None,
                  seeds_list=(1, 16), env_name: str = "gymnax/CartPole-v1",
                  variants=("evaluation_minimal", "as_called")) -> dict:
  """`jaxrl.train` as a user calls it, repeated: per seed count, the first call
  (trace, compile, run) and the median of `reps` calls with new seeds, with
  training's evaluation minimal and as called (`variants`, either or both).
  Evaluation is reported on its own where both ran: the env steps it stepped and
  its seconds (the difference of the two medians)."""
  unknown = set(variants) - {"evaluation_minimal", "as_called"}
  if unknown or not variants:
    raise ValueError(f"variants must be a non-empty subset of ('evaluation_minimal', "
                     f"'as_called'), got {variants!r}")
  out = {"algo": algo, "settings": dict(settings),
         "persistent_cache_dir": jax.config.jax_compilation_cache_dir or None}
  env, params = envs.make(env_name)
  horizon = envs.episode_limit(env, params)
  for seeds in seeds_list:
    rows = {}
    for variant, extra in (("evaluation_minimal", MINIMAL_EVAL), ("as_called", {})):
      if variant not in variants:
        continue
      st = {**settings, **extra}
      if total_steps:
        st["total_steps"] = total_steps
      call = lambda i: jaxrl.train(algo, env_name, seed=1000 * i, num_seeds=seeds, **st)
      traces = compiled.traces("train")
      t0 = time.perf_counter()
      first = call(0)
      first_s = time.perf_counter() - t0
      traces_first = compiled.traces("train") - traces
      times = [common.seconds(lambda: call(i).state) for i in range(1, reps + 1)]
      steps = int(np.max(first.metrics["step"])) * seeds
      median = float(np.median(times))
      c = first.config
      rows[variant] = {
          "seeds": seeds, "first_call_s": first_s, "median_s": median,
          "min_s": min(times), "max_s": max(times), "reps": reps,
          "traces_first_call": traces_first,
          "traces_repeated_calls": compiled.traces("train") - traces - traces_first,
          "train_env_steps": steps, "train_env_steps_per_s": steps / median,
          "eval_points": c.num_evals, "eval_episodes": c.eval_episodes,
          # At most: the evaluation loop steps all its episodes until the last one
          # ends or the env's limit. Not in train_env_steps.
          "eval_env_steps_at_most": c.num_evals * c.eval_episodes * horizon * seeds,
          "final_train_return": float(np.mean(first.metrics["train_return"][..., -1])),
          "final_eval_return": float(np.mean(first.metrics["eval_return"][..., -1]))}
      print(f"  {algo} {env_name} repeated call, {seeds} seed(s), {variant}: "
            f"{rows[variant]['train_env_steps_per_s']:,.0f} train steps/s, first call "
            f"{first_s:.1f} s, {rows[variant]['traces_repeated_calls']} traces after "
            "the first", flush=True)
    if len(rows) == 2:
      m, a = rows["evaluation_minimal"], rows["as_called"]
      rows["evaluation"] = {"env_steps_at_most": a["eval_env_steps_at_most"]
                                                 - m["eval_env_steps_at_most"],
                            "seconds": a["median_s"] - m["median_s"]}
    out[f"seeds_{seeds}"] = rows
  return out


def brax_time_to_950(num_envs_list, total_steps: int) -> list[dict]:
  rows = []
  for n in num_envs_list:
    settings = {"total_steps": total_steps if n else total_steps // 2, "num_evals": 20}
    if n is not None:  # many envs: shorter rollouts keep the number of updates up
      settings.update(num_envs=n, num_steps=8)
    t0 = time.perf_counter()
    compiled, args, config, compile_s = _compiled("ppo", "brax/inverted_pendulum", 1,
                                                  settings)
    t1 = time.perf_counter()
    _, metrics = jax.block_until_ready(compiled(*args))
    run_s = time.perf_counter() - t1
    step, ret = np.asarray(metrics["step"]), np.asarray(metrics["eval_return"])
    hit = np.nonzero(ret >= 950)[0]
    # The program is one scan, so the time to a curve point is interpolated at the
    # measured (constant) throughput: compile + run_s * step / total.
    to_950 = compile_s + run_s * step[hit[0]] / step[-1] if hit.size else None
    rows.append({"num_envs": config.num_envs, "num_steps": config.num_steps,
                 "compile_s": compile_s, "run_s": run_s,
                 "env_steps_per_s": step[-1] / run_s,
                 "steps_to_950": int(step[hit[0]]) if hit.size else None,
                 "seconds_to_950": to_950, "final_eval_return": float(ret[-1]),
                 "curve": {"step": step.tolist(), "eval_return": ret.tolist()},
                 "total_s": time.perf_counter() - t0})
    print(f"  ppo inverted_pendulum N={config.num_envs}: to 950 in "
          f"{to_950 if to_950 is None else round(to_950, 1)} s", flush=True)
  return rows


# (algo, budget target in env steps): the Pendulum targets, each with its
# documented defaults (jaxrl.deep.sac / td3 defaults("gymnax/Pendulum-v1")).
OFFPOLICY_PENDULUM = (("sac", 20_000), ("td3", 30_000))
PENDULUM_THRESHOLD = -200.0


def offpolicy_pendulum(seeds: int) -> list[dict]:
  """SAC and TD3 on gymnax/Pendulum-v1 with their defaults, `seeds` seeds in one
  vmapped program: each seed's final evaluation (`evaluate(10)`, the deterministic
  policy), the first curve point at >= -200, and wall time with compile."""
  rows = []
  for algo, target_steps in OFFPOLICY_PENDULUM:
    compiled.clear()
    t0 = time.perf_counter()
    res = jaxrl.train(algo, "gymnax/Pendulum-v1", seed=0, num_seeds=seeds)
    wall = time.perf_counter() - t0
    final = np.ravel(res.evaluate(10))
    steps = np.atleast_2d(res.metrics["step"])
    ret = np.atleast_2d(res.metrics["eval_return"])
    first = [int(st[np.argmax(r >= PENDULUM_THRESHOLD)]) if (r >= PENDULUM_THRESHOLD).any()
             else None for st, r in zip(steps, ret)]
    ok = sum(f >= PENDULUM_THRESHOLD for f in final)
    rows.append({"algo": algo, "seeds": seeds, "total_steps": int(steps[0, -1]),
                 "final evaluate(10) per seed": [round(float(f), 1) for f in final],
                 "seeds >= -200 at the end": f"{ok}/{seeds}",
                 "first point >= -200 (steps)": first,
                 "target": f">= -200 within {target_steps:,} steps, 5 of 5 seeds",
                 "wall s (compile included)": round(wall, 1)})
    print(f"  {algo} on Pendulum-v1: finals {rows[-1]['final evaluate(10) per seed']} "
          f"({wall:.0f} s)", flush=True)
  return rows


def curves(quick: bool) -> dict:
  runs = {"gymnax/CartPole-v1": ["ppo", "a2c", "reinforce", "dqn"],
          "brax/inverted_pendulum": ["ppo", "a2c", "reinforce"]}
  if quick:  # every Brax compile costs 20-50 s here
    runs = {"gymnax/CartPole-v1": ["ppo", "dqn"]}
  # Brax: every learner with its documented Brax defaults and budget (None).
  budgets = {"gymnax/CartPole-v1": {"ppo": 500_000, "a2c": 500_000, "reinforce": 500_000,
                                    "dqn": 500_000},
             "brax/inverted_pendulum": {"ppo": 400_000, "a2c": None, "reinforce": None}}
  out = {}
  for env_name, algos in runs.items():
    for algo in algos:
      steps = budgets[env_name][algo]
      steps = steps // (8 if quick else 1) if steps else None
      t0 = time.perf_counter()
      res = jaxrl.train(algo, env_name, seed=0, total_steps=steps)
      out[f"{env_name}:{algo}"] = {"step": res.metrics["step"].tolist(),
                                   "eval_return": res.metrics["eval_return"].tolist(),
                                   "seconds": time.perf_counter() - t0}
      print(f"  {algo} on {env_name}: final eval {res.metrics['eval_return'][-1]:.1f} "
            f"({out[f'{env_name}:{algo}']['seconds']:.0f} s)", flush=True)
  return out


def run(quick: bool = False, out: str = ".") -> dict:
  res = {"ppo_cartpole": ppo_cartpole(2 if quick else 3, 131_072 if quick else None,
                                      32_768 if quick else None)}
  # --quick: one seed, a short run (the 16-seed first call alone is ~1 min here).
  res["ppo_cartpole_repeated"] = ppo_cartpole_repeated(
      2 if quick else 3, 32_768 if quick else None, (1,) if quick else (1, 16))
  res["ppo_gradient_floor"] = ppo_gradient_floor(2 if quick else 3,
                                                 (1,) if quick else (1, 16))
  # One Brax PPO compile costs ~50 s here: full mode only.
  res["brax_ppo"] = [] if quick else brax_time_to_950([None, 2048], 2_000_000)
  res["throughput"] = throughput(2 if quick else 3, quick)
  # 1 seed only: 16 seeds of DQN take ~150 s per call here (the compiled-program
  # row above has them), and this view's two variants x 4 calls would add ~20 min.
  res["dqn_cartpole_repeated"] = repeated_call(
      "dqn", {"total_steps": 500_000}, 2 if quick else 3, 50_000 if quick else None, (1,))
  res["recurrent_cost"] = recurrent_cost(2 if quick else 3, quick,
                                         (1,) if quick else (1, 16))
  res["dqn_gradient_floor"] = dqn_gradient_floor(2 if quick else 3,
                                                 steps=100 if quick else 400)
  res["offpolicy_pendulum"] = offpolicy_pendulum(2 if quick else 5)
  res["curves"] = curves(quick)
  res["plot"] = plot_curves(res["curves"], os.path.join(out, "learning_curves.png"))
  return res


def add_recurrent_cost(path: str, reps: int = 2) -> dict:
  """`python -m benchmarks.learners --add recurrent_cost DIR/learners.json`: the
  recurrent-cost rows measured now into a finished suite file (a full run takes
  ~1 hour here), with their own machine, date and commit."""
  with open(path, encoding="utf-8") as f:
    res = json.load(f)
  res["recurrent_cost"] = recurrent_cost(reps, quick=False)
  res["recurrent_cost_run"] = {
      "machine": common.machine(), **common.git_commit(),
      "date": datetime.datetime.now().isoformat(timespec="seconds")}
  common.write_json(path, res)
  return res


def _add(rows: str, path: str) -> None:
  checks.one_of(rows, "--add", ("recurrent_cost",))
  add_recurrent_cost(path)


def main() -> None:
  common.main("learners", __doc__, run, report, commands={
      "--add": (("ROWS", "FILE"), "measure ROWS (recurrent_cost) into a finished "
                "learners.json", _add)})


if __name__ == "__main__":
  main()
