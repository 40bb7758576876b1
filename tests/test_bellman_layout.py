"""The solvers' loop-ready backups (`bellman.expectation`, `q_backup`,
`policy_expectation`) give the model's own backups, in every layout they pick."""

import jax
import numpy as np
import pytest

import envs
from jaxrl.planning import bellman


def _garnet(sparse):
  return envs.tabular.garnet(jax.random.PRNGKey(3), None, 20, 3, 5, gamma=0.9,
                             sparse=sparse)


@pytest.mark.parametrize("layout", ["transposed", "as_stored", "sparse"])
def test_loop_backups_equal_the_models_own(layout, monkeypatch):
  m = _garnet(sparse=layout == "sparse")
  if layout == "as_stored":   # a model past the byte limit keeps its layout
    monkeypatch.setattr(bellman, "TRANSPOSED_MAX_BYTES", 16)
  V = jax.random.normal(jax.random.PRNGKey(0), (m.num_states,))
  pol = jax.random.randint(jax.random.PRNGKey(1), (m.num_states,), 0, m.num_actions)
  want = np.asarray(m.expected(V))
  np.testing.assert_allclose(bellman.expectation(m)(V), want, rtol=1e-5, atol=1e-6)
  np.testing.assert_allclose(bellman.q_backup(m)(V), m.q_values(V), rtol=1e-5,
                             atol=1e-6)
  np.testing.assert_allclose(bellman.policy_expectation(m, pol)(V),
                             want[np.arange(m.num_states), np.asarray(pol)],
                             rtol=1e-5, atol=1e-6)
  pi = jax.nn.softmax(jax.random.normal(jax.random.PRNGKey(5), want.shape), -1)
  np.testing.assert_allclose(bellman.policy_expectation(m, pi)(V),
                             (np.asarray(pi) * want).sum(-1), rtol=1e-5, atol=1e-6)
  # Under jit and vmap over MDPs too, as the solvers call them.
  ms = envs.tabular.garnet(jax.random.PRNGKey(4), 3, 20, 3, 5, gamma=0.9,
                           sparse=layout == "sparse")
  Vs = jax.random.normal(jax.random.PRNGKey(2), (3, m.num_states))
  got = jax.jit(jax.vmap(lambda mi, v: bellman.q_backup(mi)(v)))(ms, Vs)
  np.testing.assert_allclose(got, ms.q_values(Vs), rtol=1e-5, atol=1e-6)


def test_small_dense_models_take_the_vector_matrix_layout(monkeypatch):
  m = _garnet(sparse=False)
  assert bellman.expectation(m) is not m.expected   # laid out once as [x', (x, u)]
  monkeypatch.setattr(bellman, "TRANSPOSED_MAX_BYTES", 16)
  assert bellman.expectation(m) == m.expected
