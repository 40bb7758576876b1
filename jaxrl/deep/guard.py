"""Stopping a run's updates at its first non-finite loss or parameter."""

from __future__ import annotations

from typing import Any

import chex
import jax
import jax.numpy as jnp


def all_finite(tree: Any) -> chex.Array:
  """True when every leaf of `tree` is finite."""
  return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]))


def guard_update(loss: chex.Array, new: Any, old: Any, step: chex.Array,
                 diverged_at: chex.Array) -> tuple[Any, chex.Array]:
  """`new` while the run is healthy; from the first update whose loss or new
  parameters are non-finite on, `old` is kept and that env `step` is recorded in
  `diverged_at` (-1 while healthy). `new`/`old` are (params, opt_state, ...) trees.
  """
  ok = jnp.isfinite(loss) & all_finite(new)
  diverged_at = jnp.where((diverged_at < 0) & ~ok, step, diverged_at)
  keep = diverged_at < 0
  return jax.tree.map(lambda n, o: jnp.where(keep, n, o), new, old), diverged_at
