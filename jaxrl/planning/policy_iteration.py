"""Policy evaluation and policy iteration (lecture notes, section 3.2, Algorithms 2-3)."""

from __future__ import annotations

import functools
from typing import Any, Optional

import jax
import jax.numpy as jnp

from envs import TabularMDP, checks
from jaxrl.planning import _checks
from jaxrl.actions import greedy
from jaxrl.planning.bellman import default_chunk, map_mdps, mdp_mesh, policy_table
from jaxrl.planning.result import DPResult
from jaxrl.planning.value_iteration import _iterate

METHODS = ("iterative", "exact")
# Above this many states the exact (dense S x S linear solve) method is refused.
EXACT_MAX_STATES = 8192


def policy_evaluation(mdp: TabularMDP, policy: Any, *, method: str = "exact",
                      tol: float = 1e-6, max_iters: int = 10_000,
                      chunk_size: Optional[int] = None, devices: Any = None) -> DPResult:
  """V^pi of a fixed policy: V(x) = sum_u pi(u|x) [R(x,u) + gamma sum p(x'|x,u) V(x')].

  Lecture notes, eq. (3.7) and Algorithm 2 (policy evaluation).

  Args:
    mdp: single or batched TabularMDP (gamma < 1, or = 1 with terminal states
      under a proper policy).
    policy: deterministic actions, int [..., S] or [S], or probabilities
      pi(u|x), float [..., S, A] or [S, A] (rows sum to 1). Unbatched policies
      are shared by every MDP of a batch.
    method: "exact" solves (I - gamma P_pi) V = R_pi (S <= 8192, dense S x S);
      "iterative" sweeps V <- T_pi V from V = 0 until the change is <= tol.
    tol, max_iters: stopping rule of the iterative method.
    chunk_size, devices: as in `value_iteration`.
  Returns:
    DPResult with V^pi [..., S], Q^pi [..., S, A], the policy as given
    (broadcast to the batch), iterations (1 for exact), residual (exact: the
    Bellman residual |T_pi V - V|_inf of the solution), converged.
  """
  _checks.mdp(mdp, discounted=True)
  checks.one_of(method, "method", METHODS)
  tol, max_iters = _checks.tol_iters(tol, max_iters)
  if method == "exact" and mdp.num_states > EXACT_MAX_STATES:
    raise ValueError(f"method='exact' builds a dense S x S system; S = "
                     f"{mdp.num_states} > {EXACT_MAX_STATES}: use method='iterative'")
  pol = jnp.asarray(_checks.policy(policy, mdp))
  chunk = _checks.chunk(chunk_size) or default_chunk(mdp)
  return _policy_evaluation(mdp, pol, jnp.asarray(tol, mdp.R.dtype), max_iters,
                            method, chunk, mdp_mesh(devices, mdp))


def policy_iteration(mdp: TabularMDP, *, max_iters: int = 1_000,
                     evaluation: str = "auto", eval_tol: float = 1e-6,
                     eval_max_iters: int = 10_000,
                     chunk_size: Optional[int] = None, devices: Any = None) -> DPResult:
  """Policy iteration: evaluate, then improve greedily, until the policy is stable.

  Lecture notes, Algorithm 3. Starts from the policy "always action 0". The
  improvement keeps an action that ties (within the greedy tie tolerance) with the
  best one, so the loop cannot cycle between equally good policies; the returned
  policy is the greedy one of the final values (lowest index on ties).

  Args:
    mdp: single or batched TabularMDP.
    max_iters: most improvement steps.
    evaluation: "exact", "iterative", or "auto" (exact when S <= 8192).
    eval_tol, eval_max_iters: stopping rule of iterative evaluation.
    chunk_size, devices: as in `value_iteration`.
  Returns:
    DPResult; iterations counts improvement steps, residual the number of states
    whose action could still improve (0 when converged).
  """
  _checks.mdp(mdp, discounted=True)
  max_iters = checks.int_at_least(max_iters, "max_iters", 1)
  checks.one_of(evaluation, "evaluation", METHODS + ("auto",))
  if evaluation == "auto":
    evaluation = "exact" if mdp.num_states <= EXACT_MAX_STATES else "iterative"
  eval_tol, eval_max_iters = _checks.tol_iters(eval_tol, eval_max_iters)
  chunk = _checks.chunk(chunk_size) or default_chunk(mdp)
  return _policy_iteration(mdp, max_iters, jnp.asarray(eval_tol, mdp.R.dtype),
                           eval_max_iters, evaluation, chunk, mdp_mesh(devices, mdp))


def _evaluate(m: TabularMDP, pi, tol, max_iters, method):
  """V^pi for one MDP and a policy table pi [S, A]: (iterations, V, residual, ok)."""
  R_pi = jnp.sum(pi * m.R, axis=-1)

  def backup(V):
    return jnp.sum(pi * m.q_values(V), axis=-1)

  if method == "iterative":
    return _iterate(backup, jnp.zeros_like(R_pi), tol, max_iters)
  S = m.num_states
  if m.is_sparse:
    rows = jnp.broadcast_to(jnp.arange(S)[:, None, None], m.next_states.shape)
    P_pi = jnp.zeros((S, S), m.R.dtype).at[rows, m.next_states].add(pi[..., None] * m.probs)
  else:
    P_pi = jnp.einsum("xu,xuy->xy", pi, m.P)
  eye = jnp.eye(S, dtype=m.R.dtype)
  # Terminal rows become V(x) = 0: (I - P_pi) is singular there when gamma = 1.
  A = jnp.where(m.terminal[:, None], eye, eye - m.gamma * P_pi)
  V = jnp.linalg.solve(A, jnp.where(m.terminal, 0.0, R_pi))
  res = jnp.max(jnp.abs(backup(V) - V))
  return jnp.int32(1), V, res, jnp.isfinite(res)


@functools.partial(jax.jit, static_argnames=("method", "chunk", "mesh"))
def _policy_evaluation(mdp, policy, tol, max_iters, method, chunk, mesh):
  def solve(m, pol):
    pi = policy_table(pol, m.num_actions, m.R.dtype)
    i, V, res, ok = _evaluate(m, pi, tol, max_iters, method)
    return DPResult(V, m.q_values(V), pol, i, res, ok)
  return map_mdps(solve, mdp, policy, chunk_size=chunk, mesh=mesh)


@functools.partial(jax.jit, static_argnames=("method", "chunk", "mesh"))
def _policy_iteration(mdp, max_iters, eval_tol, eval_max_iters, method, chunk, mesh):
  def solve(m):
    A = m.num_actions

    def value(pol):
      return _evaluate(m, jax.nn.one_hot(pol, A, dtype=m.R.dtype), eval_tol,
                       eval_max_iters, method)[1]

    def improve(pol, V):
      Q = m.q_values(V)
      best = greedy(Q)
      q_best = jnp.take_along_axis(Q, best[:, None], -1)[:, 0]
      q_pol = jnp.take_along_axis(Q, pol[:, None], -1)[:, 0]
      # Same tolerance as `greedy`: an action that ties with the best is kept.
      tie = 16 * jnp.finfo(Q.dtype).eps * (1 + jnp.abs(q_best))
      better = q_best > q_pol + tie
      return jnp.where(better, best, pol), jnp.sum(better), Q

    def cond(carry):
      i, _, _, changes = carry
      return (i < max_iters) & (changes > 0)

    def body(carry):
      i, pol, V, _ = carry
      new, changes, _ = improve(pol, V)
      return i + 1, new, value(new), changes

    pol0 = jnp.zeros(m.num_states, jnp.int32)
    init = (jnp.int32(0), pol0, value(pol0), jnp.int32(1))
    i, pol, V, _ = jax.lax.while_loop(cond, body, init)
    _, changes, Q = improve(pol, V)
    return DPResult(V, Q, greedy(Q), i, changes.astype(m.R.dtype), changes == 0)
  return map_mdps(solve, mdp, chunk_size=chunk, mesh=mesh)
