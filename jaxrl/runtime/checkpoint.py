"""Full-state checkpoints with orbax.

A checkpoint holds a learner's whole train state (parameters, optimizer state,
env states, normaliser statistics, PRNG keys, counters and, for DQN, the replay
buffer: everything `Program.chunk` reads) plus a small JSON record. orbax writes
each step into a temporary directory and renames it when complete, so a process
killed mid-write leaves the previous checkpoint as the latest readable one.

orbax refuses arrays of zero size (an MJX `Data`'s `act` on a task without
activations): each is saved as a one-element stand-in and rebuilt, zeros of its
shape, dtype and sharding, from the state `restore` is given to match.

Replacing a checkpoint that exists (best/ of a resumed sweep, or a step written
again after a damaged one) never deletes the only copy first: the new one is
written beside it and swapped in by renames, and a process killed in between
leaves one complete copy, which the next `Checkpoints` on the folder puts back.
"""

from __future__ import annotations

import math
import os
import shutil
import warnings
from typing import Any, Callable, Optional

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp

_STAGING = ".staging"      # <directory>.staging: a replacement being written
_REPLACED = ".replaced-"   # <directory>/.replaced-<step>: the copy being replaced


class Checkpoints:
  """Numbered checkpoints (the number: learning-curve points done) in `directory`.

      with Checkpoints(directory) as ck:   # closed on leaving, also on an error
        ck.save(done, states, {"next_eval": done})
  """

  def __init__(self, directory: str, max_to_keep: Optional[int] = 2):
    self.directory = os.path.abspath(directory)
    self.max_to_keep = max_to_keep
    if jax.process_index() == 0:
      _recover(self.directory)
    options = ocp.CheckpointManagerOptions(max_to_keep=max_to_keep,
                                           enable_async_checkpointing=False,
                                           create=True)
    self.manager = ocp.CheckpointManager(self.directory, options=options)

  def save(self, step: int, state: Any, meta: dict) -> None:
    """Writes checkpoint `step` and waits until it is complete on disk. A step of
    that number already there (best/ on a resumed sweep) is replaced: the new one
    is written first, then swapped in (one process; several delete it first, as
    orbax's save is collective and the swap is not)."""
    if step in self.manager.all_steps():
      if jax.process_count() == 1:
        self._replace(step, state, meta)
        return
      self.manager.delete(step)
    self._save(self.manager, step, state, meta)

  @staticmethod
  def _save(manager, step: int, state: Any, meta: dict) -> None:
    state = jax.tree.map(lambda x: _stand_in(x) if _empty(x) else x, state)
    manager.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(state),
                                               meta=ocp.args.JsonSave(meta)),
                 force=True)
    manager.wait_until_finished()

  def _replace(self, step: int, state: Any, meta: dict) -> None:
    staging = self.directory + _STAGING
    shutil.rmtree(staging, ignore_errors=True)
    with Checkpoints(staging, max_to_keep=None) as new:
      self._save(new.manager, step, state, meta)
    old = os.path.join(self.directory, f"{_REPLACED}{step}")
    os.replace(os.path.join(self.directory, str(step)), old)
    os.replace(os.path.join(staging, str(step)), os.path.join(self.directory, str(step)))
    shutil.rmtree(old)
    shutil.rmtree(staging, ignore_errors=True)
    self.manager.reload()

  def steps(self) -> list[int]:
    """Every complete checkpoint's number, oldest first."""
    self.manager.reload()
    return sorted(self.manager.all_steps())

  def readable(self, step: int) -> Optional[str]:
    """None when checkpoint `step` restores (its arrays and record are read back
    in full), else why not."""
    try:
      self.manager.restore(step, args=ocp.args.Composite(
          state=ocp.args.StandardRestore(), meta=ocp.args.JsonRestore()))
    except Exception as e:  # orbax/tensorstore raise many kinds on damaged files
      return f"{type(e).__name__}: {str(e).splitlines()[0][:200]}"
    return None

  def newest_readable(self, accept: Callable[[int, dict], Optional[str]] = None,
                      warn: Callable[[str], None] = None) -> Optional[int]:
    """The newest checkpoint that restores (and whose record `accept(step, meta)`
    finds right: None, or a reason), falling back to older ones; None if none.
    Each one passed over is reported through `warn`."""
    warn = warn or (lambda m: warnings.warn(m, RuntimeWarning, stacklevel=3))
    for step in reversed(self.steps()):
      why = self.readable(step)
      if why is None and accept is not None:
        why = accept(step, self.meta(step))
      if why is None:
        return step
      warn(f"[jaxrl] checkpoint {step} in {self.directory} is unusable ({why}); "
           "trying the one before it")
    return None

  def meta(self, step: int) -> dict:
    """The JSON record saved with checkpoint `step`."""
    return self.manager.restore(step, args=ocp.args.Composite(
        meta=ocp.args.JsonRestore())).meta

  def latest(self) -> Optional[int]:
    """The newest complete checkpoint's number, or None."""
    self.manager.reload()
    return self.manager.latest_step()

  def restore(self, step: int, like: Any) -> tuple[Any, dict]:
    """(state, meta) of checkpoint `step`; `like` gives the state's structure,
    shapes, dtypes and shardings (arrays or jax.ShapeDtypeStructs)."""
    abstract = jax.tree.map(lambda x: _stand_in(x) if _empty(x) else _abstract(x), like)
    r = self.manager.restore(step, args=ocp.args.Composite(
        state=ocp.args.StandardRestore(abstract), meta=ocp.args.JsonRestore()))
    return jax.tree.map(lambda w, got: _zeros(w) if _empty(w) else got, like,
                        r.state), r.meta

  def close(self) -> None:
    """Releases the manager's threads and files (also when a run stops early)."""
    self.manager.close()

  def __enter__(self) -> "Checkpoints":
    return self

  def __exit__(self, *exc) -> None:
    self.close()


def _recover(directory: str) -> None:
  """Finishes or undoes a replacement that a killed process left half done."""
  staging = directory + _STAGING
  if os.path.isdir(directory):
    for name in os.listdir(directory):
      if not name.startswith(_REPLACED):
        continue
      step_dir = os.path.join(directory, name[len(_REPLACED):])
      if os.path.isdir(step_dir):   # the new copy is in place: drop the old
        shutil.rmtree(os.path.join(directory, name))
      else:                          # killed between the renames: put the old back
        os.replace(os.path.join(directory, name), step_dir)
  shutil.rmtree(staging, ignore_errors=True)


def _stand_in(x) -> np.ndarray:
  """What a zero-size array is saved as: one element of its dtype."""
  return np.zeros(1, jnp.result_type(x))


def _empty(x) -> bool:
  return math.prod(jnp.shape(x)) == 0


def _zeros(like):
  """A zero-size array of `like`'s shape, dtype and sharding (where it has one),
  built from host data: no program to compile, and global under jax.distributed."""
  host = np.zeros(jnp.shape(like), jnp.result_type(like))
  sharding = getattr(like, "sharding", None)
  if sharding is None:
    return jnp.asarray(host)
  return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])


def _abstract(x):
  if isinstance(x, jax.ShapeDtypeStruct):
    return x
  return ocp.utils.to_shape_dtype_struct(x)
