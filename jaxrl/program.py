"""A learner as a program: `init` and one learning-curve `chunk`, both pure (and the
small helpers every learner's chunk uses).

Every learner in jaxrl splits its training loop at evaluation points:

    state = program.init(key, hparams)
    for c in range(program.num_evals):
      state, metrics = program.chunk(state, hparams, c)

`program.train(key, hparams)` runs exactly that loop under one `lax.scan`, so a
whole run is one jitted function; `program.run(state, hparams, start)` runs its
points from `start` on (a run trained on from a saved state, `jaxrl.train(init=)`).
The sweep driver (`jaxrl.sweep`) instead runs a few chunks per call, vmapped and
sharded, streaming `metrics` out after each chunk and checkpointing `state`
between calls; since all paths apply the same `chunk` to the same state, a
resumed run continues bit for bit.
"""

from __future__ import annotations

from typing import Any, Callable, NamedTuple

import chex
import jax
import jax.numpy as jnp

from jaxrl.deep._xla import one_trip


class Program(NamedTuple):
  """init(key, hp) -> state; chunk(state, hp, c) -> (state, metrics) where c is
  the index (int32) of the learning-curve point the chunk ends at."""
  init: Callable[[Any, Any], Any]
  chunk: Callable[[Any, Any, Any], tuple]
  num_evals: int

  def train(self, key, hp):
    """The whole run: (final state, metrics stacked over [num_evals])."""
    return self.run(self.init(key, hp), hp)

  def run(self, state, hp, start: int = 0):
    """Chunks start, ..., num_evals - 1 from `state` (the state after point start - 1):
    (final state, metrics stacked over [num_evals - start]). `start` is a Python int."""
    if self.num_evals - start == 1:
      state, metrics = one_trip(lambda s: self.chunk(s, hp, jnp.int32(start)), state)
      return state, jax.tree.map(lambda x: x[None], metrics)
    return jax.lax.scan(lambda s, c: self.chunk(s, hp, c), state,
                        jnp.arange(start, self.num_evals, dtype=jnp.int32))


def ceil_div(a: int, b: int) -> int:
  """ceil(a / b) for positive integers."""
  return -(-a // b)


def mean_episode_return(return_sum: chex.Array, episodes: chex.Array) -> chex.Array:
  """Mean return of the episodes that ended (NaN when none did)."""
  return jnp.where(episodes > 0, return_sum / jnp.maximum(episodes, 1), jnp.nan)


def take_eval_key(state: Any) -> tuple[Any, chex.PRNGKey]:
  """(state with its key advanced, a key for this curve point's evaluation)."""
  key, k_eval = jax.random.split(state.key)
  return state._replace(key=key), k_eval
