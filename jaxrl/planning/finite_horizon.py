"""Finite-horizon dynamic programming by backward induction."""

from __future__ import annotations

import functools
import math
from typing import Any, Optional

import jax
import jax.numpy as jnp
import numpy as np

from envs import TabularMDP, checks
from jaxrl.runtime import devices as devices_mod
from jaxrl.planning import _checks
from jaxrl.actions import greedy
from jaxrl.planning.bellman import default_chunk, map_mdps, mdp_mesh, q_backup, spread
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
    horizon: N >= 1, the number of decisions k = 0..N-1; below 2**31, and a
      horizon whose tables do not fit memory is refused (`check_horizon`).
    terminal_values: g_N(x), [..., S] or [S]; default 0. May be traced (a
      caller's jit or vmap): then only its shape is checked, not finiteness.
    chunk_size, devices: as in `value_iteration`.
  Returns:
    DPResult with V [..., N+1, S] (V[..., k, :] = J_k, V[..., N, :] = g_N),
    Q [..., N, S, A], policy [..., N, S] (mu_k, lowest index on ties),
    iterations = N, residual 0, converged (True unless a value overflowed).
  """
  _checks.mdp(mdp, discounted=False)
  horizon = check_horizon(mdp, horizon, devices)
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


# Of the memory free, the most the result may take: the MDP, XLA's temporaries and
# the host process need the rest.
MEMORY_FRACTION = 0.8


def check_horizon(mdp: TabularMDP, horizon: Any, devices: Any = None,
                  name: str = "horizon") -> int:
  """Checks `horizon` is a loop count (1 <= N < 2**31) whose tables fit memory.

  `name` is how the caller's user gave it (the CLI: "--horizon"). Refuses, with
  the estimate, a result larger than MEMORY_FRACTION of what `devices` (as in
  `finite_horizon`) have free: every stage's Q, V and policy are kept, so memory
  grows with N (the inventory's N = 1e8 grew to 8 GB and ran on).
  """
  horizon = checks.loop_count(horizon, name)
  need = result_bytes(mdp, horizon)
  mesh = mdp_mesh(devices, mdp)
  devs = list(mesh.devices.flat) if mesh is not None else jax.devices()[:1]
  free = devices_mod.available_memory(devs)
  if free is not None and need > MEMORY_FRACTION * free:
    S, A = mdp.num_states, mdp.num_actions
    of = f" for each of {math.prod(mdp.batch_shape)} MDPs" if mdp.batch_shape else ""
    most = _largest_horizon(mdp, MEMORY_FRACTION * free)
    raise ValueError(
        f"{name}={horizon} needs about {_gib(need)} for its tables (Q [N, S, A] = "
        f"[{horizon}, {S}, {A}] {np.dtype(mdp.R.dtype).name}{of}, and V and the "
        f"policy of every stage), more than {MEMORY_FRACTION:.0%} of the "
        f"{_gib(free)} free on {devs[0].platform}; "
        + (f"give a horizon of at most {most:,}" if most else "not one stage fits"))
  return horizon


def result_bytes(mdp: TabularMDP, horizon: int) -> int:
  """Bytes of `finite_horizon`'s result: Q [..., N, S, A], V [..., N+1, S] (held
  twice while the terminal stage is appended) and the int32 policy [..., N, S]."""
  S, A = mdp.num_states, mdp.num_actions
  item = np.dtype(mdp.R.dtype).itemsize
  per_mdp = horizon * S * A * item + 2 * (horizon + 1) * S * item + horizon * S * 4
  return math.prod(mdp.batch_shape) * per_mdp


def _largest_horizon(mdp: TabularMDP, budget: float) -> int:
  one = result_bytes(mdp, 1)
  step = result_bytes(mdp, 2) - one   # the bytes each further stage adds
  return max(0, int((budget - one) // step) + 1)


def _gib(n: float) -> str:
  return f"{n / 2**30:.1f} GiB" if n >= 2**30 else f"{n / 2**20:.1f} MiB"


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
