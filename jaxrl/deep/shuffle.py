"""Random permutations by a one-operand sort.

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
"""

from __future__ import annotations

import math

import chex
import jax
import jax.numpy as jnp
import numpy as np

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
