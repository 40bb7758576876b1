"""Memory suite (issue 39): recurrent PPO on partially observed tasks.

    python -m benchmarks.memory [--quick] [--out DIR]

Every task runs its seeds vmapped in one `jaxrl.train` call; each seed's final
policy is scored with `evaluate(16)` (deterministic, fresh episodes), apart from
training. Settings are fixed here, the same for both sides of a comparison:

- masked-velocity CartPole (`gymnax/CartPole-v1-masked`: x and theta only):
  recurrent PPO (GRU) at RL Zoo's CartPoleNoVel set (RNN_CARTPOLE) against PPO
  feed-forward: the same budget and settings, the feed-forward net's two 64-wide
  layers in place of the recurrent one's 64-wide torso, GRU and 64-wide heads.
  Target: recurrent >= 475 on every seed, feed-forward < 200 on every seed.
- MemoryChain (gymnax bsuite, memory length 16: the context bit is seen at the
  first step only; +1 for recalling it at the end, -1 else): recurrent PPO.
  Target: solved on every seed (evaluate return 1.0).
- masked-velocity Brax inverted_pendulum (positions only): recurrent PPO.
  Target: >= 900 on every seed.
- cost: recurrent PPO's env steps/s beside feed-forward PPO's on masked CartPole
  (measured in the runs above between the first and the last learning-curve
  point, so compile is excluded).

Where a target is missed the report says so with the figures. Quick mode: masked
CartPole only, 2 seeds, a tenth of the budget (a first look, not the targets).
"""

from __future__ import annotations

import time

import numpy as np

from benchmarks import common

SEEDS = 5
EVAL_EPISODES = 16
# PureJaxRL's ppo_rnn settings (purejaxrl/ppo_rnn.py: 4 envs x 128 steps, 4 epochs x
# 4 minibatches, lr 2.5e-4 annealed, entropy 0.01, a 128-relu embedding, GRU 128,
# 128-relu heads), with 16 envs for throughput.
RNN = dict(num_envs=16, num_steps=128, update_epochs=4, num_minibatches=4,
           hidden=(128,), activation="relu", core="gru", core_size=128,
           head_hidden=(128,), lr=2.5e-4, ent_coef=0.01, gamma=0.99, gae_lambda=0.95,
           clip_eps=0.2, max_grad_norm=0.5, num_evals=10, eval_episodes=8)
FEED_FORWARD = {**{k: v for k, v in RNN.items()
                   if k not in ("core", "core_size", "head_hidden")},
                "hidden": (128, 128)}

# Masked CartPole: RL Zoo's RecurrentPPO set for CartPoleNoVel-v1
# (sb3/ppo_lstm-CartPoleNoVel-v1: 8 envs x 32 steps, one minibatch, 20 epochs, lr
# 1e-3 annealed, gamma 0.98, GAE lambda 0.8, no entropy, 64-wide relu layers,
# VecNormalize's observation and reward normalisation) with a GRU 64: on tuning
# seeds 10-12 it ended at 500 / 468 / 492 after 300k steps, where PureJaxRL's set
# above stayed at 33-47 after 1M (benchmarks/tuning/ppo_rnn_cartpole_masked.toml).
RNN_CARTPOLE = dict(num_envs=8, num_steps=32, update_epochs=20, num_minibatches=1,
                    hidden=(64,), activation="relu", core="gru", core_size=64,
                    head_hidden=(64,), normalize_obs=True, normalize_reward=True,
                    lr=1e-3, ent_coef=0.0, gamma=0.98, gae_lambda=0.8, clip_eps=0.2,
                    max_grad_norm=0.5, num_evals=10, eval_episodes=8)
FF_CARTPOLE = {**{k: v for k, v in RNN_CARTPOLE.items()
                  if k not in ("core", "core_size", "head_hidden")}, "hidden": (64, 64),
               "core": "none", "head_hidden": ()}   # the tuned default has a core

TASKS = {
    "cartpole_masked": dict(env="gymnax/CartPole-v1-masked", total_steps=1_000_000,
                            threshold=475.0, ff_below=200.0, settings=RNN_CARTPOLE,
                            ff_settings=FF_CARTPOLE),
    "memory_chain_16": dict(env="gymnax/MemoryChain-bsuite", total_steps=500_000,
                            threshold=1.0, memory_length=16),
    "inverted_pendulum_masked": dict(env="brax/inverted_pendulum-masked",
                                     total_steps=1_000_000, threshold=900.0,
                                     env_kwargs={"backend": "generalized"}),
}


def _env(task: dict):
  """The registry name, or an (env, params) pair where the task sets env params."""
  if "memory_length" not in task:
    return task["env"]
  import envs  # pylint: disable=import-outside-toplevel
  env, params = envs.make(task["env"])
  return env, params.replace(memory_length=task["memory_length"])


def train_task(name: str, settings: dict, seeds: int, total_steps: int) -> dict:
  """One vmapped run of `seeds` seeds: per-seed evaluate(16), train seconds (compile
  included) and eval seconds apart, env steps/s between the first and last points."""
  import jaxrl  # pylint: disable=import-outside-toplevel
  task = TASKS[name]
  kw = dict(settings, total_steps=total_steps, num_seeds=seeds, seed=0,
            env_kwargs=task.get("env_kwargs"))
  env = _env(task)
  stamps = []    # (wall time, env steps) at each learning-curve point, on the host
  t0 = time.perf_counter()
  res = jaxrl.train("ppo", env, callback=lambda c, m: stamps.append(
      (time.perf_counter(), int(np.max(m["step"])))), **kw)
  train_s = time.perf_counter() - t0
  t0 = time.perf_counter()
  finals = np.atleast_1d(res.evaluate(EVAL_EPISODES))
  eval_s = time.perf_counter() - t0
  steps = int(np.max(res.metrics["step"]))
  (ta, sa), (tb, sb) = stamps[0], stamps[-1]
  return {"task": name, "env": task["env"], "recurrent": res.recurrent, "seeds": seeds,
          "total_steps": steps, "finals": [float(x) for x in finals],
          "train_s": train_s, "eval_s": eval_s,
          # between the first and the last point: the program's steps alone
          "steps_per_s": (sb - sa) * seeds / (tb - ta) if tb > ta else None,
          "curve": np.asarray(res.metrics["eval_return"]).tolist()}


def _race(out: str):
  """The PureJaxRL ppo_rnn race (`benchmarks.memory_race`), run apart into `out`."""
  import json  # pylint: disable=import-outside-toplevel
  import os  # pylint: disable=import-outside-toplevel
  path = os.path.join(out, "memory_race.json")
  if not os.path.exists(path):
    return None
  with open(path, encoding="utf-8") as f:
    return json.load(f)


def task_rows(name: str, seeds: int, total_steps: int) -> list:
  """A task's rows: its recurrent run, and its feed-forward one where it has one."""
  task = TASKS[name]
  rows = [train_task(name, task.get("settings", RNN), seeds, total_steps)]
  if "ff_settings" in task:
    rows.append(train_task(name, task["ff_settings"], seeds, total_steps))
  return rows


def run(quick: bool = False, out: str = ".") -> dict:
  seeds = 2 if quick else SEEDS
  share = 10 if quick else 1   # quick: a tenth of the budget (a first look)
  rows = []
  names = ["cartpole_masked"] if quick else list(TASKS)
  for name in names:
    rows += task_rows(name, seeds, TASKS[name]["total_steps"] // share)
  return {"rows": rows, "settings": {"recurrent": RNN, "feed_forward": FEED_FORWARD,
                                     "cartpole_masked": RNN_CARTPOLE,
                                     "cartpole_masked_feed_forward": FF_CARTPOLE},
          "tasks": TASKS, "eval_episodes": EVAL_EPISODES, "seeds": seeds,
          "race": _race(out)}


def _verdict(row: dict) -> str:
  task = TASKS[row["task"]]
  finals = row["finals"]
  if not row["recurrent"]:
    ok = all(f < task["ff_below"] for f in finals)
    return f"{'met' if ok else 'MISSED'} (feed-forward < {task['ff_below']:g} every seed)"
  ok = all(f >= task["threshold"] for f in finals)
  return f"{'met' if ok else 'MISSED'} (>= {task['threshold']:g} every seed)"


def report(res: dict) -> str:
  rows = [{"task": r["task"], "policy": "GRU" if r["recurrent"] else "feed-forward",
           "steps": f"{r['total_steps']:,}",
           "evaluate(16) per seed": " / ".join(f"{x:.1f}" for x in r["finals"]),
           "env steps/s": f"{r['steps_per_s'] or 0:,.0f}", "train s": f"{r['train_s']:.0f}",
           "target": _verdict(r)} for r in res["rows"]]
  cost = [r for r in res["rows"] if r["task"] == "cartpole_masked"]
  lines = ["Recurrent PPO (PureJaxRL's ppo_rnn settings, 16 envs; masked CartPole: RL "
           "Zoo's CartPoleNoVel set, 8 envs) on partially observed "
           f"tasks, {res['seeds']} seeds vmapped per run, each seed's final policy "
           f"scored with evaluate({res['eval_episodes']}).", "",
           common.table(rows, ["task", "policy", "steps", "evaluate(16) per seed",
                               "env steps/s", "train s", "target"])]
  if len(cost) == 2:
    rnn, ff = sorted(cost, key=lambda r: not r["recurrent"])
    lines += ["", f"Cost of the core on masked CartPole: {rnn['steps_per_s']:,.0f} env "
              f"steps/s recurrent against {ff['steps_per_s']:,.0f} feed-forward "
              f"({rnn['steps_per_s'] / ff['steps_per_s']:.2f}x), the same settings."]
  for name, r in (res.get("reruns") or {}).items():
    lines += ["", f"{name}'s rows were run again on {r['date']} (commit "
              f"{str(r.get('commit', '?'))[:10]}, `python -m benchmarks.memory --rerun "
              f"{name} memory.json`) with the settings above; the rows they replace are "
              "kept in memory.json under \"superseded\"."]
  if res.get("race"):
    from benchmarks import memory_race  # pylint: disable=import-outside-toplevel
    lines += ["", memory_race.report(res["race"]),
              f"(measured {res['race']['machine']['date']}, by `python -m "
              "benchmarks.memory_race`, apart from this suite's runs)"]
  else:
    lines += ["", "PureJaxRL's ppo_rnn race: not run (`python -m benchmarks.memory_race "
              "SNAPSHOT --site DIR --out <this folder>`, then this suite)."]
  return "\n".join(lines)


def rerun(name: str, path: str) -> dict:
  """`python -m benchmarks.memory --rerun TASK DIR/memory.json`: TASK's rows run again
  (its settings, SEEDS seeds, its budget) into a suite file, the rows they replace
  kept under "superseded", the rerun's machine, date and commit recorded."""
  import datetime  # pylint: disable=import-outside-toplevel
  import json  # pylint: disable=import-outside-toplevel
  with open(path, encoding="utf-8") as f:
    res = json.load(f)
  task = TASKS[name]
  rows = task_rows(name, SEEDS, task["total_steps"])
  res.setdefault("superseded", []).append(
      {"rows": [r for r in res["rows"] if r["task"] == name], "why": f"{name} rerun"})
  res["rows"] = rows + [r for r in res["rows"] if r["task"] != name]
  res["settings"].update({name: task.get("settings", RNN),
                          f"{name}_feed_forward": task.get("ff_settings")})
  res["tasks"] = TASKS
  res.setdefault("reruns", {})[name] = {
      "machine": common.machine(), **common.git_commit(),
      "date": datetime.datetime.now().isoformat(timespec="seconds")}
  common.write_json(path, res)
  return res


def main() -> None:
  common.main("memory", __doc__, run, report, commands={
      "--rerun": (("TASK", "FILE"), "run TASK's rows again into a finished memory.json",
                  rerun)})


if __name__ == "__main__":
  main()
