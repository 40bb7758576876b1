"""Random Garnet MDPs (Archibald, McKinnon & Thomas, 1995), generated batched."""

from __future__ import annotations

import functools

from typing import Optional

import chex
import jax
import jax.numpy as jnp
import numpy as np

from envs import checks
from envs.mdp import MDPMeta, TabularMDP

# What envs.make and `jaxrl solve` fill in where the caller gives none (garnet's own
# signature asks for every size): one MDP of these sizes, drawn from PRNGKey(SEED).
DEFAULTS = {"num_mdps": None, "num_states": 20, "num_actions": 4, "branching": 5}
SEED = 0


def garnet(key: chex.PRNGKey, num_mdps: Optional[int], num_states: int,
           num_actions: int, branching: int, *, gamma: float = 0.95,
           sparse: bool = False) -> TabularMDP:
  """A batch of Garnet(S, A, K) MDPs drawn from `key`.

  "Generic Average Reward Non-stationary Environment Test-bench" (Archibald et al.,
  1995; Bhatnagar et al., 2009): each (x, u) reaches ``branching`` distinct
  successors chosen uniformly, with probabilities from a flat Dirichlet (a random
  partition of [0, 1]); rewards R(x, u) ~ U[0, 1].

  Args:
    key: a PRNG key; the same key gives the same MDPs.
    num_mdps: batch size B, or None for one unbatched MDP.
    num_states, num_actions: S and A.
    branching: K, successors per (x, u), 1 <= K <= S.
    gamma: discount, shared by the batch.
    sparse: return the sparse form (next_states/probs [B, S, A, K]) instead of
      a dense P [B, S, A, S].
  """
  S = checks.int_at_least(num_states, "num_states", 1)
  A = checks.int_at_least(num_actions, "num_actions", 1)
  K = checks.int_at_least(branching, "branching", 1)
  if K > S:
    raise ValueError(f"branching must be <= num_states={S}, got {K}")
  B = 1 if num_mdps is None else checks.int_at_least(num_mdps, "num_mdps", 1)
  ns, probs, R = _draw(key, B, S, A, K)
  ns, probs, R = np.asarray(ns), np.asarray(probs, np.float64), np.asarray(R)
  probs /= probs.sum(-1, keepdims=True)
  if num_mdps is None:
    ns, probs, R = ns[0], probs[0], R[0]
  meta = MDPMeta(name="garnet")
  if sparse:
    return TabularMDP.from_sparse(ns, probs, R, gamma, meta=meta)
  P = np.zeros(probs.shape[:-1] + (S,))
  np.put_along_axis(P, ns, probs, axis=-1)  # successors are distinct
  return TabularMDP.from_dense(P, R, gamma, meta=meta)


# Above this many (B*S*A*S) scores, successors are drawn without the dense sort.
_DENSE_DRAW_LIMIT = 1 << 26


@functools.partial(jax.jit, static_argnums=(1, 2, 3, 4))
def _draw(key, B, S, A, K):
  k_succ, k_prob, k_rew = jax.random.split(key, 3)
  if B * S * A * S <= _DENSE_DRAW_LIMIT:
    # K distinct successors per (x, u), uniform over K-subsets: the K smallest of
    # S uniforms.
    scores = jax.random.uniform(k_succ, (B, S, A, S))
    ns = jnp.argsort(scores, axis=-1)[..., :K]
  else:
    # Large S (e.g. 10^6 states): sorted draws y_1 <= .. <= y_K from [0, S-K] plus
    # their rank are K distinct states in O(K) memory per row. Not exactly uniform
    # over K-subsets (subsets from tied draws are rarer), a deviation of order
    # K^2 / S that is negligible where this branch runs.
    y = jnp.sort(jax.random.randint(k_succ, (B, S, A, K), 0, S - K + 1), axis=-1)
    ns = y + jnp.arange(K)
  ns = ns.astype(jnp.int32)
  probs = jax.random.dirichlet(k_prob, jnp.ones(K), (B, S, A))
  R = jax.random.uniform(k_rew, (B, S, A))
  return ns, probs, R
