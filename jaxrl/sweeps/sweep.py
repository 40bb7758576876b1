"""`jaxrl.sweep`: configs x seeds in one compiled program, sharded over devices.

    result = jaxrl.sweep("ppo", "brax/inverted_pendulum", {"lr": [3e-4, 1e-3, 3e-3]},
                         seeds=3, total_steps=200_000, out="runs/pendulum")
    print(result.table())

Only traced hyperparameters (the algorithm's `HParams`) vary inside one program;
a swept static field (`Config`: network width, num_envs, ...) splits the sweep into
one program per static setting ("groups", reported). Every run is reproducible
from its config and seed alone: seed s gets `PRNGKey(s)` in every config.

The loop here is short: the batch layout is `layout.py`, the run directory (config,
resume, best/) `rundir.py`, the learning curves `curves.py`, the best states
`best.py`, and one batch's compiled programs `execute.py`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import time
import warnings
from typing import Any, NamedTuple, Optional, Sequence, Union

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

from envs import checks
from jaxrl import cache as compile_cache_mod
from jaxrl import algorithms, compiled, training
from jaxrl.checkpoint import Checkpoints
from jaxrl.devices import select_devices
from jaxrl.program import ceil_div
from jaxrl.progress import Progress
from jaxrl.sweeps import execute, layout, rundir, schedulers
from jaxrl.sweeps import wandb_log
from jaxrl.sweeps import summary as summ
from jaxrl.sweeps.best import BestStates, train_result
from jaxrl.sweeps.curves import Curves
from jaxrl.sweeps.plan import Plan, make_plan
from jaxrl.sweeps.report import Report, intro

__all__ = ["METRICS_VIA", "Plan", "SweepResult", "make_plan", "select_devices", "sweep"]

METRICS_VIA = ("return", "callback")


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
      `jaxrl.cache.default_dir()`), or None to leave it off.
    scheduler: None (the whole grid or random search), "pbt" or "halving", a
      `schedulers.PBT`/`Halving`, or a dict {"name": "pbt", "ready_every": 2, ...}
      (a sweep file's [scheduler] table): see `jaxrl.sweeps.schedulers`.
    wandb: also log to Weights & Biases, one W&B run per (config, seed) with its
      settings, seed, algo and env as the run's config, metrics against env
      steps (process 0 only; the `wandb` extra): True, a project name, or a dict
      of project/entity/group/tags/notes/mode/dir. See `jaxrl.sweeps.wandb_log`.
    **fixed: settings shared by every config.
  """
  if isinstance(algo, Plan):
    _no_plan_arguments(env=env, space=space, seeds=seeds, total_steps=total_steps,
                       num_samples=num_samples, sample_seed=sample_seed,
                       env_kwargs=env_kwargs, **fixed)
    plan = algo
  else:
    plan = make_plan(algo, env, space, seeds=seeds, total_steps=total_steps,
                     num_samples=num_samples, sample_seed=sample_seed,
                     env_kwargs=env_kwargs, **fixed)
  opts = _run_options(out, resume, max_parallel, checkpoint_every, tensorboard,
                      progress, metrics_via)._replace(wandb=wandb_log.options(wandb))
  sched = schedulers.make(scheduler, plan)
  if sched is not None and metrics_via == "callback":
    raise ValueError("a scheduler decides on each learning-curve point's returns on "
                     "the host: use metrics_via='return'")
  opts = opts._replace(scheduler=sched)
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


def _run_options(out, resume, max_parallel, checkpoint_every, tensorboard, progress,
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


# --------------------------------------------------------------------- loop
class _Setup(NamedTuple):
  """What stays fixed while a plan runs."""
  plan: Plan
  opts: RunOptions
  devices: list
  mesh: Any
  writer: bool             # this process writes the run directory
  resumed: rundir.Resumed  # where an earlier run stopped (empty: a fresh run)


def _run(plan: Plan, opts: RunOptions, devices: list) -> SweepResult:
  """Runs a plan group by group, batch by batch; writes metrics, checkpoints and
  the summary to `opts.out`."""
  setup = _Setup(plan, opts, devices, execute.make_mesh(devices),
                 jax.process_index() == 0 and opts.out is not None, rundir.NOT_RESUMED)
  resumed, lock = _open_out(setup)
  try:
    return _locked_run(setup._replace(resumed=resumed))
  finally:
    if lock is not None:
      lock.release()


def _locked_run(setup: _Setup) -> SweepResult:
  plan, opts = setup.plan, setup.opts
  curves = Curves(len(plan.seeds))
  curves.add_lines(setup.resumed.lines, plan.seeds)
  steps_before = curves.steps_done()   # what earlier sessions ran (not timed here)
  report = Report(plan, curves, opts.out if setup.writer else None,
                  tensorboard=opts.tensorboard,
                  progress=opts.progress and jax.process_index() == 0,
                  wandb=opts.wandb if jax.process_index() == 0 else None)
  if opts.scheduler is not None:
    report.lines.extend(setup.resumed.lines)
  report.progress.message(intro(plan, devices=setup.devices))
  best, sizes = BestStates(len(plan.seeds)), dict(setup.resumed.sizes)
  compile_s = run_s = 0.0
  chunks = 0
  try:
    for group in _layout(setup, setup.resumed.sizes):
      program, exe, seconds = _build_group(setup, group, report)
      compile_s += seconds
      _record_size(setup, sizes, group.index, exe.batch_size)
      if opts.scheduler is not None:
        t, n = _train_scheduled(setup, group, program, exe, report, best)
      else:
        t, n = _run_group(setup, group.index, group.runs, program.num_evals, exe,
                          report, best)
      run_s, chunks = run_s + t, chunks + n
  finally:
    report.close()
  return _finish(setup, curves, best, compile_s, run_s, report.batches, chunks,
                 report.lines, curves.steps_done() - steps_before)


def _layout(setup: _Setup, sizes: dict, population: bool = False) -> list:
  """[layout.Group] with each group's runs per program (`sizes`: as a resumed sweep
  ran them). A halving sweep's programs hold one block of runs. `population`: one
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
  if population:
    groups = [g._replace(size=max(g.size, len(g.runs))) for g in groups]
  return groups


def _open_out(setup: _Setup):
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


def _record_size(setup: _Setup, sizes: dict, group: int, size: int) -> None:
  """Keeps a group's batch size as run in layout.json (before its first batch)."""
  if setup.opts.out is None:
    return
  sizes[group] = size
  if setup.writer:
    rundir.write_layout(setup.opts.out, sizes)


def _build_group(setup: _Setup, group: layout.Group, report: Report):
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


def _compile(setup: _Setup, config, program, example, size: int, per_call: int, sink,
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


def _executables(setup: _Setup, config, program, example, size: int, per_call: int,
                 sink):
  """A program's compiled init and step for `size` runs, kept in process
  (`jaxrl.compiled`): a later sweep of the same static setting, batch size and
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


def _run_group(setup: _Setup, g: int, runs: list, num_evals: int, exe,
               report: Report, best: BestStates) -> tuple[float, int]:
  """Runs a group's batches; returns (seconds spent running them, program calls)."""
  seconds, calls = 0.0, 0
  for b, batch in enumerate(layout.split(runs, exe.batch_size)):
    tag = len(report.batches)
    report.batches.append(layout.Batch(g, batch, exe.batch_size))
    out = setup.opts.out
    with (Checkpoints(rundir.checkpoint_dir(out, g, b)) if out is not None
          else contextlib.nullcontext()) as ck:
      # Closed also when a run stops early (an error, an interrupt): the manager's
      # threads and files are released now, not whenever it is collected.
      start = setup.resumed.positions.get((g, b), 0)
      states, t = _train_batch(setup, exe, num_evals, tag, batch, ck, start, report)
    seconds += t
    calls += len(range(start, num_evals, exe.evals_per_call))
    best.add(batch, execute.host_copy(states), report.curves.score)
  return seconds, calls


def _train_batch(setup: _Setup, exe, num_evals: int, tag: int, batch: list,
                 ck: Optional[Checkpoints], start: int, report: Report):
  """(final states, seconds): one batch from point `start` (its checkpoint) on."""
  keys, hps = _inputs(setup, batch, exe.batch_size)
  if start:
    states, _ = ck.restore(start, exe.state_shapes)
    _notice(report, f"[jaxrl] batch {tag}: resumed at learning-curve point "
            f"{start}/{num_evals}")
  else:
    states = exe.init(keys, hps)
  report.progress.start(report.curves.steps_done())
  every = setup.opts.checkpoint_every
  t0 = time.perf_counter()
  for c in range(start, num_evals, exe.evals_per_call):
    states, m = exe.step(states, hps, jnp.int32(c), jnp.int32(tag))
    if m != ():
      report(tag, c, m)
    else:
      jax.block_until_ready(states)
    done = c + exe.evals_per_call
    if ck is not None and (done % every == 0 or done == num_evals):
      ck.save(done, states, {"batch": tag, "next_eval": done,
                             "runs": [list(r) for r in batch]})
  return states, time.perf_counter() - t0


def _notice(report: Report, text: str) -> None:
  """A line that is no progress (shown with progress=False too), on process 0."""
  if jax.process_index() == 0:
    report.progress.notice(text)


def _inputs(setup: _Setup, batch: list, size: int):
  """(keys [B, 2], hparams [B]) of a batch padded to `size`, sharded on "runs"."""
  plan = setup.plan
  padded = layout.pad(batch, size)
  keys = np.stack([np.asarray(jax.random.PRNGKey(plan.seeds[s])) for _, s in padded])
  hps = jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]),
                     *[algorithms.as_leaves(plan.hparams[c]) for c, _ in padded])
  return _sharded(setup, keys), _sharded(setup, hps)


def _sharded(setup: _Setup, tree: Any) -> Any:
  """Host arrays [B, ...] as global arrays sharded on "runs"."""
  sh = NamedSharding(setup.mesh, PartitionSpec(execute.RUNS))
  return jax.tree.map(lambda x: execute.global_array(np.asarray(x), sh), tree)


# --------------------------------------------------------------- schedulers
def _train_scheduled(setup: _Setup, group: layout.Group, program, exe, report: Report,
                     best: BestStates) -> tuple[float, int]:
  """A group's runs as one population under a PBT or halving scheduler, acted on
  between learning-curve points. The live runs are held in blocks of
  `exe.batch_size` (PBT: one block, the whole population; halving: as many as the
  live runs need, so every rung calls the one program). Returns (run seconds,
  program calls)."""
  sched, plan, out = setup.opts.scheduler, setup.plan, setup.opts.out
  g, runs, num_evals = group.index, group.runs, program.num_evals
  b = exe.batch_size
  halving = isinstance(sched, schedulers.Halving)
  if not halving and b < len(runs):
    raise ValueError(f"a {sched.name} scheduler needs every run in one program; the "
                     f"{len(runs)} runs were split into batches of {b} "
                     "(max_parallel, or the memory estimate): use fewer configs or "
                     "seeds, or give max_parallel >= the number of runs")
  runs_sh = NamedSharding(setup.mesh, PartitionSpec(execute.RUNS))
  gather = jax.jit(_take_runs, out_shardings=runs_sh)
  exploit = jax.jit(schedulers.exploit, out_shardings=runs_sh)

  def cut(population, n: int) -> list:   # [n * b, ...] -> n blocks [b, ...]
    if n == 1:
      return [population]
    return [gather([population], jnp.arange(j * b, (j + 1) * b)) for j in range(n)]

  def hp_blocks(hp_host) -> list:   # numpy [n * b] -> n sharded blocks [b]
    n = len(jax.tree.leaves(hp_host)[0]) // b
    return [_sharded(setup, jax.tree.map(lambda x: np.asarray(x)[j * b:(j + 1) * b],
                                         hp_host)) for j in range(n)]

  start = setup.resumed.positions.get((g, 0), 0)
  live = list(runs)
  seconds, calls = 0.0, 0
  with (Checkpoints(rundir.checkpoint_dir(out, g, 0)) if out is not None
        else contextlib.nullcontext()) as ck:
    if start:
      meta = ck.meta(start)
      live = [tuple(r) for r in meta["runs"]]
      nb = ceil_div(len(live), b)
      like = jax.tree.map(lambda x: jax.ShapeDtypeStruct((nb * b,) + x.shape[1:], x.dtype,
                                                         sharding=x.sharding),
                          exe.state_shapes)
      population, _ = ck.restore(start, like)
      states = cut(population, nb)
      hp_host = _hparams_with(_host_hparams(plan, live, nb * b), meta["hparams"])
      _notice(report, f"[jaxrl] resumed at learning-curve point "
              f"{start}/{num_evals} ({len(live)} runs)")
    else:
      hp_host = _host_hparams(plan, live, ceil_div(len(live), b) * b)
    hps = hp_blocks(hp_host)
    if not start:
      states = [exe.init(_inputs(setup, blk, b)[0], hp)
                for blk, hp in zip(layout.split(live, b), hps)]
    tags = [_new_batch(report, g, blk, b) for blk in layout.split(live, b)]
    report.progress.start(report.curves.steps_done())
    t0 = time.perf_counter()
    for c in range(start, num_evals):
      stepped = [exe.step(s, hp, jnp.int32(c), jnp.int32(t))
                 for s, hp, t in zip(states, hps, tags)]   # dispatched back to back
      calls += len(stepped)
      states, ms = [s for s, _ in stepped], [m for _, m in stepped]
      returns = np.concatenate([np.asarray(m["eval_return"]) for m in ms])
      extra = {i: {"hparams": {n: float(getattr(hp_host, n)[i]) for n in plan.swept}}
               for i in range(len(live))}
      acted = schedulers.ready(sched, c, num_evals)
      if acted and halving:
        scores = schedulers.window_scores(sched, live, c, num_evals, report.curves.points,
                                          returns[:len(live)])
        keep = schedulers.survivors(sched, live, scores)
        acted = len(keep) < len({r[0] for r in live})   # a rung that stops someone
        if acted:
          for i, r in enumerate(live):
            if r[0] not in keep:
              extra[i]["stopped"] = True
      elif acted:
        current = {n: np.asarray(getattr(hp_host, n)) for n in plan.swept}
        src, new, copies = schedulers.pbt_step(sched, plan, c, returns, current,
                                               len(live))
        for i, j in copies.items():
          extra[i]["copied_from"] = [live[j][0], plan.seeds[live[j][1]]]
          extra[i]["next_hparams"] = {n: float(new[n][i]) for n in plan.swept}
      for j, (t, m) in enumerate(zip(tags, ms)):
        report(t, c, m, {i - j * b: extra[i]
                         for i in range(j * b, min((j + 1) * b, len(live)))})
      if acted and halving:
        idx = [i for i, r in enumerate(live) if r[0] in keep]
        live = [live[i] for i in idx]
        idx = np.asarray(layout.pad(idx, ceil_div(len(idx), b) * b))
        states = [gather(states, jnp.asarray(idx[k:k + b]))
                  for k in range(0, len(idx), b)]
        hp_host = jax.tree.map(lambda x: np.asarray(x)[idx], hp_host)
        hps = hp_blocks(hp_host)
        tags = [_new_batch(report, g, blk, b) for blk in layout.split(live, b)]
      elif acted:
        # Salted by member and point, not by the padded batch size, so the copies'
        # keys (and the run) are the same on any number of devices.
        salt = np.arange(b, dtype=np.uint32) + np.uint32((c * len(runs)) % 2**31)
        states = [exploit(states[0], jnp.asarray(src), jnp.asarray(salt))]
        hp_host = dataclasses.replace(hp_host, **new)
        hps = hp_blocks(hp_host)
      done = c + 1
      if ck is not None and (done % setup.opts.checkpoint_every == 0 or acted
                             or done == num_evals):
        population = states[0] if len(states) == 1 else \
            gather(states, jnp.arange(len(states) * b))
        ck.save(done, population, {
            "batch": tags[0], "next_eval": done, "runs": [list(r) for r in live],
            "hparams": {n: [float(x) for x in np.asarray(getattr(hp_host, n))]
                        for n in plan.swept}})
    jax.block_until_ready(states)
    seconds = time.perf_counter() - t0
  host = jax.tree.map(lambda *xs: np.concatenate(xs)[:len(live)],
                      *[execute.host_copy(s) for s in states])
  best.add(live, host, report.curves.score)
  return seconds, calls


def _take_runs(blocks: list, idx: jax.Array) -> Any:
  """The runs `idx` (into the blocks laid end to end) of a list of blocks of states
  (leaves [b, ...] each -> [len(idx), ...])."""
  return jax.tree.map(lambda *xs: jnp.concatenate(xs)[idx], *blocks)


def _new_batch(report: Report, g: int, live: list, size: int) -> int:
  report.batches.append(layout.Batch(g, list(live), size))
  return len(report.batches) - 1


def _host_hparams(plan: Plan, runs: list, size: int) -> Any:
  """The runs' traced hyperparameters as one HParams of numpy [size] arrays."""
  padded = layout.pad(runs, size)
  return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]),
                      *[algorithms.as_leaves(plan.hparams[c]) for c, _ in padded])


def _hparams_with(hp: Any, values: dict) -> Any:
  """`hp` with the swept names' values as a checkpoint recorded them (float32)."""
  return dataclasses.replace(hp, **{n: np.asarray(v, np.float32)
                                    for n, v in values.items()})


# ------------------------------------------------------------------- finish
def _finish(setup: _Setup, curves: Curves, best: BestStates, compile_s: float,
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
  if isinstance(sched, schedulers.Halving):   # survivors first, then by rung
    stopped = {l["config"]: l["eval"] for l in lines if l.get("stopped")}
    for r in rows:
      r["stopped_at"] = stopped.get(r["config"])
    ranking = summ.rank([r for r in rows if r["stopped_at"] is None])
    later = sorted([r for r in rows if r["stopped_at"] is not None],
                   key=lambda r: (-r["stopped_at"], -(r["iqm"] if r["iqm"] is not None
                                                      else -np.inf)))
    for i, r in enumerate(later):
      r["rank"] = len(ranking) + i + 1
    ranking += later
  else:
    ranking = summ.rank(rows)
  b = ranking[0]["config"]
  best_result = _best_result(plan, b, best, curves)
  summary = _summary(setup, ranking, b, _timings(compile_s, run_s, chunks, timed_steps),
                     curves.steps_done())
  if sched is not None:
    summary["scheduler"] = _scheduler_summary(setup, curves, lines)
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


def _scheduler_summary(setup: _Setup, curves: Curves, lines: list) -> dict:
  """What the scheduler did, for summary.json and SweepResult.scheduler."""
  plan, sched = setup.plan, setup.opts.scheduler
  out = dict(schedulers.record(sched))
  if isinstance(sched, schedulers.PBT):
    scores = {run: (v if v is not None and np.isfinite(v) else -np.inf)
              for run, v in curves.latest.items()}
    member = max(scores, key=lambda r: (scores[r], -r[0], -r[1]))
    out["best_member"] = {"config": member[0], "seed": plan.seeds[member[1]],
                          "final_return": curves.latest.get(member)}
    out["exploits"] = sum(1 for l in lines if l.get("copied_from") is not None)
    out["schedule"] = schedulers.lineage(lines, member, plan.seeds)
  else:
    rungs: dict = {}
    for l in lines:
      if l.get("stopped"):
        rungs.setdefault(l["eval"], set()).add(l["config"])
    out["rungs"] = [{"eval": e, "stopped": sorted(v)} for e, v in sorted(rungs.items())]
    done = curves.steps_done()
    per_run = max(curves.latest_step.values(), default=0)
    full = per_run * len(plan.configs) * len(plan.seeds)
    out["env_steps"], out["grid_env_steps"] = done, full
    out["saved_fraction"] = 1 - done / full if full else None
  return out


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
  from jaxrl.continuation import steps_per_run
  steps = [steps_per_run(c) for c in plan.statics]
  return steps[0] if len(set(steps)) == 1 else steps


def _summary(setup: _Setup, ranking: list, b: int, timings: dict,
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
    # stacklevel: the line in `sweep` (_warn_diverged <- _finish <- _run <- sweep).
    warnings.warn(training.DivergenceWarning(
        f"{n_div} of {n_runs} runs diverged (see the 'diverged' column); "
        "their updates stopped at the first non-finite loss"), stacklevel=4)
