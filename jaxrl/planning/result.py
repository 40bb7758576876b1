"""The result pytree shared by every exact solver."""

from __future__ import annotations

from typing import NamedTuple, Optional

import chex


class DPResult(NamedTuple):
  """What an exact solver returns; every field keeps the MDP's batch axes in front.

  Attributes:
    V: state values V(x)                # [..., S] ([..., N+1, S] for finite_horizon)
    Q: action values Q(x, u)            # [..., S, A] ([..., N, S, A])
    policy: greedy (or the evaluated) policy; int [..., S] ([..., N, S]), or
      the stochastic policy [..., S, A] that `policy_evaluation` was given
    iterations: sweeps / improvement steps done     # [...] int32
    residual: last sup-norm change (VI, QVI, iterative evaluation), Bellman
      residual of the answer (exact evaluation), policy changes left (PI: 0 when
      stable), 0 for finite_horizon               # [...]
    converged: residual within tolerance / policy stable     # [...] bool
    gain: the average reward per step (`relative_value_iteration` only; its V
      is then the bias h); None for every other solver        # [...]
  """
  V: chex.Array
  Q: chex.Array
  policy: chex.Array
  iterations: chex.Array
  residual: chex.Array
  converged: chex.Array
  gain: Optional[chex.Array] = None
