"""Eager input checks shared by `envs` and `jaxrl`.

Every public entry point validates what a user can get wrong in Python, before
anything is traced, and raises an exception that names the value and what was
expected. Values that are JAX tracers (a caller jitting or vmapping through our
functions) cannot be inspected and are let through unchanged.
"""

from __future__ import annotations

import difflib
import numbers
from typing import Any, Iterable

import jax
import numpy as np


def is_concrete(x: Any) -> bool:
  """True when every leaf of `x` can be read on the host (no tracer inside)."""
  return not any(isinstance(leaf, jax.core.Tracer) for leaf in jax.tree.leaves(x))


def positive_float(value: Any, name: str) -> Any:
  """Checks `value` is a finite number > 0 (tracers pass)."""
  if not is_concrete(value):
    return value
  v = _as_float(value, name)
  if not (np.isfinite(v) and v > 0):
    raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
  return value


def float_in_range(value: Any, name: str, low: float, high: float, *,
                   low_open: bool = False, high_open: bool = False) -> Any:
  """Checks a scalar or array `value` lies in [low, high] (ends open on request)."""
  if not is_concrete(value):
    return value
  arr = np.asarray(value, dtype=np.float64) if _is_numeric(value) else None
  if arr is None:
    raise TypeError(f"{name} must be a number, got {value!r}")
  lo_ok = arr > low if low_open else arr >= low
  hi_ok = arr < high if high_open else arr <= high
  bad = ~(lo_ok & hi_ok & np.isfinite(arr))
  if bad.any():
    idx = np.argwhere(bad)[0]
    where = f"[{', '.join(map(str, idx))}]" if arr.ndim else ""
    shown = arr[tuple(idx)] if arr.ndim else arr
    interval = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open else ']'}"
    raise ValueError(f"{name}{where} must lie in {interval}, got {float(shown)!r}")
  return value


def int_at_least(value: Any, name: str, low: int) -> int:
  """Checks `value` is a Python/numpy integer >= low and returns it as int."""
  if isinstance(value, bool) or not isinstance(value, numbers.Integral):
    raise TypeError(f"{name} must be an integer, got {value!r}")
  if value < low:
    raise ValueError(f"{name} must be >= {low}, got {value!r}")
  return int(value)


INT32_MAX = 2**31 - 1


def loop_count(value: Any, name: str, low: int = 1) -> int:
  """`int_at_least`, and at most INT32_MAX: a count a jitted loop carries in int32
  (a larger one would overflow inside JAX with a traceback naming nothing)."""
  value = int_at_least(value, name, low)
  if value > INT32_MAX:
    raise ValueError(f"{name}={value} does not fit the int32 loop counter (at most "
                     f"{INT32_MAX})")
  return value


def like_defaults(fn: Any, kwargs: dict, where: str) -> None:
  """Arguments of `fn` whose default is a boolean must be booleans, and those whose
  default is a number must be numbers: text such as "false" or "no" (a truthy
  string) would otherwise silently mean True."""
  import inspect
  params = inspect.signature(fn).parameters
  for k, v in kwargs.items():
    default = params[k].default if k in params else None
    if isinstance(default, bool):
      if not isinstance(v, (bool, np.bool_)):
        raise TypeError(f"{where}: {k} must be true or false (a boolean), got {v!r}")
    elif isinstance(default, numbers.Real) and (
        isinstance(v, (bool, str)) or not isinstance(v, numbers.Real)):
      raise TypeError(f"{where}: {k} must be a number, got {v!r}")


SEED_LIMIT = 2**32


def seed(value: Any, name: str = "seed") -> int:
  """Checks a PRNG seed: an integer in [0, 2**32), for train and sweep alike.

  2**32 because it is the range `jax.random.PRNGKey` tells apart: without x64 it
  keeps only the low 32 bits (seed 2**32 + 5 gives seed 5's key), so a larger seed
  would silently repeat a smaller one. Not 2**31 (int32): sweeps have taken seeds
  up to 2**32 - 1, and resumes of their run directories must keep working;
  `jaxrl.train` passes its seeds to the program as uint32 for the same range."""
  value = int_at_least(value, name, 0)
  if value >= SEED_LIMIT:
    raise ValueError(f"{name} must be < 2**32 = {SEED_LIMIT} (JAX's PRNGKey keeps 32 "
                     f"bits: a larger seed repeats a smaller one's key), got {value}")
  return value


def one_of(value: str, name: str, choices: Iterable[str]) -> str:
  """Checks `value` is one of `choices`, suggesting the closest ones if not."""
  choices = list(choices)
  if value not in choices:
    raise ValueError(f"unknown {name} {value!r}{suggest(value, choices)}")
  return value


def suggest(value: str, choices: Iterable[str]) -> str:
  """A ' (did you mean ...?)' hint plus the full list, for error messages."""
  choices = sorted(choices)
  close = difflib.get_close_matches(str(value), choices, n=3, cutoff=0.5)
  hint = f"; did you mean {', '.join(map(repr, close))}?" if close else ""
  return f"{hint} (expected one of: {', '.join(choices)})"


def _is_numeric(value: Any) -> bool:
  try:
    arr = np.asarray(value)
  except Exception:  # pylint: disable=broad-except
    return False
  return arr.dtype.kind in "biuf"


def _as_float(value: Any, name: str) -> float:
  if isinstance(value, bool) or not _is_numeric(value) or np.ndim(value) != 0:
    raise TypeError(f"{name} must be a number, got {value!r}")
  return float(value)
