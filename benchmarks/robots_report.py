"""The robots suite's report, plots and README block, built from rung files only.

Every figure the README and report.md show about the robot race comes from here,
read from the rung files (robots<tag>_<env>.json) and rounded by the same
functions, so the prose cannot drift from the files:

    python -m benchmarks.robots --report-only --out DIR        # robots_report.md
    python -m benchmarks.robots_report --readme DIR [DIR ...]  # README's block
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Optional

from benchmarks import common, race

README = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                      "README.md")
BEGIN, END = "<!-- robots-race:begin -->", "<!-- robots-race:end -->"
SHARE = "env's share of jaxrl's training"   # a column of (b) with a profile
FIELD_BEGIN, FIELD_END = "<!-- field-scale:begin -->", "<!-- field-scale:end -->"


# ------------------------------------------------------------------ rounding
def secs(x: Optional[float]) -> str:
  return "-" if x is None else f"{x:.0f}"


def ret(x: Optional[float]) -> str:
  return "-" if x is None else f"{x:.0f}" if abs(x) >= 100 else f"{x:.1f}"


def rate(x: Optional[float]) -> str:
  return "-" if x is None else f"{x:,.0f}"


def ratio(x: Optional[float]) -> str:
  return "-" if x is None else f"{x:.2f}x"


def per_seed(values: list, fmt=secs) -> str:
  """Every seed's figure ('never' for one that did not cross)."""
  return ", ".join("never" if v is None else fmt(v) for v in values) or "-"


def spread(s: dict) -> str:
  """'median (min-max)' of a summary's times to threshold."""
  sp = s["seconds_spread"]
  if sp["median"] is None:
    return f"never (median; {s['crossed']}/{s['runs']} crossed)"
  return (f"{secs(sp['median'])} ({secs(sp['min'])}-"
          f"{'never' if sp['max'] is None else secs(sp['max'])}; "
          f"{s['crossed']}/{s['runs']} crossed)")


# ------------------------------------------------------------------ rows
def _a_row(rec: dict) -> dict:
  s, c = rec["summary"], rec.get("column_a") or {}
  j, b = s.get("jaxrl"), s.get("brax")
  base = rec["baseline"]["zero_action_return"]
  if c.get("ratio") is not None:
    r = ratio(c["ratio"])
  elif c.get("ratio_below") is not None:
    r = f"< {ratio(c['ratio_below'])} (Brax's median never crossed by " \
        f"{secs(b['seconds_lower_bound'])} s)"
  else:
    r = "-"
  return {"env": rec["env"], "backend": rec["backend"],
          "threshold": f"{rec['threshold']:g}", "zero-action return": ret(base),
          "jaxrl s to thr, median (min-max)": spread(j) if j else "-",
          "Brax s to thr, median (min-max)": spread(b) if b else "-",
          "jaxrl / Brax": r,
          "target (<= 0.5x, every jaxrl seed)": _met(c.get("target_met")),
          "jaxrl finals": per_seed(j["finals"], ret) if j else "-",
          "Brax finals": per_seed(b["finals"], ret) if b else "-",
          "jaxrl steps/s": rate(j["steps_per_s_median"]) if j else "-",
          "Brax steps/s": rate(b["steps_per_s_median"]) if b else "-",
          "status": _status(rec)}


def _met(v: Optional[bool]) -> str:
  return "-" if v is None else "met" if v else "**missed**"


def _status(rec: dict) -> str:
  n = {k: len(v) for k, v in rec["runs"].items()}
  want = len(rec["seeds"])
  done = "complete" if rec["complete"] else "PARTIAL"
  short = [k for k, v in n.items() if v < want]
  return done + (f" ({', '.join(f'{k} {n[k]}/{want}' for k in short)})" if short else "")


def _equal_row(rec: dict, col: str, jkey: str, bkey: str) -> Optional[dict]:
  c = rec.get(f"column_{col}")
  if not c:
    return None
  at = "; ".join(f"{p['seed']}: {ret(p['jaxrl'])} / {ret(p['brax'])} at "
                 f"{p['step']:,}" for p in c["at_equal_steps"])
  s = rec["summary"]
  row = {"env": rec["env"], "jaxrl steps/s": rate(c["jaxrl_steps_per_s"]),
         "Brax steps/s": rate(c["brax_steps_per_s"]), "jaxrl / Brax speed":
         ratio(c["speedup"]), "returns jaxrl / Brax at equal steps, per seed": at,
         "jaxrl s to thr": spread(s[jkey]), "Brax s to thr": spread(s[bkey]),
         "returns within seed noise or better":
         "yes" if c["returns_overlap_or_better"] else "**no**",
         "not mapped": "; ".join(rec["unmapped"].get(col, [])) or "-"}
  if col == "b":
    row["target (>= 1.5x, returns)"] = _met(
        c["speedup"] is not None and c["speedup"] >= 1.5 and
        c["returns_overlap_or_better"])
    p = rec.get("profile")
    if p:
      top = ceiling(rec)
      row["env alone steps/s (profiled)"] = rate(p["env_only_steps_per_s"])
      row[SHARE] = ("-" if rec["env"] in EARLY_TERMINATION else f"{p['env_share']:.0%}")
      row["ceiling over Brax"] = ratio(top) if top is not None else (
          "- (random actions end its episodes early)"
          if rec["env"] in EARLY_TERMINATION else "-")
  return row


# Envs whose episodes end when the robot falls: under the profile's random actions
# they end within tens of steps, far sooner than in training, so the env alone
# resets far more often than a learner's rollout does, and its rate is no ceiling
# (measured 2026-12-25: hopper alone 20.9k steps/s over a chunk's 1,984 steps,
# ~37k over 64, where jaxrl trained at 49.5k in its race). DMC's tasks and Brax's
# halfcheetah and reacher run every episode to its time limit.
EARLY_TERMINATION = ("hopper", "inverted_pendulum", "inverted_double_pendulum", "ant")


def ceiling(rec: dict) -> Optional[float]:
  """The most a trainer on jaxrl's env stack could reach over Brax's trainer's env
  steps/s at column (b)'s settings: the race's jaxrl / Brax over the profile's
  env_share (`benchmarks.race_profile`); None without both, or where the env's
  episodes end early (EARLY_TERMINATION)."""
  b, p = rec.get("column_b"), rec.get("profile")
  if not b or not p or not b.get("speedup") or rec["env"] in EARLY_TERMINATION:
    return None
  return b["speedup"] / p["env_share"]


def _provenance(rec: dict) -> str:
  m = rec["machine"]
  load = ", ".join(f"{x:g}" for x in (m.get("load_avg") or [])) or "?"
  v = m.get("versions", {})
  return (f"{rec['env']}: {m.get('cpu')}, {m.get('cores')} cores, load {load} at the "
          f"start; {rec.get('started', rec['date'])}; commit "
          f"{(m.get('commit') or '?')[:10]}{' (dirty)' if m.get('dirty') else ''}; "
          f"jax {v.get('jax')}, brax {v.get('brax')}")


# ------------------------------------------------------------------ report
def report(res: dict) -> str:
  """The rungs of res["algo"], then those of the other algorithms in res["also"],
  then the field's published returns."""
  parts = [_report(res["rungs"], res.get("algo"), res.get("smoke"))]
  parts += [_report(rungs, algo, res.get("smoke"))
            for algo, rungs in (res.get("also") or {}).items() if rungs]
  return "\n\n".join(parts + [field_text()])


def field_text() -> str:
  """The field-scale goals beside the returns the field publishes, with sources."""
  lines = ["### Field scale: the goals and what the field publishes", "",
           "Goal: every seed holds it for two evaluations in one run of at most 60 "
           "minutes here (3 seeds vmapped, compile included); where the field "
           "publishes less than the goal, its figure is the goal. The runs made under "
           "these rules are in the field files (field_<robot>.json, README's "
           "field-scale block).", "",
           "| robot | goal | published return | what | source |", "|---|---|---|---|---|"]
  for robot, goal in race.FIELD_GOALS.items():
    pubs = race.PUBLISHED[robot] or [(None, "none published (paper, README, sweep "
                                      "files, notebook outputs)", "-")]
    for i, (x, what, src) in enumerate(pubs):
      lines.append(f"| {robot if i == 0 else ''} | "
                   f"{f'{race.field_goal(robot):.0f}' if i == 0 else ''} | "
                   f"{ret(x)} | {what} | {src} |")
  return "\n".join(lines)


HOW_THEY_DIFFER = (
    "How the race's jaxrl runs differ from the user's call: each seed s runs alone "
    "with the key `jaxrl.train(..., seed=1000, num_seeds=3)` gives it "
    "(PRNGKey(s)), chunk by chunk (to interleave with Brax and stop at the cap), with "
    "its own evaluation off (eval_episodes=0: the race evaluates); the user's call "
    "vmaps the three seeds in one program. `--user-call` runs that call and records "
    "each seed's evaluate(16).")


def rules_text() -> str:
  return (f"Rules (benchmarks/race.py, fixed {race.RULES_FIXED} before any run under "
          f"them): thresholds fixed; a crossing holds for two evaluations running, "
          f"timed at the first; both trainers evaluated by one protocol (the "
          f"deterministic policy, the same {race.EVAL_EPISODES} fresh episodes at "
          f"every point, timed apart); clocks are training seconds from each call's "
          f"start, compile included, evaluation excluded; reporting seeds "
          f"{', '.join(map(str, race.REPORT_SEEDS))}, which no tuning run used, "
          f"interleaved in one invocation; a rung passes only if every jaxrl seed "
          f"crosses. Columns (b) and (c) run the first {race.SHARE:.0%} of their "
          "budget in env steps.")


def _report(rungs: dict, algo: Optional[str], smoke: bool) -> str:
  recs = [r for r in rungs.values() if "rules" in r]
  if not recs:
    return "No rung has results under the race rules yet."
  name = (algo or recs[0]["algo"]).upper()
  lines = (["**SMOKE TEST: tiny budgets, the figures mean nothing.**", ""]
           if smoke else [])
  rows = [_a_row(r) for r in recs]
  lines += [f"### {name} on Brax robots", "", rules_text(), "", HOW_THEY_DIFFER, "",
            "#### (a) Each trainer's own best settings: training seconds to the "
            "sustained threshold", "", common.table(rows, list(rows[0])), ""]
  for col, jkey, bkey, title in (
      ("b", "jaxrl", "brax_same", "(b) Same settings: Brax's trainer given jaxrl's "
       "defaults (jaxrl's figures: its column-(a) runs)"),
      ("c", "jaxrl_brax_set", "brax", "(c) The reverse: jaxrl given Brax's published "
       "set (Brax's figures: its column-(a) runs)")):
    eq = [x for x in (_equal_row(r, col, jkey, bkey) for r in recs) if x]
    if eq:
      lines += [f"#### {title}", "", common.table(eq, list(eq[0])), ""]
  calls = [r for r in recs if r.get("user_call")]
  if calls:
    lines += ["#### The defaults as a user calls them (seeds vmapped in one program)",
              ""]
    lines += [f"- {r['env']}: `{r['user_call']['call']}` took "
              f"{secs(r['user_call']['train_s'])} s; evaluate(16) per seed: "
              f"{per_seed(r['user_call']['evaluate_16'], ret)}: "
              + ("every seed at or above" if r["user_call"]["every_seed_at_threshold"]
                 else "**not every seed at**") + f" {r['threshold']:g}" for r in calls]
    lines.append("")
  lines += ["#### Every seed", ""] + [_seed_lines(r) for r in recs] + [""]
  lines += ["#### Settings and sources", ""]
  lines += [f"- {r['env']}: jaxrl: {r['jaxrl_source']}; Brax: {r['brax_source']}. "
            f"Cap {secs(r['cap_s'])} training seconds per run." for r in recs]
  lines += ["", "#### Where each rung ran", ""] + [f"- {_provenance(r)}" for r in recs]
  fixes = [r for r in recs if r.get("units_fix")]
  if fixes:
    lines += ["", "#### Corrections", ""] + [f"- {r['env']}: {r['units_fix']}"
                                              for r in fixes]
  lines += [f"\nPlot: {os.path.basename(r['plot'])}" for r in recs if r.get("plot")]
  return "\n".join(lines)


def _seed_lines(rec: dict) -> str:
  out = []
  for who, rs in rec["runs"].items():
    for r in rs:
      hit = race.sustained_crossing(r["curve"], rec["threshold"])[1]
      c = r["curve"]
      out.append(f"- {rec['env']} {who} seed {r['seed']}: crossed at "
                 f"{'never' if hit is None else secs(hit) + ' s'}; final "
                 f"{ret(c['eval_return'][-1] if c['eval_return'] else None)} at "
                 f"{c['step'][-1] if c['step'] else 0:,} steps; train "
                 f"{secs(r['train_s'])} s, eval {secs(r['eval_s'])} s"
                 + (f"; {r['stopped']}" if r.get("stopped") else ""))
  return "\n".join(out)


# ------------------------------------------------------------------ README block
def readme_block(recs: list) -> str:
  """The README's lines on the race, one per rung file under the rules."""
  lines = [rules_text(), ""]
  for rec in recs:
    row, c = _a_row(rec), rec.get("column_a") or {}
    b = _equal_row(rec, "b", "jaxrl", "brax_same")
    c = _equal_row(rec, "c", "jaxrl_brax_set", "brax")
    call = rec.get("user_call")
    lines.append(
        f"- {rec['algo'].upper()} {rec['env']} ("
        + (f"{rec['backend']}, " if rec["backend"] else "") + f"threshold "
        f"{row['threshold']}, zero-action {row['zero-action return']}): (a) jaxrl "
        f"{row['jaxrl s to thr, median (min-max)']} s, Brax "
        f"{row['Brax s to thr, median (min-max)']} s: {row['jaxrl / Brax']}, target "
        f"{row['target (<= 0.5x, every jaxrl seed)']}; finals jaxrl "
        f"{row['jaxrl finals']}, Brax {row['Brax finals']}"
        + (f"; (b) Brax at jaxrl's settings: jaxrl {b['jaxrl steps/s']} against "
           f"Brax {b['Brax steps/s']} env steps/s ({b['jaxrl / Brax speed']}), "
           f"returns at equal steps {_pairs(rec, 'b')}, target "
           f"{b['target (>= 1.5x, returns)']}; Brax's time to threshold there "
           f"{b['Brax s to thr']} s" if b else "")
        + (f"; profiled {rec['profile']['machine']['date'][:10]} (benchmarks.race_profile)"
           f": the env alone steps at {b['env alone steps/s (profiled)']}/s"
           + (f", {b[SHARE]} of jaxrl's training time, so a trainer's ceiling over "
              f"Brax's at these settings is {b['ceiling over Brax']}"
              if ceiling(rec) is not None else
              " under random actions, which end its episodes early, so it resets more "
              "often than in training: no share or ceiling is read from it")
           if b and rec.get("profile") else "")
        + (f"; (c) jaxrl at Brax's set: {c['jaxrl steps/s']} against "
           f"{c['Brax steps/s']} env steps/s ({c['jaxrl / Brax speed']}), returns "
           f"{_pairs(rec, 'c')}" if c else "")
        + (f"; the user's call: evaluate(16) {per_seed(call['evaluate_16'], ret)}"
           if call else "")
        + f" ({rec.get('started', rec['date'])[:10]}, {_status(rec)}).")
  return "\n".join(lines)


def field_files(folder: str) -> list:
  """Every field-scale file (`field_<robot>.json`, benchmarks.field) in `folder`."""
  out = []
  for robot in race.FIELD_GOALS:
    path = os.path.join(folder, f"field_{robot}.json")
    if os.path.exists(path):
      with open(path) as f:
        out.append(json.load(f))
  return out


def _field_seeds(rows: list) -> str:
  """One trainer's seeds in a field-scale summary, in one phrase."""
  return ", ".join(
      f"seed {x['seed']} " + (f"held it from {secs(x['seconds_to_goal'])} s "
                              f"({x['steps_to_goal']:,} steps), final {ret(x['final'])}"
                              if x["steps_to_goal"] is not None else
                              f"never (final {ret(x['final'])}, best {ret(x['best'])})")
      for x in rows)


def field_block(recs: list) -> str:
  """The README's lines on the field-scale runs, one per robot's file."""
  if not recs:
    return "No field-scale run has been made under these rules yet."
  lines = []
  for rec in recs:
    s = rec["summary"]
    rate = {r["trainer"]: r.get("steps_per_s") for r in rec["runs"] if r.get("steps_per_s")}
    brax_seeds = [x["seed"] for x in s["brax"]]
    parts = [p["part"] for p in rec.get("parts", [{"part": "all"}])]
    lines.append(
        f"- {rec['algo'].upper()} {rec['robot']} ({rec['backend']}), goal "
        f"{rec['goal']:.0f}, {rec['minutes']:.0f} minutes for seeds "
        f"{', '.join(map(str, rec['seeds']))} vmapped: jaxrl {_field_seeds(s['jaxrl'])}; every "
        f"seed at the goal: {'yes' if s['every_jaxrl_seed_reached'] else '**no**'}. "
        f"Brax's published set, {rec['brax_cap_s_per_seed']:.0f} s per seed: "
        f"{_field_seeds(s['brax'])}"
        + ("" if len(brax_seeds) == len(rec["seeds"]) else
           f" (seeds {', '.join(str(x) for x in rec['seeds'] if x not in brax_seeds)} "
           "not run yet: part 2)")
        + ". Published: " + ("; ".join(f"{ret(x['return'])} ({x['what']})"
                                         for x in rec["published"]) or "none found")
        + f". Env steps/s: jaxrl {rate.get('jaxrl', 0):,.0f} (3 seeds together), Brax "
        f"{rate.get('brax', 0):,.0f} (one seed). ({rec['date'][:10]}, commit "
        f"{(rec.get('commit') or '?')[:7]}, parts run: {', '.join(parts)}.)")
  return "\n".join(lines)


def write_field_readme(recs: list, path: str = README) -> str:
  return common.replace_block(path, FIELD_BEGIN, FIELD_END, field_block(recs))


def _pairs(rec: dict, col: str) -> str:
  """'jaxrl / Brax' returns per seed at equal env steps, in one short phrase."""
  c = rec[f"column_{col}"]["at_equal_steps"]
  return (", ".join(f"{ret(p['jaxrl'])} / {ret(p['brax'])}" for p in c)
          + f" (jaxrl / Brax, at {c[0]['step']:,} steps)" if c else "-")


def write_readme(recs: list, path: str = README) -> str:
  """Replaces the README's block between BEGIN and END with readme_block(recs)."""
  return common.replace_block(path, BEGIN, END, readme_block(recs))


def race_files(folders: list) -> list:
  """Every rung file under the rules in `folders`, PPO's then SAC's, in ladder order."""
  from benchmarks import robots  # pylint: disable=import-outside-toplevel
  out = []
  for algo in robots.ALGOS:
    for folder in folders:
      out += [r for r in robots.gather(folder, robots._tag(False, False, algo),
                                       algo).values() if "rules" in r]
  return out


# ------------------------------------------------------------------ plot
def plot_rung(rec: dict, path: str) -> str:
  """Evaluation return against training seconds (compile included), every run."""
  fig, ax = common.pyplot().subplots(figsize=(6.4, 4.0))
  name = rec.get("algo", "ppo").upper()
  styles = {"jaxrl": ("tab:blue", "-", f"jaxrl {name}, own defaults"),
            "brax": ("tab:orange", "-", f"Brax {name}, published set"),
            "brax_same": ("tab:orange", ":", f"Brax {name}, jaxrl's settings"),
            "jaxrl_brax_set": ("tab:blue", ":", f"jaxrl {name}, Brax's set")}
  for who, rs in rec["runs"].items():
    color, ls, label = styles[who]
    for i, r in enumerate(rs):
      c = r["curve"]
      ax.plot(c["seconds"], c["eval_return"], marker="o", ls=ls, ms=3, color=color,
              alpha=0.8, label=label if i == 0 else None)
  ax.axhline(rec["threshold"], ls="--", color="gray", lw=1,
             label=f"threshold {rec['threshold']:g}")
  base = (rec.get("baseline") or {}).get("zero_action_return")
  if base is not None:
    ax.axhline(base, ls="-.", color="black", lw=0.8, label=f"zero action {base:.0f}")
  ax.set_xlim(left=0)
  from benchmarks.robots_trainers import env_name  # pylint: disable=import-outside-toplevel
  backend = f" ({rec['backend']})" if rec["backend"] else ""
  ax.set_title(f"{env_name(rec['env'])}{backend}, seeds "
               f"{', '.join(map(str, rec['seeds']))}", fontsize=9)
  ax.set_xlabel("training seconds from the call's start (compile in, evaluation out)")
  ax.set_ylabel(f"return, {race.EVAL_EPISODES} deterministic episodes")
  ax.legend(fontsize=7)
  return common.save_plot(fig, path)


def main(argv=None) -> None:
  p = argparse.ArgumentParser(description="Rewrite README.md's robot race block "
                              "from the rung files in the given folders")
  p.add_argument("--readme", nargs="+", metavar="DIR")
  p.add_argument("--field-readme", metavar="DIR",
                 help="rewrite the field-scale block from DIR's field_<robot>.json")
  args = p.parse_args(argv)
  if not args.readme and not args.field_readme:
    p.error("give --readme DIR ... or --field-readme DIR")
  if args.readme:
    print("wrote", write_readme(race_files(args.readme)))
  if args.field_readme:
    print("wrote", write_field_readme(field_files(args.field_readme)))


if __name__ == "__main__":
  main(sys.argv[1:])
