"""The end of a sweep: the ranking, summary.json/md and plots, best/ and the
`SweepResult`."""

from __future__ import annotations

import json
import warnings

import numpy as np

from jaxrl import training
from jaxrl.sweeps import rundir, schedulers
from jaxrl.sweeps import summary as summ
from jaxrl.sweeps.best import BestStates, train_result
from jaxrl.sweeps.curves import Curves
from jaxrl.sweeps.options import Setup
from jaxrl.sweeps.plan import Plan
from jaxrl.sweeps.result import SweepResult


def finish(setup: Setup, curves: Curves, best: BestStates, compile_s: float,
           run_s: float, batches: list, chunks: int, lines: list,
           timed_steps: int) -> SweepResult:
  """Ranks the configs, writes the summary, plots and best/, returns the result.
  A resume that ran nothing (the sweep had finished) keeps the summary and plots
  it finds, so the directory is left as it was; where it must write the summary
  again, it keeps the timings recorded there (none: it says none were measured)."""
  plan, out = setup.plan, setup.opts.out
  K = len(plan.configs)
  arrays = curves.table(range(K), max(s.num_evals for s in plan.statics))
  with warnings.catch_warnings():   # NaN past a rung where halving stopped a config
    warnings.simplefilter("ignore", RuntimeWarning)
    steps = np.nanmax(arrays["step"], axis=1)
  rows = [{"config": c, "settings": rundir.jsonable(plan.configs[c]),
           "finals": curves.finals(c), **summ.aggregate(curves.finals(c), seed=c),
           "diverged": curves.num_diverged(c)} for c in range(K)]
  sched = setup.opts.scheduler
  ranking = summ.rank(rows) if sched is None else sched.rank(rows, lines)
  b = ranking[0]["config"]
  best_result = _best_result(plan, b, best, curves)
  summary = _summary(setup, ranking, b, _timings(compile_s, run_s, chunks, timed_steps),
                     curves.steps_done())
  if sched is not None:
    summary["scheduler"] = {**schedulers.record(sched),
                            **sched.summary(plan, curves, lines)}
  kept = summ.read(out) if (out is not None and chunks == 0 and setup.opts.resume) \
      else None
  if kept is not None and kept.get("ranking") == json.loads(json.dumps(
      rundir.jsonable(ranking))):
    summary = kept
  elif setup.writer:
    if kept is not None:   # a stale ranking, rebuilt; the timings it recorded kept
      summary.update({k: kept.get(k) for k in TIMINGS})
    summary["plots"] = summ.plot(out, steps, arrays["eval_return"], rows,
                                 plan.configs, plan.swept, plan.labels())
    if isinstance(sched, schedulers.PBT):
      summary["plots"].append(summ.lineage_plot(out, lines, plan.swept))
    summ.write(out, summary)
  if out is not None and best_result is not None:  # orbax: every process saves
    rundir.save_best(out, int(best_result.config.num_evals), best_result.state,
                     {"config": b, "settings": rundir.jsonable(plan.settings[b]),
                      "seeds": plan.seeds})
  rundir.barrier("jaxrl-sweep-finished")
  _warn_diverged(sum(r["diverged"] for r in rows), K * len(plan.seeds))
  return SweepResult(plan=plan, steps=steps, metrics=arrays, ranking=ranking, best=b,
                     best_result=best_result, out=out, compile_s=compile_s,
                     run_s=run_s, devices=len(setup.devices), batches=batches,
                     plots=summary.get("plots", []), chunks_run=chunks,
                     scheduler=summary.get("scheduler"))


def _best_result(plan: Plan, b: int, best: BestStates, curves: Curves):
  """Config b's TrainResult over all seeds, or None when its states were not kept."""
  state = best.stacked(b)
  if state is None:
    return None
  return train_result(plan, b, state, curves.of_config(b, plan.statics[b].num_evals))


# summary.json's timings (None: none were measured).
TIMINGS = ("compile_s", "run_s", "steps_per_s", "timed_steps")


def _timings(compile_s: float, run_s: float, chunks: int, steps: int) -> dict:
  """This invocation's timings; steps_per_s is over the env steps it ran
  (`timed_steps`: a resume's earlier sessions were not timed here). With no
  program call (a resume that only rebuilds the summary) nothing was measured:
  None, not run_s 3e-6 and 1.3e9 env steps/s."""
  if chunks == 0:
    return dict.fromkeys(TIMINGS)
  return {"compile_s": compile_s, "run_s": run_s, "timed_steps": steps,
          "steps_per_s": steps / run_s if run_s > 0 else None}


def _steps_per_run(plan: Plan):
  """The env steps each run takes: total_steps rounded up to whole iterations (one
  number, or one per config where a swept static setting changes it)."""
  from jaxrl.runtime.continuation import steps_per_run
  steps = [steps_per_run(c) for c in plan.statics]
  return steps[0] if len(set(steps)) == 1 else steps


def _summary(setup: Setup, ranking: list, b: int, timings: dict,
             steps_total: int) -> dict:
  """summary.json's record (plots added where they are drawn)."""
  plan = setup.plan
  return {"algo": plan.algo, "env": plan.env_name, "seeds": plan.seeds,
          "total_steps": int(plan.statics[0].total_steps),
          "steps_per_run": _steps_per_run(plan),
          "eval_episodes": getattr(plan.statics[0], "eval_episodes", None),
          "swept": plan.swept, "configs": rundir.jsonable(plan.configs),
          "programs": len(plan.groups), "static_swept": plan.static_swept,
          "ranking": ranking,
          "best": {"config": b, "settings": rundir.jsonable(plan.settings[b])},
          **timings, "env_steps": steps_total, "devices": len(setup.devices)}


def _warn_diverged(n_div: int, n_runs: int) -> None:
  if n_div:
    # stacklevel: the caller's line (_warn_diverged <- finish <- _locked_run <- _run
    # <- sweep <- the caller).
    warnings.warn(training.DivergenceWarning(
        f"{n_div} of {n_runs} runs diverged (see the 'diverged' column); "
        "their updates stopped at the first non-finite loss"), stacklevel=6)
