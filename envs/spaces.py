"""Observation and action spaces: shape, dtype, bounds, sampling."""

from __future__ import annotations

import dataclasses
from typing import Any

import chex
import jax
import jax.numpy as jnp
import numpy as np


@dataclasses.dataclass(frozen=True)
class Discrete:
  """Integers {0, ..., n-1}; scalar (shape ()) int32."""
  n: int
  shape: tuple = ()
  dtype: Any = jnp.int32

  def __repr__(self):
    return f"Discrete({self.n})"

  def sample(self, key: chex.PRNGKey) -> chex.Array:
    return jax.random.randint(key, self.shape, 0, self.n, self.dtype)

  def contains(self, x: Any) -> bool:
    x = np.asarray(x)
    return x.shape == self.shape and x.dtype.kind in "iu" and bool(
        ((x >= 0) & (x < self.n)).all())


@dataclasses.dataclass(frozen=True)
class Box:
  """Real vectors within [low, high] (bounds may be +-inf), float32."""
  low: Any
  high: Any
  shape: tuple
  dtype: Any = jnp.float32

  def __post_init__(self):
    object.__setattr__(self, "shape", tuple(self.shape))
    for name in ("low", "high"):
      value = getattr(self, name)
      # Bounds read from traced params (gymnax) stay JAX arrays; else numpy.
      arr = jnp.broadcast_to(jnp.asarray(value, jnp.float32), self.shape) \
          if isinstance(value, jax.core.Tracer) else \
          np.broadcast_to(np.asarray(value, np.float32), self.shape)
      object.__setattr__(self, name, arr)

  def __hash__(self):
    return hash(self.shape)

  def __eq__(self, other):
    if not isinstance(other, Box) or self.shape != other.shape:
      return False
    try:
      return bool(np.array_equal(self.low, other.low) and
                  np.array_equal(self.high, other.high))
    except jax.errors.TracerArrayConversionError:
      return NotImplemented

  def __repr__(self):
    if isinstance(self.low, jax.core.Tracer) or isinstance(self.high, jax.core.Tracer):
      return f"Box(shape={self.shape})"
    lo, hi = np.unique(self.low), np.unique(self.high)
    show = lambda v: f"{float(v[0]):g}" if v.size == 1 else "[...]"
    return f"Box(shape={self.shape}, low={show(lo)}, high={show(hi)})"

  @property
  def bounded(self) -> bool:
    """Finite bounds on every axis (False when the bounds are traced)."""
    if isinstance(self.low, jax.core.Tracer) or isinstance(self.high, jax.core.Tracer):
      return False
    return bool(np.isfinite(self.low).all() and np.isfinite(self.high).all())

  def sample(self, key: chex.PRNGKey) -> chex.Array:
    """Uniform within finite bounds; standard normal along unbounded axes."""
    low = jnp.where(jnp.isfinite(self.low), self.low, -1.0)
    high = jnp.where(jnp.isfinite(self.high), self.high, 1.0)
    return jax.random.uniform(key, self.shape, self.dtype, low, high)

  def contains(self, x: Any) -> bool:
    x = np.asarray(x)
    return x.shape == self.shape and bool(((x >= self.low) & (x <= self.high)).all())


Space = Discrete | Box
