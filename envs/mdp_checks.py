"""Eager (numpy) validation of a TabularMDP's inputs and the absorbing rewrite of
terminal states: what `envs.mdp.TabularMDP`'s constructors run before building one."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from envs import checks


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
