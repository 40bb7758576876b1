"""The tabular generators match their sources."""

import gymnasium
import jax
import numpy as np
import pytest

import envs


def test_inventory_lecture_example():
  m = envs.tabular.inventory()
  assert (m.num_states, m.num_actions) == (3, 3) and float(m.gamma) == 1.0
  assert m.meta.cost
  # Stock 0, order 1: cost 1 + E(1 - w)^2 = 1 + 0.1*1 + 0.7*0 + 0.2*1 = 1.3;
  # next stock max(0, 1 - w) is 1 w.p. 0.1 and 0 w.p. 0.9.
  assert float(m.R[0, 1]) == pytest.approx(-1.3)
  np.testing.assert_allclose(m.P[0, 1], [0.9, 0.1, 0.0], atol=1e-7)
  # Stock 2, order 0: E(2 - w)^2 = 0.1*4 + 0.7*1 + 0 = 1.1.
  assert float(m.R[2, 0]) == pytest.approx(-1.1)
  # Stock 2 cannot take more: the order is cut to 0 and equals u = 0.
  np.testing.assert_allclose(m.P[2, 2], m.P[2, 0])


def test_inventory_bad_demand():
  with pytest.raises(ValueError, match="demand_probs"):
    envs.tabular.inventory(demand_probs=(0.5, 0.6))


@pytest.mark.parametrize("map_name", ["4x4", "8x8"])
@pytest.mark.parametrize("slippery", [True, False])
def test_frozen_lake_matches_gymnasium(map_name, slippery):
  ref = gymnasium.make("FrozenLake-v1", map_name=map_name, is_slippery=slippery).unwrapped
  m = envs.tabular.frozen_lake(map_name, slippery)
  S, A = ref.observation_space.n, ref.action_space.n
  P = np.zeros((S, A, S))
  R = np.zeros((S, A))
  terminal = np.zeros(S, bool)
  for s in range(S):
    for a in range(A):
      for p, s2, r, done in ref.P[s][a]:
        P[s, a, s2] += p
        R[s, a] += p * r
        if done and s2 == s and p == 1.0:
          terminal[s] = True
  np.testing.assert_allclose(m.P, P, atol=1e-7)
  np.testing.assert_allclose(m.R, R, atol=1e-7)
  np.testing.assert_array_equal(m.terminal, terminal)
  np.testing.assert_allclose(m.initial, ref.initial_state_distrib)


def test_frozen_lake_unknown_map():
  with pytest.raises(ValueError, match="did you mean '4x4'"):
    envs.tabular.frozen_lake("4x5")


def test_gridworld_sutton_barto_3_5_dynamics():
  m = envs.tabular.gridworld("sutton_barto_3_5")
  assert float(m.gamma) == pytest.approx(0.9)
  A, A_prime, B, B_prime = 1, 21, 3, 13
  for u in range(4):
    assert float(m.P[A, u, A_prime]) == 1.0 and float(m.R[A, u]) == 10.0
    assert float(m.P[B, u, B_prime]) == 1.0 and float(m.R[B, u]) == 5.0
  assert float(m.R[0, 0]) == -1.0 and float(m.P[0, 0, 0]) == 1.0  # bump up
  assert float(m.R[6, 1]) == 0.0 and float(m.P[6, 1, 7]) == 1.0


def test_gridworld_custom_map_and_noise():
  m = envs.tabular.gridworld(["S.#", "..G"], noise=0.2, goal_reward=5.0)
  assert m.num_states == 6 and bool(m.terminal[5])
  # From (1,1) moving right reaches G w.p. 0.8 + 0.2/4.
  assert float(m.P[4, 1, 5]) == pytest.approx(0.85)
  assert float(m.R[4, 1]) == pytest.approx(5.0 * 0.85)
  # The wall at (0,2) bounces back.
  assert float(m.P[1, 1, 1]) == pytest.approx(0.8 + 0.2 * 2 / 4)
  np.testing.assert_allclose(m.initial, [1, 0, 0, 0, 0, 0])
  with pytest.raises(ValueError, match="unknown grid map characters"):
    envs.tabular.gridworld(["S.Z"])
  with pytest.raises(ValueError, match="unknown gridworld layout"):
    envs.tabular.gridworld("sutton_barto_9")


def test_garnet_is_reproducible_with_distinct_successors():
  key = jax.random.PRNGKey(7)
  a = envs.tabular.garnet(key, 3, 20, 4, 5, sparse=True)
  b = envs.tabular.garnet(key, 3, 20, 4, 5, sparse=True)
  np.testing.assert_array_equal(a.next_states, b.next_states)
  np.testing.assert_array_equal(a.probs, b.probs)
  ns = np.sort(np.asarray(a.next_states), axis=-1)
  assert (np.diff(ns, axis=-1) > 0).all()
  c = envs.tabular.garnet(jax.random.PRNGKey(8), 3, 20, 4, 5, sparse=True)
  assert not np.array_equal(a.next_states, c.next_states)
  single = envs.tabular.garnet(key, None, 20, 4, 5)
  assert single.batch_shape == ()
  with pytest.raises(ValueError, match="branching"):
    envs.tabular.garnet(key, 1, 4, 2, 5)


def test_chain_riverswim():
  m = envs.tabular.chain(6)
  np.testing.assert_allclose(m.P[2, 1, 1:4], [0.05, 0.6, 0.35], atol=1e-7)
  np.testing.assert_allclose(m.P[0, 1, :2], [0.4, 0.6], atol=1e-7)
  assert float(m.R[0, 0]) == pytest.approx(0.005)
  assert float(m.R[5, 1]) == pytest.approx(1.0)
