"""Sweep suite: K configs in one vmapped sweep against K sequential runs.

    python -m benchmarks.sweeps [--quick] [--out DIR]

PPO on gymnax/CartPole-v1 (PureJaxRL's settings, fewer steps), K learning rates
log-spaced in [1e-4, 1e-2], one seed each. Baseline: K sequential `jaxrl.train`
calls, as a user's Python loop would make them (each compiles its own program).
Both: total wall time, compile included, persistent compilation cache off.
Target: the sweep of 16 at least 3x faster than 16 sequential runs. Also a plot
of sweep wall time against K.

Schedulers (issue 18): on the same space (16 members = 16 configs x 1 seed), the
grid (16 log-spaced lrs), random search (16 log-uniform draws), PBT (starting from
the grid; also at half the budget per member) and successive halving (eta 2; with
`--methods ...,halving_latest`, also halving whose rungs rank on the latest point
alone), R repetitions with different seeds. Per method: the best member's final evaluation
return (median and IQM over repetitions with bootstrap 95% CIs), wall time
(compile included), the sweep's run time (compile excluded) and env steps. The
suite runs the CartPole race (lr in [1e-4, 1e-2]); the Brax pendulum race (lr in
[1e-4, 1e-3], 32 envs per member) runs alone as a part, and the suite's report
merges every part it finds in --out:

    python -m benchmarks.sweeps --race pendulum --steps 65536 --reps 5 --out DIR
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

from benchmarks import common

ENV = "gymnax/CartPole-v1"


def _lrs(k: int, low: float = 1e-4, high: float = 1e-2) -> list:
  return [float(x) for x in np.geomspace(low, high, k)] if k > 1 else [2.5e-4]


def sweep_vs_sequential(ks, total_steps: int, sequential_max: int) -> list[dict]:
  import jax
  import jaxrl
  jax.config.update("jax_compilation_cache_dir", None)
  settings = {"total_steps": total_steps, "num_evals": 2, "eval_episodes": 2}
  rows = []
  for k in ks:
    t0 = time.perf_counter()
    res = jaxrl.sweep("ppo", ENV, {"lr": _lrs(k)}, seeds=1, progress=False,
                      compile_cache=None, **settings)
    sweep_s = time.perf_counter() - t0
    row = {"K": k, "sweep_s": sweep_s, "sweep_compile_s": res.compile_s,
           "sweep_run_s": res.run_s, "runs": k,
           "steps_per_s": k * float(np.nanmax(res.steps)) / res.run_s}
    if k <= sequential_max:
      t0 = time.perf_counter()
      for lr in _lrs(k):
        jaxrl.train("ppo", ENV, seed=0, lr=lr, **settings)
      row["sequential_s"] = time.perf_counter() - t0
      row["speedup"] = row["sequential_s"] / sweep_s
    rows.append(row)
  return rows


def plot(rows: list[dict], path: str) -> str:
  fig, ax = common.pyplot().subplots(figsize=(6, 4))
  ks = [r["K"] for r in rows]
  ax.plot(ks, [r["sweep_s"] for r in rows], "o-", label="one vmapped sweep (total)")
  ax.plot(ks, [r["sweep_compile_s"] for r in rows], "o:", label="  of which compile")
  seq = [r for r in rows if "sequential_s" in r]
  meas = [r for r in seq if not r.get("sequential_estimated")]
  ax.plot([r["K"] for r in meas], [r["sequential_s"] for r in meas], "s-",
          label="K sequential jaxrl.train")
  est = [r for r in seq if r.get("sequential_estimated")]
  if est:
    ax.plot([r["K"] for r in meas[-1:] + est], [r["sequential_s"] for r in meas[-1:] + est],
            "s:", color="C2", label="  estimated (--quick)")
  ax.set_xscale("log", base=2)
  ax.set_yscale("log")
  ax.set_xlabel("K configs")
  ax.set_ylabel("wall time, s (compile included)")
  ax.set_title(f"PPO {ENV}: sweep vs sequential")
  ax.legend(fontsize=8)
  return common.save_plot(fig, path)


METHODS = ("grid", "random", "pbt", "pbt_half", "halving", "halving_latest")
# The suite's race: halving_latest (rungs ranked on the single latest point, the
# rule before rank_by="mean") runs when asked for by --methods.
RACE_METHODS = METHODS[:5]


# The races: PPO's space of learning rates on an env; `settings` beside the
# learner's defaults. CartPole saturates (the grid's best reaches 500 within 8k env
# steps per member), so the Brax pendulum race narrows lr to [1e-4, 1e-3], where a
# 16-lr grid at 64k steps per member has 1 to 3 members at the 1,000 maximum.
RACES = {
    "cartpole": {"env": ENV, "lr": (1e-4, 1e-2), "settings": {"eval_episodes": 8},
                 "max_return": 500.0},
    "pendulum": {"env": "brax/inverted_pendulum", "lr": (1e-4, 1e-3),
                 "settings": {"num_envs": 32, "eval_episodes": 4}, "max_return": 1000.0},
}


def schedulers_race(total_steps: int, reps: int, members: int = 16,
                    race: str = "cartpole", methods=RACE_METHODS) -> list[dict]:
  """One row per (method, repetition): best final return, wall time (compile
  included), the sweep's own compile and run seconds, env steps."""
  import jax
  import jaxrl
  jax.config.update("jax_compilation_cache_dir", None)
  spec = RACES[race]
  low, high = spec["lr"]
  base = {"num_evals": 8, "progress": False, "compile_cache": None, **spec["settings"]}
  grid = {"lr": _lrs(members, low, high)}
  rows = []
  for rep in range(reps):
    seeds = [100 * rep]
    runs = {
        "grid": dict(space=grid, total_steps=total_steps),
        "random": dict(space={"lr": jaxrl.LogUniform(low, high)},
                       num_samples=members, sample_seed=rep, total_steps=total_steps),
        "pbt": dict(space=grid, total_steps=total_steps,
                    scheduler=jaxrl.PBT(ready_every=2, seed=rep)),
        "pbt_half": dict(space=grid, total_steps=total_steps // 2,
                         scheduler=jaxrl.PBT(ready_every=2, seed=rep)),
        "halving": dict(space=grid, total_steps=total_steps,
                        scheduler=jaxrl.Halving(ready_every=1, eta=2)),
        "halving_latest": dict(space=grid, total_steps=total_steps,
                               scheduler=jaxrl.Halving(ready_every=1, eta=2,
                                                       rank_by="latest")),
    }
    for method in methods:
      jaxrl.runtime.compiled.clear()   # compile included in every wall time
      t0 = time.perf_counter()
      res = jaxrl.sweep("ppo", spec["env"], seeds=seeds, **base, **runs[method])
      wall = time.perf_counter() - t0
      finals = res.metrics["eval_return"][:, 0, -1]
      if method.startswith("halving"):   # the survivor, not a config stopped early
        best = res.ranking[0]["mean"]
        steps = res.scheduler["env_steps"]
      else:
        best = float(np.nanmax(finals))
        steps = int(np.nansum(res.metrics["step"][:, :, -1]))
      rows.append({"method": method, "rep": rep, "best_return": best, "wall_s": wall,
                   "compile_s": res.compile_s, "run_s": res.run_s,
                   "env_steps": steps})
  return rows


def summarise_race(rows: list[dict]) -> list[dict]:
  from jaxrl.sweeps import summary as summ
  out = []
  for m in METHODS:
    mine = [r for r in rows if r["method"] == m]
    if not mine:
      continue
    agg = summ.aggregate([r["best_return"] for r in mine])
    out.append({"method": m, "reps": len(mine), "median": agg["median"],
                "median_ci": agg["median_ci"], "iqm": agg["iqm"], "iqm_ci": agg["iqm_ci"],
                "wall_s": float(np.median([r["wall_s"] for r in mine])),
                "run_s": float(np.median([r.get("run_s", np.nan) for r in mine])),
                "env_steps": int(np.median([r["env_steps"] for r in mine]))})
  return out


def run(quick: bool = False, out: str = ".") -> dict:
  ks = (4, 16) if quick else (1, 4, 16, 64)
  steps = 32_768 if quick else 131_072
  rows = sweep_vs_sequential(ks, steps, sequential_max=4 if quick else 64)
  if quick:  # 16 sequential compiles alone take ~100 s here: scale the measured K=4
    seq4 = next(r["sequential_s"] for r in rows if r["K"] == 4)
    for r in rows:
      if "sequential_s" not in r:
        r["sequential_s"] = seq4 * r["K"] / 4
        r["speedup"] = r["sequential_s"] / r["sweep_s"]
        r["sequential_estimated"] = True
  race_steps, reps = (16_384, 1) if quick else (32_768, 5)
  race = schedulers_race(race_steps, reps)
  return {"rows": rows, "total_steps": steps,
          "plot": plot(rows, os.path.join(out, "sweep_time.png")),
          "target": "sweep of 16 >= 3x faster than 16 sequential runs",
          "repetitions": 1,
          "schedulers": {"rows": race, "summary": summarise_race(race),
                         "total_steps": race_steps, "repetitions": reps},
          "race_parts": race_parts(out)}


def race_parts(out: str) -> list:
  """The races run alone as parts (`--race`, race_<race>_<steps>.json in `out`),
  merged into the suite's report."""
  import glob  # pylint: disable=import-outside-toplevel
  import json  # pylint: disable=import-outside-toplevel
  parts = []
  for path in sorted(glob.glob(os.path.join(out, "race_*_*.json"))):
    with open(path, encoding="utf-8") as f:
      part = json.load(f)
    if part.get("suite") == "sweeps-race" and part.get("race") in RACES:
      parts.append({**part, "path": path})
  return parts


def report(res: dict) -> str:
  rows = [{**r, "sequential_s": r.get("sequential_s", "-"), "speedup": r.get("speedup", "-")}
          for r in res["rows"]]
  lines = [f"### Sweeps: PPO on {ENV}, K configs x 1 seed, {res['total_steps']} steps "
           "per run (one repetition each: wall times of whole programs, compile included)",
           "", common.table(rows, ["K", "sweep_s", "sweep_compile_s", "sweep_run_s",
                                   "steps_per_s", "sequential_s", "speedup"]), ""]
  r16 = next((r for r in res["rows"] if r["K"] == 16 and "speedup" in r), None)
  if r16:
    ok = "met" if r16["speedup"] >= 3 else "NOT met"
    est = (" (sequential time *estimated* as 4 x the measured K=4 loop: --quick skips "
           "16 sequential compiles)" if r16.get("sequential_estimated") else "")
    lines.append(f"Target (sweep of 16 >= 3x faster than 16 sequential runs): "
                 f"{r16['speedup']:.2f}x, {ok}{est}.")
  lines.append(f"Plot: {res['plot']}")
  race = res.get("schedulers")
  if race:
    lines += [""] + race_lines(race)
  for part in res.get("race_parts", []):
    lines += ["", f"(run alone: {part['path']}, {part['wall_s'] / 60:.0f} min)"] + \
        race_lines(part)
  return "\n".join(lines)


def race_lines(race: dict) -> list:
  """The schedulers race's table and goals (`race`: as `run` or `race_main` wrote it)."""
  spec = RACES[race.get("race", "cartpole")]
  lines = [f"### Schedulers: PPO on {spec['env']}, 16 members (lr in "
           f"[{spec['lr'][0]:g}, {spec['lr'][1]:g}]), {race['total_steps']} env steps "
           f"per member (pbt_half: half), {race['repetitions']} repetitions", "",
           "wall_s: the whole sweep call, compile included (median); run_s: the "
           "sweep's programs running, compile excluded (the in-process cache shares "
           "a compile between sweeps of one static setting).", "",
           common.table([{**r, "median_ci": _ci(r["median_ci"]),
                          "iqm_ci": _ci(r["iqm_ci"])} for r in race["summary"]],
                        ["method", "reps", "median", "median_ci", "iqm", "iqm_ci",
                         "wall_s", "run_s", "env_steps"]), ""]
  by = {r["method"]: r for r in race["summary"]}
  if "grid" in by and "pbt_half" in by:
    g, p = by["grid"], by["pbt_half"]
    for col in ("wall_s", "run_s"):
      if p.get(col) is None or not np.isfinite(p[col]):
        continue
      ok = p["median"] >= g["median"] and p[col] <= g[col] / 2
      lines.append(f"Goal (PBT's best >= the grid's best at <= half the grid's "
                   f"{col}): PBT at half budget {p['median']:.4g} in {p[col]:.1f} s vs "
                   f"grid {g['median']:.4g} in {g[col]:.1f} s: "
                   f"{'met' if ok else 'NOT met'}.")
  if "grid" in by:
    lines += compile_floor_lines(spec, by["grid"], race.get("rows", []))
  if "grid" in by and "halving" in by:
    saved = 1 - by["halving"]["env_steps"] / by["grid"]["env_steps"]
    lines.append(f"Halving used {100 * saved:.0f}% fewer env steps than the grid "
                 f"(goal >= 40%), best {by['halving']['median']:.4g} vs "
                 f"{by['grid']['median']:.4g}; wall {by['halving']['wall_s']:.1f} s vs "
                 f"{by['grid']['wall_s']:.1f} s.")
  return lines


def compile_floor_lines(spec: dict, grid: dict, rows: list) -> list:
  """Whether PBT's compile alone rules out its wall-time goal. PBT's sweep takes
  at least its compile; the goal wants it within half the wall time of a grid that
  reaches PBT's return. Where this grid's best already reaches the env's maximum,
  it reaches every return PBT can, so the cheapest such grid takes no longer than
  it: a compile at or past half its wall time puts the goal out of reach on this
  task and machine, at any PBT budget. `grid`: the grid's summary row; `rows`:
  the race's rows, whose compile seconds give PBT's (the median per PBT method,
  the smaller of pbt and pbt_half)."""
  compiles = [float(np.median(c)) for c in (
      [r["compile_s"] for r in rows if r["method"] == m and "compile_s" in r]
      for m in ("pbt", "pbt_half")) if c]
  if not compiles:
    return []
  c, half = min(compiles), grid["wall_s"] / 2
  head = (f"Compile floor: PBT's sweep compiles for {c:.1f} s (median) before its "
          f"first step; half the grid's wall time is {half:.1f} s")
  if c < half:
    return [head + ": compile alone does not rule the wall-time goal out here."]
  if grid["median"] >= spec["max_return"]:
    return [head + f". This grid's best reaches the maximum return "
            f"{spec['max_return']:g}, so a grid reaching any return PBT reaches takes "
            f"at most {grid['wall_s']:.1f} s: the wall-time goal is out of reach on "
            "this task on this machine, at any PBT budget."]
  return [head + ": PBT at any budget takes more than half of this grid's wall time."]


def race_main(argv: list) -> None:
  """`python -m benchmarks.sweeps --race pendulum --steps 65536 --reps 5 --out DIR`:
  one race alone (a part that fits a session), written to
  DIR/race_<race>_<steps>.json and .md."""
  import argparse  # pylint: disable=import-outside-toplevel
  p = argparse.ArgumentParser(description="one schedulers race")
  p.add_argument("--race", choices=sorted(RACES), required=True)
  p.add_argument("--steps", type=int, required=True, help="env steps per member")
  p.add_argument("--reps", type=int, default=5)
  p.add_argument("--methods", default=",".join(RACE_METHODS))
  p.add_argument("--out", default=os.path.join("benchmarks", "results", "latest"))
  a = p.parse_args(argv)
  methods = [m for m in a.methods.split(",") if m]
  unknown = [m for m in methods if m not in METHODS]
  if unknown:
    p.error(f"unknown methods {unknown}; known: {', '.join(METHODS)}")
  t0 = time.perf_counter()
  rows = schedulers_race(a.steps, a.reps, race=a.race, methods=methods)
  res = {"suite": "sweeps-race", "race": a.race, "machine": common.machine(),
         "total_steps": a.steps, "repetitions": a.reps, "rows": rows,
         "summary": summarise_race(rows), "wall_s": time.perf_counter() - t0}
  stem = os.path.join(a.out, f"race_{a.race}_{a.steps}")
  print("wrote", common.write_json(stem + ".json", res))
  text = "\n".join(race_lines(res)) + "\n"
  with open(stem + ".md", "w", encoding="utf-8") as f:
    f.write(text)
  print(text)


def _ci(ci) -> str:
  return "-" if ci[0] is None else f"[{ci[0]:.4g}, {ci[1]:.4g}]"


def main() -> None:
  if "--race" in sys.argv[1:]:
    race_main(sys.argv[1:])
    return
  common.main("sweeps", __doc__, run, report)


if __name__ == "__main__":
  main()
