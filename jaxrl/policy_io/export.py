"""Ship a trained policy: one file that runs with only jax and numpy installed.

    jaxrl.export_policy(result, "cartpole.jaxpolicy")          # or result.export(path)
    policy = jaxrl.load_policy("cartpole.jaxpolicy")
    policy(obs)                      # one observation -> one action (jax + numpy +
                                     # flatbuffers; no jaxrl, flax or envs)
    policy(obs_batch)                # [B, *obs_shape] -> [B, *action_shape], one dispatch
    policy.observation_space, policy.action_space   # Gymnasium spaces, or dicts
    policy.metadata

    # a recurrent policy (core "gru"/"lstm"; policy.recurrent set) carries its state:
    actions, carry = policy(obs_batch)               # the episodes' first observations
    actions, carry = policy(next_obs_batch, carry)   # and so on; policy.initial_carry(B)

The file holds the deterministic policy (the greedy action of a Q table or
Q-network, the argmax or mean action of an actor-critic, the observation
normaliser's statistics included) serialised with `jax.export` as StableHLO, its
batch dimension symbolic, after a JSON header with the observation and action
spaces (format version 1; version 2: a recurrent policy, exported as (obs, *core,
first) -> (action, *core, first) with the core [b, core_size], an LSTM's c and h).
Layout (all integers little-endian):

    b"JAXRLPOL"  uint32 header_bytes  header (UTF-8 JSON)  the jax.export bytes

This module imports nothing from jaxrl or envs at module level, so the loader
works without them: `load_policy` needs jax, numpy and flatbuffers (which
jax.export's serialisation imports but jax does not declare), and this file can
be copied into a project that does not install jaxrl (or loaded by path with
importlib, as tests/test_export.py does in a fresh process). Gymnasium is optional:
where it is installed, the spaces are Gymnasium spaces.
"""

from __future__ import annotations

import json
import math
import os
import struct
from typing import Any, Optional, Sequence

import jax
import numpy as np

MAGIC = b"JAXRLPOL"
FORMAT_VERSION = 2     # 2: a recurrent policy (the carry in and out); 1 otherwise
READS = (1, 2)
_DTYPES = {"discrete": "int32", "box": "float32"}   # what the envs spaces emit


class PolicyFileError(ValueError):
  """A policy file that is missing, truncated, corrupt or of another format."""


# ------------------------------------------------------------------ export
def export_policy(result: Any, path: str | os.PathLike, *, seed_index: int = 0,
                  platforms: Optional[Sequence[str]] = None) -> str:
  """Writes the deterministic policy of a `jaxrl.TrainResult` to `path`.

  Args:
    result: what `jaxrl.train` returned (any learner).
    path: the file to write (parent folders are created; written atomically).
    seed_index: which seed's policy, in [0, result.num_seeds).
    platforms: jax platforms to lower for; default ("cpu", "cuda") plus the
      platform of jax's default backend here, so a file written on a laptop also
      runs on a GPU (a file only runs on the platforms it was lowered for).
  Returns:
    The path written.
  Raises:
    TypeError / ValueError: a result that is not a TrainResult, a bad path, a
      seed_index out of range or an unknown platform, before anything is traced.
  """
  for attr in ("spec", "state", "config", "env", "env_params", "num_seeds"):
    if not hasattr(result, attr):
      raise TypeError(f"export_policy expects the TrainResult that jaxrl.train returns, "
                      f"got {type(result).__name__} (no attribute {attr!r})")
  path = _check_path(path)
  seed_index = _check_seed_index(seed_index, result.num_seeds)
  platforms = _check_platforms(platforms)
  obs_space = space_to_json(result.env.observation_space(result.env_params))
  act_space = space_to_json(result.env.action_space(result.env_params))
  state = _one_seed(result.state, seed_index, result.num_seeds)
  policy = result.spec.make_policy(result.config, result.env, result.env_params)
  recurrent = None
  if getattr(result, "recurrent", False):
    recurrent = {"core": result.config.core, "core_size": int(result.config.core_size)}
    exported = _export_recurrent(policy, state, obs_space, platforms, **recurrent)
  else:
    exported = _export(policy, state, obs_space, platforms)
  header = {"format": "jaxrl-policy", "version": 2 if recurrent else 1,
            "algo": result.algo, "env": result.env_name, "seed_index": seed_index,
            "num_seeds": int(result.num_seeds),
            "observation_space": obs_space, "action_space": act_space,
            "platforms": list(exported.platforms), "jax_version": jax.__version__,
            "recurrent": recurrent}
  _write(path, header, bytes(exported.serialize()))
  return path


def _export(policy, state: Any, obs_space: dict, platforms) -> Any:
  """policy(state, obs [b, *obs_shape]) with `state` baked in, exported for any b."""
  (b,) = jax.export.symbolic_shape("b")
  arg = jax.ShapeDtypeStruct((b, *obs_space["shape"]), np.dtype(obs_space["dtype"]))
  fn = jax.jit(lambda obs: policy(state, obs))
  return jax.export.export(fn, platforms=platforms)(arg)


def _export_recurrent(policy, state: Any, obs_space: dict, platforms, core: str,
                      core_size: int) -> Any:
  """policy(state, obs, (core, first)) -> (action, (core, first)) with `state` baked
  in, exported for any batch b as (obs, *core leaves, first) -> (action, *core
  leaves, first): the core [b, core_size] (an LSTM's c and h), first [b] bool."""
  (b,) = jax.export.symbolic_shape("b")
  obs = jax.ShapeDtypeStruct((b, *obs_space["shape"]), np.dtype(obs_space["dtype"]))
  h = jax.ShapeDtypeStruct((b, core_size), np.float32)
  first = jax.ShapeDtypeStruct((b,), np.bool_)
  lstm = core == "lstm"

  def flat(out):
    a, (c, f) = out
    return (a, *jax.tree.leaves(c), f)

  if lstm:
    fn = jax.jit(lambda o, c, hh, f: flat(policy(state, o, ((c, hh), f))))
    return jax.export.export(fn, platforms=platforms)(obs, h, h, first)
  fn = jax.jit(lambda o, hh, f: flat(policy(state, o, (hh, f))))
  return jax.export.export(fn, platforms=platforms)(obs, h, first)


def _one_seed(state: Any, seed_index: int, num_seeds: int) -> Any:
  if num_seeds == 1:
    return state
  return jax.tree.map(lambda x: x[seed_index], state)


def _check_path(path: Any) -> str:
  if not isinstance(path, (str, os.PathLike)) or not os.fspath(path):
    raise TypeError(f"path must be a file path (str or os.PathLike), got {path!r}")
  path = os.fspath(path)
  if os.path.isdir(path):
    raise ValueError(f"path {path!r} is a directory; give a file name such as "
                     f"{os.path.join(path, 'policy.jaxpolicy')!r}")
  return path


def _check_seed_index(seed_index: Any, num_seeds: int) -> int:
  if isinstance(seed_index, bool) or not isinstance(seed_index, (int, np.integer)):
    raise TypeError(f"seed_index must be an integer, got {seed_index!r}")
  if not 0 <= int(seed_index) < num_seeds:
    raise ValueError(f"seed_index must be in [0, {num_seeds}) for a result with "
                     f"num_seeds={num_seeds}, got {seed_index}")
  return int(seed_index)


def _check_platforms(platforms: Any) -> Optional[tuple]:
  if platforms is None:
    here = jax.default_backend()
    return ("cpu", "cuda") + (() if here in ("cpu", "cuda", "gpu") else (here,))
  known = ("cpu", "cuda", "rocm", "tpu")
  if not isinstance(platforms, (list, tuple)) or not platforms or \
      not all(p in known for p in platforms):
    raise ValueError(f"platforms must be a non-empty list drawn from {known}, got "
                     f"{platforms!r}")
  return tuple(platforms)


def space_to_json(space: Any) -> dict:
  """An envs space (Discrete or Box) as a JSON-able dict; infinite bounds as
  the strings "inf"/"-inf" (JSON has no infinities)."""
  kind = type(space).__name__
  if kind == "Discrete":
    return {"type": "discrete", "n": int(space.n), "shape": [],
            "dtype": _DTYPES["discrete"]}
  if kind == "Box":
    bound = lambda v: [_float(x) for x in np.asarray(v, np.float64).ravel()]
    return {"type": "box", "shape": [int(d) for d in space.shape],
            "low": bound(space.low), "high": bound(space.high),
            "dtype": _DTYPES["box"]}
  raise TypeError(f"cannot export a policy over a {kind} space (Discrete and Box are "
                  "supported)")


def _float(x: float) -> Any:
  return float(x) if math.isfinite(x) else ("inf" if x > 0 else "-inf")


def _write(path: str, header: dict, payload: bytes) -> None:
  folder = os.path.dirname(os.path.abspath(path))
  os.makedirs(folder, exist_ok=True)
  head = json.dumps(header, allow_nan=False).encode("utf-8")
  tmp = f"{path}.tmp{os.getpid()}"
  try:
    with open(tmp, "wb") as f:
      f.write(MAGIC + struct.pack("<I", len(head)) + head + payload)
    os.replace(tmp, path)
  finally:
    if os.path.exists(tmp):
      os.remove(tmp)


# -------------------------------------------------------------------- load
class LoadedPolicy:
  """A deterministic policy read back from a file: call it on observations.

  Attributes:
    observation_space: what it takes: a `gymnasium.spaces.Discrete` or `Box`
      where Gymnasium is installed (as `envs.to_gymnasium` builds them), else a
      dict (type, shape, dtype, n or low/high).
    action_space: what it returns, in the same form.
    metadata: the whole header (algo, env, seed_index, platforms, jax_version,
      recurrent and the spaces as JSON dicts).
    recurrent: {"core": "gru" or "lstm", "core_size": n} for a recurrent policy,
      which takes and returns a carry (`initial_carry`), else None.
  """

  def __init__(self, header: dict, exported: Any):
    self.metadata = header
    self._obs = _space_from_json(header["observation_space"])
    self.observation_space = _gymnasium_space(self._obs)
    self.action_space = _gymnasium_space(_space_from_json(header["action_space"]))
    self._obs_shape = tuple(self._obs["shape"])
    self._obs_dtype = np.dtype(self._obs["dtype"])
    self._exported = exported
    self._call = jax.jit(exported.call)   # built once: later calls only dispatch
    # {"core": "gru" | "lstm", "core_size": n} of a recurrent policy, else None
    self.recurrent = header.get("recurrent")

  def __repr__(self):
    m = self.metadata
    return (f"LoadedPolicy({m.get('algo')} on {m.get('env')}, observations "
            f"{self._obs['type']}{self._obs_shape})")

  def __call__(self, obs: Any, carry: Any = None) -> Any:
    """Actions for one observation [*obs_shape] or a batch [B, *obs_shape]; a
    recurrent policy (`recurrent` set) returns (actions, carry): pass the carry back
    with the next observations (None: the observations start their episodes)."""
    x = np.asarray(obs)
    single = x.shape == self._obs_shape
    if not single and x.shape[1:] != self._obs_shape:
      raise ValueError(f"observations must have shape {self._obs_shape} or "
                       f"[batch, *{self._obs_shape}], got {x.shape}")
    if self._obs["type"] == "discrete":
      n = self._obs["n"]
      if x.dtype.kind not in "iu" or (x.size and (x.min() < 0 or x.max() >= n)):
        raise ValueError(f"observations are state indices in [0, {n}), got {x.dtype} "
                         f"values {x.ravel()[:5]}")
    x = x.astype(self._obs_dtype)
    if self.recurrent is not None:
      return self._recurrent_call(x, single, carry)
    if carry is not None:
      raise ValueError("carry is for a recurrent policy; this one is feed-forward")
    out = np.asarray(self._call(x[None] if single else x))
    return out[0] if single else out

  def initial_carry(self, batch_shape: Any = ()) -> tuple:
    """A recurrent policy's carry for `batch_shape` episodes at their first
    observation: (core, first), the core zeros [*batch_shape, core_size] (an
    LSTM's: (c, h)), first all True."""
    if self.recurrent is None:
      raise ValueError("this policy is feed-forward: it has no carry")
    if isinstance(batch_shape, (int, np.integer)) and not isinstance(batch_shape, bool):
      batch_shape = (batch_shape,)
    try:
      batch_shape = tuple(int(b) for b in batch_shape)
    except (TypeError, ValueError):
      raise TypeError(f"batch_shape must be a tuple of ints, got {batch_shape!r}") from None
    if any(b < 0 for b in batch_shape):
      raise ValueError(f"batch_shape must not be negative, got {batch_shape}")
    z = np.zeros(batch_shape + (self.recurrent["core_size"],), np.float32)
    core = (z, z.copy()) if self.recurrent["core"] == "lstm" else z
    return core, np.ones(batch_shape, bool)

  def _recurrent_call(self, x: np.ndarray, single: bool, carry: Any) -> tuple:
    batch = () if single else x.shape[:1]
    if carry is None:
      carry = self.initial_carry(batch)
    lstm, size = self.recurrent["core"] == "lstm", self.recurrent["core_size"]
    want = [batch + (size,)] * (2 if lstm else 1) + [batch]
    try:
      core, first = carry
      leaves = list(core) if lstm else [core]
      leaves = [np.asarray(c, np.float32) for c in leaves] + [np.asarray(first, bool)]
    except (TypeError, ValueError):
      leaves = None
    if leaves is None or [leaf.shape for leaf in leaves] != want:
      raise ValueError(f"carry must be (core, first) as initial_carry({batch}) makes it "
                       f"(shapes {want[:-1]} and {want[-1]}); got "
                       f"{[l.shape for l in leaves] if leaves else repr(carry)[:200]}")
    if single:
      x, leaves = x[None], [leaf[None] for leaf in leaves]
    out = [np.array(o) for o in self._call(x, *leaves)]   # writable copies
    if single:
      out = [o[0] for o in out]
    a, *core_out, f = out
    core = tuple(core_out) if self.recurrent["core"] == "lstm" else core_out[0]
    return a, (core, f)


def load_policy(path: str | os.PathLike) -> LoadedPolicy:
  """Reads a policy file written by `export_policy` (needs jax and numpy only).

  Raises:
    FileNotFoundError: no file at `path`.
    PolicyFileError: not a jaxrl policy file, truncated, corrupt or of a newer
      format version.
  """
  path = os.fspath(path)
  if not os.path.isfile(path):
    raise FileNotFoundError(f"no policy file at {path!r}")
  with open(path, "rb") as f:
    data = f.read()
  header, payload = _split(data, path)
  try:
    exported = jax.export.deserialize(bytearray(payload))
  except ImportError:   # flatbuffers missing: jax's own message says so
    raise
  except Exception as e:  # flatbuffers/MLIR raise assorted types on garbage
    raise PolicyFileError(f"{path!r}: the StableHLO payload is corrupt or was "
                          f"written by an incompatible jax ({header.get('jax_version')}"
                          f", this is {jax.__version__}): {e}") from None
  return LoadedPolicy(header, exported)


def _split(data: bytes, path: str) -> tuple[dict, bytes]:
  """(header, payload) of a policy file, checking magic, length and version."""
  start = len(MAGIC) + 4
  if data[:len(MAGIC)] != MAGIC or len(data) < start:
    raise PolicyFileError(f"{path!r} is not a jaxrl policy file (it does not start "
                          f"with {MAGIC!r}); write one with jaxrl.export_policy")
  (size,) = struct.unpack("<I", data[len(MAGIC):start])
  if len(data) <= start + size:
    raise PolicyFileError(f"{path!r} is truncated: its header says {size} bytes of "
                          f"JSON, the file holds {len(data) - start} after the magic")
  try:
    header = json.loads(data[start:start + size].decode("utf-8"))
  except (UnicodeDecodeError, json.JSONDecodeError) as e:
    raise PolicyFileError(f"{path!r}: corrupt header ({e})") from None
  if not isinstance(header, dict) or header.get("format") != "jaxrl-policy":
    raise PolicyFileError(f"{path!r}: header is not a jaxrl-policy header")
  if header.get("version") not in READS:
    raise PolicyFileError(f"{path!r}: format version {header.get('version')}, this "
                          f"loader reads versions {', '.join(map(str, READS))}")
  return header, data[start + size:]


def _space_from_json(space: dict) -> dict:
  """The header's space with bounds as float32 numpy arrays (infinities restored)."""
  space = dict(space)
  for name in ("low", "high"):
    if name in space:
      space[name] = np.asarray([float(v) for v in space[name]],
                               np.float32).reshape(space["shape"])
  return space


def _gymnasium_space(space: dict) -> Any:
  """A header space as a Gymnasium space, or the dict itself without Gymnasium."""
  try:
    from gymnasium import spaces  # pylint: disable=import-outside-toplevel
  except ImportError:
    return space
  if space["type"] == "discrete":
    return spaces.Discrete(int(space["n"]))
  return spaces.Box(space["low"], space["high"], tuple(space["shape"]), np.float32)
