"""Epsilon-greedy exploration (lecture notes, section 3.4)."""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp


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
