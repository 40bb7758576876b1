"""The DMC ladder (issue 37, section 2): jaxrl's PPO against MuJoCo Playground's own
training path on DM Control Suite tasks, under the robots race's rules
(`benchmarks.race`, `benchmarks.robots.run_rung`: sustained crossings, one
evaluation protocol for both trainers, 3 reporting seeds interleaved, the machine
recorded, a same-settings column).

    python -m benchmarks.dmc_race --fix-threshold TASK   # once per task, then commit
    python -m benchmarks.dmc_race --task TASK [--columns a,b] [--seeds N] [--out DIR]
    python -m benchmarks.dmc_race --readme               # README's thresholds and race

- **Playground's trainer, as its users run it:** `brax.training.agents.ppo.train` on
  the task wrapped by `mujoco_playground.wrapper.wrap_for_brax_training`, with
  `mujoco_playground.config.dm_control_suite_params.brax_ppo_config(task)`, its
  num_envs and batch_size divided by SCALE (one factor for every task: 2048 envs ->
  128 here). Built as jaxrl's env is (`envs.playground_env.load`, impl "jax" on CPU).
- **Thresholds:** the MuJoCo Playground paper (arXiv 2502.08844) shows its DM
  Control results as curves, with no per-task table (searched 2026-12-24), so each
  task's threshold comes from the issue's fallback: one run of Playground's trainer
  here on a tuning seed (THRESHOLD_SEED, below race.TUNING_SEED_LIMIT), 90% of its
  best evaluation in the capped run (whose last point is the trainer's first
  evaluation after the cap: AcrobotSwingup's best, 26.9, came 47 s past it, where
  the best before it was 17.5; the code's reading, the higher, stands). `--fix-threshold` writes it, with that run's
  curve, machine and commit, to `dmc_thresholds.json` beside this file; it must be
  committed before any jaxrl run on the task, and is never rewritten (a second
  --fix-threshold refuses, and a race refuses a task without one). A run that never
  scores above 0 (DMC's floor: rewards lie in [0, 1]) gives no threshold: the task is
  recorded as void and not raced (PendulumSwingup, 2026-12-25: 0.0 at all 10
  evaluations within the cap; Playground's config misses its PendulumSwingUp branch,
  so its trainer runs the suite's defaults there; BallInCup, the same day: 0.0 at all 6
  evaluations, its reward being sparse, 1 only while the ball is in the cup). The race also checks every
  threshold against the task's zero-action return before any trainer runs.
- **Caps** (CAP_S) are fixed here, with the thresholds' rule, before any run.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
from typing import Optional

from benchmarks import common, race, robots, robots_report, robots_trainers
from envs import checks

TASKS = ("CartpoleBalance", "CartpoleSwingup", "PendulumSwingup", "AcrobotSwingup",
         "ReacherEasy", "FingerSpin", "BallInCup", "PointMass")
# In the ladder only where their stepping allows a rung within an hour here
# (256 envs, idle machine: WalkerWalk 8.9k steps/s, CheetahRun 2.0k, HopperStand
# 1.4k: benchmarks.dmc measures them); not raced yet.
HEAVY = ("CheetahRun", "WalkerWalk", "HopperStand")
SCALE = 16
THRESHOLD_SHARE = 0.9
THRESHOLD_SEED = 0
CAP_S = {task: 900.0 for task in TASKS}     # fixed 2026-12-24, before any run
# Brax's num_evals in every run here (Playground's 10 over 60M steps leave one or two
# points inside a cap): more curve points, the same training.
BRAX_EVALS = 120
# The IQM target: return / DMC_MAX (DMC's rewards lie in [0, 1] over 1000
# steps) at equal wall time, fixed 2026-12-25 from the caps, before it was computed.
DMC_MAX = 1000.0
IQM_TIMES = (60.0, 120.0, 300.0, 900.0)
THRESHOLDS_FILE = os.path.join(os.path.dirname(os.path.abspath(__file__)),
                               "dmc_thresholds.json")
SOURCE = ("mujoco_playground.config.dm_control_suite_params.brax_ppo_config(task) "
          "(playground {version}); num_envs and batch_size / {scale}")
TAG = "_dmc"
README = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                      "README.md")
BEGIN, END = "<!-- dmc-thresholds:begin -->", "<!-- dmc-thresholds:end -->"
RACE_BEGIN, RACE_END = "<!-- dmc-race:begin -->", "<!-- dmc-race:end -->"
# The raced tasks' rung files the README's race block is generated from.
RACE_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "example",
                        "dmc-race")


def env_of(task: str) -> str:
  checks.one_of(task, "DMC ladder task", TASKS)
  return f"playground/{task}"


def playground_ppo_set(task: str, scale: int = SCALE) -> tuple[str, dict]:
  """(source, Brax PPO keyword arguments): Playground's tuned config for `task`,
  num_envs and batch_size divided by `scale` (num_minibatches, unroll_length and
  every other setting as Playground gives them)."""
  import importlib.metadata  # pylint: disable=import-outside-toplevel
  from mujoco_playground.config import dm_control_suite_params  # pylint: disable=import-outside-toplevel
  checks.int_at_least(scale, "scale", 1)
  cfg = dm_control_suite_params.brax_ppo_config(task).to_dict()
  for key in ("num_envs", "batch_size"):
    if cfg[key] % scale:
      raise ValueError(f"{key}={cfg[key]} of {task} does not divide by scale={scale}")
    cfg[key] //= scale
  return SOURCE.format(version=importlib.metadata.version("playground"), scale=scale), cfg


def read_thresholds(path: str = THRESHOLDS_FILE) -> dict:
  if not os.path.exists(path):
    return {}
  with open(path) as f:
    return json.load(f)


def threshold_of(task: str, path: str = THRESHOLDS_FILE) -> float:
  fixed = read_thresholds(path).get(task)
  if fixed is None:
    raise ValueError(f"no threshold is fixed for {task}: run `python -m "
                     f"benchmarks.dmc_race --fix-threshold {task}` and commit "
                     f"{os.path.basename(path)} before racing it")
  if fixed["threshold"] is None:
    raise ValueError(f"{task} has no threshold, and is not raced: {fixed['void']}")
  return float(fixed["threshold"])


def fix_threshold(task: str, path: str = THRESHOLDS_FILE, smoke: bool = False) -> dict:
  """One run of Playground's trainer on THRESHOLD_SEED to the task's cap; the
  threshold is THRESHOLD_SHARE of its best evaluation (the race's protocol)."""
  env = env_of(task)
  fixed = read_thresholds(path)
  if task in fixed:
    raise ValueError(f"{task}'s threshold is fixed ({fixed[task]['threshold']}, "
                     f"{fixed[task]['date']}) and is never rewritten")
  source, hyper = playground_ppo_set(task)
  hyper["num_evals"] = BRAX_EVALS
  source += f"; num_evals={BRAX_EVALS} (more curve points, same training)"
  if smoke:
    hyper = {**hyper, **robots.SMOKE_BRAX}
  evaluator = robots_trainers.Evaluator(env, {}, 2 if smoke else race.EVAL_EPISODES)
  run = robots_trainers.brax_run(env, None, THRESHOLD_SEED, hyper, CAP_S[task],
                                 evaluator, "ppo")
  best = max(run["curve"]["eval_return"])
  rec = {"threshold": THRESHOLD_SHARE * best if best > 0 else None, "best_eval": best,
         "rule": f"{THRESHOLD_SHARE:g} x the best evaluation of one run of "
                 f"Playground's trainer (seed {THRESHOLD_SEED}) within the cap",
         "cap_s": CAP_S[task], "source": source, "run": run,
         "machine": common.machine(), **common.git_commit(),
         "date": datetime.datetime.now().isoformat(timespec="seconds")}
  if rec["threshold"] is None:   # DMC rewards lie in [0, 1]: 0 is any policy's floor
    rec["void"] = (f"Playground's trainer scored {best:g} at best within the cap, so the "
                   "rule gives no threshold above doing nothing")
  if not smoke:
    common.write_json(path, {**fixed, task: rec})
  return rec


def readme_block(fixed: dict) -> str:
  """README's sentence on the fixed thresholds, from `dmc_thresholds.json`'s records
  (`fixed`), in the ladder's task order."""
  parts, void = [], []
  for task in TASKS:
    rec = fixed.get(task)
    if rec is None:
      continue
    if rec["threshold"] is None:
      void.append(f"{task} none ({rec['void'].split(' (')[0]}): not raced")
      continue
    curve = rec["run"]["curve"]["eval_return"]
    rising = ", its last evaluation" if (
        len(curve) > 1 and curve[-1] == rec["best_eval"] > curve[-2]) else ""
    parts.append(f"{task} {rec['threshold']:.1f} ({rec['best_eval']:.1f}{rising})")
  left = [t for t in TASKS if t not in fixed]
  text = ("Fixed so far (`benchmarks/dmc_thresholds.json`; Playground's best evaluation "
          "in brackets): " + (", ".join(parts) or "none"))
  text += "".join(f"; {v}" for v in void) + "."
  if left:
    text += " Not fixed yet: " + ", ".join(left) + "."
  return text


def race_files(folder: str = RACE_DIR) -> list:
  """The rung files under the race's rules in `folder`, in the ladder's task order."""
  out = []
  for task in TASKS:
    path = robots.rung_path(folder, env_of(task), TAG)
    if os.path.exists(path):
      with open(path) as f:
        rec = json.load(f)
      if "rules" in rec:
        out.append(rec)
  return out


def race_block(recs: list) -> str:
  """README's lines on the raced tasks (benchmarks.robots_report's, one per file)."""
  if not recs:
    return "No task raced yet."
  lines = [robots_report.readme_block(recs), ""]
  for rec in recs:
    lines.append(f"- {rec['env']}'s evaluation grids: " + "; ".join(
        _grid(who, rec["runs"][who]) for who in ("brax", "jaxrl") if rec["runs"].get(who))
        + ". A time to threshold is that of the first evaluation of the two that hold it.")
  return "\n".join(lines + [iqm_line(recs)])


def return_at_time(curve: dict, seconds: float) -> Optional[float]:
  """The return of the policy a run holds `seconds` training seconds in: its last
  evaluation at or before then (past its end, its final one); None before its first."""
  held = [r for r, t in zip(curve["eval_return"], curve["seconds"]) if t <= seconds]
  return held[-1] if held else None


def iqm_at_times(recs: list, times: tuple = IQM_TIMES) -> dict:
  """{trainer: [{"seconds", "n", "iqm", "iqm_ci", ...}, ...]}: per wall time T, the
  IQM over the raced tasks' seeds of return / 1000 (DMC's maximum) of the policy each
  run holds at T, with a percentile-bootstrap 95% CI (`jaxrl.sweeps.summary`); a run
  with no evaluation by T counts 0, DMC's floor (it has no policy to hand over)."""
  from jaxrl.sweeps import summary  # pylint: disable=import-outside-toplevel
  out = {}
  for who in ("jaxrl", "brax"):
    out[who] = []
    for t in times:
      vals = [(return_at_time(r["curve"], t) or 0.0) / DMC_MAX for rec in recs
              for r in rec["runs"].get(who, [])]
      out[who].append({"seconds": t, **summary.aggregate(vals)})
  return out


def iqm_line(recs: list, times: tuple = IQM_TIMES) -> str:
  """README's line on the IQM of normalised returns at equal wall time."""
  res = iqm_at_times(recs, times)
  fmt = lambda a: (f"{a['iqm']:.2f} [{a['iqm_ci'][0]:.2f}, {a['iqm_ci'][1]:.2f}]"
                   if a["iqm"] is not None else "-")
  parts = [f"{t:g} s: jaxrl {fmt(j)}, Brax {fmt(b)}"
           for t, j, b in zip(times, res["jaxrl"], res["brax"])]
  tasks = ", ".join(r["env"].split("/")[-1] for r in recs)
  return (f"- IQM of return / {DMC_MAX:g} over {tasks} ({res['jaxrl'][0]['n']} jaxrl "
          f"and {res['brax'][0]['n']} Brax runs: every seed of every raced task), of "
          "the policy each run holds at equal training seconds (its last evaluation by "
          "then; none yet counts 0), with percentile-bootstrap 95% CIs: "
          + "; ".join(parts) + ".")


def _grid(who: str, runs: list) -> str:
  """Where a trainer's first evaluation past step 0 came, in steps and seconds."""
  name = "Brax's at Playground's set" if who == "brax" else "jaxrl's"
  c = [r["curve"] for r in runs if any(r["curve"]["step"])]
  firsts = [next(p for p in zip(x["step"], x["seconds"], x["eval_return"]) if p[0])
            for x in c]
  if not firsts:
    return f"{name}: none past step 0"
  ts, rs = [f[1] for f in firsts], [f[2] for f in firsts]
  return (f"{name} first past step 0 at {firsts[0][0]:,} steps, "
          f"{robots_report.secs(min(ts))}-{robots_report.secs(max(ts))} s, returning "
          f"{robots_report.ret(min(rs))}-{robots_report.ret(max(rs))}")


def write_readme(path: str = THRESHOLDS_FILE, race_dir: str = RACE_DIR,
                 readme: str = README) -> None:
  """`--readme`: README's thresholds block from `path`, its race block from the rung
  files in `race_dir`."""
  common.replace_block(readme, BEGIN, END, readme_block(read_thresholds(path)))
  print("wrote", common.replace_block(readme, RACE_BEGIN, RACE_END,
                                      race_block(race_files(race_dir))))


def race_task(task: str, out: str, columns: tuple = ("a", "b"),
              seeds: tuple = race.REPORT_SEEDS, thresholds: str = THRESHOLDS_FILE,
              smoke: bool = False) -> dict:
  """The task's rung under the robots race's rules: (a) each trainer's own settings
  (jaxrl's documented defaults for the task; Playground's scaled set), (b) Brax's
  trainer given jaxrl's, (c) jaxrl given Playground's."""
  env = env_of(task)
  threshold = threshold_of(task, thresholds)
  rung = robots.Rung(None, cap_s=CAP_S[task], brax_evals=BRAX_EVALS)
  return robots.run_rung(env, rung, out, TAG, "ppo",
                         seeds, columns, smoke=smoke, threshold=threshold,
                         brax_set=playground_ppo_set(task))


def main(argv: Optional[list] = None) -> None:
  p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  g = p.add_mutually_exclusive_group(required=True)
  g.add_argument("--fix-threshold", metavar="TASK", choices=TASKS)
  g.add_argument("--task", choices=TASKS)
  g.add_argument("--readme", action="store_true",
                 help="write README's thresholds block from dmc_thresholds.json")
  p.add_argument("--columns", default="a,b", help="comma-separated, of a, b, c")
  p.add_argument("--seeds", type=int, default=len(race.REPORT_SEEDS))
  p.add_argument("--out", default="benchmarks/results/dmc-race")
  p.add_argument("--thresholds", default=THRESHOLDS_FILE, metavar="FILE",
                 help="the thresholds file (default: the committed one)")
  p.add_argument("--race-dir", default=RACE_DIR, metavar="DIR",
                 help="--readme: the rung files of the race block (default: the "
                      "committed results/example/dmc-race)")
  a = p.parse_args(argv)
  columns = tuple(c.strip() for c in a.columns.split(",") if c.strip())
  for c in columns:
    if c not in robots.COLUMNS:
      p.error(f"--columns: unknown column {c!r} (of {', '.join(robots.COLUMNS)})")
  if a.seeds < 1:
    p.error(f"--seeds must be >= 1, got {a.seeds}")
  if a.readme:
    write_readme(a.thresholds, a.race_dir)
    return
  if a.fix_threshold:
    rec = fix_threshold(a.fix_threshold, a.thresholds)
    fixed = ("none: " + rec["void"] if rec["threshold"] is None else
             f"{rec['threshold']:.1f}")
    print(f"{a.fix_threshold}: threshold {fixed} (best evaluation {rec['best_eval']:.1f}); "
          f"commit {a.thresholds} before any jaxrl run")
    return
  race.check_seed_split()
  seeds = tuple(race.REPORT_SEEDS[0] + i for i in range(a.seeds))
  os.makedirs(a.out, exist_ok=True)
  rec = race_task(a.task, a.out, columns, seeds, thresholds=a.thresholds)
  print(json.dumps({k: rec[k] for k in ("column_a", "column_b") if k in rec}, indent=1,
                   default=float))


if __name__ == "__main__":
  main()
