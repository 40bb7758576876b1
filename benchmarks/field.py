"""Field scale (issue 36, section 3): one robot, jaxrl's 3 seeds vmapped in one run
of at most `--minutes` (60) here, beside Brax's own trainer for the same machine time.

    python -m benchmarks.field --robot hopper [--minutes 60] [--total-steps N]
        [--num-evals K] [--out DIR] [--smoke] [--part all|1|2]

The goal is `race.field_goal(robot)` (ant and halfcheetah 6000, hopper 2500, or the
field's published figure where it is lower), printed beside every return the field
publishes (`race.PUBLISHED`, with sources). A seed reaches it when two evaluations
running are at or above it (`race.sustained_crossing`). Both trainers are evaluated
by the race's one protocol (`robots_trainers.Evaluator`: the deterministic policy, the same
16 fresh episodes at every point, on its own clock); training clocks include
compile.

- jaxrl: the robot's documented default learner and settings (`--total-steps` and
  `--num-evals` replace the budget and the curve's points; the file records every
  setting used and how it differs from the defaults), the seeds (PRNGKey(s) for
  the reporting seeds s) vmapped in one program, run chunk by chunk so that the
  race evaluates each seed between chunks; it stops at the first point past the
  cap.
- Brax: its published PPO set (`robots.BRAX_PPO`, 10x its evaluations), one run
  per seed (its trainer runs one seed at a time), each capped at the same total
  machine time divided by the seeds (60 minutes for 3 seeds: 20 each).
  Order in the one invocation: Brax's first seed, jaxrl's seeds, Brax's others.

The whole run takes twice `--minutes` and more (Brax's cap, jaxrl's, evaluations):
longer than a 3-hour session at 60 minutes. `--part 1` runs Brax's first seed and
jaxrl's seeds (still interleaved in one invocation); `--part 2` reads that file and
appends Brax's other seeds, refusing a file of other settings. Each part's machine,
date and commit are kept under "parts".

The file (`field_<robot>.json`) records the machine, date, commit and versions, and
is rewritten after every run (nothing is lost to a stop). Where a goal is missed the
summary says by how much, with the steps/s of each side.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import time
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks import common, race, robots, robots_trainers

ROBOTS = {"hopper": "positional", "halfcheetah": "spring", "ant": "spring"}
SMOKE = {"total_steps": 8192, "num_evals": 2}


def jaxrl_field_run(robot: str, used: dict, seeds: tuple, cap_s: float,
                    evaluator: "robots_trainers.Evaluator", algo: str = "ppo") -> dict:
  """jaxrl's seeds vmapped in one program, chunk by chunk, each seed evaluated by
  the race's evaluator after every chunk (its time apart); stops past `cap_s`."""
  t0, eval0 = time.perf_counter(), evaluator.seconds
  program, policy, hp = robots_trainers.program_for(robot, used, algo)  
  keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
  init = jax.jit(jax.vmap(program.init, in_axes=(0, None)))
  chunk = jax.jit(jax.vmap(program.chunk, in_axes=(0, None, None)))
  state = init(keys, hp)
  evaluate = evaluator.build(policy)
  curves = [robots_trainers.new_curve() for _ in seeds]  
  train_s, stopped, m = time.perf_counter() - t0, None, {}
  for c in range(program.num_evals):
    t = time.perf_counter()
    state, m = chunk(state, hp, jnp.int32(c))
    m = jax.tree.map(np.asarray, m)   # blocks until the chunk is done
    train_s += time.perf_counter() - t
    for k, curve in enumerate(curves):
      one = jax.tree.map(lambda x, k=k: x[k], state)
      robots_trainers.add_point(curve, m["step"][k], evaluator(evaluate, one), train_s)  
    print(f"  jaxrl chunk {c + 1}/{program.num_evals}: {int(m['step'][0]):,} steps, "
          f"{train_s:.0f} s, returns "
          + ", ".join(f"{cv['eval_return'][-1]:.0f}" for cv in curves), flush=True)
    if train_s > cap_s and c < program.num_evals - 1:
      stopped = f"capped at {cap_s:.0f} s"
      break
  return {"trainer": "jaxrl", "seeds": list(seeds), "curves": curves,
          "train_s": train_s, "eval_s": evaluator.seconds - eval0,
          "total_s": time.perf_counter() - t0, "stopped": stopped,
          "steps_per_s": _rate(curves[0], len(seeds)),
          "diverged_at": np.asarray(m.get("diverged_at", [-1])).tolist(),
          "settings": robots_trainers.jsonable(used)}  


def _rate(curve: dict, seeds: int) -> Optional[float]:
  """Env steps per training second over every seed, past the first point."""
  r = robots_trainers.steady_rate(curve)
  return r * seeds if r else None


def brax_settings(robot: str, smoke: bool) -> tuple[str, dict]:
  """Brax's published PPO set for `robot` (its budget, 50M-60M steps, outlasts the
  cap here), with 10x its evaluations: more curve points, the same training."""
  source, hyper = robots.BRAX_PPO[robot]
  if smoke:
    return source, {**hyper, **robots.SMOKE_BRAX}
  return source + "; num_evals x10 (more curve points, same training)", {
      **hyper, "num_evals": hyper["num_evals"] * 10}


def summary(rec: dict) -> dict:
  """Per side and seed: the steps and seconds of the sustained crossing of the goal
  (None: never), the last and best return; whether every jaxrl seed reached it."""
  goal = rec["goal"]
  out = {"jaxrl": [], "brax": []}
  for run in rec["runs"]:
    for seed, curve in zip(run.get("seeds", [run.get("seed")]),
                           run.get("curves", [run.get("curve")])):
      step, sec = race.sustained_crossing(curve, goal)
      r = curve["eval_return"]
      out[run["trainer"]].append({
          "seed": seed, "steps_to_goal": step, "seconds_to_goal": sec,
          "final": r[-1] if r else None, "best": max(r) if r else None,
          "short_of_goal": None if step is not None or not r else goal - r[-1]})
  out["every_jaxrl_seed_reached"] = bool(out["jaxrl"]) and all(
      s["steps_to_goal"] is not None for s in out["jaxrl"])
  return out


def run(robot: str, out: str, minutes: float = 60.0, total_steps: Optional[int] = None,
        num_evals: Optional[int] = None, seeds: tuple = race.REPORT_SEEDS,
        smoke: bool = False, algo: str = "ppo", part: str = "all") -> dict:
  if part not in PARTS:
    raise ValueError(f"part must be one of {PARTS}, got {part!r}")
  backend = ROBOTS[robot]
  cap_s = 60.0 * minutes
  overrides = dict(SMOKE) if smoke else {}
  if total_steps:
    overrides["total_steps"] = int(total_steps)
  if num_evals:
    overrides["num_evals"] = int(num_evals)
  used = robots_trainers.jaxrl_settings(robot, backend, overrides, algo)
  defaults = robots_trainers.jaxrl_settings(robot, backend, {}, algo)
  source, hyper = brax_settings(robot, smoke)
  evaluator = robots_trainers.Evaluator(robot, used["env_kwargs"], 2 if smoke else race.EVAL_EPISODES)
  jsonable = robots_trainers.jsonable
  rec = {"robot": robot, "backend": backend, "algo": algo, "goal": race.field_goal(robot),
         "published": [{"return": x, "what": w, "source": s}
                       for x, w, s in race.PUBLISHED[robot]],
         "minutes": minutes, "seeds": list(seeds),
         "brax_cap_s_per_seed": cap_s / len(seeds),
         "jaxrl_differs_from_defaults": {k: v for k, v in jsonable(used).items()
                                         if jsonable(defaults).get(k) != v},
         "brax_source": source, "brax_settings": jsonable(hyper),
         "machine": common.machine(),
         "date": datetime.datetime.now().isoformat(timespec="seconds"),
         **common.git_commit(), "runs": []}
  path = os.path.join(out, f"field_{robot}{'_smoke' if smoke else ''}.json")
  this_part = {"part": part, "machine": rec["machine"], "date": rec["date"],
               **common.git_commit()}
  if part == "2":
    rec = _first_part(path, rec)
  rec["parts"] = rec.get("parts", []) + [this_part]

  def save():
    rec["summary"] = summary(rec)
    common.write_json(path, rec)

  def brax(seed):
    print(f"  brax seed {seed} (cap {cap_s / len(seeds):.0f} s)", flush=True)
    rec["runs"].append(robots_trainers.brax_run(robot, backend, seed, hyper, cap_s / len(seeds),
                                       evaluator, algo))
    save()
  if part in ("all", "1"):
    brax(seeds[0])
    print(f"  jaxrl seeds {list(seeds)} vmapped (cap {cap_s:.0f} s)", flush=True)
    rec["runs"].append(jaxrl_field_run(robot, used, tuple(seeds), cap_s, evaluator, algo))
    save()
  if part in ("all", "2"):
    for seed in seeds[1:]:
      brax(seed)
  return rec


PARTS = ("all", "1", "2")
# What part 2 must share with part 1's file: the same race.
_SAME = ("robot", "backend", "algo", "goal", "minutes", "seeds", "brax_settings",
         "jaxrl_differs_from_defaults")


def _first_part(path: str, fresh: dict) -> dict:
  """Part 1's record, checked to be the same race as `fresh` (part 2's settings)."""
  try:
    with open(path) as f:
      rec = json.load(f)
  except FileNotFoundError:
    raise ValueError(f"--part 2 appends to part 1's file; {path} does not exist") from None
  for k in _SAME:
    if rec.get(k) != fresh[k]:
      raise ValueError(f"--part 2: {path} has {k}={rec.get(k)!r}, this run "
                       f"{fresh[k]!r}; run part 2 with part 1's settings")
  sides = [(r["trainer"], r.get("seed")) for r in rec["runs"]]
  if ("jaxrl", None) not in sides or ("brax", fresh["seeds"][0]) not in sides:
    raise ValueError(f"--part 2: {path} lacks part 1's runs (Brax's first seed and "
                     f"jaxrl's), found {sides}")
  if any(t == "brax" and s in fresh["seeds"][1:] for t, s in sides):
    raise ValueError(f"--part 2: {path} already holds Brax's other seeds")
  return rec


def report(rec: dict) -> str:
  s = rec["summary"]
  lines = [f"### Field scale: {rec['robot']} ({rec['backend']}), goal {rec['goal']:.0f}, "
           f"{rec['minutes']:.0f} minutes for {len(rec['seeds'])} seeds", ""]
  for p in rec["published"]:
    lines.append(f"- published: {p['return']:.0f}, {p['what']} ({p['source']})")
  if not rec["published"]:
    lines.append("- published: none found (the goal stands)")
  rows = [{"trainer": side, "seed": x["seed"], "steps to goal": x["steps_to_goal"] or "never",
           "s to goal": x["seconds_to_goal"] or "", "final": x["final"], "best": x["best"],
           "short of goal at the end": x["short_of_goal"] or ""}
          for side in ("jaxrl", "brax") for x in s[side]]
  if rows:
    lines += ["", common.table(rows, list(rows[0]))]
  rate = lambda side: [r["steps_per_s"] for r in rec["runs"]
                       if r["trainer"] == side and r.get("steps_per_s")]
  jx, bx = rate("jaxrl"), rate("brax")
  lines.append(f"\nEnv steps/s: jaxrl {jx[0] if jx else 0:,.0f} (its seeds together), "
               f"Brax {float(np.median(bx)) if bx else 0:,.0f} (median of its runs, one "
               "seed at a time). Every jaxrl seed at the goal: "
               f"{'yes' if s['every_jaxrl_seed_reached'] else 'no'}.")
  return "\n".join(lines)


def main(argv=None) -> None:
  p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  p.add_argument("--robot", choices=sorted(ROBOTS), required=True)
  p.add_argument("--minutes", type=float, default=60.0)
  p.add_argument("--total-steps", type=int, default=None)
  p.add_argument("--num-evals", type=int, default=None)
  p.add_argument("--out", default="benchmarks/results/field")
  p.add_argument("--smoke", action="store_true", help="tiny budgets: plumbing only")
  p.add_argument("--part", choices=PARTS, default="all",
                 help="1: Brax's first seed and jaxrl's; 2: Brax's others, appended")
  a = p.parse_args(argv)
  if a.minutes <= 0:
    p.error(f"--minutes must be positive, got {a.minutes}")
  for name in ("total_steps", "num_evals"):
    if getattr(a, name) is not None and getattr(a, name) < 1:
      p.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(a, name)}")
  os.makedirs(a.out, exist_ok=True)
  rec = run(a.robot, a.out, a.minutes, a.total_steps, a.num_evals, smoke=a.smoke,
            part=a.part)
  text = report(rec)
  with open(os.path.join(a.out, f"field_{a.robot}{'_smoke' if a.smoke else ''}.md"), "w") as f:
    f.write(text + "\n")
  print(text)


if __name__ == "__main__":
  main()
