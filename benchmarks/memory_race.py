"""Recurrent PPO against PureJaxRL's ppo_rnn.py at its own settings (issue 39).

    python -m benchmarks.memory_race SNAPSHOT --site DIR [--seeds 3] [--reps 2]
        [--out DIR]

SNAPSHOT and --site as for benchmarks/reference/run_purejaxrl.py (PureJaxRL needs
gymnax before 1.0 and distrax, installed apart: each of its runs is a subprocess
of that script). One invocation, the sides interleaved seed by seed (PureJaxRL's
seed 0, jaxrl's seed 0, PureJaxRL's seed 1, ...); for each, the same protocol:

- the compiled training program, compile timed apart, then the median of --reps
  runs; env steps/s = the run's env steps / that median;
- the final policy scored deterministically (greedy on the logits, the GRU
  carried from zeros) over 16 fresh episodes of CartPole-v1.

jaxrl runs PPO with `core="gru"` on gymnax/CartPole-v1 (ppo_rnn.py's env, every
observation seen), its settings mapped one to one from ppo_rnn.py's ``__main__``
(`SETTINGS`). jaxrl's timed program also holds its final evaluation (16 episodes);
PureJaxRL's does not (scored after, apart): a cost on jaxrl's side only.

What does not map: PureJaxRL's heads start from orthogonal(2) kernels, jaxrl's
MLP heads from orthogonal(sqrt 2) (the last layers alike: 0.01 and 1.0).

Targets: jaxrl's evaluate(16) at least PureJaxRL's on every seed (both at 500, the
maximum, meets it), and its env steps/s at least 1.2x PureJaxRL's (medians over
seeds). Writes memory_race.json; `benchmarks.memory`'s report shows it when the
file is in its --out folder.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

import numpy as np

from benchmarks import common

EPISODES = 16
# ppo_rnn.py's __main__ config (benchmarks/reference/run_purejaxrl.py RNN_CONFIG),
# in jaxrl's names.
SETTINGS = dict(num_envs=4, num_steps=128, total_steps=500_000, update_epochs=4,
                num_minibatches=4, lr=2.5e-4, anneal_lr=True, gamma=0.99,
                gae_lambda=0.95, clip_eps=0.2, ent_coef=0.01, vf_coef=0.5,
                max_grad_norm=0.5, value_clipping=True, normalize_advantages=True,
                hidden=(128,), activation="relu", core="gru", core_size=128,
                head_hidden=(128,), normalize_obs=False,
                num_evals=1, eval_episodes=EPISODES)
SCRIPT = os.path.join(os.path.dirname(__file__), "reference", "run_purejaxrl.py")


def purejaxrl(snapshot: str, site: str, seed: int, reps: int) -> dict:
  """One PureJaxRL ppo_rnn.py seed in a fresh process: compiled-program figures
  and its deterministic evaluate(16)."""
  with tempfile.TemporaryDirectory() as tmp:
    path = os.path.join(tmp, "pjr.json")
    cmd = [sys.executable, SCRIPT, snapshot, "--algo", "ppo_rnn", "--site", site,
           "--seeds", "1", "--reps", str(reps), "--seed", str(seed),
           "--views", "compiled_program", "--evaluate", str(EPISODES), "--out", path]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=1800)
    if proc.returncode:
      raise SystemExit(f"PureJaxRL's run failed:\n{proc.stderr[-3000:]}")
    with open(path) as f:
      res = json.load(f)
  r = res["compiled_program"]["seeds_1"]
  return {"side": "purejaxrl", "seed": seed, "compile_s": r["compile_s"],
          "median_s": r["median_s"], "min_s": r["min_s"], "max_s": r["max_s"],
          "env_steps": r["env_steps"], "env_steps_per_s": r["env_steps_per_s"],
          "evaluate": r["evaluate"], "final_train_return": r["final_train_return"],
          "commit": res["purejaxrl_commit"], "imported_versions": res["imported_versions"]}


def jaxrl_side(seed: int, reps: int) -> dict:
  """One jaxrl seed: its training program compiled apart, the median of `reps`
  runs, and the program's own final evaluation (deterministic, 16 episodes)."""
  import jax  # pylint: disable=import-outside-toplevel
  from jaxrl import algorithms  # pylint: disable=import-outside-toplevel
  spec = algorithms.ALGORITHMS["ppo"]
  _, env, params = algorithms.resolve_env("gymnax/CartPole-v1", None)
  config, hp = algorithms.split_settings(spec, {**spec.defaults("gymnax/CartPole-v1"),
                                               **SETTINGS})
  spec.validate(config, hp, env, params)
  prog = jax.jit(spec.make_train(config, env, params))
  args = (jax.random.PRNGKey(seed), algorithms.as_leaves(hp))
  compiled, compile_s = common.compile_timed(prog, *args)
  t = common.timeit(lambda: compiled(*args), reps=reps)
  _, metrics = compiled(*args)
  steps = int(np.max(np.asarray(metrics["step"])))
  return {"side": "jaxrl", "seed": seed, "compile_s": compile_s,
          "median_s": t["median_s"], "min_s": t["min_s"], "max_s": t["max_s"],
          "env_steps": steps, "env_steps_per_s": steps / t["median_s"],
          "evaluate": float(np.asarray(metrics["eval_return"])[-1]),
          "final_train_return": float(np.asarray(metrics["train_return"])[-1])}


def summary(rows: list[dict]) -> dict:
  side = lambda s: [r for r in rows if r["side"] == s]
  ours, theirs = side("jaxrl"), side("purejaxrl")
  med = lambda rs, k: statistics.median(r[k] for r in rs)
  ratio = med(ours, "env_steps_per_s") / med(theirs, "env_steps_per_s")
  by_seed = {r["seed"]: r["evaluate"] for r in theirs}
  returns_ok = all(r["evaluate"] >= by_seed[r["seed"]] or r["evaluate"] >= 500.0
                   for r in ours)
  return {"throughput_ratio": ratio, "throughput_target": ">= 1.2x",
          "throughput_met": ratio >= 1.2, "returns_met": returns_ok,
          "returns_target": "jaxrl's evaluate(16) >= PureJaxRL's, every seed"}


def report(res: dict) -> str:
  rows = [{**r, "evaluate(16)": r["evaluate"], "env steps/s": r["env_steps_per_s"],
           "run s (median)": r["median_s"], "compile s": r["compile_s"],
           "train return": r["final_train_return"]} for r in res["rows"]]
  s = res["summary"]
  lines = [f"### Recurrent PPO against PureJaxRL's ppo_rnn.py (commit "
           f"{res['purejaxrl_commit'][:10]}), its settings, CartPole-v1, "
           f"{res['seeds']} seeds a side interleaved, median of {res['reps']} runs "
           "each (compile apart)",
           common.table(rows, ["side", "seed", "evaluate(16)", "env steps/s",
                               "run s (median)", "compile s", "train return"]),
           "",
           "train return: each side's own training figure, not one protocol (PureJaxRL: "
           "the episodes that ended in its last update; jaxrl: every episode of the "
           "run, its one learning-curve chunk); evaluate(16) is the compared return.",
           "",
           f"env steps/s, jaxrl / PureJaxRL (medians): {s['throughput_ratio']:.2f}x "
           f"(target {s['throughput_target']}: {'met' if s['throughput_met'] else 'MISSED'}); "
           f"returns ({s['returns_target']}): "
           f"{'met' if s['returns_met'] else 'MISSED'}."]
  return "\n".join(lines)


def main(argv=None) -> dict:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("snapshot", help="PureJaxRL checkout or bare git directory")
  p.add_argument("--site", required=True, help="folder with PureJaxRL's own "
                 "dependencies (see benchmarks/reference/run_purejaxrl.py)")
  p.add_argument("--seeds", type=int, default=3)
  p.add_argument("--reps", type=int, default=2)
  p.add_argument("--out", default=os.path.join("benchmarks", "results", "latest"))
  args = p.parse_args(argv)
  if args.seeds < 3 or args.reps < 1:
    p.error(f"--seeds must be at least 3 (got {args.seeds}) and --reps at least 1 "
            f"(got {args.reps})")
  rows = []
  for seed in range(args.seeds):
    rows.append(purejaxrl(args.snapshot, os.path.abspath(args.site), seed, args.reps))
    print(f"  purejaxrl seed {seed}: {rows[-1]['env_steps_per_s']:,.0f} steps/s, "
          f"evaluate {rows[-1]['evaluate']:.1f}", flush=True)
    rows.append(jaxrl_side(seed, args.reps))
    print(f"  jaxrl seed {seed}: {rows[-1]['env_steps_per_s']:,.0f} steps/s, "
          f"evaluate {rows[-1]['evaluate']:.1f}", flush=True)
  res = {"suite": "memory-race", "machine": common.machine(), "seeds": args.seeds,
         "reps": args.reps, "settings": {k: list(v) if isinstance(v, tuple) else v
                                         for k, v in SETTINGS.items()},
         "purejaxrl_commit": rows[0]["commit"], "rows": rows, "summary": summary(rows)}
  print(report(res))
  print("wrote", common.write_json(os.path.join(args.out, "memory_race.json"), res))
  return res


if __name__ == "__main__":
  main()
