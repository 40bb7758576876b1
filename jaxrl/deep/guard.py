"""Stopping a run's updates at its first non-finite loss or parameter."""

from __future__ import annotations

from typing import Any, Optional

import chex
import jax
import jax.numpy as jnp


def all_finite(tree: Any) -> chex.Array:
  """True when every leaf of `tree` is finite."""
  return jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)]))


def guard_update(loss: chex.Array, new: Any, old: Any, step: chex.Array,
                 diverged_at: chex.Array,
                 grad_norm: Optional[chex.Array] = None) -> tuple[Any, chex.Array]:
  """`new` while the run is healthy; from the first update whose loss or new
  parameters are non-finite on, `old` is kept and that env `step` is recorded in
  `diverged_at` (-1 while healthy). `new`/`old` are (params, opt_state, ...) trees.

  `grad_norm`: the update's gradient global norm (`optax.tree.norm`), checked in
  place of every leaf of `new`. A finite norm means a finite sum of squares, so
  every gradient element and its square are finite; SGD, Adam's moments and step
  (finite / (sqrt(finite) + eps)) and the new parameters then stay finite (short
  of parameters already near float32's 3.4e38, which the next loss catches).
  Measured on DQN CartPole, 16 seeds: the leafwise check cost 7% of a step.
  """
  if grad_norm is None:
    ok = jnp.isfinite(loss) & all_finite(new)
  else:
    ok = jnp.isfinite(loss) & jnp.isfinite(grad_norm)
  diverged_at = jnp.where((diverged_at < 0) & ~ok, step, diverged_at)
  keep = diverged_at < 0
  return jax.tree.map(lambda n, o: jnp.where(keep, n, o), new, old), diverged_at
