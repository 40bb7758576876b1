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
import jax.extend.core
import jax.numpy as jnp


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


def one_trip(chunk, state):
  """`chunk(state)` -> (state, metrics), run as a loop of one trip that XLA
  cannot remove. XLA drops a loop of one trip and runs its body's
  loops at the top of the program, where XLA:CPU spreads every small kernel
  over its thread pool: measured 1.3-1.5x slower for PPO and DQN on CartPole
  with 1 seed (PPO: 95k against 143k env steps/s) than the same loops inside a loop,
  which run on one thread. The trip count goes through an optimisation barrier,
  so the loop stays. `chunk` is traced once (a Brax chunk's trace costs seconds):
  its jaxpr gives the metrics' shapes and is replayed as the loop's body."""
  closed, out_shape = jax.make_jaxpr(chunk, return_shape=True)(state)
  body = jax.extend.core.jaxpr_as_fun(closed)
  out_tree = jax.tree.structure(out_shape)
  metrics = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), out_shape[1])
  n = jax.lax.optimization_barrier(jnp.int32(1))
  state, metrics = jax.lax.fori_loop(
      0, n, lambda i, sm: jax.tree.unflatten(out_tree, body(*jax.tree.leaves(sm[0]))),
      (state, metrics))
  return state, metrics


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
