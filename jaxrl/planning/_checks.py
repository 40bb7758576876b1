"""Eager checks of the solvers' arguments (before anything is traced)."""

from __future__ import annotations

from typing import Any, Optional

import jax.numpy as jnp
import numpy as np

from envs import TabularMDP, checks
from envs.mdp_checks import check_probabilities


def mdp(m: Any, *, discounted: bool) -> TabularMDP:
  """Checks `m` is a TabularMDP with gamma in [0, 1]; with `discounted`, that
  gamma < 1 or the MDP has terminal states.

  gamma = 1 is accepted for infinite-horizon solvers only on MDPs with terminal
  states (episodic, stochastic-shortest-path problems such as Sutton & Barto's
  Example 4.1), where values stay finite under proper policies. The range is
  checked always, as `replace(gamma=...)` bypasses the constructors' check; a
  traced gamma (a caller's vmap) cannot be read and passes.
  """
  if not isinstance(m, TabularMDP):
    raise TypeError(f"expected an envs.TabularMDP, got {type(m).__name__}; build one "
                    "with TabularMDP.from_dense/from_sparse or envs.tabular")
  if not checks.is_concrete((m.gamma, m.terminal)):
    return m
  gamma = np.asarray(m.gamma, np.float64)
  _first_bad(gamma, ~((gamma >= 0) & (gamma <= 1)), "[0, 1]", "")
  if discounted:
    episodic = np.asarray(m.terminal).any(axis=-1)
    _first_bad(gamma, (gamma >= 1) & ~episodic, "[0, 1) for an infinite-horizon solver",
               "; gamma = 1 needs terminal states (or use finite_horizon)")
  return m


def _first_bad(gamma: np.ndarray, bad: np.ndarray, interval: str, hint: str) -> None:
  """Raises naming the first gamma (and its batch index) flagged by `bad`."""
  if not bad.any():
    return
  idx = tuple(np.argwhere(bad)[0]) if bad.ndim else ()
  where = f" (MDP {tuple(int(i) for i in idx)} of the batch)" if bad.ndim else ""
  raise ValueError(f"gamma must lie in {interval}, got {float(gamma[idx])}{where}{hint}")


def tol_iters(tol: Any, max_iters: Any, prefix: str = "") -> tuple[Any, int]:
  """tol > 0 and max_iters an int32 loop count, named with `prefix` (policy
  iteration's eval_tol, eval_max_iters)."""
  checks.positive_float(tol, prefix + "tol")
  return tol, checks.loop_count(max_iters, prefix + "max_iters")


def chunk(chunk_size: Optional[int]) -> Optional[int]:
  return None if chunk_size is None else checks.int_at_least(chunk_size, "chunk_size", 1)


def batched_arg(x: Any, name: str, m: TabularMDP, event_shape: tuple) -> Any:
  """Checks `x` has shape batch + event_shape or event_shape (then broadcast).

  A traced `x` (a caller's jit or vmap) is checked for its shape only (shapes are
  static) and broadcast with jnp; its values cannot be read here.
  """
  batch = m.batch_shape
  shape = tuple(jnp.shape(x))
  if shape not in (batch + event_shape, event_shape):
    raise ValueError(f"{name} must have shape {batch + event_shape} or {event_shape} "
                     f"for this MDP, got {shape}")
  if not checks.is_concrete(x):
    return jnp.broadcast_to(x, batch + event_shape)
  return np.broadcast_to(np.asarray(x), batch + event_shape)


def policy(pi: Any, m: TabularMDP) -> Any:
  """A deterministic int [..., S] or stochastic [..., S, A] policy, checked.

  Traced policies (a caller's vmap over policies) are checked for dtype and
  shape; their entries (actions in range, rows summing to 1) cannot be read
  under a trace and are not checked.
  """
  S, A = m.num_states, m.num_actions
  arr = pi if not checks.is_concrete(pi) else np.asarray(pi)
  kind = np.dtype(arr.dtype).kind
  if kind in "iu":
    arr = batched_arg(arr, "policy", m, (S,))
    if checks.is_concrete(arr):
      bad = (arr < 0) | (arr >= A)
      if bad.any():
        idx = tuple(np.argwhere(bad)[0])
        raise ValueError(f"policy{[int(i) for i in idx]} = {int(arr[idx])} is not an "
                         f"action in [0, {A})")
    return arr
  if kind == "f":
    arr = batched_arg(arr, "policy", m, (S, A))
    if checks.is_concrete(arr):
      check_probabilities(arr, "policy", m.batch_shape)
    return arr
  raise TypeError(f"policy must be int actions [..., S] or float probabilities "
                  f"[..., S, A], got dtype {arr.dtype}")
