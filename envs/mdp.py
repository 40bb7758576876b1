"""Tabular MDPs as pytrees, dense or sparse, single or batched.

Notation follows the lecture notes: states x in X = {0..S-1}, actions u in
U = {0..A-1}, transition model p(x' | x, u), expected reward R(x, u), discount
gamma. Index order is always ``P[..., x, u, x']`` (pymdptoolbox uses ``P[u, x, x']``).

Two storage forms:
- dense:  ``P[..., S, A, S]``;
- sparse: ``next_states[..., S, A, K]`` (int32) and ``probs[..., S, A, K]``, so the
  model takes S*A*K entries instead of S*A*S. Duplicate next states are allowed
  (their probabilities add up).

Leading batch dimensions ``...`` are allowed on every field: a stack of B MDPs with
equal S and A (and, sparse, equal K) is one batched TabularMDP; ``gamma`` is a leaf
of shape ``[...]`` so it can be vmapped like any other field.

Terminal states are absorbing with zero reward: the constructors replace their rows
by a self-loop with reward 0, so every backup treats them alike; learners end an
episode on entering one.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Optional, Sequence

import chex
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs import checks
from envs.mdp_checks import (_absorb, _check_broadcast, _check_finite, _check_fits,
                              _check_gamma, _eager_only, _float_array, _reward,
                              _terminal_initial, _where, check_probabilities)


@dataclasses.dataclass(frozen=True)
class MDPMeta:
  """Static, hashable description used for printing and plotting.

  Attributes:
    name: generator name, e.g. "frozen_lake".
    grid: for grid worlds, the map as a tuple of row strings (state index
      ``row * width + col``); None otherwise.
    action_names: one short label per action (arrows for grid worlds).
    state_names: optional labels for states (e.g. stock levels).
    cost: True when the problem is stated as a cost to minimise and the MDP's
      reward is ``-cost`` (values printed as ``J = -V``).
  """
  name: str = "mdp"
  grid: Optional[tuple[str, ...]] = None
  action_names: Optional[tuple[str, ...]] = None
  state_names: Optional[tuple[str, ...]] = None
  cost: bool = False


@struct.dataclass
class TabularMDP:
  """A (batch of) finite MDP(s). Build with `from_dense` or `from_sparse`.

  Fields (``...`` = batch dimensions, shared by all fields):
    R: expected reward R(x, u)                       # [..., S, A]
    gamma: discount factor                            # [...]
    terminal: absorbing zero-reward states            # [..., S] bool
    initial: initial-state distribution               # [..., S]
    P: dense transition model p(x' | x, u) or None    # [..., S, A, S]
    next_states: sparse successor indices or None     # [..., S, A, K] int32
    probs: sparse successor probabilities or None     # [..., S, A, K]
    R_next: reward of each successor, or None (then R(x, u) is paid whatever the
      successor); samplers (`envs.from_mdp`) pay it, solvers use R
                                                      # [..., S, A, S] or [..., S, A, K]
    meta: static description (not a pytree leaf)

  The dataclass constructor does no checking (it is also called by JAX when it
  unflattens the pytree); the `from_*` constructors validate everything.
  """
  R: chex.Array
  gamma: chex.Array
  terminal: chex.Array
  initial: chex.Array
  P: Optional[chex.Array] = None
  next_states: Optional[chex.Array] = None
  probs: Optional[chex.Array] = None
  R_next: Optional[chex.Array] = None
  meta: MDPMeta = struct.field(pytree_node=False, default=MDPMeta())

  # ---------------------------------------------------------------- shapes
  @property
  def is_sparse(self) -> bool:
    return self.P is None

  @property
  def num_states(self) -> int:
    return self.R.shape[-2]

  @property
  def num_actions(self) -> int:
    return self.R.shape[-1]

  @property
  def batch_shape(self) -> tuple[int, ...]:
    return tuple(self.R.shape[:-2])

  @property
  def branching(self) -> int:
    """K for sparse MDPs, S for dense ones."""
    return self.probs.shape[-1] if self.is_sparse else self.num_states

  def __getitem__(self, index) -> "TabularMDP":
    """Indexes the batch dimensions: ``mdps[3]`` is the fourth MDP."""
    if not self.batch_shape:
      raise IndexError("this TabularMDP has no batch dimension to index")
    return jax.tree.map(lambda x: x[index], self)

  # ---------------------------------------------------------------- backups
  def expected(self, V: chex.Array) -> chex.Array:
    """E[V(x') | x, u] for every (x, u).

    Args:
      V: values with the MDP's batch shape            # [..., S]
    Returns:
      sum_x' p(x' | x, u) V(x')                       # [..., S, A]
    """
    if not self.is_sparse:
      return jnp.einsum("...xuy,...y->...xu", self.P, V)
    v_next = jnp.take_along_axis(V[..., None, None, :], self.next_states, axis=-1)
    return jnp.sum(self.probs * v_next, axis=-1)

  def q_values(self, V: chex.Array) -> chex.Array:
    """One Bellman backup, eq. (3.9): Q(x,u) = R(x,u) + gamma sum p(x'|x,u) V(x')."""
    return self.R + self.gamma[..., None, None] * self.expected(V)

  # ---------------------------------------------------------------- conversions
  def to_dense(self) -> "TabularMDP":
    """The same MDP with a dense ``P[..., S, A, S]`` (eager)."""
    if not self.is_sparse:
      return self
    S = self.num_states
    onehot = jax.nn.one_hot(self.next_states, S, dtype=self.probs.dtype)
    P = jnp.einsum("...k,...ky->...y", self.probs, onehot)
    R_next = None
    if self.R_next is not None:  # probability-weighted reward of merged successors
      mass = jnp.einsum("...k,...ky->...y", self.probs * self.R_next, onehot)
      R_next = jnp.where(P > 0, mass / jnp.where(P > 0, P, 1), 0.0)
    return self.replace(P=P, next_states=None, probs=None, R_next=R_next)

  def to_sparse(self, branching: Optional[int] = None) -> "TabularMDP":
    """The same MDP in sparse form, K = the largest row support (eager)."""
    if self.is_sparse:
      return self
    P = np.asarray(self.P)
    nnz = (P > 0).sum(-1)
    K = int(branching or max(1, nnz.max()))
    if nnz.max() > K:
      raise ValueError(f"branching={K} is smaller than the largest row support "
                       f"{int(nnz.max())}")
    # Stable sort puts the nonzero entries first, in state order.
    order = np.argsort(~(P > 0), axis=-1, kind="stable")[..., :K]
    probs = np.take_along_axis(P, order, axis=-1)
    R_next = None if self.R_next is None else jnp.asarray(
        np.take_along_axis(np.asarray(self.R_next), order, axis=-1), self.R.dtype)
    return self.replace(P=None, next_states=jnp.asarray(order, jnp.int32),
                        probs=jnp.asarray(probs, self.R.dtype), R_next=R_next)

  def with_gamma(self, gamma: Any) -> "TabularMDP":
    """A copy with another discount, checked to lie in [0, 1].

    `gamma` may be traced (``jax.vmap(lambda g: solve(mdp.with_gamma(g)))``):
    then its shape is checked (it must broadcast to the batch shape) but its
    range cannot be read and is not; the solvers skip their gamma check too.
    """
    batch = self.batch_shape
    if not checks.is_concrete(gamma):
      _check_broadcast(jnp.shape(gamma), batch)
      return self.replace(gamma=jnp.broadcast_to(jnp.asarray(gamma, self.R.dtype),
                                                 batch))
    gamma = _check_gamma(gamma, batch)
    return self.replace(gamma=jnp.asarray(np.broadcast_to(gamma, batch), self.R.dtype))

  # ---------------------------------------------------------------- builders
  @classmethod
  def from_dense(cls, P: Any, R: Any, gamma: Any, *, terminal: Any = None,
                 initial: Any = None, meta: MDPMeta = MDPMeta()) -> "TabularMDP":
    """Builds a validated dense MDP.

    Args:
      P: transition probabilities p(x' | x, u)         # [..., S, A, S]
      R: expected rewards R(x, u), or R(x, u, x') which is reduced to the expected
        reward sum_x' p(x'|x,u) R(x,u,x')              # [..., S, A] or [..., S, A, S]
      gamma: discount in [0, 1], scalar or per batch   # [] or [...]
      terminal: optional absorbing states               # [..., S] or [S] bool
      initial: optional initial distribution, default uniform  # [..., S] or [S]
      meta: static description for printing.
    Raises:
      ValueError: naming the offending entry, for any malformed input.
      TypeError: for traced inputs (see `_eager_only`).
    """
    _eager_only("from_dense", P=P, R=R, gamma=gamma, terminal=terminal,
                initial=initial)
    P = _float_array(P, "P")
    if P.ndim < 3:
      raise ValueError(f"P must have shape [..., S, A, S], got shape {P.shape}")
    *batch, S, A, S2 = P.shape
    batch = tuple(batch)
    if S == 0 or A == 0:
      raise ValueError(f"an MDP needs at least one state and one action, got "
                       f"P of shape {P.shape}")
    if S2 != S:
      raise ValueError(f"P must have shape [..., S, A, S]: its last axis has "
                       f"{S2} entries but it has {S} states (shape {P.shape})")
    check_probabilities(P, "P", batch)
    R, R_next = _reward(R, P, batch, S, A, S)
    terminal, initial = _terminal_initial(terminal, initial, batch, S)
    P, R, R_next = _absorb(P, R, R_next, terminal, dense=True)
    return cls._build(R, gamma, terminal, initial, meta, P=P, R_next=R_next)

  @classmethod
  def from_sparse(cls, next_states: Any, probs: Any, R: Any, gamma: Any, *,
                  terminal: Any = None, initial: Any = None,
                  meta: MDPMeta = MDPMeta()) -> "TabularMDP":
    """Builds a validated sparse MDP (memory S*A*K instead of S*A*S).

    Args:
      next_states: successor indices in [0, S)         # [..., S, A, K] int
      probs: their probabilities, rows sum to 1        # [..., S, A, K]
      R: expected rewards R(x, u), or per-successor rewards, reduced to the
        expected reward                                 # [..., S, A] or [..., S, A, K]
      gamma, terminal, initial, meta: as in `from_dense`.
    """
    _eager_only("from_sparse", next_states=next_states, probs=probs, R=R, gamma=gamma,
                terminal=terminal, initial=initial)
    probs = _float_array(probs, "probs")
    ns = np.asarray(next_states)
    if probs.ndim < 3:
      raise ValueError(f"probs must have shape [..., S, A, K], got {probs.shape}")
    if ns.shape != probs.shape:
      raise ValueError(f"next_states and probs must have the same shape, got "
                       f"{ns.shape} and {probs.shape}")
    if ns.dtype.kind not in "iu":
      raise ValueError(f"next_states must hold integers, got dtype {ns.dtype}")
    *batch, S, A, K = probs.shape
    batch = tuple(batch)
    if S == 0 or A == 0 or K == 0:
      raise ValueError(f"an MDP needs at least one state, one action and one "
                       f"successor, got probs of shape {probs.shape}")
    bad = (ns < 0) | (ns >= S)
    if bad.any():
      idx = tuple(np.argwhere(bad)[0])
      raise ValueError(f"next_states{_where(idx, batch, ('x', 'u', 'k'))} = "
                       f"{int(ns[idx])} is out of range [0, {S})")
    check_probabilities(probs, "probs", batch)
    R, R_next = _reward(R, probs, batch, S, A, K)
    terminal, initial = _terminal_initial(terminal, initial, batch, S)
    (ns, probs), R, R_next = _absorb((ns.astype(np.int32), probs), R, R_next, terminal,
                                     dense=False)
    return cls._build(R, gamma, terminal, initial, meta, R_next=R_next,
                      next_states=jnp.asarray(ns, jnp.int32), probs=probs)

  @classmethod
  def _build(cls, R, gamma, terminal, initial, meta, **model) -> "TabularMDP":
    batch = R.shape[:-2]
    _check_finite(R, "R", batch)
    gamma = np.broadcast_to(_check_gamma(gamma, batch), batch)
    dtype = jnp.asarray(np.zeros((), R.dtype)).dtype  # float32 unless x64 is on
    _check_fits(R, "R", batch, dtype)
    if model.get("R_next") is not None:
      _check_fits(model["R_next"], "R", batch, dtype)
    model = {k: (v if k == "next_states" or v is None else jnp.asarray(v, dtype))
             for k, v in model.items()}
    return cls(R=jnp.asarray(R, dtype), gamma=jnp.asarray(gamma, dtype),
               terminal=jnp.asarray(terminal, bool), initial=jnp.asarray(initial, dtype),
               meta=meta, **model)


def stack(mdps: Sequence[TabularMDP]) -> TabularMDP:
  """Stacks MDPs of equal form (S, A, dense/sparse, K) into one batched MDP."""
  mdps = list(mdps)
  if not mdps:
    raise ValueError("stack needs at least one TabularMDP")
  first = mdps[0]
  for i, m in enumerate(mdps[1:], 1):
    if (m.R.shape, m.is_sparse, m.branching) != (first.R.shape, first.is_sparse,
                                                  first.branching):
      raise ValueError(f"mdps[{i}] has shape R{m.R.shape}, sparse={m.is_sparse}, "
                       f"K={m.branching}; mdps[0] has R{first.R.shape}, "
                       f"sparse={first.is_sparse}, K={first.branching}")
  metas = {m.meta for m in mdps}
  out = jax.tree.map(lambda *xs: jnp.stack(xs), *[m.replace(meta=first.meta)
                                                  for m in mdps])
  return out if len(metas) == 1 else out.replace(meta=MDPMeta(name="stack"))


