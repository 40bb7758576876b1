"""The replay buffer (the notes' experience set S_exp) held in the jitted state:
flashbax's item buffer, shared by DQN, SAC and TD3.

A circular buffer of `capacity` transitions; `add` writes a batch of N over the
oldest slots, `sample` draws uniformly, with replacement, from the filled ones.
Its state is a pytree (flashbax's `TrajectoryBufferState`: the transitions with
leaves [1, capacity, ...], the write index and a full flag), so it is vmapped
over seeds and configs, sharded by `jaxrl.sweep` and checkpointed like any other
part of a train state. flashbax was measured here against the hand-written
buffer this module held before: the same speed for an add of 128 transitions and
a sample of 256 (20.0 vs 21.5 us per step for one seed, 201.7 vs 198.4 us for 16
vmapped seeds; 2026-12-13, flashbax 0.1.3).
"""

from __future__ import annotations

import functools
from typing import Any

import chex
import flashbax as fbx
import jax
import jax.numpy as jnp

Buffer = fbx.buffers.trajectory_buffer.TrajectoryBufferState


@functools.lru_cache(maxsize=None)
def _items(capacity: int, batch_size: int = 1):
  return fbx.make_item_buffer(max_length=capacity, min_length=1,
                              sample_batch_size=batch_size, add_batches=True)


def init(example: Any, capacity: int) -> Buffer:
  """An empty buffer for transitions shaped like `example` (one transition)."""
  example = jax.tree.map(jnp.asarray, example)
  return _items(int(capacity)).init(example)


def capacity(buf: Buffer) -> int:
  return jax.tree.leaves(buf.experience)[0].shape[1]


def size(buf: Buffer) -> chex.Array:
  """Filled slots."""
  return jnp.where(buf.is_full, capacity(buf), buf.current_index).astype(jnp.int32)


def data(buf: Buffer) -> Any:
  """The stored transitions, leaves [capacity, ...] in slot order."""
  return jax.tree.map(lambda x: x[0], buf.experience)


def add(buf: Buffer, batch: Any) -> Buffer:
  """Writes a batch of transitions (leaves [N, ...]) over the oldest slots."""
  batch = jax.tree.map(lambda d, x: jnp.asarray(x).astype(d.dtype), buf.experience,
                       batch)
  return _items(capacity(buf)).add(buf, batch)


def sample(buf: Buffer, key: chex.PRNGKey, batch_size: int) -> Any:
  """`batch_size` transitions drawn uniformly, with replacement, from the filled slots."""
  return _items(capacity(buf), int(batch_size)).sample(buf, key).experience


def grow(buf: Buffer, new_capacity: int) -> Buffer:
  """The same transitions in a buffer of `new_capacity` >= capacity(buf) slots, oldest
  first from slot 0, so later writes overwrite them in the order `add` would have.

  A run trained on from a saved state (`jaxrl.train(init=)`) may hold more slots
  than the saved one (SAC and TD3 size the buffer by the run's steps). A buffer that
  never wrapped keeps every slot where it was: the one a longer run had at that point.
  """
  old = capacity(buf)
  if new_capacity < old:
    raise ValueError(f"a buffer of {old} slots cannot grow to {new_capacity}")
  head = jnp.where(buf.is_full, buf.current_index, 0)       # the oldest slot
  order = (head + jnp.arange(old)) % old
  filled = size(buf)

  def move(x):   # [1, old, ...] -> [1, new_capacity, ...]
    x = jnp.take(x, order, axis=1)
    pad = [(0, 0)] * x.ndim
    pad[1] = (0, new_capacity - old)
    return jnp.pad(x, pad)
  return buf.replace(experience=jax.tree.map(move, buf.experience),
                     current_index=(filled % new_capacity).astype(buf.current_index.dtype),
                     is_full=filled >= new_capacity)
