"""A sweep's run directory: its files, the resume checks and the best/ checkpoint.

    config.json        the resolved sweep (`Plan.resolved()`) and its run options
    layout.json        group -> runs per program, as run (after any halving)
    metrics.jsonl      one line per learning-curve point (`metrics.py`)
    summary.json/md    the ranking (`summary.py`)
    checkpoints/group-<g>-batch-<b>/   each batch's latest states
    best/              the best config's final states, all seeds

Only process 0 writes files; every process reads them and takes part in the
orbax saves, and `barrier` keeps the processes of a multi-host run in step.
"""

from __future__ import annotations

import json
import os
from typing import Any, Callable, NamedTuple

import jax
import numpy as np

from jaxrl.checkpoint import Checkpoints
from jaxrl.sweeps import layout as layout_mod, metrics as mlog

CONFIG_FILE = "config.json"
LAYOUT_FILE = "layout.json"
SUMMARY_FILE = "summary.json"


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


def barrier(name: str) -> None:
  """All processes of a multi-host run meet here (a no-op in one process)."""
  if jax.process_count() > 1:
    from jax.experimental import multihost_utils
    multihost_utils.sync_global_devices(name)


def read_config(out: str) -> dict:
  """The record in `<out>/config.json`."""
  path = os.path.join(out, CONFIG_FILE)
  if not os.path.exists(path):
    raise ValueError(f"{out} is not a jaxrl run directory (no config.json)")
  return _read_json(path)


def open_run(out: str, record: dict, resume: bool, writer: bool) -> None:
  """Checks that `out` is new (or, to resume, holds this very sweep) and writes
  config.json; errors name the directory and what differs."""
  if writer:
    os.makedirs(out, exist_ok=True)
  path = os.path.join(out, CONFIG_FILE)
  exists = os.path.exists(path)
  barrier("jaxrl-sweep-looked")  # every process looks before process 0 writes
  if exists:
    _check_resumable(out, _read_json(path), record, resume)
  elif resume:
    raise ValueError(f"nothing to resume in {out} (no config.json)")
  if writer:
    _write_json(path, record, indent=2)


def _check_resumable(out: str, old: dict, record: dict, resume: bool) -> None:
  if not resume:
    raise ValueError(f"{out} already holds a run; pass resume=True (--resume) "
                     "to continue it, or choose a new directory")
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
  _write_json(os.path.join(out, LAYOUT_FILE), {str(k): v for k, v in sizes.items()})


def checkpoint_dir(out: str, group: int, batch: int) -> str:
  return os.path.join(out, "checkpoints", f"group-{group}-batch-{batch}")


class Resumed(NamedTuple):
  """Where an earlier run of the sweep in a directory stopped."""
  sizes: dict              # group -> runs per program, as run
  positions: dict          # (group, batch) -> learning-curve points done
  lines: list              # the metric lines before those points


NOT_RESUMED = Resumed({}, {}, [])


def resumed(out: str, layout_of: Callable[[dict], list], seeds: list,
            writer: bool) -> Resumed:
  """Batch sizes, checkpoint positions and metric lines of `out`; `layout_of(sizes)`
  gives the [layout.Group] of those sizes. metrics.jsonl loses (on process 0) the
  lines past a batch's latest checkpoint: the resumed run writes them again."""
  sizes = read_layout(out)
  where = layout_mod.batch_of_run(layout_of(sizes))
  done = positions(out, sorted(set(where.values())))
  seed_index = {s: i for i, s in enumerate(seeds)}
  keep = lambda l: l["eval"] < done[where[(l["config"], seed_index[l["seed"]])]]
  lines = mlog.truncate(out, keep) if writer else [
      l for l in mlog.read_lines(out) if keep(l)]
  return Resumed(sizes, done, lines)


def positions(out: str, batches: list) -> dict:
  """(group, batch) -> learning-curve points its latest checkpoint holds (0: none)."""
  done = {}
  for g, b in batches:
    with Checkpoints(checkpoint_dir(out, g, b)) as ck:
      done[(g, b)] = ck.latest() or 0
  return done


def save_best(out: str, step: int, state: Any, meta: dict) -> None:
  """Writes best/ (every process takes part: orbax)."""
  with Checkpoints(_best_dir(out), max_to_keep=1) as ck:
    # numpy (host) values: in a multi-host run orbax writes them from process 0.
    ck.save(step, jax.tree.map(np.asarray, state), meta)


def restore_best(out: str, like_of: Callable[[int], Any]) -> tuple[Any, int]:
  """(states in best/, the best config's index); `like_of(config)` gives their
  structure (as for `Checkpoints.restore`)."""
  with Checkpoints(_best_dir(out), max_to_keep=1) as ck:
    step = ck.latest()
    if step is None:
      raise ValueError(f"{out} has no best/ checkpoint yet (is the sweep finished? "
                       "resume it with --resume)")
    best = _read_json(os.path.join(out, SUMMARY_FILE))["best"]["config"]
    state, _ = ck.restore(step, like_of(best))
  return state, best


def _best_dir(out: str) -> str:
  return os.path.join(out, "best")


def _read_json(path: str) -> Any:
  with open(path, encoding="utf-8") as f:
    return json.load(f)


def _write_json(path: str, obj: Any, indent=None) -> None:
  """Writes `path` whole or not at all (a temporary file, then a rename)."""
  tmp = path + ".tmp"
  with open(tmp, "w", encoding="utf-8") as f:
    json.dump(obj, f, indent=indent)
  os.replace(tmp, path)
