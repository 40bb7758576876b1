"""TabularMDP construction, conversion and validation."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs import TabularMDP


def _two_state():
  # x=0: u=0 stays, u=1 moves to 1; x=1: both actions go back to 0 w.p. 1/2.
  P = np.array([[[1.0, 0.0], [0.0, 1.0]], [[0.5, 0.5], [0.5, 0.5]]])
  R = np.array([[0.0, 1.0], [2.0, 3.0]])
  return P, R


def test_dense_fields_and_shapes():
  P, R = _two_state()
  m = TabularMDP.from_dense(P, R, 0.9)
  assert (m.num_states, m.num_actions, m.batch_shape) == (2, 2, ())
  assert not m.is_sparse and m.branching == 2
  assert m.gamma.shape == () and float(m.gamma) == pytest.approx(0.9)
  np.testing.assert_allclose(m.initial, [0.5, 0.5])
  assert m.P.dtype == jnp.float32 and m.terminal.dtype == jnp.bool_


def test_reward_per_successor_is_reduced_to_expectation():
  P, _ = _two_state()
  R3 = np.zeros((2, 2, 2))
  R3[1, :, 0], R3[1, :, 1] = 4.0, 8.0  # from x=1: 4 or 8 w.p. 1/2 -> 6
  m = TabularMDP.from_dense(P, R3, 0.5)
  np.testing.assert_allclose(m.R, [[0, 0], [6, 6]])


def test_dense_sparse_roundtrip_and_backup_agree():
  key = jax.random.PRNGKey(3)
  dense = envs.tabular.garnet(key, 4, 12, 3, 4)
  sparse = envs.tabular.garnet(key, 4, 12, 3, 4, sparse=True)
  np.testing.assert_allclose(sparse.to_dense().P, dense.P, atol=1e-6)
  V = jax.random.normal(key, (4, 12))
  np.testing.assert_allclose(sparse.q_values(V), dense.q_values(V), atol=1e-5)
  back = dense.to_sparse()
  assert back.branching == 4
  np.testing.assert_allclose(back.to_dense().P, dense.P, atol=1e-7)


def test_terminal_rows_become_zero_reward_self_loops():
  P, R = _two_state()
  m = TabularMDP.from_dense(P, R, 0.9, terminal=np.array([False, True]))
  np.testing.assert_array_equal(m.P[1], [[0, 1], [0, 1]])
  np.testing.assert_array_equal(m.R[1], [0, 0])
  s = TabularMDP.from_sparse(np.array([[[0], [1]], [[0], [0]]]), np.ones((2, 2, 1)),
                             R, 0.9, terminal=np.array([False, True]))
  np.testing.assert_array_equal(s.to_dense().P[1], [[0, 1], [0, 1]])


def test_stack_and_index():
  ms = [envs.tabular.chain(5, gamma=g) for g in (0.5, 0.9)]
  b = envs.stack(ms)
  assert b.batch_shape == (2,)
  np.testing.assert_allclose(b.gamma, [0.5, 0.9])
  np.testing.assert_array_equal(b[1].P, ms[1].P)
  with pytest.raises(ValueError, match="mdps\\[1\\]"):
    envs.stack([envs.tabular.chain(5), envs.tabular.chain(6)])


def test_float32_normalised_rows_pass():
  rng = np.random.default_rng(0)
  for S in (3, 2000):
    P = rng.random((S, 2, S)).astype(np.float32)
    P /= P.sum(-1, keepdims=True)
    TabularMDP.from_dense(P, np.zeros((S, 2), np.float32), 0.9)


# ----------------------------------------------------------------- bad input
@pytest.mark.parametrize("P, R, match", [
    (np.ones((2, 2)), np.zeros((2, 2)), "shape \\[..., S, A, S\\]"),
    (np.ones((2, 2, 3)) / 3, np.zeros((2, 2)), "last axis has 3"),
    (np.ones((0, 2, 0)), np.zeros((0, 2)), "at least one state"),
    (np.ones((2, 2, 2)) / 2, np.zeros((2, 3)), "R must have shape \\(2, 2\\)"),
])
def test_bad_shapes(P, R, match):
  with pytest.raises(ValueError, match=match):
    TabularMDP.from_dense(P, R, 0.9)


def test_negative_probability_names_the_entry():
  P, R = _two_state()
  P[1, 0] = [1.5, -0.5]
  with pytest.raises(ValueError, match=r"P\[x=1, u=0, y=1\] = -0.5 is negative"):
    TabularMDP.from_dense(P, R, 0.9)


def test_row_not_summing_to_one_names_the_row():
  P, R = _two_state()
  P[1, 1] = [0.5, 0.4]
  with pytest.raises(ValueError, match=r"P\[x=1, u=1\] sums to 0.9"):
    TabularMDP.from_dense(P, R, 0.9)


def test_batched_error_names_the_batch_index():
  P, R = _two_state()
  Pb = np.stack([P, P, P])
  Pb[2, 0, 1] = [0.3, 0.3]
  with pytest.raises(ValueError, match=r"P\[batch=\(2,\), x=0, u=1\]"):
    TabularMDP.from_dense(Pb, np.stack([R] * 3), 0.9)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_values(bad):
  P, R = _two_state()
  R[0, 1] = bad
  with pytest.raises(ValueError, match=r"R\[x=0, u=1\] = .* is not finite"):
    TabularMDP.from_dense(P, R, 0.9)
  P, R = _two_state()
  P[0, 0, 0] = bad
  with pytest.raises(ValueError, match="not finite"):
    TabularMDP.from_dense(P, R, 0.9)


@pytest.mark.parametrize("gamma", [-0.1, 1.5, np.nan])
def test_gamma_out_of_range(gamma):
  P, R = _two_state()
  with pytest.raises(ValueError, match="gamma"):
    TabularMDP.from_dense(P, R, gamma)


def test_gamma_one_allowed_in_the_model():
  P, R = _two_state()
  assert float(TabularMDP.from_dense(P, R, 1.0).gamma) == 1.0


def test_sparse_index_out_of_range():
  ns = np.array([[[0, 1], [1, 2]], [[0, 0], [1, 1]]])
  with pytest.raises(ValueError, match=r"next_states\[x=0, u=1, k=1\] = 2 is out of "
                     r"range \[0, 2\)"):
    TabularMDP.from_sparse(ns, np.full((2, 2, 2), 0.5), np.zeros((2, 2)), 0.9)
  with pytest.raises(ValueError, match="integers"):
    TabularMDP.from_sparse(ns * 0.5, np.full((2, 2, 2), 0.5), np.zeros((2, 2)), 0.9)
  with pytest.raises(ValueError, match="same shape"):
    TabularMDP.from_sparse(ns[..., :1], np.full((2, 2, 2), 0.5), np.zeros((2, 2)), 0.9)


def test_sparse_probabilities_checked():
  ns = np.zeros((2, 2, 2), int)
  probs = np.full((2, 2, 2), 0.5)
  probs[0, 1] = [0.7, 0.7]
  with pytest.raises(ValueError, match=r"probs\[x=0, u=1\] sums to 1.4"):
    TabularMDP.from_sparse(ns, probs, np.zeros((2, 2)), 0.9)


def test_bad_terminal_and_initial():
  P, R = _two_state()
  with pytest.raises(ValueError, match="terminal must be a boolean"):
    TabularMDP.from_dense(P, R, 0.9, terminal=np.array([0, 1]))
  with pytest.raises(ValueError, match="initial"):
    TabularMDP.from_dense(P, R, 0.9, initial=np.array([0.5, 0.6]))


def test_initial_errors_name_its_own_index_not_a_bogus_action():
  # initial [S] is one row: it used to be checked as P [x, u, y] ("initial[x=0, u=0]")
  P, R = _two_state()
  with pytest.raises(ValueError, match=r"^initial sums to 1\.1;"):
    TabularMDP.from_dense(P, R, 0.9, initial=np.array([0.5, 0.6]))
  with pytest.raises(ValueError, match=r"^initial\[x=1\] = -0\.1 is negative"):
    TabularMDP.from_dense(P, R, 0.9, initial=np.array([1.1, -0.1]))
  with pytest.raises(ValueError, match=r"^initial\[x=0\] = nan is not finite"):
    TabularMDP.from_dense(P, R, 0.9, initial=np.array([np.nan, 1.0]))
  batch_P, batch_R = np.stack([P, P]), np.stack([R, R])
  with pytest.raises(ValueError, match=r"^initial\[batch=\(1,\)\] sums to 0\.9;"):
    TabularMDP.from_dense(batch_P, batch_R, 0.9,
                          initial=np.array([[0.5, 0.5], [0.4, 0.5]]))


@pytest.mark.parametrize("R_shape", ["expected", "per_successor"])
def test_rewards_must_fit_in_float32(R_shape):
  # 1e39 is finite in float64 but inf in float32 (max 3.4e38): it used to pass
  # the check and let value iteration report convergence with V = inf.
  P, R = _two_state()
  if R_shape == "per_successor":
    R = np.repeat(R[..., None], 2, axis=-1)
  R[0, 1] = 1e39
  with pytest.raises(ValueError, match=r"R\[x=0, u=1.*\] = 1e\+39 does not fit in "
                     r"float32"):
    TabularMDP.from_dense(P, R, 0.9)
  with pytest.raises(ValueError, match="does not fit in float32"):
    TabularMDP.from_sparse(np.array([[[0, 1], [0, 1]], [[0, 1], [0, 1]]]), P, R, 0.9)
  R[0, 1] = 3e38  # fits
  assert float(TabularMDP.from_dense(P, R, 0.9).R[0, 1]) == pytest.approx(3e38)
