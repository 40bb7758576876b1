"""Finite-horizon dynamic programming by backward induction."""

from __future__ import annotations

import functools
from typing import Any, Optional

import jax
import jax.numpy as jnp
import numpy as np

from envs import TabularMDP, checks
from jaxrl.planning import _checks
from jaxrl.actions import greedy
from jaxrl.planning.bellman import default_chunk, map_mdps, q_backup, spread
from jaxrl.planning.result import DPResult


def finite_horizon(mdp: TabularMDP, horizon: int, *, terminal_values: Any = None,
                   chunk_size: Optional[int] = None, devices: Any = None) -> DPResult:
  """Backward induction: J_N = g_N, J_k(x) = max_u [R(x,u) + gamma E J_{k+1}(x')].

  The DP algorithm of the lecture (previous chapter, and the inventory example of
  section 3.2) with time-varying values and policies; gamma = 1 is allowed.
  Terminal states are absorbing with zero reward, so J_k there is
  gamma^(N-k) g_N(x).

  Args:
    mdp: single or batched TabularMDP (any gamma in [0, 1]).
    horizon: N >= 1, the number of decisions k = 0..N-1.
    terminal_values: g_N(x), [..., S] or [S]; default 0. May be traced (a
      caller's jit or vmap): then only its shape is checked, not finiteness.
    chunk_size, devices: as in `value_iteration`.
  Returns:
    DPResult with V [..., N+1, S] (V[..., k, :] = J_k, V[..., N, :] = g_N),
    Q [..., N, S, A], policy [..., N, S] (mu_k, lowest index on ties),
    iterations = N, residual 0, converged (True unless a value overflowed).
  """
  _checks.mdp(mdp, discounted=False)
  horizon = checks.int_at_least(horizon, "horizon", 1)
  S = mdp.num_states
  if terminal_values is None:
    g = jnp.zeros(mdp.batch_shape + (S,), mdp.R.dtype)
  else:
    g = _checks.batched_arg(terminal_values, "terminal_values", mdp, (S,))
    # A traced g (a caller's jit/vmap) cannot be read: only its shape is checked.
    if checks.is_concrete(g) and not np.all(np.isfinite(np.asarray(g, np.float64))):
      raise ValueError("terminal_values must be finite numbers")
    g = jnp.asarray(g, mdp.R.dtype)
  chunk = _checks.chunk(chunk_size) or default_chunk(mdp)
  mdp, mesh = spread(devices, mdp)
  return _finite_horizon(mdp, g, horizon, chunk, mesh)


@functools.partial(jax.jit, static_argnames=("horizon", "chunk", "mesh"))
def _finite_horizon(mdp, terminal_values, horizon, chunk, mesh):
  def solve(m, g):
    q = q_backup(m)

    def stage(V_next, _):
      Q = q(V_next)
      V = jnp.max(Q, axis=-1)
      return V, (V, Q, greedy(Q))

    _, (V, Q, pol) = jax.lax.scan(stage, g, None, length=horizon, reverse=True)
    V = jnp.concatenate([V, g[None]], axis=0)
    n = jnp.int32(horizon)
    # Finite rewards can still overflow float32 over a long horizon.
    ok = jnp.all(jnp.isfinite(V)) & jnp.all(jnp.isfinite(Q))
    return DPResult(V, Q, pol, n, jnp.zeros((), m.R.dtype), ok)
  return map_mdps(solve, mdp, terminal_values, chunk_size=chunk, mesh=mesh)
