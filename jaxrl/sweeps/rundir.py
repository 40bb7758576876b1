"""A sweep's run directory: its files, the resume checks and the best/ checkpoint.

    config.json        the resolved sweep (`Plan.resolved()`) and its run options
    layout.json        group -> runs per program, as run (after any halving)
    metrics.jsonl      one line per learning-curve point (`metrics.py`)
    summary.json/md    the ranking (`summary.py`)
    checkpoints/group-<g>-batch-<b>/   each batch's latest states
    best/              the best config's final states, all seeds
    .jaxrl.lock        held (flock) by the process that runs the sweep

Only process 0 writes files; every process reads them and takes part in the
orbax saves, and `barrier` keeps the processes of a multi-host run in step (each
meeting times out after `$JAXRL_BARRIER_TIMEOUT_S` seconds, default 600).

What a directory guarantees: one process at a time runs in it (an exclusive lock
for the life of the run; a second launch or resume is refused at once); a folder
that holds something else is never written into; every JSON file is replaced
whole (a temporary file, fsynced, renamed); metrics.jsonl loses at most a torn
last line, and a resume checks that every run has its points up to the
checkpoint it restarts from (an unreadable or mismatched checkpoint falls back to
the one before it, or the batch starts again).
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import sys
from typing import Any, Callable, NamedTuple, Optional

import jax
import numpy as np

from jaxrl.runtime.checkpoint import Checkpoints
from jaxrl.sweeps import layout as layout_mod, metrics as mlog

CONFIG_FILE = "config.json"
LAYOUT_FILE = "layout.json"
SUMMARY_FILE = "summary.json"
LOCK_FILE = ".jaxrl.lock"
BARRIER_TIMEOUT_S = 600.0


def jsonable(x: Any) -> Any:
  """`x` with numpy scalars as Python numbers and tuples as lists."""
  if isinstance(x, dict):
    return {k: jsonable(v) for k, v in x.items()}
  if isinstance(x, (list, tuple)):
    return [jsonable(v) for v in x]
  if isinstance(x, (np.integer,)):
    return int(x)
  if isinstance(x, (np.floating,)):
    return float(x)
  return x


_barriers = {"n": 0}


def barrier(name: str) -> None:
  """All processes of a multi-host run meet here (a no-op in one process); waits at
  most `$JAXRL_BARRIER_TIMEOUT_S` seconds (default 600), then raises: a process
  that stopped on an error never leaves the others waiting forever."""
  if jax.process_count() == 1:
    return
  timeout = float(os.environ.get("JAXRL_BARRIER_TIMEOUT_S", BARRIER_TIMEOUT_S))
  _barriers["n"] += 1
  from jax._src import distributed
  client = distributed.global_state.client
  if client is None:  # not under jax.distributed (e.g. a TPU pod's own runtime)
    from jax.experimental import multihost_utils
    multihost_utils.sync_global_devices(name)
    return
  try:
    client.wait_at_barrier(f"{name}-{_barriers['n']}", int(timeout * 1000))
  except Exception as e:  # JaxRuntimeError: DEADLINE_EXCEEDED, or a peer that left
    raise RuntimeError(
        f"jaxrl sweep: process {jax.process_index()} waited {timeout:.0f} s at "
        f"'{name}' for the other processes (did one stop on an error? see its "
        f"output; JAXRL_BARRIER_TIMEOUT_S sets the wait): {str(e).splitlines()[0]}") \
        from None


def read_config(out: str) -> dict:
  """The record in `<out>/config.json`."""
  path = os.path.join(out, CONFIG_FILE)
  if not os.path.exists(path):
    raise ValueError(f"{out} is not a jaxrl run directory (no config.json)")
  return _read_json(path)


class RunBusy(ValueError):
  """Another process holds a run directory's lock."""


class RunLock:
  """An exclusive `flock` on `<out>/.jaxrl.lock`, held for the life of a run (the
  kernel drops it when the process ends, however it ends)."""

  def __init__(self, out: str):
    self.path = os.path.join(out, LOCK_FILE)
    try:
      self.fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as e:
      raise ValueError(f"cannot write in the run directory {out!r}: {e.strerror}") \
          from None
    try:
      fcntl.flock(self.fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as e:
      os.close(self.fd)
      self.fd = None
      if e.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
        raise RunBusy(f"{out} is in use: another jaxrl process is running a sweep "
                      "there (or resuming it); wait until it ends, or choose "
                      "another directory") from None
      raise

  def release(self) -> None:
    if self.fd is not None:
      os.close(self.fd)  # closing the descriptor drops the lock
      self.fd = None


def open_run(out: str, record: dict, resume: bool, writer: bool) -> Optional[RunLock]:
  """Checks that `out` is new or empty (or, to resume, holds this very sweep),
  locks it (process 0) and writes config.json; errors name the directory and
  what differs. Returns the lock (None on the other processes)."""
  lock = None
  made = not os.path.exists(out)
  had_lock = os.path.exists(os.path.join(out, LOCK_FILE))
  if writer:
    try:
      os.makedirs(out, exist_ok=True)
    except OSError as e:
      raise ValueError(f"cannot create the run directory {out!r}: "
                       f"{e.strerror or e}") from None
    lock = RunLock(out)
  try:
    path = os.path.join(out, CONFIG_FILE)
    exists = os.path.exists(path)
    others = [n for n in (os.listdir(out) if os.path.isdir(out) else [])
              if n != LOCK_FILE]
    barrier("jaxrl-sweep-looked")  # every process looks before process 0 writes
    if exists:
      _check_resumable(out, _read_json(path), record, resume)
    elif resume:
      raise ValueError(f"nothing to resume in {out} (no config.json)")
    elif others:
      raise ValueError(f"{out} is not empty and holds no jaxrl run (no config.json; "
                       f"it has {', '.join(sorted(others)[:3])}"
                       f"{', ...' if len(others) > 3 else ''}): choose a new or "
                       "empty directory")
    if writer and not exists:
      write_json(path, record, indent=2)
    if writer and exists:
      _remove_stale_temporaries(out)
  except BaseException:
    if lock is not None:
      lock.release()
      _undo_open(out, made, had_lock)
    raise
  return lock


def _undo_open(out: str, made: bool, had_lock: bool) -> None:
  """After a refusal: removes what open_run created (the folder it made, or the
  lock file it added to a folder it refused), so a refused run leaves nothing."""
  try:
    if not had_lock:
      os.remove(os.path.join(out, LOCK_FILE))
    if made:
      os.rmdir(out)     # only if empty: a refusal wrote nothing else
  except OSError:
    pass


def _remove_stale_temporaries(out: str) -> None:
  """Deletes `<file>.tmp-<pid>` files an interrupted atomic write left in `out`
  (a kill between writing the temporary and its rename). Called with the run's
  lock held, so no other jaxrl process is writing there."""
  for root, _, files in os.walk(out):
    for name in files:
      if ".tmp-" in name and name.rsplit(".tmp-", 1)[1].isdigit():
        try:
          os.remove(os.path.join(root, name))
        except OSError:
          pass


class RunExists(ValueError):
  """`out` already holds a run and resume was not asked for (`.out`: the folder).
  The message names the library's argument; the CLI says its --resume flag."""

  def __init__(self, out: str):
    super().__init__(f"{out} already holds a run; pass resume=True to continue it, "
                     "or choose a new directory")
    self.out = out


def _check_resumable(out: str, old: dict, record: dict, resume: bool) -> None:
  if not resume:
    raise RunExists(out)
  diff = [k for k in record if jsonable(old.get(k)) != jsonable(
      json.loads(json.dumps(record[k])))]
  if diff:
    raise ValueError(f"cannot resume {out}: it holds a different sweep "
                     f"(differs in {', '.join(diff)}); resume with the same "
                     "settings and device count, or use a new directory")


def read_layout(out: str) -> dict:
  """Group -> runs per program, as a previous run of the sweep had them ({} if none)."""
  path = os.path.join(out, LAYOUT_FILE)
  if not os.path.exists(path):
    return {}
  return {int(k): v for k, v in _read_json(path).items()}


def write_layout(out: str, sizes: dict) -> None:
  """Batch sizes as run (after any halving), so a resume splits runs alike."""
  write_json(os.path.join(out, LAYOUT_FILE), {str(k): v for k, v in sizes.items()})


def checkpoint_dir(out: str, group: int, batch: int) -> str:
  return os.path.join(out, "checkpoints", f"group-{group}-batch-{batch}")


class Resumed(NamedTuple):
  """Where an earlier run of the sweep in a directory stopped."""
  sizes: dict              # group -> runs per program, as run
  positions: dict          # (group, batch) -> learning-curve points done
  lines: list              # the metric lines before those points


NOT_RESUMED = Resumed({}, {}, [])


def resumed(out: str, layout_of: Callable[[dict], list], seeds: list,
            writer: bool, subsets: bool = False) -> Resumed:
  """Batch sizes, checkpoint positions and metric lines of `out`; `layout_of(sizes)`
  gives the [layout.Group] of those sizes.

  A batch restarts from its newest checkpoint that restores, holds that batch's
  runs and is covered by metric lines (every run has its points before it);
  otherwise from an older one, or from the start (said on stderr). metrics.jsonl
  then loses (on process 0) the lines past each batch's restart point: the
  resumed run writes them again. A damaged line other than a torn last one stops
  the resume before anything is written (`metrics.DamagedMetrics`). With
  `subsets` (successive halving) a checkpoint may hold only some of its batch's
  runs: those that went on past a rung.
  """
  sizes = read_layout(out)
  where = layout_mod.batch_of_run(layout_of(sizes))
  seed_index = {s: i for i, s in enumerate(seeds)}
  lines = mlog.read_lines(out)
  points: dict = {}
  for n, l in enumerate(lines, start=1):
    run = (l["config"], seed_index.get(l["seed"], -1))
    if run not in where:
      raise ValueError(f"{os.path.join(out, mlog.METRICS_FILE)}: line {n} belongs to "
                       f"no run of this sweep (config {l['config']}, seed {l['seed']})")
    points.setdefault(run, set()).add(l["eval"])
  runs_of: dict = {}
  for run, gb in where.items():
    runs_of.setdefault(gb, []).append(run)
  done = {gb: _restart_point(out, gb, runs, points, subsets)
          for gb, runs in runs_of.items()}
  keep = lambda l: l["eval"] < done[where[(l["config"], seed_index[l["seed"]])]]
  lines = mlog.truncate(out, keep) if writer else [l for l in lines if keep(l)]
  return Resumed(sizes, done, lines)


def _restart_point(out: str, gb: tuple, runs: list, points: dict,
                   subsets: bool = False) -> int:
  """Learning-curve points done of batch `gb` that the resume can build on."""
  want = [list(r) for r in runs]

  def accept(step: int, meta: dict) -> Optional[str]:
    held = meta.get("runs")
    fits = (isinstance(held, list) and held and all(r in want for r in held)) \
        if subsets else held == want
    if not fits or meta.get("next_eval") != step:
      return (f"its record {str(meta)[:200]} is not batch {gb[1]} of group {gb[0]} "
              f"at point {step}")
    covered = min(_contiguous(points.get(tuple(r), set())) for r in held)
    if step > covered:
      return (f"metrics.jsonl has only the first {covered} points of some of its "
              "runs; the missing ones are computed again from an earlier point")
    return None

  warn = lambda m: print(m, file=sys.stderr, flush=True)
  with Checkpoints(checkpoint_dir(out, *gb)) as ck:
    step = ck.newest_readable(accept, warn) if ck.steps() else None
  return step or 0


def _contiguous(evals: set) -> int:
  """How many points 0, 1, 2, ... are all in `evals`."""
  n = 0
  while n in evals:
    n += 1
  return n


def save_best(out: str, step: int, state: Any, meta: dict) -> None:
  """Writes best/ (every process takes part: orbax), unless it already holds this
  very record (a resumed sweep that had finished changes nothing)."""
  with Checkpoints(_best_dir(out), max_to_keep=1) as ck:
    if ck.steps() == [step] and ck.readable(step) is None and \
        jsonable(ck.meta(step)) == jsonable(json.loads(json.dumps(meta))):
      return
    # numpy (host) values: in a multi-host run orbax writes them from process 0.
    ck.save(step, jax.tree.map(np.asarray, state), meta)


def best_record(out: str) -> tuple[int, dict]:
  """(step, record) of best/: its own record names the config, so it cannot
  disagree with the states it holds."""
  with Checkpoints(_best_dir(out), max_to_keep=1) as ck:
    step = ck.latest()
    if step is None:
      raise ValueError(f"{out} has no best/ checkpoint yet (is the sweep finished? "
                       "resume it with --resume)")
    return step, ck.meta(step)


def restore_best(out: str, like_of: Callable[[int], Any]) -> tuple[Any, int]:
  """(states in best/, the best config's index); `like_of(config)` gives their
  structure (as for `Checkpoints.restore`)."""
  step, meta = best_record(out)
  best = meta.get("config")
  if not isinstance(best, int):
    raise ValueError(f"{_best_dir(out)}: its record names no config ({meta})")
  with Checkpoints(_best_dir(out), max_to_keep=1) as ck:
    state, _ = ck.restore(step, like_of(best))
  return state, best


def _best_dir(out: str) -> str:
  return os.path.join(out, "best")


def _read_json(path: str) -> Any:
  try:
    with open(path, encoding="utf-8") as f:
      return json.load(f)
  except json.JSONDecodeError as e:
    raise ValueError(f"{path} is damaged (not valid JSON: {e})") from None
  except UnicodeDecodeError as e:
    raise ValueError(f"{path} is damaged (not UTF-8 text: {e})") from None


def write_json(path: str, obj: Any, indent=None) -> None:
  """Writes `path` whole or not at all (a temporary file, fsynced, then a rename)."""
  tmp = f"{path}.tmp-{os.getpid()}"
  with open(tmp, "w", encoding="utf-8") as f:
    json.dump(obj, f, indent=indent)
    f.flush()
    os.fsync(f.fileno())
  os.replace(tmp, path)


def write_text(path: str, text: str) -> None:
  """Writes a text file whole or not at all."""
  tmp = f"{path}.tmp-{os.getpid()}"
  with open(tmp, "w", encoding="utf-8") as f:
    f.write(text)
    f.flush()
    os.fsync(f.fileno())
  os.replace(tmp, path)


