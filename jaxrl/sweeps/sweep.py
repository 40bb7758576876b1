"""`jaxrl.sweep`: configs x seeds in one compiled program, sharded over devices.

    result = jaxrl.sweep("ppo", "brax/inverted_pendulum", {"lr": [3e-4, 1e-3, 3e-3]},
                         seeds=3, total_steps=200_000, out="runs/pendulum")
    print(result.table())

Only traced hyperparameters (the algorithm's `HParams`) vary inside one program;
a swept static field (`Config`: network width, num_envs, ...) splits the sweep into
one program per static setting ("groups", reported). Every run is reproducible
from its config and seed alone: seed s gets `PRNGKey(s)` in every config.

The loop here is short: the batch layout is `layout.py`, the run directory (config,
resume, best/) `rundir.py`, each group's compiled programs `programs.py` and
`execute.py`, the one training loop of every batch or population `population.py`
(schedulers: `schedulers.py`, `halving.py`), and the ranking, summary and best/
`finish.py`.
"""

from __future__ import annotations

from typing import Any, Optional, Sequence, Union

import jax

from jaxrl.runtime import cache as compile_cache_mod
from jaxrl.runtime.devices import select_devices
from jaxrl.sweeps import execute, layout, population, programs, rundir, schedulers
from jaxrl.sweeps import wandb_log
from jaxrl.sweeps.best import BestStates
from jaxrl.sweeps.curves import Curves
from jaxrl.sweeps.finish import finish
from jaxrl.sweeps.options import METRICS_VIA, RunOptions, Setup, run_options
from jaxrl.sweeps.plan import Plan, make_plan
from jaxrl.sweeps.report import Lineage, Report, intro
from jaxrl.sweeps.result import SweepResult

__all__ = ["METRICS_VIA", "Plan", "RunOptions", "SweepResult", "make_plan",
           "select_devices", "sweep"]


def sweep(algo: Union[str, Plan], env: Union[str, tuple, None] = None,
          space: Optional[dict] = None, *,
          seeds: Union[int, Sequence[int]] = 3, total_steps: Optional[int] = None,
          num_samples: Optional[int] = None, sample_seed: int = 0,
          env_kwargs: Optional[dict] = None, out: Optional[str] = None,
          resume: bool = False, devices: Any = None, max_parallel: Optional[int] = None,
          checkpoint_every: int = 1, tensorboard: bool = False, progress: bool = True,
          metrics_via: str = "return", compile_cache: Optional[str] = compile_cache_mod.DEFAULT,
          scheduler: Any = None, wandb: Union[bool, str, dict, None] = False,
          **fixed: Any) -> SweepResult:
  """Runs every config of `space` for every seed, as few compiled programs as the
  static settings allow, sharded over `devices`.

  Args:
    algo, env: as for `jaxrl.train`; or `algo` a `Plan` (from `make_plan`) and the
      sweep's own arguments (env to env_kwargs, **fixed) left out.
    space: name -> list (grid) or `Uniform`/`LogUniform`/`Choice` (random search).
    seeds: number of seeds (0..n-1) or a list of seeds; the same in every config.
    total_steps: env steps per run.
    num_samples, sample_seed: draws of the space's distributions.
    out: run directory (config.json, metrics.jsonl, summary.json/md, plots,
      checkpoints/, best/); None writes nothing.
    resume: continue the sweep in `out` from its checkpoints.
    devices: None (all of `jax.devices()`, every host's under
      jax.distributed), a count (the first n) or a list of devices/ids.
    max_parallel: most runs in one program; more are run in batches. Without it a
      batch is halved until XLA's memory estimate fits 60% of the memory.
    checkpoint_every: learning-curve points between checkpoints (with `out`).
    tensorboard: also write TensorBoard event files, one run per (config, seed).
    progress: show progress (a bar on a terminal, plain lines otherwise).
    metrics_via: "return" (metrics come back from every per-chunk call; the
      programs can use the persistent compilation cache) or "callback" (the
      chunks of one checkpoint interval run in one program and metrics leave it
      through io_callback; JAX does not cache such programs on disk).
    compile_cache: folder of JAX's persistent compilation cache (default:
      `jaxrl.runtime.cache.default_dir()`), or None to leave it off.
    scheduler: None (the whole grid or random search), "pbt" or "halving", a
      `schedulers.PBT`/`Halving`, or a dict {"name": "pbt", "ready_every": 2, ...}
      (a sweep file's [scheduler] table): see `jaxrl.sweeps.schedulers`.
    wandb: also log to Weights & Biases, one W&B run per (config, seed) with its
      settings, seed, algo and env as the run's config, metrics against env
      steps (process 0 only; the `wandb` extra): True, a project name, or a dict
      of project/entity/group/tags/notes/mode/dir. See `jaxrl.sweeps.wandb_log`.
    **fixed: settings shared by every config.
  """
  made = dict(seeds=seeds, total_steps=total_steps, num_samples=num_samples,
              sample_seed=sample_seed, env_kwargs=env_kwargs, **fixed)
  if isinstance(algo, Plan):
    _no_plan_arguments(env=env, space=space, **made)
  plan = algo if isinstance(algo, Plan) else make_plan(algo, env, space, **made)
  opts = run_options(out, resume, max_parallel, checkpoint_every, tensorboard,
                     progress, metrics_via)._replace(wandb=wandb_log.options(wandb))
  opts = opts._replace(scheduler=schedulers.make(scheduler, plan))
  if opts.scheduler is not None and metrics_via == "callback":
    raise ValueError("a scheduler decides on each learning-curve point's returns on "
                     "the host: use metrics_via='return'")
  devs = select_devices(devices)
  compile_cache_mod.enable(compile_cache)
  return _run(plan, opts, devs)


_PLAN_DEFAULTS = dict(env=None, space=None, seeds=3, total_steps=None, num_samples=None,
                      sample_seed=0, env_kwargs=None)


def _no_plan_arguments(**given: Any) -> None:
  """With a ready Plan, the arguments that make one must keep their defaults."""
  named = [k for k, v in given.items()
           if k not in _PLAN_DEFAULTS or v != _PLAN_DEFAULTS[k]]
  if named:
    raise TypeError(f"sweep(plan, ...) takes run options only; {named} belong to the "
                    "plan (pass them to make_plan)")


# --------------------------------------------------------------------- loop
def _run(plan: Plan, opts: RunOptions, devices: list) -> SweepResult:
  """Runs a plan group by group, batch by batch; writes metrics, checkpoints and
  the summary to `opts.out`."""
  setup = Setup(plan, opts, devices, execute.make_mesh(devices),
                jax.process_index() == 0 and opts.out is not None, rundir.NOT_RESUMED)
  resumed, lock = _open_out(setup)
  try:
    return _locked_run(setup._replace(resumed=resumed))
  finally:
    if lock is not None:
      lock.release()


def _locked_run(setup: Setup) -> SweepResult:
  plan, opts = setup.plan, setup.opts
  curves = Curves(len(plan.seeds))
  curves.add_lines(setup.resumed.lines, plan.seeds)
  steps_before = curves.steps_done()   # what earlier sessions ran (not timed here)
  batches: list = []
  report = Report(plan, curves, batches, opts.out if setup.writer else None,
                  tensorboard=opts.tensorboard,
                  progress=opts.progress and jax.process_index() == 0,
                  wandb=opts.wandb if jax.process_index() == 0 else None)
  lineage = Lineage(plan, setup.resumed.lines if opts.scheduler is not None else ())
  report.progress.message(intro(plan, devices=setup.devices))
  sinks = population.Sinks(report, lineage, batches, BestStates(len(plan.seeds)))
  sizes = dict(setup.resumed.sizes)
  compile_s = run_s = 0.0
  chunks = 0
  try:
    for group in _layout(setup, setup.resumed.sizes):
      program, exe, seconds = programs.build_group(setup, group, report)
      compile_s += seconds
      _record_size(setup, sizes, group.index, exe.batch_size)
      # A plain sweep trains each batch as a population of its own; a scheduler
      # acts on the whole group's runs at once.
      if opts.scheduler is None:
        pops = layout.split(group.runs, exe.batch_size)
      else:
        opts.scheduler.check_batch(exe.batch_size, len(group.runs))
        pops = [group.runs]
      for i, runs in enumerate(pops):
        t, n = population.train(setup, group.index, i, runs, exe, program.num_evals,
                                sinks)
        run_s, chunks = run_s + t, chunks + n
  finally:
    report.close()
  return finish(setup, curves, sinks.best, compile_s, run_s, batches, chunks,
                lineage.lines, curves.steps_done() - steps_before)


def _layout(setup: Setup, sizes: dict, whole_groups: bool = False) -> list:
  """[layout.Group] with each group's runs per program (`sizes`: as a resumed sweep
  ran them). A halving sweep's programs hold one block of runs. `whole_groups`: one
  batch per group, as a scheduler checkpoints them (its whole population in one
  directory, whatever the runs per program call)."""
  plan, opts = setup.plan, setup.opts
  groups = layout.groups([idx for _, idx in plan.groups], len(plan.seeds),
                         len(setup.devices), opts.max_parallel, sizes)
  if isinstance(opts.scheduler, schedulers.Halving):
    block = schedulers.block_size(opts.scheduler, len(plan.configs), len(plan.seeds),
                                  plan.statics[0].num_evals, len(setup.devices),
                                  opts.max_parallel)
    groups = [g._replace(size=sizes.get(g.index, block)) for g in groups]
  if whole_groups:
    groups = [g._replace(size=max(g.size, len(g.runs))) for g in groups]
  return groups


def _open_out(setup: Setup):
  """(where each batch stopped, the run directory's lock): checks and writes
  config.json, and on resume reads back where each batch stopped."""
  opts, plan = setup.opts, setup.plan
  if opts.out is None:
    return rundir.NOT_RESUMED, None
  record = {**plan.resolved(), "devices": len(setup.devices),
            "max_parallel": opts.max_parallel, "metrics_via": opts.metrics_via,
            "checkpoint_every": opts.checkpoint_every}
  if opts.scheduler is not None:
    record["scheduler"] = schedulers.record(opts.scheduler)
  lock = rundir.open_run(opts.out, record, opts.resume, setup.writer)
  try:
    resumed = rundir.NOT_RESUMED
    if opts.resume:
      resumed = rundir.resumed(opts.out,
                               lambda sizes: _layout(setup, sizes,
                                                     opts.scheduler is not None),
                               plan.seeds, setup.writer,
                               subsets=isinstance(opts.scheduler, schedulers.Halving))
    rundir.barrier("jaxrl-sweep-prepared")
  except BaseException:
    if lock is not None:
      lock.release()
    raise
  return resumed, lock


def _record_size(setup: Setup, sizes: dict, group: int, size: int) -> None:
  """Keeps a group's batch size as run in layout.json (before its first batch)."""
  if setup.opts.out is None:
    return
  sizes[group] = size
  if setup.writer:
    rundir.write_layout(setup.opts.out, sizes)


