"""Host side of a running sweep's metrics: `Report` takes each point into the
curves, metrics.jsonl (TensorBoard, W&B) and the progress line; `Lineage` keeps a
scheduler's record of each run (hyperparameters, copies, stops)."""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from jaxrl.runtime.continuation import steps_per_point, steps_per_run
from jaxrl.runtime.progress import Progress
from jaxrl.sweeps import metrics as mlog
from jaxrl.sweeps.curves import Curves


def rounding(plan) -> list:
  """A line per distinct total_steps that runs rounded up to whole iterations
  (every learner steps num_envs [x num_steps] at a time, to each curve point)."""
  lines = []
  for cfg, _ in plan.groups:
    line = (f"[jaxrl] total_steps {cfg.total_steps:,} runs as {steps_per_run(cfg):,} "
            f"env steps per run: whole iterations, {cfg.num_evals} points of "
            f"{steps_per_point(cfg):,}")
    if steps_per_run(cfg) != cfg.total_steps and line not in lines:
      lines.append(line)
  return lines


class Report:
  """Takes one chunk's metrics of one batch (from a step's return or io_callback)
  into the curves, metrics.jsonl/TensorBoard/W&B and the progress line."""

  def __init__(self, plan, curves: Curves, batches: list, out: Optional[str], *,
               tensorboard: bool, progress: bool, wandb: Optional[dict] = None):
    """batches: [layout.Batch] indexed by a program's tag (the training loop adds
    them; read here); out: where metrics.jsonl goes (None: only this process's
    memory); wandb: W&B run options (`wandb_log.options`), None on every process
    but 0."""
    self.plan, self.curves, self.labels = plan, curves, plan.labels()
    self.batches = batches
    runs = None
    if wandb is not None:
      from jaxrl.sweeps import wandb_log
      runs = wandb_log.WandbRuns(plan, wandb, out)
    self.log = mlog.MetricsLog(out, tensorboard=tensorboard, labels=self.labels,
                               wandb=runs)
    self.progress = Progress(self.total(), self.labels, enabled=progress)
    if runs is not None:
      self.progress.message(runs.describe())
    for line in rounding(plan):
      self.progress.message(line)

  def total(self) -> int:
    """Env steps of the whole sweep (exact for the groups seen so far)."""
    S = len(self.plan.seeds)
    return sum(steps_per_run(cfg) * len(idx) * S
               for g, (cfg, idx) in enumerate(self.plan.groups))

  def __call__(self, tag, c, m: dict, extra: Optional[dict] = None) -> None:
    """Point c of batch `tag`: m, name -> [B] (padding last); extra: run index in
    the batch -> what a scheduler records in its line (hparams, copied_from, ...)."""
    tag, c = int(tag), int(c)
    batch = self.batches[tag]
    m = {k: np.asarray(v) for k, v in m.items()}
    for i, (config, s) in enumerate(batch.runs):
      values = {k: v[i] for k, v in m.items()}
      d = int(values.get("diverged_at", -1))
      newly_diverged = d >= 0 and (config, s) not in self.curves.diverged
      self.curves.add(config, s, c, values)
      self.log.write(config, self.plan.seeds[s], c, values, (extra or {}).get(i))
      if newly_diverged:
        self.progress.message(
            f"[jaxrl] {self.labels[config]} seed {self.plan.seeds[s]}: loss or "
            f"parameters became non-finite at env step {d}; its updates stopped there "
            "(last finite parameters kept), the other runs go on")
    self.log.flush()
    self.progress.update(self.curves.steps_done(), mlog.best_so_far(self.curves.latest))

  def close(self) -> None:
    try:
      self.progress.close()
    finally:
      self.log.close()


class Lineage:
  """A scheduler's record of each run at each point, as its metric lines carry it
  (hyperparameters, copied_from, next_hparams, stopped), oldest first: the PBT
  lineage and the halving rungs of the summary are read from it."""

  def __init__(self, plan, lines: Sequence[dict] = ()):
    """lines: those an earlier session wrote (a resume reads them back)."""
    self.plan, self.lines = plan, list(lines)

  def add(self, batch, c: int, m: dict, extra: dict) -> None:
    """Point c of `batch` (a layout.Batch): extra, run index in the batch -> what
    the scheduler records for it; m: name -> [B] (the env step read from it)."""
    step = np.asarray(m["step"])
    for i in sorted(extra):
      config, s = batch.runs[i]
      self.lines.append({"config": config, "seed": self.plan.seeds[s], "eval": int(c),
                         "step": int(step[i]), **extra[i]})


def intro(plan, devices: list) -> str:
  """The sweep's first progress line: runs, devices and programs."""
  K, S = len(plan.configs), len(plan.seeds)
  groups_note = ""
  if len(plan.groups) > 1:
    groups_note = (f"; static settings {plan.static_swept} vary, so "
                   f"{len(plan.groups)} programs (one per static setting)")
  return (f"[jaxrl] sweep {plan.algo} on {plan.env_name}: {K} configs x {S} "
          f"seeds = {K * S} runs on {len(devices)} "
          f"{devices[0].platform} device(s){groups_note}")
