"""Step-size and exploration schedules whose numbers are traced (vmappable).

A schedule's kind is static (it fixes the program); its numbers are pytree leaves,
so a sweep can vmap over start, end and duration.
"""

from __future__ import annotations

from typing import Any

import chex
import jax.numpy as jnp
from flax import struct

from envs import checks

KINDS = ("constant", "linear", "exponential")


@struct.dataclass
class Schedule:
  """value(t): constant `start`; or from `start` to `end` over `steps` steps,
  linearly or geometrically ("exponential" decay), then held at `end`."""
  start: chex.Array
  end: chex.Array
  steps: chex.Array
  kind: str = struct.field(pytree_node=False, default="constant")

  def __call__(self, t: chex.Array) -> chex.Array:
    if self.kind == "constant":
      return jnp.asarray(self.start, jnp.float32)
    frac = jnp.clip(jnp.asarray(t, jnp.float32) / jnp.maximum(self.steps, 1.0), 0.0, 1.0)
    if self.kind == "linear":
      return self.start + frac * (self.end - self.start)
    return self.start * (self.end / self.start) ** frac


def make(name: str, kind: str, start: Any, end: Any, steps: Any, *, low: float,
         high: float, low_open: bool = False) -> Schedule:
  """A checked schedule for hyperparameter `name` whose values lie in [low, high]."""
  checks.one_of(kind, f"{name}_schedule", KINDS)
  checks.float_in_range(start, name, low, high, low_open=low_open)
  if kind != "constant":
    checks.float_in_range(end, f"{name}_end", low, high, low_open=low_open)
    checks.positive_float(steps, f"{name}_decay_steps")
    if kind == "exponential" and checks.is_concrete((start, end)) and (
        float(jnp.min(jnp.asarray(start))) <= 0 or float(jnp.min(jnp.asarray(end))) <= 0):
      raise ValueError(f"an exponential {name} schedule needs start and end > 0, got "
                       f"{start} and {end}")
  f = lambda v: jnp.asarray(v, jnp.float32)
  return Schedule(f(start), f(end), f(steps), kind)
