"""jaxrl.deep._xla.permutation: PPO's minibatch permutation by a one-operand sort."""

import jax
import numpy as np
import pytest
from scipy import stats

from jaxrl.deep import _xla as shuffle


@pytest.mark.parametrize("n", [1, 2, 3, 7, 8, 100, 512, 1000, 4096, shuffle.MAX_N + 5])
def test_every_index_once(n):
  perm = jax.jit(shuffle.permutation, static_argnums=1)
  for seed in range(2):
    p = np.asarray(perm(jax.random.PRNGKey(seed), n))
    assert p.dtype == np.int32 and sorted(p.tolist()) == list(range(n))


def test_rounds_leave_few_ties():
  # 2 rounds for PPO's 512 (9 index bits, 23 random bits per round), as jax's rule
  # ceil(3 log n / log 2**32) would give with 23-bit keys.
  assert [shuffle.rounds(n) for n in (2, 128, 512, 2048, 32768)] == [1, 1, 2, 2, 3]


def test_positions_are_uniform_and_keys_matter():
  n, draws = 8, 20_000
  keys = jax.random.split(jax.random.PRNGKey(3), draws)
  p = np.asarray(jax.jit(jax.vmap(lambda k: shuffle.permutation(k, n)))(keys))
  counts = np.stack([np.bincount(p[:, i], minlength=n) for i in range(n)])
  # Where index j lands, for every position: one chi-square over the 8 x 8 table.
  chi2 = ((counts - draws / n) ** 2 / (draws / n)).sum()
  assert stats.chi2.sf(chi2, n * (n - 1)) > 1e-3
  assert len({tuple(r) for r in p[:200]}) > 190     # not a handful of permutations
  # One fixed key gives one permutation, also as PPO passes it (a fused key).
  k = jax.random.PRNGKey(11)
  np.testing.assert_array_equal(shuffle.permutation(k, 512),
                                shuffle.permutation(shuffle.fused_key(k), 512))


def test_a_permutation_needs_a_static_positive_int():
  for bad in (0, -3, 2.5, True):
    with pytest.raises(ValueError, match="static int n >= 1"):
      shuffle.permutation(jax.random.PRNGKey(0), bad)
