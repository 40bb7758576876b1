"""Successive halving over configs (Jamieson & Talwalkar, 2016; the rungs of ASHA,
Li et al., 2020, run synchronously): see `jaxrl.sweeps.schedulers`.

Rungs at points `ready_every * eta**k`; at each, the configs are ranked by the mean
over seeds of each run's score (`rank_by`), the top 1/eta (at least one) go on and
the rest stop: the population keeps only the survivors' states.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Optional

import numpy as np

from envs import checks
from jaxrl.program import ceil_div
from jaxrl.sweeps import summary as summ
from jaxrl.sweeps.curves import finite_score

RANK_BY = ("mean", "latest")


@dataclasses.dataclass(frozen=True)
class Halving:
  """Successive halving over configs (see `jaxrl.sweeps.schedulers`)."""
  ready_every: int = 1
  eta: int = 3
  block: Optional[int] = None   # runs per program call; None: those left at the end
  rank_by: str = "mean"         # "mean" since the previous rung, or "latest"
  name: str = "halving"

  def ready(self, c: int, num_evals: int) -> bool:
    """Whether a rung comes after point c (0-based) of a run."""
    done = c + 1
    if done >= num_evals:
      return False
    k = done / self.ready_every
    if k < 1:
      return False
    power = round(math.log(k, self.eta))
    return self.ready_every * self.eta ** power == done

  def check(self, plan) -> None:
    """eta, block and the number of configs (rank_by: `schedulers.make`)."""
    eta = checks.int_at_least(self.eta, "eta", 2)
    if len(plan.configs) < eta:
      raise ValueError(f"successive halving keeps 1/eta = 1/{eta} of the configs at each "
                       f"rung; this sweep has {len(plan.configs)} config(s)")
    if self.block is not None:
      checks.int_at_least(self.block, "block", 1)

  def check_batch(self, size: int, runs: int) -> None:
    """Any block size serves: the live runs are cut into blocks of it."""

  def act(self, pop, plan, c: int, num_evals: int, returns: np.ndarray,
          curves) -> tuple[dict, bool]:
    """(what each live run's line records, whether anyone stopped) after point c:
    at a rung, the configs outside the top 1/eta stop and `pop` keeps only the
    survivors' runs (a gather of their states, re-cut into blocks)."""
    extra = pop.records(plan.swept)
    if not self.ready(c, num_evals):
      return extra, False
    scores = window_scores(self, pop.live, c, num_evals, curves.points,
                           returns[:len(pop.live)])
    keep = survivors(self, pop.live, scores)
    if len(keep) == len({r[0] for r in pop.live}):   # a rung that stops nobody
      return extra, False
    for i, r in enumerate(pop.live):
      if r[0] not in keep:
        extra[i]["stopped"] = True
    pop.take([i for i, r in enumerate(pop.live) if r[0] in keep])
    return extra, True

  def rank(self, rows: list, lines: list) -> list:
    """The summary's ranking: the survivors first, then by the rung each stopped at
    (later first), each rung by IQM."""
    stopped = {l["config"]: l["eval"] for l in lines if l.get("stopped")}
    for r in rows:
      r["stopped_at"] = stopped.get(r["config"])
    ranking = summ.rank([r for r in rows if r["stopped_at"] is None])
    later = sorted([r for r in rows if r["stopped_at"] is not None],
                   key=lambda r: (-r["stopped_at"], -(r["iqm"] if r["iqm"] is not None
                                                      else -np.inf)))
    for i, r in enumerate(later):
      r["rank"] = len(ranking) + i + 1
    return ranking + later

  def summary(self, plan, curves, lines: list) -> dict:
    """The rungs, who stopped at each, and the env steps saved against the grid."""
    rungs: dict = {}
    for l in lines:
      if l.get("stopped"):
        rungs.setdefault(l["eval"], set()).add(l["config"])
    done = curves.steps_done()
    per_run = max(curves.latest_step.values(), default=0)
    full = per_run * len(plan.configs) * len(plan.seeds)
    return {"rungs": [{"eval": e, "stopped": sorted(v)} for e, v in sorted(rungs.items())],
            "env_steps": done, "grid_env_steps": full,
            "saved_fraction": 1 - done / full if full else None}


def configs_left(sched: Halving, num_configs: int, num_evals: int) -> int:
  """How many configs run past the last rung."""
  n = num_configs
  for c in range(num_evals):
    if sched.ready(c, num_evals):
      n = max(1, n // sched.eta)
  return n


def block_size(sched: Halving, num_configs: int, num_seeds: int, num_evals: int,
               num_devices: int, max_parallel: Optional[int]) -> int:
  """Runs per program call of a halving sweep: `block`, or the runs left after the
  last rung, capped by `max_parallel`, rounded up to a multiple of the devices."""
  want = sched.block or configs_left(sched, num_configs, num_evals) * num_seeds
  if max_parallel:
    want = min(want, max_parallel)
  return ceil_div(want, num_devices) * num_devices


def rung_window(sched: Halving, c: int, num_evals: int) -> list:
  """The points (0-based) a rung after point c ranks runs on: those since the
  previous rung (`rank_by="mean"`), or c alone ("latest")."""
  if sched.rank_by == "latest":
    return [c]
  first = max((e + 1 for e in range(c) if sched.ready(e, num_evals)), default=0)
  return list(range(first, c + 1))


def window_scores(sched: Halving, runs: list, c: int, num_evals: int,
                  points: dict, returns: np.ndarray) -> np.ndarray:
  """[len(runs)] each run's score at the rung after point c: the mean of its
  evaluation returns over `rung_window` (`points`: (config, seed index, point) ->
  metrics of the points before c, as `Curves.points`; `returns`: point c's). A
  non-finite return in the window makes the score -inf."""
  window = rung_window(sched, c, num_evals)
  out = np.empty(len(runs))
  for i, (config, s) in enumerate(runs):
    vals = [finite_score(returns[i]) if e == c else
            finite_score(points[(config, s, e)].get("eval_return", math.nan))
            for e in window]
    out[i] = float(np.mean(vals))
  return out


def survivors(sched: Halving, runs: list, returns: np.ndarray) -> list:
  """The configs that go on past a rung: the top 1/eta (at least one) of those in
  `runs` by mean over seeds of `returns` ([len(runs)], one score per run, as
  `window_scores` gives them)."""
  per: dict = {}
  for (config, _), r in zip(runs, returns):
    per.setdefault(config, []).append(finite_score(r))
  means = {k: float(np.mean(v)) for k, v in per.items()}
  keep = max(1, len(means) // sched.eta)
  ranked = sorted(means, key=lambda k: (-means[k], k))
  return sorted(ranked[:keep])
