"""Exact DP on episodic (gamma = 1) MDPs: proper and improper policies, finite
values behind every converged=True, and gamma's range (issue 13, section 1)."""

import jax.numpy as jnp
import numpy as np
import pytest

import envs
import jaxrl

# Sutton & Barto Example 4.1: reward -1 per move, corners 0 and 15 terminal, no
# noise, so the optimal value is minus the Manhattan distance to the nearer corner.
SB41_OPTIMAL = -np.array([0, 1, 2, 3, 1, 2, 3, 2, 2, 3, 2, 1, 3, 2, 1, 0], float)
UP, RIGHT, DOWN, LEFT = range(4)


def _walk(mdp, policy, x, steps):
  """States visited following a deterministic policy on a deterministic MDP."""
  P = np.asarray(mdp.P)
  path = [x]
  for _ in range(steps):
    x = int(np.argmax(P[x, policy[x]]))
    path.append(x)
  return path


def _assert_no_nan(res):
  for name in ("V", "Q", "residual"):
    assert not np.isnan(np.asarray(getattr(res, name))).any(), name


# ------------------------------------------------------------- policy iteration
def test_policy_iteration_sutton_barto_4_1():
  # Used to start from "always up", which bounces off the top row forever:
  # I - P_pi was singular and PI returned NaN in 14 states with converged=True.
  m = envs.tabular.gridworld("4.1")
  res = jaxrl.policy_iteration(m)
  np.testing.assert_allclose(res.V, SB41_OPTIMAL, atol=1e-5)
  assert bool(res.converged)
  # Its policy is proper and optimal: evaluated on its own, it gives V*, and from
  # state 6 (row 1, col 2; 3 moves from either corner) it ends in 3 moves.
  ev = jaxrl.policy_evaluation(m, res.policy)
  np.testing.assert_allclose(ev.V, SB41_OPTIMAL, atol=1e-5)
  assert bool(ev.converged)
  assert _walk(m, np.asarray(res.policy), 6, 3)[-1] in (0, 15)
  np.testing.assert_allclose(jaxrl.value_iteration(m).V, SB41_OPTIMAL, atol=1e-5)


def test_policy_iteration_deterministic_frozen_lake_gamma_one():
  # FrozenLake 4x4, not slippery, gamma = 1: reward 1 on entering G, holes end
  # the episode with 0. Every F cell of SFFF/FHFH/FFFH/HFFG has a path to G that
  # avoids the holes, so V* = 1 there and 0 on H and G (terminal).
  m = envs.tabular.frozen_lake("4x4", slippery=False, gamma=1.0)
  res = jaxrl.policy_iteration(m)
  expected = np.array([1, 1, 1, 1, 1, 0, 1, 0, 1, 1, 1, 0, 0, 1, 1, 0], float)
  np.testing.assert_allclose(res.V, expected, atol=1e-6)
  assert bool(res.converged)
  # Bumping a wall costs nothing here and ties with the way out, so a
  # lowest-index greedy policy would stay at S (LEFT); PI's policy reaches G from
  # S in the 6 moves of a shortest path.
  assert _walk(m, np.asarray(res.policy), 0, 6)[-1] == 15
  np.testing.assert_allclose(jaxrl.policy_evaluation(m, res.policy).V, expected,
                             atol=1e-6)
  # Value iteration's greedy policy used to be "always LEFT" (every action ties
  # at V = 1 in S): it now picks a proper one among the tying actions.
  for solve in (jaxrl.value_iteration, jaxrl.q_value_iteration):
    vi = solve(m)
    np.testing.assert_allclose(vi.V, expected, atol=1e-6)
    assert _walk(m, np.asarray(vi.policy), 0, 6)[-1] == 15
    assert bool(jaxrl.policy_evaluation(m, vi.policy).converged)


def test_no_proper_policy_from_a_walled_off_cell():
  # One row "G.#.": cell 3 is cut off by the wall (a state that bounces moves
  # into itself), so no policy ends the episode from it; -1 per move, goal pays 0.
  # From 1: one move left (-1); from the wall cell 2 (a state of the model, never
  # started in): two (-2); from 3: -inf, so nothing has converged.
  m = envs.tabular.gridworld(["G.#."], gamma=1.0, step_reward=-1.0, goal_reward=0.0)
  res = jaxrl.policy_iteration(m)
  np.testing.assert_array_equal(res.V, [0.0, -1.0, -2.0, -np.inf])
  assert not bool(res.converged)
  _assert_no_nan(res)
  np.testing.assert_array_equal(res.Q[3], [-np.inf] * 4)
  # Value iteration drifts by -1 per sweep in cell 3 and never converges.
  vi = jaxrl.value_iteration(m, max_iters=50)
  assert not bool(vi.converged) and float(vi.V[3]) == -50.0


# ------------------------------------------------------------- policy evaluation
@pytest.mark.parametrize("method", ["exact", "iterative"])
def test_evaluating_an_improper_policy(method):
  # "Always up" on Example 4.1: column 0 walks up to the terminal corner 0
  # (V = -1, -2, -3 for states 4, 8, 12); every other non-terminal state ends on
  # the top row and bounces forever at -1 a move: V = -inf, never NaN.
  m = envs.tabular.gridworld("4.1")
  res = jaxrl.policy_evaluation(m, np.full(16, UP), method=method)
  inf = -np.inf
  np.testing.assert_array_equal(
      res.V, [0, inf, inf, inf, -1, inf, inf, inf, -2, inf, inf, inf, -3, inf, inf, 0])
  assert not bool(res.converged)
  _assert_no_nan(res)
  # From state 4: up -> 0: -1; right -> 5: -inf; down -> 8: -1 - 2; left bumps
  # and stays: -1 - 1.
  np.testing.assert_array_equal(res.Q[4], [-1, inf, -3, -2])
  # The iterative method finds the looping states first, so it does not sweep
  # them to max_iters (it used to stop at V = -10000 after 10000 sweeps).
  assert int(res.iterations) < 10


def test_improper_policy_batched_dense_and_sparse():
  # A batch of Example 4.1 at gamma = 1 and 0.9 under "always up". At 0.9 every
  # policy has finite values: compare with numpy's linear solve of
  # (I - 0.9 P_up) V = R_up (terminal rows V = 0).
  one = envs.tabular.gridworld("4.1")
  batch = envs.stack([one, one.with_gamma(0.9)])
  P = np.asarray(one.P)[:, UP]
  R = np.asarray(one.R)[:, UP]
  A = np.eye(16) - 0.9 * P
  A[[0, 15]] = np.eye(16)[[0, 15]]
  V09 = np.linalg.solve(A, np.where(np.isin(np.arange(16), [0, 15]), 0.0, R))
  pol = np.full(16, UP)
  for mdp in (batch, batch.to_sparse()):
    for method in ("exact", "iterative"):
      res = jaxrl.policy_evaluation(mdp, pol, method=method, tol=1e-7)
      np.testing.assert_array_equal(np.isinf(res.V[0]), np.isin(
          np.arange(16), [1, 2, 3, 5, 6, 7, 9, 10, 11, 13, 14]))
      np.testing.assert_allclose(res.V[1], V09, atol=1e-4)
      np.testing.assert_array_equal(res.converged, [False, True])
      _assert_no_nan(res)
    pi = jaxrl.policy_iteration(mdp)
    np.testing.assert_allclose(pi.V[0], SB41_OPTIMAL, atol=1e-5)
    # gamma = 0.9: a state d moves from a corner is worth -(1 - 0.9^d) / 0.1.
    np.testing.assert_allclose(pi.V[1], -(1 - 0.9 ** -SB41_OPTIMAL) / 0.1, atol=1e-5)
    assert bool(pi.converged.all())


def test_sutton_barto_4_1_equiprobable_policy_still_proper():
  # Figure 4.1 (k = inf): the random policy terminates a.s. and keeps its values.
  m = envs.tabular.gridworld("4.1")
  res = jaxrl.policy_evaluation(m, np.full((16, 4), 0.25))
  np.testing.assert_allclose(res.V[:4], [0, -14, -20, -22], atol=1e-4)
  assert bool(res.converged)


# ------------------------------------------------------------- converged => finite
def test_overflow_is_not_convergence():
  # R = 1e38 fits float32 (max 3.4e38) but V = R / (1 - 0.9) = 1e39 does not:
  # V overflows to inf after 4 sweeps, which used to stop the loop as converged.
  P = np.ones((2, 1, 2)) / 2
  m = envs.TabularMDP.from_dense(P, np.array([[1e38], [0.0]]), 0.9)
  for res in (jaxrl.value_iteration(m), jaxrl.q_value_iteration(m),
              jaxrl.policy_evaluation(m, np.zeros(2, int), method="iterative"),
              jaxrl.policy_evaluation(m, np.zeros(2, int)),
              jaxrl.policy_iteration(m), jaxrl.finite_horizon(m, 20)):
    assert not bool(res.converged)


# ------------------------------------------------------------- gamma's range
@pytest.mark.parametrize("gamma", [1.5, -0.5, np.nan])
def test_gamma_range_checked_with_terminal_states(gamma):
  # replace() bypasses the constructor's check; the solvers check again.
  m = envs.tabular.gridworld("4.1").replace(gamma=jnp.float32(gamma))
  for solve in (jaxrl.value_iteration, jaxrl.q_value_iteration, jaxrl.policy_iteration,
                lambda m: jaxrl.finite_horizon(m, 3),
                lambda m: jaxrl.policy_evaluation(m, np.zeros(16, int))):
    with pytest.raises(ValueError, match=r"gamma must lie in \[0, 1\], got"):
      solve(m)


def test_gamma_range_names_the_batch_member():
  one = envs.tabular.gridworld("4.1")
  batch = envs.stack([one, one]).replace(gamma=jnp.array([1.0, 1.5]))
  with pytest.raises(ValueError, match=r"got 1.5 \(MDP \(1,\) of the batch\)"):
    jaxrl.value_iteration(batch)
