"""How a sweep's plan is run (`RunOptions`, checked eagerly) and what stays fixed
while it runs (`Setup`)."""

from __future__ import annotations

import os
from typing import Any, NamedTuple, Optional

import jax
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

from envs import checks
from jaxrl.sweeps import execute, rundir

METRICS_VIA = ("return", "callback")


class RunOptions(NamedTuple):
  """How a plan is run (none of it changes the results)."""
  out: Optional[str]
  resume: bool
  max_parallel: Optional[int]
  checkpoint_every: int
  tensorboard: bool
  progress: bool
  metrics_via: str
  scheduler: Any = None    # schedulers.PBT | Halving | None (this one does change them)
  wandb: Optional[dict] = None   # wandb.init arguments (wandb_log.options); None: off


def run_options(out, resume, max_parallel, checkpoint_every, tensorboard, progress,
                metrics_via) -> RunOptions:
  """Checks the run options eagerly (before anything compiles or is written)."""
  checks.one_of(metrics_via, "metrics_via", METRICS_VIA)
  if metrics_via == "callback" and jax.process_count() > 1:
    raise ValueError("metrics_via='callback' runs on one process only (JAX calls the "
                     "host callback on process 0 alone); multi-host sweeps take "
                     "metrics_via='return'")
  if out is not None:
    if not isinstance(out, (str, os.PathLike)) or not str(out).strip():
      raise ValueError(f"out must be a directory path (or None to write nothing), "
                       f"got {out!r}")
    out = os.fspath(out)
  checkpoint_every = checks.int_at_least(checkpoint_every, "checkpoint_every", 1)
  if max_parallel is not None:
    max_parallel = checks.int_at_least(max_parallel, "max_parallel", 1)
  if resume and out is None:
    raise ValueError("resume needs the run directory `out`")
  return RunOptions(out=out, resume=resume, max_parallel=max_parallel,
                    checkpoint_every=checkpoint_every, tensorboard=tensorboard,
                    progress=progress, metrics_via=metrics_via)


class Setup(NamedTuple):
  """What stays fixed while a plan runs."""
  plan: Any                # sweeps.plan.Plan
  opts: RunOptions
  devices: list
  mesh: Any
  writer: bool             # this process writes the run directory
  resumed: rundir.Resumed  # where an earlier run stopped (empty: a fresh run)

  @property
  def runs_sharding(self) -> NamedSharding:
    """Leading axis of every leaf split over the devices."""
    return NamedSharding(self.mesh, PartitionSpec(execute.RUNS))

  def sharded(self, tree: Any) -> Any:
    """Host arrays [B, ...] as global arrays sharded on "runs"."""
    return jax.tree.map(lambda x: execute.global_array(np.asarray(x),
                                                       self.runs_sharding), tree)

  def notice(self, progress, text: str) -> None:
    """A line that is no progress (shown with progress=False too), on process 0."""
    if jax.process_index() == 0:
      progress.notice(text)
