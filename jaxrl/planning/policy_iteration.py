"""Policy evaluation and policy iteration (lecture notes, section 3.2, Algorithms 2-3)."""

from __future__ import annotations

import functools
from typing import Any, Optional

import jax
import jax.numpy as jnp

from envs import TabularMDP, checks
from jaxrl.planning import _checks, proper
from jaxrl.actions import greedy
from jaxrl.planning.bellman import (default_chunk, map_mdps, policy_expectation, policy_matrix,
                                    policy_table, spread)
from jaxrl.planning.result import DPResult
from jaxrl.planning.value_iteration import CHECK_EVERY, _iterate

METHODS = ("iterative", "exact")
# Above this many states the exact (dense S x S linear solve) method is refused.
EXACT_MAX_STATES = 8192


def policy_evaluation(mdp: TabularMDP, policy: Any, *, method: str = "exact",
                      tol: float = 1e-6, max_iters: int = 10_000,
                      chunk_size: Optional[int] = None, devices: Any = None) -> DPResult:
  """V^pi of a fixed policy: V(x) = sum_u pi(u|x) [R(x,u) + gamma sum p(x'|x,u) V(x')].

  Lecture notes, eq. (3.7) and Algorithm 2 (policy evaluation).

  With gamma = 1 (episodic MDPs) V^pi is the expected total reward until a
  terminal state, defined where pi terminates with probability 1. Where it may
  never terminate (an improper policy, e.g. always "up" in Sutton & Barto's
  Example 4.1), V is -inf, the stochastic-shortest-path convention (exact when
  every cycle avoiding the terminal states costs), Q is -inf on the actions that
  lead there, and converged is False: never NaN. Both methods find those states
  by graph search before solving, so the iterative one does not sweep to
  max_iters on them.

  Args:
    mdp: single or batched TabularMDP (gamma < 1, or = 1 with terminal states).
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
    Bellman residual |T_pi V - V|_inf of the solution, over the states where
    V is finite), converged (implies every V finite).
  """
  _checks.mdp(mdp, discounted=True)
  checks.one_of(method, "method", METHODS)
  tol, max_iters = _checks.tol_iters(tol, max_iters)
  if method == "exact" and mdp.num_states > EXACT_MAX_STATES:
    raise ValueError(f"method='exact' builds a dense S x S system; S = "
                     f"{mdp.num_states} > {EXACT_MAX_STATES}: use method='iterative'")
  pol = jnp.asarray(_checks.policy(policy, mdp))
  chunk = _checks.chunk(chunk_size) or default_chunk(mdp)
  mdp, mesh = spread(devices, mdp)
  return _policy_evaluation(mdp, pol, jnp.asarray(tol, mdp.R.dtype), max_iters,
                            method, chunk, mesh, proper.episodic(mdp))


def policy_iteration(mdp: TabularMDP, *, max_iters: int = 1_000,
                     evaluation: str = "auto", eval_tol: float = 1e-6,
                     eval_max_iters: int = 10_000,
                     chunk_size: Optional[int] = None, devices: Any = None) -> DPResult:
  """Policy iteration: evaluate, then improve greedily, until the policy is stable.

  Lecture notes, Algorithm 3. Starts from a proper policy (`proper.proper_policy`:
  one that reaches a terminal state with probability 1 from every state where
  some policy does; "always action 0" on MDPs without terminal states), as
  policy iteration needs with gamma = 1 (Bertsekas, Vol. II, ch. 2): an
  improper start makes I - P_pi singular. The improvement keeps an action that
  ties (within the greedy tie tolerance) with the best one, so the loop cannot
  cycle between equally good policies and a proper policy stays proper (a
  zero-reward cycle, such as bumping a wall in FrozenLake, never strictly
  improves). The returned policy is that stable policy: greedy on the final
  values, keeping the loop's action on ties (a lowest-index greedy policy can
  loop forever where such a cycle ties with the way out).

  Args:
    mdp: single or batched TabularMDP.
    max_iters: most improvement steps.
    evaluation: "exact", "iterative", or "auto" (exact when S <= 8192).
    eval_tol, eval_max_iters: stopping rule of iterative evaluation.
    chunk_size, devices: as in `value_iteration`.
  Returns:
    DPResult; iterations counts improvement steps, residual the number of states
    whose action could still improve (0 when converged). With gamma = 1, states
    from which no policy terminates get V = -inf and converged is False.
  """
  _checks.mdp(mdp, discounted=True)
  max_iters = checks.loop_count(max_iters, "max_iters")
  checks.one_of(evaluation, "evaluation", METHODS + ("auto",))
  if evaluation == "auto":
    evaluation = "exact" if mdp.num_states <= EXACT_MAX_STATES else "iterative"
  eval_tol, eval_max_iters = _checks.tol_iters(eval_tol, eval_max_iters, "eval_")
  chunk = _checks.chunk(chunk_size) or default_chunk(mdp)
  mdp, mesh = spread(devices, mdp)
  return _policy_iteration(mdp, max_iters, jnp.asarray(eval_tol, mdp.R.dtype),
                           eval_max_iters, evaluation, chunk, mesh,
                           proper.episodic(mdp))


def _evaluate(m: TabularMDP, pi, tol, max_iters, method, episodic=True):
  """V^pi for one MDP and a policy table pi [S, A]: (iterations, V, residual, ok).

  Only the states where pi terminates almost surely (all of them when gamma < 1)
  are solved; they never reach the others, which are set to -inf (`proper`).
  The residual is taken over the solved states; ok needs every state solved.
  """
  solved = proper.proper_states(m, pi, episodic)
  R_pi = jnp.sum(pi * m.R, axis=-1)
  ev = policy_expectation(m, pi)

  def backup(V):
    return jnp.where(solved, R_pi + m.gamma * ev(V), 0.0)

  if method == "iterative":
    i, V, res, ok = _iterate(backup, jnp.zeros_like(R_pi), tol, max_iters, CHECK_EVERY)
  else:
    i, V = jnp.int32(1), _solve(m, pi, R_pi, m.terminal | ~solved)
    res = jnp.max(jnp.abs(backup(V) - V))
    ok = jnp.isfinite(res)
  ok = ok & jnp.all(solved) & jnp.all(jnp.isfinite(V))
  return i, jnp.where(solved, V, -jnp.inf), res, ok


def _solve(m: TabularMDP, pi, R_pi, fixed):
  """Solves (I - gamma P_pi) V = R_pi with V = 0 on the `fixed` states [S]."""
  S = m.num_states
  if m.is_sparse:
    rows = jnp.broadcast_to(jnp.arange(S)[:, None, None], m.next_states.shape)
    P_pi = jnp.zeros((S, S), m.R.dtype).at[rows, m.next_states].add(pi[..., None] * m.probs)
  else:
    P_pi = policy_matrix(m, pi)
  eye = jnp.eye(S, dtype=m.R.dtype)
  # Terminal rows (and those of improper states, which solved states never reach)
  # become V(x) = 0: (I - P_pi) is singular there when gamma = 1.
  A = jnp.where(fixed[:, None], eye, eye - m.gamma * P_pi)
  return jnp.linalg.solve(A, jnp.where(fixed, 0.0, R_pi))


@functools.partial(jax.jit, static_argnames=("method", "chunk", "mesh", "episodic"))
def _policy_evaluation(mdp, policy, tol, max_iters, method, chunk, mesh, episodic):
  def solve(m, pol):
    pi = policy_table(pol, m.num_actions, m.R.dtype)
    i, V, res, ok = _evaluate(m, pi, tol, max_iters, method, episodic)
    return DPResult(V, proper.q_values(m, V, episodic), pol, i, res, ok)
  return map_mdps(solve, mdp, policy, chunk_size=chunk, mesh=mesh)


@functools.partial(jax.jit, static_argnames=("method", "chunk", "mesh", "episodic"))
def _policy_iteration(mdp, max_iters, eval_tol, eval_max_iters, method, chunk, mesh,
                      episodic):
  def solve(m):
    A = m.num_actions

    def value(pol):
      return _evaluate(m, jax.nn.one_hot(pol, A, dtype=m.R.dtype), eval_tol,
                       eval_max_iters, method, episodic)[1]

    def improve(pol, V):
      Q = proper.q_values(m, V, episodic)
      best = greedy(Q)
      q_best = jnp.take_along_axis(Q, best[:, None], -1)[:, 0]
      q_pol = jnp.take_along_axis(Q, pol[:, None], -1)[:, 0]
      # Same tolerance as `greedy`: an action that ties with the best is kept, so
      # a proper policy stays proper (a free cycle never strictly improves).
      tie = jnp.where(jnp.isfinite(q_best),
                      16 * jnp.finfo(Q.dtype).eps * (1 + jnp.abs(q_best)), 0.0)
      better = q_best > q_pol + tie
      return jnp.where(better, best, pol), jnp.sum(better), Q

    def cond(carry):
      i, _, _, changes = carry
      return (i < max_iters) & (changes > 0)

    def body(carry):
      i, pol, V, _ = carry
      new, changes, _ = improve(pol, V)
      return i + 1, new, value(new), changes

    pol0 = proper.proper_policy(m, episodic)
    init = (jnp.int32(0), pol0, value(pol0), jnp.int32(1))
    i, pol, V, _ = jax.lax.while_loop(cond, body, init)
    new, changes, Q = improve(pol, V)
    ok = (changes == 0) & jnp.all(jnp.isfinite(V))
    return DPResult(V, Q, new, i, changes.astype(m.R.dtype), ok)
  return map_mdps(solve, mdp, chunk_size=chunk, mesh=mesh)
