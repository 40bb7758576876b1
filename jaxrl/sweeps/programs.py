"""One group's compiled programs: built once per static setting, batch size and
devices (kept in process, `jaxrl.runtime.compiled`), the batch halved until XLA's memory
estimate fits."""

from __future__ import annotations

import dataclasses
from typing import Optional

import jax

from jaxrl import algorithms
from jaxrl.runtime import compiled
from jaxrl.runtime.progress import Progress
from jaxrl.sweeps import execute, layout
from jaxrl.sweeps.options import Setup


def build_group(setup: Setup, group: layout.Group, report):
  """(program, Executables, compile seconds) of one group's batches."""
  plan, opts = setup.plan, setup.opts
  config, configs = plan.groups[group.index]
  program = plan.spec.make_program(config, plan.env, plan.env_params)
  callback = opts.metrics_via == "callback"
  per_call = layout.divisor_at_most(program.num_evals, opts.checkpoint_every) \
      if callback else 1
  example = algorithms.as_leaves(plan.hparams[configs[0]])
  # A resumed group keeps the batch size it ran with, whatever the memory now.
  budget = None if (opts.max_parallel or group.index in setup.resumed.sizes) \
      else execute.memory_budget(setup.devices)
  exe, seconds = _compile(setup, config, program, example, group.size, per_call,
                          report if callback else None, budget, report.progress,
                          len(group.runs))
  return program, exe, seconds


def _compile(setup: Setup, config, program, example, size: int, per_call: int, sink,
             budget: Optional[int], progress: Progress, runs: int):
  """(Executables, compile seconds): halves the batch until XLA's memory estimate
  fits `budget` (None: no limit) or one run per device is left."""
  n_dev = len(setup.devices)
  seconds = 0.0
  while True:
    exe = _executables(setup, config, program, example, size, per_call, sink)
    seconds += exe.compile_s
    fits = budget is None or exe.memory_bytes is None or exe.memory_bytes <= budget
    if fits or size <= n_dev:
      break
    progress.message(f"[jaxrl] {size} runs need ~{exe.memory_bytes / 2**30:.1f} "
                     f"GiB > budget {budget / 2**30:.1f} GiB: halving the batch")
    size = layout.halve(size, n_dev)
  batches = -(-runs // size)
  padding = batches * size - runs
  filled = (f" ({runs} runs in {batches} call(s); {padding} padding cop"
            f"{'y' if padding == 1 else 'ies'} of the last run fill a multiple of "
            f"{n_dev} device(s), not reported)" if padding else "")
  progress.message(f"[jaxrl] compiled {size} runs per program{filled} in "
                   f"{exe.compile_s:.1f} s (tracing and lowering {exe.lower_s:.1f} "
                   f"s, XLA {exe.xla_s:.1f} s)")
  return exe, seconds


def _executables(setup: Setup, config, program, example, size: int, per_call: int,
                 sink):
  """A program's compiled init and step for `size` runs, kept in process
  (`jaxrl.runtime.compiled`): a later sweep of the same static setting, batch size and
  devices (other traced values, seeds or scheduler) reuses them, compile_s 0.
  Programs with a host callback (metrics_via="callback") are never shared."""
  build = lambda: execute.build(program, example, setup.mesh, size,
                                evals_per_call=per_call, sink=sink)
  if sink is not None:
    return build()
  plan = setup.plan
  key = (compiled.Identity(plan.spec), plan.env_key,
         compiled.fingerprint(plan.env_params), compiled.fingerprint(config),
         tuple((x.shape, str(x.dtype)) for x in jax.tree.leaves(example)),
         str(jax.tree.structure(example)), size, per_call,
         tuple(d.id for d in setup.devices), jax.process_count())
  exe, hit = compiled.keep("sweep", key, build)
  if hit:
    exe = dataclasses.replace(exe, compile_s=0.0, lower_s=0.0, xla_s=0.0)
  return exe
