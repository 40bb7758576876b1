"""Relative value iteration for average-reward MDPs (Puterman 1994, section 8.5.5)."""

from __future__ import annotations

import functools
from typing import Any, Optional

import jax
import jax.numpy as jnp

from envs import TabularMDP, checks
from jaxrl.actions import greedy
from jaxrl.planning import _checks
from jaxrl.planning.bellman import default_chunk, expectation, map_mdps, spread
from jaxrl.planning.result import DPResult
from jaxrl.planning.value_iteration import rounding_floor


def relative_value_iteration(mdp: TabularMDP, *, tol: float = 1e-6,
                             max_iters: int = 10_000, reference_state: int = 0,
                             tau: float = 1.0, chunk_size: Optional[int] = None,
                             devices: Any = None) -> DPResult:
  """Relative value iteration: the optimal gain g* and a bias h of an average-reward MDP.

  Maximises the long-run average reward per step, lim (1/N) E sum_t R(x_t, u_t),
  which has no discount: the MDP's gamma is not used. Iterates (Puterman 1994,
  section 8.5.5) ``w = T h``, ``h <- w - w(s)`` with the undiscounted backup
  ``T h(x) = max_u [R(x,u) + sum_x' p(x'|x,u) h(x')]`` and `s` the reference
  state, from h = 0, until ``span(T h - h) = max(T h - h) - min(T h - h) <=
  tol``. Then ``min(T h - h) <= g* <= max(T h - h)`` (Puterman, Theorem 8.5.5),
  and the gain returned is their midpoint, within tol / 2 of g*.

  It converges for unichain MDPs whose optimal policies give aperiodic chains.
  For a periodic chain, set ``tau < 1``: the aperiodicity transformation
  (Puterman, section 8.5.4) iterates the MDP with ``p~ = tau p + (1 - tau) I``
  and ``r~ = tau r``, which has gain tau g* and the same bias and optimal
  policies; the gain reported is divided back by tau. On a multichain MDP
  (gain depending on the state) the span need not vanish: `converged` stays
  False at `max_iters`. Terminal states (absorbing, zero reward) count as
  states with gain 0.

  Args:
    mdp: single or batched TabularMDP, dense or sparse (gamma not used).
    tol: stopping threshold on span(T h - h) (> 0; may be traced). Floored at 4
      float-eps of max |T h|, as in `value_iteration`.
    max_iters: most sweeps.
    reference_state: the state s whose bias is pinned to h(s) = 0 (an int in
      [0, S)). pymdptoolbox's `RelativeValueIteration` uses S - 1 and keeps h(S-1)
      = g instead: its V differs from this one by a constant.
    tau: aperiodicity transformation, in (0, 1] (1: none).
    chunk_size, devices: as in `value_iteration`.
  Returns:
    DPResult: V = the bias h [..., S] (h(s) = 0), Q [..., S, A] the relative
    action values R(x,u) - g + sum p(x'|x,u) h(x') (so max_u Q ~ h), greedy
    policy [..., S], iterations, residual = span(T h - h) at the stop,
    converged, gain [...].
  """
  _checks.mdp(mdp, discounted=False)
  tol, max_iters = _checks.tol_iters(tol, max_iters)
  ref = checks.int_at_least(reference_state, "reference_state", 0)
  if ref >= mdp.num_states:
    raise ValueError(f"reference_state must be a state in [0, {mdp.num_states}), "
                     f"got {reference_state!r}")
  checks.float_in_range(tau, "tau", 0.0, 1.0, low_open=True)
  chunk = _checks.chunk(chunk_size) or default_chunk(mdp)
  dtype = mdp.R.dtype
  mdp, mesh = spread(devices, mdp)
  return _relative_vi(mdp, jnp.asarray(tol, dtype), max_iters, jnp.asarray(tau, dtype),
                      ref, chunk, mesh)


def undiscounted_q(m: TabularMDP, h, tau, expected=None):
  """tau [R(x,u) + sum_x' p(x'|x,u) h(x')] + (1 - tau) h(x): the transformed
  undiscounted backup of one MDP  # [S, A]. `expected`: E[h(x')|x,u] as a
  function of h (default `m.expected`; a solver's loop passes
  `bellman.expectation(m)`)."""
  ev = m.expected if expected is None else expected
  return tau * (m.R + ev(h)) + (1 - tau) * h[:, None]


@functools.partial(jax.jit, static_argnames=("ref", "chunk", "mesh"))
def _relative_vi(mdp, tol, max_iters, tau, ref, chunk, mesh):
  def solve(m):
    ev = expectation(m)

    def step(h):
      w = jnp.max(undiscounted_q(m, h, tau, ev), axis=-1)
      d = w - h
      return w - w[ref], jnp.max(d), jnp.min(d), rounding_floor(w)

    def cond(carry):
      i, _, hi, lo, floor = carry
      return (i < max_iters) & (hi - lo > jnp.maximum(tol, floor))

    def body(carry):
      i, h, _, _, _ = carry
      return (i + 1,) + step(h)

    h0 = jnp.zeros(m.num_states, m.R.dtype)
    inf = jnp.asarray(jnp.inf, m.R.dtype)
    i, h, hi, lo, floor = jax.lax.while_loop(
        cond, body, (jnp.int32(0), h0, inf, -inf, jnp.zeros((), m.R.dtype)))
    span = hi - lo
    gain = (hi + lo) / 2 / tau
    Q = m.R - gain + ev(h)
    ok = (span <= jnp.maximum(tol, floor)) & jnp.all(jnp.isfinite(h)) & \
        jnp.isfinite(gain)
    return DPResult(h, Q, greedy(Q), i, span, ok, gain)
  return map_mdps(solve, mdp, chunk_size=chunk, mesh=mesh)
