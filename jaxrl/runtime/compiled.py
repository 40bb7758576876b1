"""Jitted programs kept in process: one trace and one compile per static setting.

`jaxrl.train`, `TrainResult.policy` and `TrainResult.evaluate` get their jitted
functions here, keyed by everything static (algorithm, env, Config, seeds count,
devices, the structure of the env params), so a second `train` that changes only
traced hyperparameters (lr, gamma, ...) or the seed runs the executable the first
one compiled: no trace, no compile.

    fn = compiled.Bound("train", key, build, env_params)   # build(env_params) -> f
    out = fn(*args)                                       # jit(f)(*args)

Env params. Array leaves with at least one axis (a tabular MDP's P and R) are
passed to the program as arguments, so MDPs of one shape share one program and
none bakes another's numbers in. Scalar leaves (gymnax's Python floats, the
time limit, 0-d arrays) are closed over, and their values are part of the key:
code reads them on the host (`envs.episode_limit`, Box bounds). Where a program
cannot be traced with its array leaves as arguments (env code that reads them on
the host), it closes over them too, keyed by their contents.

Env objects are keyed by value where that is safe: the attributes of
`envs.Environment` objects (and of plain Python objects inside them) recursively,
arrays by their bytes; functions, modules and other objects by identity (the
cache then holds them, so an identity is never reused while its entry lives).

The cache keeps the `size()` most recently used programs (default 32, or
`$JAXRL_PROGRAM_CACHE_SIZE`; 0 turns it off); `set_size(n)` changes it, `clear()`
empties it, `info()` counts hits, misses and traces. A program holds its compiled
executables and the env it closed over. After editing learner code in a running
session, `clear()`.
"""

from __future__ import annotations

import collections
import dataclasses
import functools
import hashlib
import os
import threading
import types
from typing import Any, Callable, Hashable, Optional

import jax
import numpy as np

DEFAULT_SIZE = 32
ENV_VAR = "JAXRL_PROGRAM_CACHE_SIZE"
# Per-object caches that say nothing about behaviour (envs.Environment's).
IGNORED_ATTRS = frozenset({"_state_shape_cache"})
_MAX_DEPTH = 32


def size_from_env(value: Optional[str]) -> int:
  """The cache size `$JAXRL_PROGRAM_CACHE_SIZE` asks for (DEFAULT_SIZE when unset)."""
  if value is None or not value.strip():
    return DEFAULT_SIZE
  try:
    n = int(value)
  except ValueError:
    raise ValueError(f"{ENV_VAR} must be a whole number of programs >= 0, got "
                     f"{value!r}") from None
  if n < 0:
    raise ValueError(f"{ENV_VAR} must be >= 0, got {value!r}")
  return n


_lock = threading.RLock()
_programs: collections.OrderedDict = collections.OrderedDict()
_needs_closure: set = set()          # keys whose program failed with traced params
_size = size_from_env(os.environ.get(ENV_VAR))
_counts = collections.Counter()      # hits, misses
_traces = collections.Counter()      # kind -> Python traces


def size() -> int:
  """How many programs the cache keeps."""
  return _size


def set_size(n: int) -> None:
  """Keeps at most `n` programs (0: none), dropping the least recently used."""
  global _size
  if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
    raise ValueError(f"cache size must be an integer >= 0, got {n!r}")
  with _lock:
    _size = int(n)
    _evict()


def clear() -> None:
  """Drops every kept program (and resets the counters of `info`)."""
  with _lock:
    _programs.clear()
    _needs_closure.clear()
    _counts.clear()
    _traces.clear()


def info() -> dict:
  """{"size", "programs", "hits", "misses", "traces": {kind: n}}. A trace is one
  Python trace of a kept function (jax retraces a function for new argument
  shapes or dtypes)."""
  with _lock:
    return {"size": _size, "programs": len(_programs), "hits": _counts["hits"],
            "misses": _counts["misses"], "traces": dict(_traces)}


def traces(kind: str) -> int:
  """Python traces of the kept `kind` functions ("train", "train_on", "policy",
  "sample_policy", "evaluate")."""
  return _traces[kind]


def _evict() -> None:
  while len(_programs) > _size:
    _programs.popitem(last=False)


# ------------------------------------------------------------------ keys
class Identity:
  """Keys an object by identity (and keeps it alive while the key does)."""
  __slots__ = ("obj",)

  def __init__(self, obj: Any):
    self.obj = obj

  def __hash__(self) -> int:
    return id(self.obj)

  def __eq__(self, other: Any) -> bool:
    return isinstance(other, Identity) and other.obj is self.obj

  def __repr__(self) -> str:
    return f"Identity({type(self.obj).__name__} at {id(self.obj):#x})"


def _is_array(x: Any) -> bool:
  return isinstance(x, (np.ndarray, np.generic, jax.Array))


def array_key(x: Any) -> tuple:
  """(dtype, shape, digest of the bytes): equal exactly when the arrays are."""
  if isinstance(x, jax.core.Tracer):
    raise TypeError("a traced value cannot key a compiled program: call jaxrl.train "
                    "and TrainResult methods outside jax.jit / jax.vmap")
  if isinstance(x, jax.Array) and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
    return ("key", str(x.dtype), array_key(jax.random.key_data(x)))
  a = np.ascontiguousarray(np.asarray(x))
  digest = a.tobytes() if a.nbytes <= 64 else hashlib.blake2b(a.tobytes()).digest()
  return (a.dtype.str, a.shape, digest)


def fingerprint(x: Any, _depth: int = 0, _seen: Optional[set] = None) -> Hashable:
  """A hashable key for `x`, equal for equal values: numbers, strings, containers
  and pytrees by value, arrays by content, `envs.Environment` and plain Python
  objects by type and attributes, everything else (functions, modules, classes,
  objects without a `__dict__`) by identity."""
  if x is None or isinstance(x, (bool, int, str, bytes)):
    return (type(x), x)
  if isinstance(x, float):
    return (float, x.hex())   # nan equals nan, -0.0 differs from 0.0
  if isinstance(x, complex):
    return (complex, x.real.hex(), x.imag.hex())
  if _is_array(x):
    return array_key(x)
  if _depth > _MAX_DEPTH:
    return Identity(x)
  seen = set() if _seen is None else _seen
  if id(x) in seen:               # a cycle
    return Identity(x)
  seen.add(id(x))
  try:
    return _compound(x, _depth + 1, seen)
  finally:
    seen.discard(id(x))


def _compound(x: Any, depth: int, seen: set) -> Hashable:
  leaves, treedef = jax.tree.flatten(x)
  if not (treedef.num_leaves == 1 and treedef.num_nodes == 1):   # a pytree node
    try:
      hash(treedef)
    except TypeError:             # unhashable static (aux) data
      return Identity(x)
    return ("tree", treedef, tuple(fingerprint(l, depth, seen) for l in leaves))
  attrs = _plain_attributes(x)
  if attrs is None:
    return Identity(x)
  return ("object", type(x), tuple((k, fingerprint(v, depth, seen))
                                   for k, v in sorted(attrs.items())
                                   if k not in IGNORED_ATTRS))


# Instances of classes written in Python (no C-level state beside the __dict__).
_PLAIN_BASICSIZE = type("_Plain", (), {}).__basicsize__
_BY_IDENTITY = (type, types.ModuleType, types.FunctionType, types.MethodType,
                types.BuiltinFunctionType, functools.partial)


def _plain_attributes(x: Any) -> Optional[dict]:
  """The attributes of an instance of a Python class; None for what is keyed by
  identity: functions, classes, modules, C-level objects (whose state is not in
  their __dict__) and objects with slots."""
  cls = type(x)
  if isinstance(x, _BY_IDENTITY) or cls.__basicsize__ != _PLAIN_BASICSIZE or any(
      vars(c).get("__slots__", ()) for c in cls.__mro__[:-1]):
    return None
  attrs = getattr(x, "__dict__", None)
  return attrs if isinstance(attrs, dict) else None


def context_key() -> tuple:
  """What outside the arguments decides the program: backend, default device, x64."""
  return (jax.default_backend(), str(jax.config.jax_default_device),
          bool(jax.config.jax_enable_x64), tuple(str(d) for d in jax.devices()))


# ------------------------------------------------------------------ params
@dataclasses.dataclass(frozen=True)
class SplitParams:
  """Env params as traced array leaves (ndim >= 1) and closed-over static leaves."""
  treedef: Any
  static: tuple          # every leaf, None where traced
  positions: tuple       # indices of the traced leaves
  traced: tuple          # their values

  def key(self) -> Hashable:
    """The static part: structure, static leaf values, traced leaf shapes."""
    avals = tuple((np.shape(x), np.dtype(x.dtype).str) for x in self.traced)
    return (self.treedef, tuple(fingerprint(x) for x in self.static), self.positions,
            avals)

  def merge(self, traced: tuple) -> Any:
    leaves = list(self.static)
    for i, x in zip(self.positions, traced):
      leaves[i] = x
    return jax.tree.unflatten(self.treedef, leaves)


def split_params(params: Any, trace_arrays: bool = True) -> SplitParams:
  leaves, treedef = jax.tree.flatten(params)
  positions = tuple(i for i, x in enumerate(leaves)
                    if trace_arrays and _is_array(x) and np.ndim(x) >= 1)
  static = tuple(None if i in positions else x for i, x in enumerate(leaves))
  return SplitParams(treedef, static, positions, tuple(leaves[i] for i in positions))


# ------------------------------------------------------------------ programs
class _Retry(Exception):
  """The program failed to trace with its params' arrays as arguments."""


class _Program:
  """jit(build(params)) with `split`'s traced leaves as a last argument. With none,
  `build` runs here, outside any trace, as it would without the cache (what it
  computes from the params stays concrete: Box bounds, episode limits)."""

  def __init__(self, kind: str, build: Callable, split: SplitParams):
    split = dataclasses.replace(split, traced=())   # keep no caller's arrays alive
    self.kind, self.split, self.checked = kind, split, not split.positions
    fixed = None if split.positions else build(split.merge(()))

    def traced(*args):
      *args, leaves = args
      with _lock:
        _traces[kind] += 1
      fn = build(split.merge(leaves)) if split.positions else fixed
      return fn(*args)

    self.jitted = jax.jit(traced)

  def __call__(self, leaves: tuple, *args):
    if self.checked:
      return self.jitted(*args, leaves)
    try:
      out = self.jitted(*args, leaves)
    except Exception as e:  # pylint: disable=broad-except
      raise _Retry() from e
    self.checked = True
    return out


def _lookup(full_key: Hashable, make: Callable[[], _Program]) -> _Program:
  with _lock:
    program = _programs.get(full_key)
    if program is not None:
      _programs.move_to_end(full_key)
      _counts["hits"] += 1
      return program
    _counts["misses"] += 1
  program = make()
  with _lock:
    if _size:
      program = _programs.setdefault(full_key, program)
      _programs.move_to_end(full_key)
      _evict()
  return program


def keep(kind: str, key: Hashable, make: Callable[[], Any]) -> tuple[Any, bool]:
  """(the kept object for (`kind`, `key`), whether it was kept already): `make()`
  builds it on a miss. For programs compiled elsewhere (a sweep's executables),
  sharing this cache's size, LRU order and `clear()`. The key must hold
  everything the object depends on (`context_key()` is added here)."""
  full_key = ("keep", kind, key, context_key())
  with _lock:
    hit = full_key in _programs
  return _lookup(full_key, make), hit


class Bound:
  """The kept program for (`kind`, `key`, params' static part), bound to `params`:
  `bound(*args)` runs jit(build(params))(*args) without a new trace whenever a
  program of that key ran before.

  Args:
    kind: a label for `traces` ("train", "policy", "evaluate").
    key: hashable; everything static the program depends on besides the params
      (use `fingerprint` for values that are not hashable).
    build: build(params) -> the function to jit; called only under a trace.
    params: the env params pytree (see the module docstring).
  """

  def __init__(self, kind: str, key: Hashable, build: Callable, params: Any):
    self.kind, self.key, self.build, self.params = kind, key, build, params
    self._bind()

  def _bind(self) -> None:
    closed = (self.kind, self.key) in _needs_closure
    split = split_params(self.params, trace_arrays=not closed)
    full_key = (self.kind, self.key, split.key(), context_key())
    self._full_key = full_key
    self._program = _lookup(full_key, lambda: _Program(self.kind, self.build, split))
    self._leaves = split.traced

  def __call__(self, *args):
    try:
      return self._program(self._leaves, *args)
    except _Retry:
      pass
    # Traced params did not trace: close over their values from now on.
    with _lock:
      _needs_closure.add((self.kind, self.key))
      if _programs.get(self._full_key) is self._program:
        del _programs[self._full_key]
    self._bind()
    return self._program(self._leaves, *args)
