"""The learning-curve points of a sweep's runs, gathered on the host as they arrive.

A point is the metrics dict of one (config, seed index, eval); the points of a run
arrive in order, so its latest point is also its final one.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from jaxrl.sweeps import summary as summ

# A metric line's address, and what a scheduler records in it: not metrics.
_KEYS = ("config", "seed", "eval", "hparams", "copied_from", "next_hparams", "stopped")


def finite_score(x) -> float:
  """x as a float to rank on: -inf where it is not finite (a diverged run ranks last)."""
  x = float(x)
  return x if math.isfinite(x) else -math.inf


class Curves:
  """Every run's points, its latest return and env steps, and which diverged."""

  def __init__(self, num_seeds: int):
    self.num_seeds = num_seeds
    self.points: dict = {}          # (config, seed_index, eval) -> metrics dict
    self.latest: dict = {}          # (config, seed_index) -> latest eval_return
    self.latest_step: dict = {}     # (config, seed_index) -> env steps done
    self.diverged: set = set()      # {(config, seed_index)}

  def add(self, config: int, s: int, c: int, values: dict) -> None:
    """Point `c` of run (config, seed index s)."""
    values = {k: v for k, v in values.items() if k not in _KEYS}
    self.points[(config, s, c)] = values
    v = values.get("eval_return")
    self.latest[(config, s)] = None if v is None else float(v)
    self.latest_step[(config, s)] = int(values["step"])
    d = values.get("diverged_at")
    if int(-1 if d is None else d) >= 0:
      self.diverged.add((config, s))

  def add_lines(self, lines: Sequence[dict], seeds: Sequence[int]) -> None:
    """Metric lines as `metrics.jsonl` holds them (seeds by value)."""
    seed_index = {s: i for i, s in enumerate(seeds)}
    for l in lines:
      self.add(l["config"], seed_index[l["seed"]], l["eval"], l)

  def steps_done(self) -> int:
    """Env steps of every run so far."""
    return sum(self.latest_step.values())

  def finals(self, config: int) -> list:
    """[S] final eval_return per seed index (None where none yet)."""
    return [self.latest.get((config, s)) for s in range(self.num_seeds)]

  def score(self, config: int) -> float:
    """IQM of the final returns over seeds (-inf where none is finite)."""
    row = summ.aggregate(self.finals(config))
    return row["iqm"] if row["iqm"] is not None else -math.inf

  def num_diverged(self, config: int) -> int:
    return sum((config, s) in self.diverged for s in range(self.num_seeds))

  def of_config(self, config: int, num_evals: int) -> dict:
    """name -> [S, num_evals] float64 of one config (as `table`)."""
    return {k: v[0] for k, v in self.table([config], num_evals).items()}

  def table(self, configs: Sequence[int], num_evals: int) -> dict:
    """name -> [len(configs), S, num_evals] float64 (NaN where no point was logged
    or its value was not finite)."""
    row = {c: i for i, c in enumerate(configs)}
    mine = {key: v for key, v in self.points.items() if key[0] in row}
    names = sorted({k for v in mine.values() for k in v})
    out = {k: np.full((len(row), self.num_seeds, num_evals), np.nan) for k in names}
    for (c, s, e), v in mine.items():
      for k in names:
        x = v.get(k)
        out[k][row[c], s, e] = np.nan if x is None else float(x)
    return out
