"""Full-state checkpoints with orbax.

A checkpoint holds a learner's whole train state (parameters, optimizer state,
env states, normaliser statistics, PRNG keys, counters and, for DQN, the replay
buffer: everything `Program.chunk` reads) plus a small JSON record. orbax writes
each step into a temporary directory and renames it when complete, so a process
killed mid-write leaves the previous checkpoint as the latest readable one.
"""

from __future__ import annotations

import os
from typing import Any, Optional

import jax
import orbax.checkpoint as ocp


class Checkpoints:
  """Numbered checkpoints (the number: learning-curve points done) in `directory`.

      with Checkpoints(directory) as ck:   # closed on leaving, also on an error
        ck.save(done, states, {"next_eval": done})
  """

  def __init__(self, directory: str, max_to_keep: Optional[int] = 2):
    self.directory = os.path.abspath(directory)
    options = ocp.CheckpointManagerOptions(max_to_keep=max_to_keep,
                                           enable_async_checkpointing=False,
                                           create=True)
    self.manager = ocp.CheckpointManager(self.directory, options=options)

  def save(self, step: int, state: Any, meta: dict) -> None:
    """Writes checkpoint `step` (replacing one of that number, e.g. best/ on a
    resumed sweep) and waits until it is complete on disk."""
    if step in self.manager.all_steps():
      self.manager.delete(step)
    self.manager.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(state),
                                                    meta=ocp.args.JsonSave(meta)),
                      force=True)
    self.manager.wait_until_finished()

  def latest(self) -> Optional[int]:
    """The newest complete checkpoint's number, or None."""
    self.manager.reload()
    return self.manager.latest_step()

  def restore(self, step: int, like: Any) -> tuple[Any, dict]:
    """(state, meta) of checkpoint `step`; `like` gives the state's structure,
    shapes, dtypes and shardings (arrays or jax.ShapeDtypeStructs)."""
    abstract = jax.tree.map(_abstract, like)
    r = self.manager.restore(step, args=ocp.args.Composite(
        state=ocp.args.StandardRestore(abstract), meta=ocp.args.JsonRestore()))
    return r.state, r.meta

  def close(self) -> None:
    """Releases the manager's threads and files (also when a run stops early)."""
    self.manager.close()

  def __enter__(self) -> "Checkpoints":
    return self

  def __exit__(self, *exc) -> None:
    self.close()


def _abstract(x):
  if isinstance(x, jax.ShapeDtypeStruct):
    return x
  return ocp.utils.to_shape_dtype_struct(x)
