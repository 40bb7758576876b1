"""Value iteration and Q-value iteration (lecture notes, sections 3.2 and 3.1.2)."""

from __future__ import annotations

import functools
from typing import Any, Optional

import jax
import jax.numpy as jnp

from envs import TabularMDP, checks
from jaxrl.planning import _checks, proper
from jaxrl.planning.bellman import default_chunk, map_mdps, q_backup, spread
from jaxrl.planning.result import DPResult

# Sweeps per test of the stopping rule in value_iteration and q_value_iteration (see
# `_iterate`); results do not depend on it. Measured on 1,000 Garnets (S=50, A=4,
# dense, 4-MDP chunks) on a quiet machine (dp suite, 2026-12-16, medians of 9):
# every 8 sweeps 1.63M-1.75M MDP-sweeps/s, every 32 1.55M-1.60M, every sweep 1.23M-1.25M.
CHECK_EVERY = 8


def value_iteration(mdp: TabularMDP, *, tol: float = 1e-6, max_iters: int = 10_000,
                    chunk_size: Optional[int] = None, devices: Any = None,
                    check_every: int = CHECK_EVERY) -> DPResult:
  """Value iteration: V_{k+1}(x) = max_u [R(x,u) + gamma sum_x' p(x'|x,u) V_k(x')].

  Lecture notes, Bellman equation (3.8) iterated from V_0 = 0 until
  ``max_x |V_{k+1}(x) - V_k(x)| <= tol`` (then ``||V - V*|| <= tol gamma/(1-gamma)``)
  or `max_iters` sweeps. Each MDP of a batch stops on its own.

  Args:
    mdp: a single or batched TabularMDP, dense or sparse, gamma < 1 (or = 1 with
      terminal states).
    tol: stopping threshold on the sup-norm change of V (> 0). It is floored at
      4 float-eps times max|V| (float32: about 5e-7 |V|), the smallest change
      rounding can resolve, so a tol below the precision still terminates.
    max_iters: most sweeps.
    chunk_size: MDPs of a batch vmapped together (default: as many as fit in
      160 KiB of dense or 768 KiB of sparse model, see `bellman.map_mdps`).
      Results do not depend on it.
    devices: spread a batch of MDPs over devices: None (one device), "all" (every
      local device), a count, or a list of devices or ids; each device solves
      its share of the MDPs (results are the same, up to float rounding).
    check_every: sweeps per test of the stopping rule (>= 1) until the change
      nears tol; from there each sweep's change is measured and the first within
      tol stops the count, so V, iterations and residual do not depend on it (see
      `_iterate`); a larger value runs the loop's test less often, at the cost of
      up to check_every - 1 dropped sweeps at the end.
  Returns:
    DPResult: V [..., S] (the last iterate), Q [..., S, A] (one backup of V),
    greedy policy [..., S] (lowest index on ties; with gamma = 1, a proper one
    among the tying actions where one exists, see `proper.greedy_policy`),
    iterations, residual, converged
    (True only with finite values: with gamma = 1 and a state from which no
    policy terminates, the values drift without bound and it stays False).
  """
  _checks.mdp(mdp, discounted=True)
  tol, max_iters = _checks.tol_iters(tol, max_iters)
  chunk = _checks.chunk(chunk_size) or default_chunk(mdp)
  k = checks.loop_count(check_every, "check_every")
  mdp, mesh = spread(devices, mdp)
  return _value_iteration(mdp, jnp.asarray(tol, mdp.R.dtype), max_iters, chunk,
                          mesh, proper.episodic(mdp), k)


def q_value_iteration(mdp: TabularMDP, *, tol: float = 1e-6, max_iters: int = 10_000,
                      chunk_size: Optional[int] = None, devices: Any = None,
                      check_every: int = CHECK_EVERY) -> DPResult:
  """Q-value iteration: Q_{k+1}(x,u) = R(x,u) + gamma sum p(x'|x,u) max_u' Q_k(x',u').

  The Q form of the Bellman optimality equation in the lecture notes (3.1.2),
  iterated from Q_0 = 0 until the sup-norm change of Q is <= tol. Arguments and
  result as in `value_iteration`, with V = max_u Q.
  """
  _checks.mdp(mdp, discounted=True)
  tol, max_iters = _checks.tol_iters(tol, max_iters)
  chunk = _checks.chunk(chunk_size) or default_chunk(mdp)
  k = checks.loop_count(check_every, "check_every")
  mdp, mesh = spread(devices, mdp)
  return _q_value_iteration(mdp, jnp.asarray(tol, mdp.R.dtype), max_iters, chunk,
                            mesh, proper.episodic(mdp), k)


def rounding_floor(x):
  """The smallest sup-norm change that float rounding lets `x` resolve."""
  return 4 * jnp.finfo(x.dtype).eps * jnp.max(jnp.abs(x))


# The fast phase of `_iterate` hands over to the exact one once a block's last
# change is within NEAR times the threshold.
NEAR = 4.0


def _iterate(backup, x0, tol, max_iters, check_every=1):
  """Runs x <- backup(x) until the sup-norm change is <= tol or max_iters sweeps.

  The threshold is floored at a few float-epsilons of the values' magnitude: below
  that the change is rounding noise (float32 values near 17 cannot move by less
  than 2e-6), and waiting for it would run to max_iters.

  Two phases, each a loop over blocks of `check_every` plain sweeps:
  - fast: each block tests only its last sweep's change, against NEAR times the
    threshold (or max_iters reached);
  - exact: from the first iterate of the block that passed, each block keeps its
    iterates and measures every sweep's change: the first sweep within the
    threshold (or the max_iters-th) ends the count, and its iterate is the result.
  The Bellman operators iterated here are sup-norm non-expansions (gamma <= 1), so
  in exact arithmetic the change never grows from one sweep to the next: no
  sweep is within the threshold while a later one is NEAR times above it, and x,
  iterations and residual are those of testing after every sweep. In float32 the
  change wobbles by rounding at the threshold's floor; only a wobble past NEAR
  times the threshold inside one block could make the count end at a later
  sweep (still within the threshold). The tests assert bit-equality with
  check_every=1 on garnets, in the floor's regime, and on an episodic gridworld.
  Speed (dp suite, 1,000 garnets, S=50, A=4, 2026-12-16): 1.75M MDP-sweeps/s
  with 8-sweep blocks against 1.23M testing every sweep; the exact phase takes
  the last log(NEAR) / log(1/gamma) sweeps or so. At most check_every - 1 sweeps
  are computed and dropped at each phase's end.
  Returns (iterations, x, residual, converged); converged implies x is finite.
  """
  k = check_every
  fast = functools.partial(_fast_block, backup, k, tol, max_iters)
  exact = functools.partial(_exact_block, backup, k, tol, max_iters)
  inf = jnp.asarray(jnp.inf, x0.dtype)
  i, _, start, _ = jax.lax.while_loop(lambda carry: ~carry[3], fast,
                                      (jnp.int32(0), x0, x0, jnp.bool_(False)))
  i, x, res, _ = jax.lax.while_loop(lambda carry: ~carry[3], exact,
                                    (i - k, start, inf, jnp.bool_(False)))
  # An overflow to inf also stops the loop (its floor is inf): not convergence.
  ok = (res <= jnp.maximum(tol, rounding_floor(x))) & jnp.all(jnp.isfinite(x))
  return i, x, res, ok


def _fast_block(backup, k, tol, max_iters, carry):
  """`_iterate`'s fast phase: k sweeps, testing only the last one's change."""
  i, x, _, _ = carry
  start = x
  # A rolled loop: unrolled, XLA:CPU ran chained sparse sweeps (gathers) 2-4
  # orders of magnitude slower (8-sweep blocks: 2k MDP-sweeps/s against 530k).
  x = jax.lax.fori_loop(0, k - 1, lambda _, x: backup(x), x)
  x_new = backup(x)
  # `~(change > ...)`: an overflow (inf or NaN change) also hands over.
  near = (~(jnp.max(jnp.abs(x_new - x)) > NEAR * jnp.maximum(tol, rounding_floor(x_new)))
          | (i + k >= max_iters))
  return i + k, x_new, start, near


def _exact_block(backup, k, tol, max_iters, carry):
  """`_iterate`'s exact phase: k sweeps kept, the first within the threshold ends."""
  i, x, _, _ = carry

  def sweep(x, _):
    x_new = backup(x)
    return x_new, x_new
  _, xs = jax.lax.scan(sweep, x, None, length=k, unroll=True)
  X = jnp.concatenate([x[None], xs])                 # [k + 1, ...]
  axes = tuple(range(1, X.ndim))
  change = jnp.max(jnp.abs(X[1:] - X[:-1]), axis=axes)                 # [k]
  floor = 4 * jnp.finfo(X.dtype).eps * jnp.max(jnp.abs(X[1:]), axis=axes)
  count = i + jnp.arange(1, k + 1, dtype=i.dtype)  # sweeps done after each
  # `~(change > ...)`: an overflow (inf or NaN change) also stops.
  ends = (count <= max_iters) & (~(change > jnp.maximum(tol, floor))
                                 | (count == max_iters))
  n = jnp.where(jnp.any(ends), jnp.argmax(ends) + 1, k)
  return i + n, X[n], change[n - 1], jnp.any(ends)


@functools.partial(jax.jit, static_argnames=("chunk", "mesh", "episodic",
                                             "check_every"))
def _value_iteration(mdp, tol, max_iters, chunk, mesh, episodic,
                     check_every=CHECK_EVERY):
  def solve(m):
    q = q_backup(m)
    V0 = jnp.zeros(m.num_states, m.R.dtype)
    i, V, res, ok = _iterate(lambda V: jnp.max(q(V), axis=-1), V0, tol,
                             max_iters, check_every)
    Q = q(V)
    return DPResult(V, Q, proper.greedy_policy(m, Q, episodic), i, res, ok)
  return map_mdps(solve, mdp, chunk_size=chunk, mesh=mesh)


@functools.partial(jax.jit, static_argnames=("chunk", "mesh", "episodic",
                                             "check_every"))
def _q_value_iteration(mdp, tol, max_iters, chunk, mesh, episodic,
                       check_every=CHECK_EVERY):
  def solve(m):
    q = q_backup(m)
    Q0 = jnp.zeros(m.R.shape, m.R.dtype)
    i, Q, res, ok = _iterate(lambda Q: q(jnp.max(Q, axis=-1)), Q0, tol,
                             max_iters, check_every)
    return DPResult(jnp.max(Q, axis=-1), Q, proper.greedy_policy(m, Q, episodic), i, res, ok)
  return map_mdps(solve, mdp, chunk_size=chunk, mesh=mesh)
