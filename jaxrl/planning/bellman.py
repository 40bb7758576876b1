"""Greedy policies, policy tables, and mapping a solver over a batch of MDPs."""

from __future__ import annotations

import math
from typing import Any, Callable, Optional

import chex
import jax
import jax.numpy as jnp

from envs import TabularMDP

# Bytes of model one chunk of vmapped MDPs may hold: well inside one core's L2, so a
# chunk stays in cache while it iterates to convergence (see `map_mdps`).
CHUNK_BYTES = 3 << 18  # 768 KiB; measured best for S=50, A=4 garnets here


def greedy(q: chex.Array, tie_tol: Optional[float] = None) -> chex.Array:
  """argmax_u q[..., u], ties broken towards the lowest action index.

  Two actions tie when their values differ by at most ``tie_tol``, by default
  16 float-epsilons relative to the largest value, so that rounding noise between
  mathematically equal actions (e.g. the symmetric moves of a grid world) never
  picks a higher index.

  Args:
    q: action values                          # [..., A]
    tie_tol: absolute tie tolerance, or None for the default.
  Returns:
    int32 actions                             # [...]
  """
  q_max = jnp.max(q, axis=-1, keepdims=True)
  if tie_tol is None:
    tie_tol = 16 * jnp.finfo(q.dtype).eps * (1 + jnp.abs(q_max))
  return jnp.argmax(q >= q_max - tie_tol, axis=-1).astype(jnp.int32)


def policy_table(policy: chex.Array, num_actions: int, dtype: Any) -> chex.Array:
  """pi(u | x) for a deterministic int policy [..., S] or a stochastic one [..., S, A]."""
  if jnp.issubdtype(policy.dtype, jnp.integer):
    return jax.nn.one_hot(policy, num_actions, dtype=dtype)
  return policy.astype(dtype)


def default_chunk(mdp: TabularMDP) -> int:
  """How many MDPs of this size fit in `CHUNK_BYTES` (at least 1)."""
  shape = mdp.P.shape if not mdp.is_sparse else mdp.probs.shape
  per_mdp = 4 * math.prod(shape[len(mdp.batch_shape):])
  if mdp.is_sparse:
    per_mdp *= 2  # next_states beside probs
  return max(1, CHUNK_BYTES // per_mdp)


def map_mdps(fn: Callable, mdp: TabularMDP, *per_mdp: Any, chunk_size: int) -> Any:
  """Applies ``fn(mdp_i, *per_mdp_i)`` to every MDP of a (batched) TabularMDP.

  `fn` is written for one unbatched MDP. Chunks of `chunk_size` MDPs are vmapped
  together and the chunks run one after the other (``lax.map`` with
  ``batch_size``): each chunk iterates to its own convergence while its model is
  still in cache, instead of every sweep streaming all B models from memory.
  `per_mdp` leaves carry the MDP's batch axes in front.
  """
  batch = mdp.batch_shape
  if not batch:
    return fn(mdp, *per_mdp)
  n = math.prod(batch)
  nb = len(batch)
  flat = jax.tree.map(lambda x: x.reshape((n,) + x.shape[nb:]), (mdp, per_mdp))
  out = jax.lax.map(lambda a: fn(a[0], *a[1]), flat, batch_size=min(chunk_size, n))
  return jax.tree.map(lambda x: x.reshape(batch + x.shape[1:]), out)
