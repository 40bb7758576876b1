"""A circular replay buffer (the notes' experience set S_exp) held in the jitted state.

Pure functions over a pytree, so it is vmapped over seeds and configs and
sharded by `jaxrl.sweep` like any other part of a train state.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import chex
import jax
import jax.numpy as jnp


class Buffer(NamedTuple):
  """`capacity` transition slots; `data` leaves are [capacity, ...]."""
  data: Any
  size: chex.Array   # filled slots
  ptr: chex.Array    # next slot to write


def init(example: Any, capacity: int) -> Buffer:
  """An empty buffer for transitions shaped like `example` (one transition)."""
  data = jax.tree.map(lambda x: jnp.zeros((capacity,) + jnp.shape(x), jnp.asarray(x).dtype),
                      example)
  return Buffer(data, jnp.int32(0), jnp.int32(0))


def capacity(buf: Buffer) -> int:
  return jax.tree.leaves(buf.data)[0].shape[0]


def add(buf: Buffer, batch: Any) -> Buffer:
  """Writes a batch of transitions (leaves [N, ...]) over the oldest slots."""
  cap = capacity(buf)
  n = jax.tree.leaves(batch)[0].shape[0]
  slots = (buf.ptr + jnp.arange(n)) % cap
  data = jax.tree.map(lambda d, x: d.at[slots].set(x.astype(d.dtype)), buf.data, batch)
  return Buffer(data, jnp.minimum(buf.size + n, cap), (buf.ptr + n) % cap)


def sample(buf: Buffer, key: chex.PRNGKey, batch_size: int) -> Any:
  """`batch_size` transitions drawn uniformly, with replacement, from the filled slots."""
  idx = jax.random.randint(key, (batch_size,), 0, jnp.maximum(buf.size, 1))
  return jax.tree.map(lambda d: d[idx], buf.data)
