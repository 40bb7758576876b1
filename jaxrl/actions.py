"""Action selection from action values, shared by planning, tabular and deep learners.

`greedy` (argmax with ties to the lowest index) and epsilon-greedy exploration
(lecture notes, section 3.4).
"""

from __future__ import annotations

from typing import Optional

import chex
import jax
import jax.numpy as jnp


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


def epsilon_greedy_probs(q: chex.Array, epsilon: chex.Array) -> chex.Array:
  """pi(u | x) of epsilon-greedy: epsilon/A + (1 - epsilon) / |argmax| on the argmax.

  A random action is taken with probability epsilon; otherwise a greedy one, ties
  split evenly (so no action index is favoured while Q is still flat).

  Args:
    q: action values                     # [..., A]
    epsilon: exploration rate in [0, 1]  # [] or broadcastable to [...]
  Returns:
    action probabilities                 # [..., A]
  """
  num_actions = q.shape[-1]
  best = q >= jnp.max(q, axis=-1, keepdims=True)
  greedy = best / jnp.sum(best, axis=-1, keepdims=True)
  eps = jnp.asarray(epsilon)[..., None]
  return eps / num_actions + (1.0 - eps) * greedy


def epsilon_greedy(key: chex.PRNGKey, q: chex.Array, epsilon: chex.Array) -> chex.Array:
  """Samples actions from `epsilon_greedy_probs` (one per leading index of q)."""
  probs = epsilon_greedy_probs(q, epsilon)
  return jax.random.categorical(key, jnp.log(probs)).astype(jnp.int32)
