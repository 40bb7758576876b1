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
import math
from typing import Any, Optional, Sequence

import chex
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from envs import checks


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


# -------------------------------------------------------------------- validation
def _eager_only(builder: str, **inputs: Any) -> None:
  """Refuses traced inputs: the builders validate every entry with numpy.

  Inside a caller's jit/vmap the values cannot be read, so an MDP cannot be
  validated there; say what to do instead rather than fail in numpy.
  """
  traced = [name for name, x in inputs.items() if not checks.is_concrete(x)]
  if traced:
    raise TypeError(
        f"TabularMDP.{builder} validates its inputs eagerly (with numpy) and cannot "
        f"take traced arrays, got tracer(s) for {', '.join(traced)} (called inside "
        "jax.jit/vmap/grad?). Build the MDP outside the transformation and pass it "
        "in (a TabularMDP is a pytree), or inside it derive one from an already "
        "validated MDP: mdp.with_gamma(g) for the discount, mdp.replace(R=..., P=...) "
        "for other fields (not checked)")


def _check_broadcast(shape: tuple, batch: tuple) -> None:
  try:
    np.broadcast_to(np.empty(shape, bool), batch)
  except ValueError:
    raise ValueError(f"gamma of shape {shape} does not broadcast to the MDP "
                     f"batch shape {batch}") from None


def _float_array(x: Any, name: str) -> np.ndarray:
  try:
    arr = np.asarray(x)
  except Exception as e:  # pylint: disable=broad-except
    raise TypeError(f"{name} must be an array of numbers, got {type(x).__name__}") from e
  if arr.dtype.kind not in "biuf":
    raise TypeError(f"{name} must be an array of real numbers, got dtype {arr.dtype}")
  if arr.dtype.kind != "f":
    arr = arr.astype(np.float64)
  return arr


def _where(idx: tuple, batch: tuple, names: tuple) -> str:
  """'[b=(3,), x=2, u=1]' style location of an entry for error messages."""
  nb = len(batch)
  parts = [f"batch={tuple(int(i) for i in idx[:nb])}"] if nb else []
  parts += [f"{n}={int(i)}" for n, i in zip(names, idx[nb:])]
  return "[" + ", ".join(parts) + "]" if parts else ""


def _check_finite(x: np.ndarray, name: str, batch: tuple,
                  axes: tuple = ("x", "u", "y")) -> None:
  bad = ~np.isfinite(x)
  if bad.any():
    idx = tuple(np.argwhere(bad)[0])
    raise ValueError(f"{name}{_where(idx, batch, axes)} = {x[idx]} is not finite")


def _check_fits(x: np.ndarray, name: str, batch: tuple, dtype: Any) -> None:
  """Rejects entries that the model's dtype would turn into inf."""
  largest = float(np.finfo(dtype).max)
  bad = np.abs(x) > largest
  if bad.any():
    idx = tuple(np.argwhere(bad)[0])
    raise ValueError(f"{name}{_where(idx, batch, ('x', 'u', 'y'))} = {x[idx]:g} does "
                     f"not fit in {np.dtype(dtype).name} (|{name}| <= {largest:.4g}); "
                     "rescale the rewards or enable jax_enable_x64")


def row_sum_tolerance(dtype: np.dtype, n: int) -> float:
  """How far from 1 a probability row of `n` entries in `dtype` may sum.

  A row normalised in float32 carries one rounding per entry plus the rounding of
  a pairwise sum, about eps * log2(n); we allow 64 times that (float32, n = 1e6:
  1.5e-4) so that any honestly normalised row passes and a wrong one does not.
  Below float32 (float16) that rule would pass rows 6% off; there each entry
  rounded from an exact row is off by at most eps/2 of itself, so the row's sum by
  at most eps/2: we allow 4 eps (float16: 3.9e-3).
  """
  eps = np.finfo(dtype).eps if np.dtype(dtype).kind == "f" else np.finfo(np.float64).eps
  if np.dtype(dtype).kind == "f" and np.finfo(dtype).bits < 32:
    return float(4 * eps)
  return float(64 * eps * max(1.0, math.log2(max(n, 2))))


def check_probabilities(p: np.ndarray, name: str, batch: tuple,
                        axes: tuple = ("x", "u", "y")) -> None:
  """Checks rows p[..., :] (batch + one name per axis of `axes`) are probabilities;
  errors name the entry or row by those axes (the last axis is the row's)."""
  _check_finite(p, name, batch, axes)
  neg = p < 0
  if neg.any():
    idx = tuple(np.argwhere(neg)[0])
    raise ValueError(f"{name}{_where(idx, batch, axes)} = {p[idx]} is "
                     f"negative; probabilities must be >= 0")
  sums = p.sum(axis=-1, dtype=np.float64)
  tol = row_sum_tolerance(p.dtype, p.shape[-1])
  off = np.abs(sums - 1.0) > tol
  if off.any():
    idx = tuple(np.argwhere(off)[0])
    raise ValueError(f"{name}{_where(idx, batch, axes[:-1])} sums to "
                     f"{sums[idx]:.9g}; each row must sum to 1 (within {tol:.1e})")


def _check_gamma(gamma: Any, batch: tuple) -> np.ndarray:
  checks.float_in_range(gamma, "gamma", 0.0, 1.0)
  g = np.asarray(gamma, dtype=np.float64)
  _check_broadcast(g.shape, batch)
  return g


def _terminal_initial(terminal, initial, batch, S):
  if terminal is None:
    terminal = np.zeros(batch + (S,), bool)
  terminal = np.asarray(terminal)
  if terminal.dtype != bool:
    raise ValueError(f"terminal must be a boolean mask, got dtype {terminal.dtype}")
  if terminal.shape not in (batch + (S,), (S,)):
    raise ValueError(f"terminal must have shape {batch + (S,)} or {(S,)}, "
                     f"got {terminal.shape}")
  terminal = np.broadcast_to(terminal, batch + (S,))
  if initial is None:
    initial = np.full(batch + (S,), 1.0 / S)
  initial = _float_array(initial, "initial")
  if initial.shape not in (batch + (S,), (S,)):
    raise ValueError(f"initial must have shape {batch + (S,)} or {(S,)}, "
                     f"got {initial.shape}")
  initial = np.broadcast_to(initial, batch + (S,))
  check_probabilities(initial, "initial", batch, axes=("x",))  # one row per MDP
  return terminal, initial


def _reward(R, probs, batch, S, A, K):
  """(R [..., S, A], R_next or None) from R(x,u) or per-successor R(x,u,y|k)."""
  R = _float_array(R, "R")
  if R.shape == batch + (S, A, K):
    _check_finite(R, "R", batch)
    return np.sum(probs * R, axis=-1), R
  if R.shape != batch + (S, A):
    raise ValueError(f"R must have shape {batch + (S, A)} (or {batch + (S, A, K)}) "
                     f"to match the transition model of shape {probs.shape}, "
                     f"got {R.shape}")
  return R, None


def _absorb(model, R, R_next, terminal, *, dense):
  """Replaces terminal rows by zero-reward self-loops (copies; inputs untouched)."""
  if not terminal.any():
    return model, R, R_next
  states = np.nonzero(terminal)[-1]
  R = R.copy()
  R[terminal] = 0.0
  if R_next is not None:
    R_next = R_next.copy()
    R_next[terminal] = 0.0
  if dense:
    P = model.copy()
    P[terminal] = np.eye(P.shape[-1], dtype=P.dtype)[states][:, None, :]
    return P, R, R_next
  ns, probs = model[0].copy(), model[1].copy()
  ns[terminal] = states[:, None, None]
  probs[terminal] = 0.0
  probs[terminal, :, 0] = 1.0
  return (ns, probs), R, R_next
