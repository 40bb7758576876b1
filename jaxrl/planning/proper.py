"""Proper policies of episodic (gamma = 1) MDPs: which states a policy brings to a
terminal state, and a proper policy to start policy iteration from.

With gamma = 1 (a stochastic shortest path problem, Bertsekas, Dynamic Programming
and Optimal Control, Vol. II, ch. 2; Sutton & Barto's Example 4.1) a policy is
proper from x when it reaches a terminal state from x with probability 1. Only
there is V^pi(x) the solution of (I - P_pi) V = R_pi: an improper policy (e.g.
"up" bouncing off the top row) makes that system singular. Following the SSP
convention, a state from which the policy may never terminate is worth -inf
(exact when every cycle that avoids the terminal states costs, as in Example 4.1).

All functions here are written for one unbatched MDP (see `bellman.map_mdps`);
"reaches" means along transitions of positive probability.
"""

from __future__ import annotations

from typing import Callable

import chex
import jax
import jax.numpy as jnp
import numpy as np

from envs import TabularMDP, checks
from jaxrl.actions import greedy


def episodic(mdp: TabularMDP) -> bool:
  """Eagerly, before tracing: may some MDP of the batch be undiscounted (gamma = 1)
  with terminal states? Only then do the searches below change anything, so the
  solvers skip them otherwise (a static flag: discounted problems compile to the
  same program as before). True when gamma or terminal is traced."""
  if not checks.is_concrete((mdp.gamma, mdp.terminal)):
    return True
  return bool(np.any(np.asarray(mdp.gamma) >= 1) and np.any(np.asarray(mdp.terminal)))


def _least_fixed_point(step: Callable, start: chex.Array) -> chex.Array:
  """The smallest bool set s [S] with s = start | step(s) (at most S rounds)."""
  def cond(carry):
    return carry[1]

  def body(carry):
    s, _ = carry
    new = s | step(s)
    return new, jnp.any(new != s)

  return jax.lax.while_loop(cond, body, (start, jnp.bool_(True)))[0]


def _hits(m: TabularMDP, s: chex.Array) -> chex.Array:
  """hits[x, u]: action u in x reaches the set s in one step  # [S, A] bool."""
  return m.expected(s.astype(m.R.dtype)) > 0


def proper_states(m: TabularMDP, pi: chex.Array, episodic: bool = True) -> chex.Array:
  """States from which the policy pi [S, A] terminates with probability 1  # [S].

  All states when gamma < 1 (discounted values are finite under any policy) or
  not `episodic`. A state terminates almost surely iff it cannot reach a state
  from which no terminal state is reachable.
  """
  if not episodic:
    return jnp.ones(m.num_states, bool)
  def reach(s):
    return jnp.sum(jnp.where(pi > 0, _hits(m, s), False), axis=-1) > 0

  can_end = _least_fixed_point(reach, m.terminal)
  may_loop = _least_fixed_point(reach, ~can_end)
  return ~may_loop | (m.gamma < 1)


def _layers(m: TabularMDP, W: chex.Array, allowed: chex.Array
            ) -> tuple[chex.Array, chex.Array]:
  """Breadth-first layers towards the terminal states, using only allowed actions
  whose successors all lie in W: (states reached [S], the action that first
  reached a lower layer [S] int32, lowest index on ties)."""
  stays = allowed & ~_hits(m, ~W)  # [S, A]

  def cond(carry):
    return carry[2]

  def body(carry):
    reached, act, _ = carry
    hits = stays & _hits(m, reached)
    new = ~reached & jnp.any(hits, axis=-1)
    act = jnp.where(new, jnp.argmax(hits, axis=-1).astype(jnp.int32), act)
    return reached | new, act, jnp.any(new)

  init = (m.terminal, jnp.zeros(m.num_states, jnp.int32), jnp.bool_(True))
  reached, act, _ = jax.lax.while_loop(cond, body, init)
  return reached, act


def _almost_sure(m: TabularMDP, allowed: chex.Array) -> tuple[chex.Array, chex.Array]:
  """(W [S], act [S]): the states from which a policy using only `allowed` [S, A]
  actions terminates with probability 1, and such a policy (0 outside W).

  The almost-sure reachability fixpoint: W starts as all states; repeatedly keep
  the states that reach a terminal state with positive probability using only
  allowed actions that never leave W. At the fixpoint, the action that steps
  down a layer (and stays in W) reaches a terminal state within S steps with
  positive probability from anywhere in W, so with probability 1.
  """
  def cond(carry):
    return carry[2]

  def body(carry):
    W, _, _ = carry
    reached, act = _layers(m, W, allowed)
    return reached, act, jnp.any(reached != W)

  init = (jnp.ones(m.num_states, bool), jnp.zeros(m.num_states, jnp.int32),
          jnp.bool_(True))
  W, act, _ = jax.lax.while_loop(cond, body, init)
  return W, act


def proper_policy(m: TabularMDP, episodic: bool = True) -> chex.Array:
  """A deterministic policy [S] int32, proper from every state where one exists
  (see `_almost_sure`); action 0 elsewhere, on MDPs without terminal states and
  when not `episodic`."""
  if not episodic:
    return jnp.zeros(m.num_states, jnp.int32)
  return _almost_sure(m, jnp.ones(m.R.shape, bool))[1]


def greedy_policy(m: TabularMDP, Q: chex.Array, episodic: bool = True) -> chex.Array:
  """`greedy(Q)` [S], but with gamma = 1 a proper one among the tying actions.

  A lowest-index greedy policy of V* can loop forever where a free cycle ties
  with the way out (bumping a wall in FrozenLake at gamma = 1 is worth V(x) too);
  only a proper greedy policy attains V*. Ties are those of `greedy` (16
  float-epsilons relative); where no proper choice ties, `greedy(Q)` is kept.
  """
  if not episodic:
    return greedy(Q)
  q_max = jnp.max(Q, axis=-1, keepdims=True)
  ties = Q >= q_max - 16 * jnp.finfo(Q.dtype).eps * (1 + jnp.abs(q_max))
  W, act = _almost_sure(m, ties)
  return jnp.where((m.gamma >= 1) & W & ~m.terminal, act, greedy(Q))


def q_values(m: TabularMDP, V: chex.Array, episodic: bool = True) -> chex.Array:
  """One backup R + gamma E V(x') [S, A] where V may hold -inf (improper states):
  -inf wherever such a state is reached, never the NaN of 0 * inf."""
  if not episodic:
    return m.q_values(V)
  lost = ~jnp.isfinite(V)
  Q = m.q_values(jnp.where(lost, 0.0, V))
  return jnp.where(_hits(m, lost), -jnp.inf, Q)
