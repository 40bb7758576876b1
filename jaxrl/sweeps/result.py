"""What `jaxrl.sweep` returns."""

from __future__ import annotations

import dataclasses
from typing import Any, Optional

import numpy as np

from jaxrl.sweeps import summary as summ
from jaxrl.sweeps.plan import Plan


@dataclasses.dataclass
class SweepResult:
  """What `jaxrl.sweep` returns.

  Attributes:
    plan: the validated sweep (configs, settings, seeds, groups).
    steps: env steps per run at each learning-curve point, [K, E].
    metrics: name -> [K, S, E] numpy array (NaN where a metric was not finite).
    ranking: summary rows, best first (mean/median/IQM with 95% CIs per config).
    best: index of the best config.
    best_result: the best config's TrainResult (all seeds).
    out: the run directory (None when nothing was written).
  """
  plan: Plan
  steps: np.ndarray
  metrics: dict
  ranking: list
  best: int
  best_result: Any
  out: Optional[str]
  compile_s: float
  run_s: float
  devices: int
  batches: list            # [layout.Batch(group, runs, size)]
  plots: list = dataclasses.field(default_factory=list)
  chunks_run: int = 0      # program calls made by this invocation (0: a resume of a
                           # finished sweep, which recomputes nothing)
  scheduler: Optional[dict] = None  # PBT: best member and its hyperparameter
                                    # schedule; halving: rungs and env steps saved

  def __repr__(self) -> str:
    """One short line: the sweep, its best config and where its run directory is
    (the plan, metrics and ranking stay attributes)."""
    top = self.ranking[0] if self.ranking else {}
    iqm = top.get("iqm")
    return (f"SweepResult(algo={self.plan.algo!r}, env={self.plan.env_name!r}, "
            f"configs={len(self.plan.configs)}, seeds={len(self.plan.seeds)}, "
            f"best=config {self.best} {top.get('settings') or ''} IQM "
            f"{'-' if iqm is None else f'{iqm:.4g}'}, compile {self.compile_s:.1f} s, "
            f"run {self.run_s:.1f} s, out={self.out!r})")

  @property
  def configs(self) -> list:
    return self.plan.configs

  @property
  def final_returns(self) -> np.ndarray:
    """[K, S] final evaluation return of every run."""
    return self.metrics["eval_return"][:, :, -1]

  def table(self) -> str:
    return summ.table(self.ranking, self.plan.swept)
