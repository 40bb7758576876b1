"""XLA:CPU workarounds, each with its measured reason, kept off the reading path:
the learners call `fused_key`, `packed_scan`, `permutation` and `one_trip` where
plain JAX would do the same work slower on this backend.

**Fused Threefry keys** (`fused_key`). The rollout draws its random numbers with
the same Threefry-2x32 bits as `jax.random` (bit for bit), computed by plain
integer ops that XLA fuses with their neighbours. (jax lowers its own Threefry on
CPU as a five-trip loop, one per split or draw, three to five per step, each 5 x
~17 small kernels when vmapped over seeds: most of a rollout step's kernels.)

**Leaf packing** (`packed_scan`). A step's output leaves of one dtype and shape
(the [N] floats: log-prob, value, reward, episode return; the [N] flags; obs and
final_obs) are written into the scan's stacked output as one array, [N, k] per
step: one kernel per kind of leaf instead of one per leaf (PPO on CartPole: 42
kernels per step instead of 48).

**One-operand sort permutations** (`permutation`).
`jax.random.permutation(key, n)` sorts the pairs (random key, index): a sort of
two operands, for which XLA:CPU calls the compiled comparator once per
comparison. PPO shuffles its rollout once per epoch, and this sort was one of
its costliest kernels: ~1.4 ms for 16 seeds x 512 indices (16 seeds, 4 epochs:
about a tenth of an update; profile, issue 15).

`permutation` packs each index into the low b bits of a random uint32 (b =
bits of n - 1) and sorts those words alone, which XLA:CPU sorts with a plain
less-than: ~0.28 ms for 16 x 512 and ~17 us for 1 x 512 here (jax's: ~70 us).
The low bits read back the permuted indices. Two words tie when their 32 - b
random bits do (for n = 512, some pair does in ~1.6% of sorts); a tie keeps the
pair's order from before that sort. As `jax.random.permutation` does, it sorts
in rounds of fresh random bits, as many as make the chance that a pair ties in
every round negligible: ceil(3 b / (32 - b)) rounds (jax: ceil(3 ln n / ln
2**32)), 2 for n = 512.

The stream differs from `jax.random.permutation`'s: the same key gives another
(equally uniform) permutation.

**A loop of one trip** (`one_trip`): see its docstring (1.3-1.5x on CartPole).
"""

from __future__ import annotations

import math
from typing import Any, Callable, NamedTuple

import chex
import jax
import jax.extend.core
import jax.extend.random as jex
import jax.numpy as jnp
import numpy as np


# ------------------------------------------------------------- fused Threefry keys
_ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))


def _rotate_left(x: chex.Array, d: int) -> chex.Array:
  return jax.lax.shift_left(x, np.uint32(d)) | jax.lax.shift_right_logical(x, np.uint32(32 - d))


def threefry2x32(k1: chex.Array, k2: chex.Array, x0: chex.Array,
                 x1: chex.Array) -> tuple[chex.Array, chex.Array]:
  """The Threefry-2x32 hash of counters (x0, x1) under key (k1, k2), 20 rounds
  (Salmon et al., 2011; jax.random's hash), unrolled. All uint32, broadcastable."""
  ks = (k1, k2, k1 ^ k2 ^ np.uint32(0x1BD11BDA))
  x0, x1 = x0 + ks[0], x1 + ks[1]
  for i in range(5):
    for r in _ROTATIONS[i % 2]:
      x0 = x0 + x1
      x1 = x0 ^ _rotate_left(x1, r)
    x0 = x0 + ks[(i + 1) % 3]
    x1 = x1 + ks[(i + 2) % 3] + np.uint32(i + 1)
  return x0, x1


def _counters(shape: tuple) -> tuple[chex.Array, chex.Array]:
  """The high and low words of a uint64 iota of `shape` (jax's partitionable counters)."""
  size = math.prod(shape)
  if size >= 2 ** 32:
    raise ValueError(f"fused keys draw at most 2**32 - 1 values at once, asked for {shape}")
  low = jax.lax.iota(np.uint32, size).reshape(shape) if shape else jnp.zeros((), np.uint32)
  return jnp.zeros(shape, np.uint32), low


def _hash_counters(key: chex.Array, shape: tuple) -> tuple[chex.Array, chex.Array]:
  return threefry2x32(key[0], key[1], *_counters(tuple(shape)))


def _split(key: chex.Array, shape: tuple) -> chex.Array:
  bits1, bits2 = _hash_counters(key, shape)
  return jnp.stack([bits1, bits2], axis=bits1.ndim)


def _fold_in(key: chex.Array, data: chex.Array) -> chex.Array:
  return jnp.stack(threefry2x32(key[0], key[1], np.uint32(0), jnp.asarray(data, np.uint32)))


def _random_bits(key: chex.Array, bit_width: int, shape: tuple) -> chex.Array:
  bits1, bits2 = _hash_counters(key, shape)
  if bit_width == 64:
    return (jax.lax.shift_left(bits1.astype(np.uint64), np.uint64(32))
            | bits2.astype(np.uint64))
  bits = bits1 ^ bits2
  return bits if bit_width == 32 else bits.astype(np.dtype(f"uint{bit_width}"))


FUSED_THREEFRY = jex.define_prng_impl(
    key_shape=(2,), seed=jex.threefry_prng_impl.seed, split=_split,
    random_bits=_random_bits, fold_in=_fold_in, name="threefry2x32_fused", tag="fry_fused")


def fused_key(key: chex.PRNGKey) -> chex.PRNGKey:
  """A raw Threefry key (uint32 [..., 2], as `jax.random.PRNGKey` makes) as a typed
  key of `FUSED_THREEFRY`: every `jax.random` call on it gives the bits it gives
  on `key`. Any other key (typed, or with jax_threefry_partitionable off, whose
  stream the fused hash does not follow) is returned as it is."""
  if (jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key) or key.dtype != np.uint32
      or key.shape[-1:] != (2,) or not jax.config.jax_threefry_partitionable):
    return key
  return jax.random.wrap_key_data(key, impl=FUSED_THREEFRY)


def unfused_key(key: chex.PRNGKey) -> chex.PRNGKey:
  """The raw key data of a `fused_key` (any other key as it is)."""
  if jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key) and \
      jax.random.key_impl(key) == FUSED_THREEFRY:
    return jax.random.key_data(key)
  return key


# ------------------------------------------------------------- leaf packing
class _Packing(NamedTuple):
  treedef: Any
  groups: tuple   # per kind of leaf, the indices of its leaves


def _packing(tree: Any) -> _Packing:
  leaves, treedef = jax.tree.flatten(tree)
  groups: dict = {}
  for i, x in enumerate(leaves):
    groups.setdefault((x.dtype, x.shape), []).append(i)
  return _Packing(treedef, tuple(tuple(g) for g in groups.values()))


def _unpack(packing: _Packing, stacked: list) -> Any:
  leaves = [None] * sum(len(g) for g in packing.groups)
  for x, g in zip(stacked, packing.groups):
    for j, i in enumerate(g):
      leaves[i] = x[..., j]
  return jax.tree.unflatten(packing.treedef, leaves)


def packed_scan(step: Callable, carry: Any, length: int) -> tuple[Any, Any]:
  """`jax.lax.scan(step, carry, None, length)`, its per-step outputs stored one
  array per kind of leaf (see the module docstring); the same result."""
  # The packing is read off the step's outputs while scan traces the body (once),
  # not by a separate jax.eval_shape of the step: on a Brax pipeline each trace of
  # the step costs seconds.
  packing = []

  def body(c, x):
    c, out = step(c, x)
    packing[:] = [_packing(out)]
    leaves = jax.tree.leaves(out)
    return c, [jnp.stack([leaves[i] for i in g], axis=-1) for g in packing[0].groups]

  carry, stacked = jax.lax.scan(body, carry, None, length)
  return carry, _unpack(packing[0], stacked)


# ------------------------------------------------------------- permutations
MAX_N = 1 << 16   # beyond it too few random bits are left in a word; jax's sort is used


def rounds(n: int) -> int:
  """Sorts `permutation` makes for n indices (n <= MAX_N)."""
  b = max(1, (n - 1).bit_length())
  return math.ceil(3 * b / (32 - b))


def permutation(key: chex.PRNGKey, n: int) -> chex.Array:
  """A uniformly random permutation of 0..n-1 (int32 [n]); n a static int >= 1."""
  if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
    raise ValueError(f"permutation needs a static int n >= 1, got {n!r}")
  n = int(n)
  if n > MAX_N:
    return jax.random.permutation(key, n).astype(jnp.int32)
  b = max(1, (n - 1).bit_length())
  low = np.uint32((1 << b) - 1)
  perm = jax.lax.iota(jnp.uint32, n)
  for k in jax.random.split(key, rounds(n)):
    words = (jax.random.bits(k, (n,), jnp.uint32) << np.uint32(b)) | perm
    perm = jnp.sort(words) & low
  return perm.astype(jnp.int32)


# ------------------------------------------------------------- one trip
def one_trip(chunk, state):
  """`chunk(state)` -> (state, metrics), run as a loop of one trip that XLA
  cannot remove. XLA drops a loop of one trip and runs its body's
  loops at the top of the program, where XLA:CPU spreads every small kernel
  over its thread pool: measured 1.3-1.5x slower for PPO and DQN on CartPole
  with 1 seed (PPO: 95k against 143k env steps/s) than the same loops inside a loop,
  which run on one thread. The trip count goes through an optimisation barrier,
  so the loop stays. `chunk` is traced once (a Brax chunk's trace costs seconds):
  its jaxpr gives the metrics' shapes and is replayed as the loop's body."""
  closed, out_shape = jax.make_jaxpr(chunk, return_shape=True)(state)
  body = jax.extend.core.jaxpr_as_fun(closed)
  out_tree = jax.tree.structure(out_shape)
  metrics = jax.tree.map(lambda x: jnp.zeros(x.shape, x.dtype), out_shape[1])
  n = jax.lax.optimization_barrier(jnp.int32(1))
  state, metrics = jax.lax.fori_loop(
      0, n, lambda i, sm: jax.tree.unflatten(out_tree, body(*jax.tree.leaves(sm[0]))),
      (state, metrics))
  return state, metrics
