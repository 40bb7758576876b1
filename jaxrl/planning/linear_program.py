"""V* as the solution of a linear program, by scipy's HiGHS (eager, on the host)."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from envs import TabularMDP, checks
from jaxrl.planning import _checks, proper
from jaxrl.planning.bellman import map_mdps
from jaxrl.planning.result import DPResult


def lp_solve(mdp: TabularMDP) -> DPResult:
  """V* from the primal linear program of a discounted (or episodic) MDP.

  Puterman (1994), section 6.9: V* is the solution of

      minimise   sum_x V(x) / S
      subject to V(x) >= R(x,u) + gamma sum_x' p(x'|x,u) V(x')   for all x, u,

  with V = 0 fixed on terminal states (with gamma = 1 their self-loop constraint
  would leave them free). Solved in float64 by `scipy.optimize.linprog` with
  method="highs", the constraint matrix kept sparse (S*A rows, the nonzeros of P
  plus the diagonal), one program per MDP of a batch, one after the other. The
  rows of P are renormalised in float64 first, so a float32 model's rounding
  does not shift V (by up to |V| 1e-7 / (1 - gamma)).

  Runs eagerly on the host: it cannot be jitted, vmapped or differentiated (a
  traced MDP raises TypeError), and it does not use devices. HiGHS meets its
  constraints to its default feasibility tolerance (1e-7), so V is within about
  1e-7 / (1 - gamma) of V* before the cast to the MDP's dtype.

  Args:
    mdp: single or batched TabularMDP, dense or sparse (gamma < 1, or = 1 with
      terminal states and a proper optimal policy; otherwise the program is
      infeasible or unbounded).
  Returns:
    DPResult: V [..., S], Q [..., S, A] (one backup of V), greedy policy [..., S]
    (a proper one among ties with gamma = 1, as in `value_iteration`),
    iterations (HiGHS iterations), residual (the Bellman residual
    |max_u Q - V|_inf), converged (HiGHS found an optimum; then V is finite).
    Where HiGHS fails (infeasible or unbounded program), V is NaN there and
    converged False.
  """
  _checks.mdp(mdp, discounted=True)
  if not checks.is_concrete(mdp):
    raise TypeError("lp_solve runs scipy's HiGHS on the host and cannot be traced "
                    "(called inside jax.jit/vmap?): call it on a concrete MDP, or "
                    "use value_iteration / policy_iteration, which can")
  from scipy import optimize  # pylint: disable=import-outside-toplevel
  batch = mdp.batch_shape
  n = math.prod(batch)
  flat = jax.tree.map(lambda x: np.asarray(x).reshape((n,) + x.shape[len(batch):]), mdp)
  V = np.full((n, mdp.num_states), np.nan)
  iters, ok = np.zeros(n, np.int32), np.zeros(n, bool)
  for i in range(n):
    res = optimize.linprog(**_program(jax.tree.map(lambda x: x[i], flat)),
                           method="highs")
    iters[i] = res.nit
    if res.status == 0:
      V[i], ok[i] = res.x, True
  V = jnp.asarray(V.reshape(batch + (mdp.num_states,)), mdp.R.dtype)
  Q, policy, residual = _finish(mdp, V, proper.episodic(mdp))
  return DPResult(V, Q, policy, jnp.asarray(iters.reshape(batch)), residual,
                  jnp.asarray(ok.reshape(batch)) & jnp.all(jnp.isfinite(V), axis=-1))


def _program(m: TabularMDP) -> dict:
  """linprog's arguments for one unbatched MDP (numpy leaves): the rows
  gamma p(.|x,u) - e_x <= -R(x,u), in float64, as a sparse matrix."""
  from scipy import sparse  # pylint: disable=import-outside-toplevel
  S, A = m.num_states, m.num_actions
  gamma = float(m.gamma)
  rows = np.arange(S * A)
  # Rows renormalised in float64: a float32 row may miss 1 by a few 1e-8, which
  # moves V by about that times |V| / (1 - gamma) (1e-5 on pymdptoolbox's forest).
  if m.is_sparse:
    K = m.probs.shape[-1]
    probs = np.asarray(m.probs, np.float64).reshape(S * A, K)
    r, c = np.repeat(rows, K), np.asarray(m.next_states).reshape(-1)
    v = gamma * (probs / probs.sum(-1, keepdims=True)).reshape(-1)
  else:
    P = np.asarray(m.P, np.float64).reshape(S * A, S)
    P = P / P.sum(-1, keepdims=True)
    r, c = np.nonzero(P)
    v = gamma * P[r, c]
  # Duplicate (row, column) entries add up, which merges the diagonal -1.
  A_ub = sparse.csr_matrix((np.concatenate([v, -np.ones(S * A)]),
                            (np.concatenate([r, rows]),
                             np.concatenate([c, rows // A]))), shape=(S * A, S))
  terminal = np.asarray(m.terminal)
  bounds = np.where(terminal[:, None], 0.0, np.array([-np.inf, np.inf]))
  return {"c": np.full(S, 1.0 / S), "A_ub": A_ub,
          "b_ub": -np.asarray(m.R, np.float64).reshape(-1),
          "bounds": [(lo if np.isfinite(lo) else None, hi if np.isfinite(hi) else None)
                     for lo, hi in bounds]}


@functools.partial(jax.jit, static_argnames=("episodic",))
def _finish(mdp, V, episodic):
  """Q, greedy policy and Bellman residual of given values, per MDP."""
  def one(m, v):
    Q = m.q_values(v)
    return Q, proper.greedy_policy(m, Q, episodic), jnp.max(jnp.abs(jnp.max(Q, -1) - v))
  return map_mdps(one, mdp, V, chunk_size=max(1, math.prod(mdp.batch_shape)))
