"""Modified PI, Gauss-Seidel VI, relative VI and the LP against pymdptoolbox.

pymdptoolbox indexes P[u, x, x'] and R[x, u] (jaxrl: P[x, u, x']), works in float64
and stops on the span of V_{k+1} - V_k; jaxrl works in float32 and stops on the
sup norm. So the reference values are pymdptoolbox's exact ones (PolicyIteration
with a linear solve, float64), and each tolerance below is derived from the
solver's own error bound.
"""

import jax
import mdptoolbox.example  # pymdptoolbox, in the test extra
import mdptoolbox.mdp
import numpy as np
import pytest

import envs
import jaxrl
from jaxrl.planning import (gauss_seidel_value_iteration, lp_solve,
                            modified_policy_iteration, relative_value_iteration)

EPS32 = float(np.finfo(np.float32).eps)


def iterative_atol(V_ref, gamma):
  """How far a float32 solver that stopped at |V_k - V_{k-1}| <= tol may be from V*.

  The default tol (1e-6) is floored at 4 eps |V| (value_iteration's rounding
  floor), and the stopping rule gives |V - V*| <= floor gamma / (1 - gamma); the
  float32 rounding of every sweep (about eps |V| each) adds up to eps |V| /
  (1 - gamma). Twice their sum leaves room for the float32 model (gamma and P
  rounded: about 1e-7 |V| / (1 - gamma) more).
  """
  scale = np.abs(V_ref).max()
  floor = max(1e-6, 4 * EPS32 * scale)
  return 2 * (floor * gamma / (1 - gamma) + EPS32 * scale / (1 - gamma))


def exact(P_uxy, R, gamma):
  """pymdptoolbox's exact V* and policy (policy iteration, linear-solve evaluation)."""
  ref = mdptoolbox.mdp.PolicyIteration(P_uxy, R, gamma, eval_type=0)
  ref.run()
  return np.array(ref.V), np.array(ref.policy)


@pytest.fixture(scope="module")
def forest():
  P, R = mdptoolbox.example.forest()  # S = 3, A = 2 (wait, cut), p = 0.1
  return P, R, envs.TabularMDP.from_dense(P.transpose(1, 0, 2), R, 0.9)


@pytest.fixture(scope="module")
def garnets():
  # Six random MDPs (S = 20, A = 3, K = 4) and the same rows in float64 for
  # pymdptoolbox (renormalised: it checks rows to 10 float64 eps).
  dense = envs.tabular.garnet(jax.random.PRNGKey(7), 6, 20, 3, 4, gamma=0.9)
  P = np.asarray(dense.P, np.float64)
  P /= P.sum(-1, keepdims=True)
  return dense, P.transpose(0, 2, 1, 3), np.asarray(dense.R, np.float64)


# ------------------------------------------------------------- forest problem
def test_forest_discounted_solvers_match_pymdptoolbox(forest):
  # pymdptoolbox's docs: V* = (26.244, 29.484, 33.484), policy (0, 0, 0) (wait).
  P, R, mdp = forest
  V_ref, pol_ref = exact(P, R, 0.9)
  np.testing.assert_allclose(V_ref, [26.244, 29.484, 33.484], atol=1e-9)
  atol = iterative_atol(V_ref, 0.9)  # 2.9e-4 here
  for res in (modified_policy_iteration(mdp), modified_policy_iteration(mdp, m=1),
              gauss_seidel_value_iteration(mdp)):
    assert bool(res.converged)
    np.testing.assert_allclose(res.V, V_ref, atol=atol)
    np.testing.assert_array_equal(res.policy, pol_ref)
  # The LP is solved in float64 on the float32 model, whose gamma = 0.9 is
  # rounded by 2.4e-8: dV*/dgamma ~ |V| / (1 - gamma)^2 moves V* by ~1e-5.
  lp = lp_solve(mdp)
  assert bool(lp.converged) and float(lp.residual) < 1e-4
  np.testing.assert_allclose(lp.V, V_ref, atol=2e-5)
  np.testing.assert_array_equal(lp.policy, pol_ref)


def test_forest_gauss_seidel_iterates_equal_pymdptoolbox(forest):
  # The same in-place sweeps from V = 0 in the same state order: after k sweeps
  # (stopped early by max_iters, before convergence, where consecutive iterates
  # still differ by ~1) pymdptoolbox's ValueIterationGS run for k - 1 sweeps
  # (its final policy loop is one more in-place sweep; thresh = 0 so its span
  # rule does not stop it first) has the same values up to float32 rounding.
  P, R, mdp = forest
  for k in (4, 12):
    res = gauss_seidel_value_iteration(mdp, max_iters=k)
    assert int(res.iterations) == k and not bool(res.converged)
    ref = mdptoolbox.mdp.ValueIterationGS(P, R, 0.9)
    ref.max_iter, ref.thresh = k - 1, 0.0
    ref.run()
    np.testing.assert_allclose(res.V, ref.V, atol=2e-5)
    assert np.abs(np.asarray(jaxrl.value_iteration(mdp, max_iters=k).V)
                  - ref.V).max() > 0.1  # Jacobi sweeps are elsewhere
  # Gauss-Seidel needs fewer sweeps than Jacobi value iteration here.
  assert int(gauss_seidel_value_iteration(mdp).iterations) < int(
      jaxrl.value_iteration(mdp).iterations)


def test_forest_relative_value_iteration_gain():
  # Average reward of "always wait": every step resets to state 0 w.p. 0.1, so the
  # stationary distribution is (0.1, 0.09, 0.81) and g = 0.81 * 4 = 3.24 (the
  # reward 4 of waiting in the oldest state); pymdptoolbox agrees. Its bias keeps
  # h(S-1) = g, ours h(0) = 0: compare them up to a constant.
  P, R = mdptoolbox.example.forest()
  mdp = envs.TabularMDP.from_dense(P.transpose(1, 0, 2), R, 0.95)  # gamma unused
  res = relative_value_iteration(mdp)
  ref = mdptoolbox.mdp.RelativeValueIteration(P, R, epsilon=1e-9, max_iter=10_000)
  ref.run()
  assert bool(res.converged)
  assert float(res.gain) == pytest.approx(3.24, abs=1e-5)
  assert ref.average_reward == pytest.approx(3.24, abs=1e-8)
  h_ref = np.array(ref.V) - ref.V[0]
  np.testing.assert_allclose(res.V, h_ref, atol=1e-4)  # h = (0, 3.6, 7.6)
  np.testing.assert_array_equal(res.policy, ref.policy)
  # Q is relative: max_u Q(x, u) = h(x) at the fixed point.
  np.testing.assert_allclose(np.max(res.Q, axis=-1), res.V, atol=1e-4)


# ------------------------------------------------------------- random MDPs
def test_random_mdps_match_pymdptoolbox(garnets):
  dense, P, R = garnets
  refs = [exact(P[i], R[i], 0.9) for i in range(len(P))]
  V_ref = np.stack([r[0] for r in refs])
  pol_ref = np.stack([r[1] for r in refs])
  atol = iterative_atol(V_ref, 0.9)
  sparse = dense.to_sparse()
  for name, res in [("mpi m=3", modified_policy_iteration(dense, m=3)),
                    ("mpi sparse", modified_policy_iteration(sparse, m=3, chunk_size=4)),
                    ("gs", gauss_seidel_value_iteration(dense)),
                    ("gs sparse", gauss_seidel_value_iteration(sparse, chunk_size=4)),
                    ("lp", lp_solve(dense)), ("lp sparse", lp_solve(sparse))]:
    assert bool(res.converged.all()), name
    np.testing.assert_allclose(res.V, V_ref, atol=2e-5 if "lp" in name else atol,
                               err_msg=name)
    np.testing.assert_array_equal(res.policy, pol_ref, err_msg=name)
  # Batched equals one by one (each MDP stops on its own).
  one = modified_policy_iteration(dense[2], m=3)
  np.testing.assert_allclose(one.V, modified_policy_iteration(dense, m=3).V[2],
                             atol=1e-5)


def test_modified_pi_sweeps_trade_against_improvements(garnets):
  # More evaluation sweeps per improvement, fewer improvements (Puterman 6.5):
  # m = 1 needs far more than m = 20, which is close to policy iteration's count.
  dense, _, _ = garnets
  few = np.asarray(modified_policy_iteration(dense, m=1).iterations)
  many = np.asarray(modified_policy_iteration(dense, m=20).iterations)
  assert (many < few).all() and many.max() <= 20


def test_random_mdps_relative_value_iteration_gain(garnets):
  # pymdptoolbox's RVI stops at span < epsilon, ours at span <= 1e-6 (floored at
  # 4 eps |T h|, ~1e-5 here): both gains lie within the final span of g*.
  dense, P, R = garnets
  res = relative_value_iteration(dense)
  assert bool(res.converged.all())
  for i in range(len(P)):
    ref = mdptoolbox.mdp.RelativeValueIteration(P[i], R[i], epsilon=1e-9,
                                                max_iter=10_000)
    ref.run()
    assert float(res.gain[i]) == pytest.approx(ref.average_reward, abs=2e-5)
    np.testing.assert_allclose(res.V[i], np.array(ref.V) - ref.V[0], atol=1e-4)
    np.testing.assert_array_equal(res.policy[i], ref.policy)


# ------------------------------------------------------------- special cases
def test_episodic_gamma_one_sutton_barto_4_1():
  # Sutton & Barto Figure 4.1 (optimal): minus the steps to the nearest corner.
  m = envs.tabular.gridworld("4.1")
  expected = -np.array([0, 1, 2, 3, 1, 2, 3, 2, 2, 3, 2, 1, 3, 2, 1, 0], float)
  for res in (modified_policy_iteration(m), gauss_seidel_value_iteration(m),
              lp_solve(m)):
    assert bool(res.converged)
    np.testing.assert_allclose(res.V, expected, atol=1e-5)
    # The greedy policy is proper: evaluating it gives the same values.
    ev = jaxrl.policy_evaluation(m, res.policy)
    np.testing.assert_allclose(ev.V, expected, atol=1e-4)


def test_relative_value_iteration_periodic_chain_needs_tau():
  # Two states visited in turn (one action), reward 1 in state 0: g = 1/2, and
  # h = (0, -1/2) (h(0) = 0; h(1) + g = 0 + h(0)). Plain RVI oscillates (span
  # stays 1); the aperiodicity transformation tau = 1/2 converges.
  P = np.array([[[0.0, 1.0]], [[1.0, 0.0]]])
  m = envs.TabularMDP.from_dense(P, np.array([[1.0], [0.0]]), 0.9)
  plain = relative_value_iteration(m, max_iters=200)
  assert not bool(plain.converged) and float(plain.residual) == pytest.approx(1.0)
  res = relative_value_iteration(m, tau=0.5)
  assert bool(res.converged)
  assert float(res.gain) == pytest.approx(0.5, abs=1e-6)
  np.testing.assert_allclose(res.V, [0.0, -0.5], atol=1e-6)


def test_lp_infeasible_reports_not_converged():
  # gamma = 1 and a state that never terminates, paying -1 forever: V(x) >= -1 +
  # V(x) has no solution. No values, converged False.
  P = np.zeros((2, 1, 2))
  P[0, 0, 0] = P[1, 0, 1] = 1.0
  m = envs.TabularMDP.from_dense(P, -np.ones((2, 1)), 1.0,
                                 terminal=np.array([False, True]))
  res = lp_solve(m)
  assert not bool(res.converged) and np.isnan(np.asarray(res.V)[0])


def test_bad_input():
  m = envs.tabular.chain(4)
  with pytest.raises(ValueError, match="m must be >= 1, got 0"):
    modified_policy_iteration(m, m=0)
  with pytest.raises(TypeError, match="m must be an integer"):
    modified_policy_iteration(m, m=2.5)
  with pytest.raises(ValueError, match="tol must be a finite number > 0"):
    gauss_seidel_value_iteration(m, tol=-1.0)
  with pytest.raises(ValueError, match="max_iters must be >= 1"):
    relative_value_iteration(m, max_iters=0)
  with pytest.raises(ValueError, match=r"reference_state must be a state in \[0, 4\)"):
    relative_value_iteration(m, reference_state=4)
  with pytest.raises(ValueError, match="reference_state must be >= 0"):
    relative_value_iteration(m, reference_state=-1)
  for tau in (0.0, 1.5):
    with pytest.raises(ValueError, match=r"tau must lie in \(0, 1\]"):
      relative_value_iteration(m, tau=tau)
  inventory = envs.tabular.inventory()  # gamma = 1, no terminal states
  for solve in (modified_policy_iteration, gauss_seidel_value_iteration, lp_solve):
    with pytest.raises(ValueError, match=r"gamma must lie in \[0, 1\)"):
      solve(inventory)
  relative_value_iteration(inventory)  # fine: the average reward has no discount
  with pytest.raises(TypeError, match="expected an envs.TabularMDP"):
    lp_solve({"P": 1})
  with pytest.raises(TypeError, match="lp_solve runs scipy's HiGHS on the host"):
    jax.jit(lambda mdp: lp_solve(mdp).V)(m)
