"""The one loop of every sweep: a population of runs trained point by point,

    pop = init or restore                          # blocks of runs, sharded
    for c in range(start, num_evals):
      metrics = pop.step(c)                        # one program call per block
      lines, acted = scheduler.act(pop, ...)       # PBT / halving may change pop
      report(metrics, lines); checkpoint(pop)

A plain sweep runs each batch of a group as one population of one block, with the
scheduler `schedulers.NEVER`, which never acts; a PBT or halving sweep runs a
group's runs as one population, in as many blocks of the group's program size as
its live runs need (`jaxrl.sweeps.schedulers`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from typing import Any, Callable, NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl import algorithms
from jaxrl.runtime.checkpoint import Checkpoints
from jaxrl.program import ceil_div
from jaxrl.sweeps import execute, layout, rundir, schedulers
from jaxrl.sweeps.options import Setup


class Population:
  """The live runs of one population, in blocks of `size` runs (the last padded
  with copies of its last run): one program call per block and point.

  live: [Run]; states: [block states], leaves [size, ...] sharded on "runs";
  hparams: the runs' HParams as numpy [blocks * size] (`hps`: sharded per block);
  tags: each block's batch tag (`Report`, the program's metrics sink)."""

  def __init__(self, setup: Setup, exe, live: list, hparams: Any,
               new_tag: Callable[[list], int]):
    self.setup, self.exe, self.size = setup, exe, exe.batch_size
    self.live, self.states = list(live), []
    self._new_tag, self._jitted = new_tag, {}
    self.set_hparams(hparams)
    self.tags = [new_tag(blk) for blk in layout.split(self.live, self.size)]

  def set_hparams(self, hparams: Any) -> None:
    b = self.size
    self.hparams = hparams
    n = len(jax.tree.leaves(hparams)[0]) // b
    self.hps = [self.setup.sharded(jax.tree.map(lambda x: np.asarray(x)[j * b:(j + 1) * b],
                                                hparams)) for j in range(n)]

  def jit(self, fn: Callable) -> Callable:
    """fn jitted once per population, its outputs sharded on "runs"."""
    if fn not in self._jitted:
      self._jitted[fn] = jax.jit(fn, out_shardings=self.setup.runs_sharding)
    return self._jitted[fn]

  def step(self, c: int) -> list:
    """Point c of every block, dispatched back to back: [metrics | ()] per block."""
    stepped = [self.exe.step(s, hp, jnp.int32(c), jnp.int32(t))
               for s, hp, t in zip(self.states, self.hps, self.tags)]
    self.states = [s for s, _ in stepped]
    return [m for _, m in stepped]

  def records(self, names: list) -> dict:
    """Live run index -> {"hparams": its values of `names`} (a scheduler's lines)."""
    return {i: {"hparams": {n: float(getattr(self.hparams, n)[i]) for n in names}}
            for i in range(len(self.live))}

  def take(self, idx: list) -> None:
    """Keeps the live runs `idx` (their states gathered, cut into new blocks)."""
    b = self.size
    self.live = [self.live[i] for i in idx]
    idx = np.asarray(layout.pad(list(idx), ceil_div(len(idx), b) * b))
    gather = self.jit(_take_runs)
    self.states = [gather(self.states, jnp.asarray(idx[k:k + b]))
                   for k in range(0, len(idx), b)]
    self.set_hparams(jax.tree.map(lambda x: np.asarray(x)[idx], self.hparams))
    self.tags = [self._new_tag(blk) for blk in layout.split(self.live, b)]

  def cut(self, whole: Any) -> None:
    """The blocks from the whole population's states laid end to end."""
    b, n = self.size, len(self.hps)
    self.states = [whole] if n == 1 else [self.jit(_take_runs)([whole], jnp.arange(
        j * b, (j + 1) * b)) for j in range(n)]

  def whole(self) -> Any:
    """Every block's states laid end to end (one checkpoint)."""
    if len(self.states) == 1:
      return self.states[0]
    return self.jit(_take_runs)(self.states, jnp.arange(len(self.states) * self.size))

  def meta(self, done: int, with_hparams: bool) -> dict:
    """A checkpoint's record: where it stands and which runs it holds (a
    scheduler's also their hyperparameters, which it may have changed)."""
    meta = {"batch": self.tags[0], "next_eval": done,
            "runs": [list(r) for r in self.live]}
    if with_hparams:
      meta["hparams"] = {n: [float(x) for x in np.asarray(getattr(self.hparams, n))]
                         for n in self.setup.plan.swept}
    return meta

  def host(self) -> Any:
    """numpy copy of the live runs' states ([len(live), ...] leaves)."""
    return jax.tree.map(lambda *xs: np.concatenate(xs)[:len(self.live)],
                        *[execute.host_copy(s) for s in self.states])


class Sinks(NamedTuple):
  """Where a sweep's populations send what they produce."""
  report: Any      # report.Report: curves, metrics.jsonl, progress
  lineage: Any     # report.Lineage: a scheduler's record per run and point
  batches: list    # [layout.Batch] by program tag (SweepResult.batches)
  best: Any        # best.BestStates: the best config's final states


def train(setup: Setup, g: int, index: int, runs: list, exe, num_evals: int,
          sinks: Sinks) -> tuple[float, int]:
  """Population `index` of group g (its checkpoints in checkpoint_dir(out, g,
  index)) from where it stopped to the end; its final states go to `sinks.best`.
  Returns (run seconds, program calls)."""
  out, report = setup.opts.out, sinks.report
  with (Checkpoints(rundir.checkpoint_dir(out, g, index)) if out is not None
        else contextlib.nullcontext()) as ck:
    # Closed also when a run stops early (an error, an interrupt): the manager's
    # threads and files are released now, not whenever it is collected.
    start = setup.resumed.positions.get((g, index), 0)
    new_tag = lambda blk: _new_batch(sinks.batches, g, blk, exe.batch_size)
    pop = _start(setup, exe, runs, ck, start, new_tag)
    if start and setup.opts.scheduler is None:
      setup.notice(report.progress, f"[jaxrl] batch {pop.tags[0]}: resumed at "
                   f"learning-curve point {start}/{num_evals}")
    elif start:
      setup.notice(report.progress, f"[jaxrl] resumed at learning-curve point "
                   f"{start}/{num_evals} ({len(pop.live)} runs)")
    report.progress.start(report.curves.steps_done())
    seconds, calls = _points(setup, pop, ck, start, num_evals, sinks)
  sinks.best.add(pop.live, pop.host(), report.curves.score)
  return seconds, calls


def _points(setup: Setup, pop: Population, ck: Optional[Checkpoints], start: int,
            num_evals: int, sinks: Sinks) -> tuple[float, int]:
  """The loop: step, act, report, checkpoint."""
  sched, report = setup.opts.scheduler or schedulers.NEVER, sinks.report
  every, b, per_call = setup.opts.checkpoint_every, pop.size, pop.exe.evals_per_call
  t0, calls = time.perf_counter(), 0
  for c in range(start, num_evals, per_call):
    tags, n = pop.tags, len(pop.live)
    ms = pop.step(c)
    calls += len(ms)
    acted = False
    if ms[0] == ():   # metrics_via="callback": reported from inside the program
      jax.block_until_ready(pop.states)
    else:
      returns = None if sched is schedulers.NEVER else np.concatenate(
          [np.asarray(m["eval_return"]) for m in ms])
      extra, acted = sched.act(pop, setup.plan, c, num_evals, returns, report.curves)
      for j, (t, m) in enumerate(zip(tags, ms)):
        mine = None if extra is None else {
            i - j * b: extra[i] for i in range(j * b, min((j + 1) * b, n))}
        report(t, c, m, mine)
        if mine:
          sinks.lineage.add(sinks.batches[t], c, m, mine)
    done = c + per_call
    if ck is not None and (done % every == 0 or acted or done == num_evals):
      ck.save(done, pop.whole(), pop.meta(done, sched is not schedulers.NEVER))
  jax.block_until_ready(pop.states)
  return time.perf_counter() - t0, calls


def _start(setup: Setup, exe, runs: list, ck: Optional[Checkpoints], start: int,
           new_tag: Callable) -> Population:
  """The population at point `start`: fresh (init) or from its checkpoint, which
  says which runs it holds (halving: the survivors) and, under a scheduler, their
  hyperparameters."""
  b, plan = exe.batch_size, setup.plan
  if not start:
    pop = Population(setup, exe, runs, host_hparams(plan, runs, ceil_div(len(runs), b) * b),
                     new_tag)
    pop.states = [exe.init(_keys(setup, blk, b), hp)
                  for blk, hp in zip(layout.split(runs, b), pop.hps)]
    return pop
  meta = ck.meta(start)
  live = [tuple(r) for r in meta["runs"]]
  size = ceil_div(len(live), b) * b
  hparams = host_hparams(plan, live, size)
  if "hparams" in meta:
    hparams = dataclasses.replace(hparams, **{n: np.asarray(v, np.float32)
                                              for n, v in meta["hparams"].items()})
  like = jax.tree.map(lambda x: jax.ShapeDtypeStruct((size,) + x.shape[1:], x.dtype,
                                                     sharding=x.sharding),
                      exe.state_shapes)
  whole, _ = ck.restore(start, like)
  pop = Population(setup, exe, live, hparams, new_tag)
  pop.cut(whole)
  return pop


def host_hparams(plan, runs: list, size: int) -> Any:
  """The runs' traced hyperparameters as one HParams of numpy [size] arrays (padded
  with copies of the last run's)."""
  padded = layout.pad(runs, size)
  return jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]),
                      *[algorithms.as_leaves(plan.hparams[c]) for c, _ in padded])


def _keys(setup: Setup, runs: list, size: int) -> jax.Array:
  """[size, 2] PRNG keys of `runs` (seed s: PRNGKey(s)), padded, sharded."""
  padded = layout.pad(runs, size)
  seeds = setup.plan.seeds
  return setup.sharded(np.stack([np.asarray(jax.random.PRNGKey(seeds[s]))
                                 for _, s in padded]))


def _take_runs(blocks: list, idx: jax.Array) -> Any:
  """The runs `idx` (into the blocks laid end to end) of a list of blocks of states
  (leaves [b, ...] each -> [len(idx), ...])."""
  return jax.tree.map(lambda *xs: jnp.concatenate(xs)[idx], *blocks)


def _new_batch(batches: list, g: int, runs: list, size: int) -> int:
  """Registers a block's runs as a batch; its tag."""
  batches.append(layout.Batch(g, list(runs), size))
  return len(batches) - 1
