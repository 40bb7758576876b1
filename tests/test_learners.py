"""DQN, REINFORCE and A2C: known values, learning tests, bad input."""

import jax.numpy as jnp
import numpy as np
import pytest

import envs
import jaxrl
from jaxrl.deep import dqn, reinforce

GRID = ["S..", ".#.", "..G"]  # shortest path: 4 moves
GRID_KW = {"layout": GRID, "observation": "onehot", "step_reward": -0.1, "max_steps": 50}


def _grid_optimum() -> float:
  """Undiscounted return of the value-iteration optimal policy from S: 4 steps of
  -0.1 and the goal's +1 on the 4th = 0.6 (deterministic grid)."""
  mdp = envs.tabular.gridworld(GRID, step_reward=-0.1, gamma=0.99)
  pol = np.asarray(jaxrl.value_iteration(mdp).policy)
  P, R = np.asarray(mdp.P), np.asarray(mdp.R)
  x, total = 0, 0.0
  for _ in range(50):
    total += R[x, pol[x]]
    x = int(P[x, pol[x]].argmax())
    if bool(mdp.terminal[x]):
      break
  return total


def test_grid_optimum_by_hand():
  assert _grid_optimum() == pytest.approx(0.6)


def test_dqn_targets_plain_and_double():
  # Two next states, A = 2. Target net Q' = [[1, 3], [2, 0]], online Q = [[5, 0], [0, 5]].
  # DQN: max Q' = (3, 2); double: Q' at argmax Q = (Q'[0,0], Q'[1,1]) = (1, 0).
  # r = (1, 1), gamma = 0.5, second transition terminal: (1 + 1.5, 1) and (1.5, 1).
  qt = jnp.array([[1.0, 3.0], [2.0, 0.0]])
  qo = jnp.array([[5.0, 0.0], [0.0, 5.0]])
  r = jnp.ones(2)
  term = jnp.array([False, True])
  np.testing.assert_allclose(dqn.td_targets(qt, qo, r, term, 0.5, False), [2.5, 1.0])
  np.testing.assert_allclose(dqn.td_targets(qt, qo, r, term, 0.5, True), [1.5, 1.0])
  term = jnp.array([False, False])
  np.testing.assert_allclose(dqn.td_targets(qt, qo, r, term, 0.5, True), [1.5, 1.0])


def test_reinforce_returns_and_loss():
  # One episode of 3 steps (the 4th masked): r = (1, 2, 3), gamma = 0.5.
  # Reward-to-go: G = (1 + .5*2 + .25*3, 2 + .5*3, 3) = (2.75, 3.5, 3); whole-episode
  # weights all G_0 = 2.75.
  r = jnp.array([[1.0], [2.0], [3.0], [9.0]])
  alive = jnp.array([[1.0], [1.0], [1.0], [0.0]])
  zero = jnp.zeros_like(r)
  g = reinforce.returns(r, alive, zero, 0.5, True)
  np.testing.assert_allclose(g[:, 0], [2.75, 3.5, 3.0, 0.0])
  g0 = reinforce.returns(r, alive, zero, 0.5, False)
  np.testing.assert_allclose(g0[:, 0], [2.75, 2.75, 2.75, 0.0])
  # Truncation after step 3 with V(final) = 4 adds gamma * 4 to G_2 and back.
  boot = zero.at[2, 0].set(4.0)
  np.testing.assert_allclose(reinforce.returns(r, alive, boot, 0.5, True)[:3, 0],
                             [3.25, 4.5, 5.0])
  # Loss: -sum mask logp (G - b) / sum mask. logp = (-1, -2, -0.5, -7):
  # without baseline -(-2.75 - 7 - 1.5) / 3 = 3.75; with b = 3, G - b = (-.25, .5, 0):
  # -((-1)(-.25) + (-2)(.5) + 0) / 3 = 0.25.
  logp = jnp.array([[-1.0], [-2.0], [-0.5], [-7.0]])
  assert float(reinforce.reinforce_loss(logp, g, 0.0, alive)) == pytest.approx(3.75)
  assert float(reinforce.reinforce_loss(logp, g, 3.0, alive)) == pytest.approx(0.25)


def test_dqn_cartpole_reaches_400():
  # PureJaxRL's DQN settings (10 envs, buffer 10k, batch 128, lr 2.5e-4, target copy
  # every 500 env steps, epsilon 1 -> 0.05 over 250k); budget 500k env steps.
  res = jaxrl.train("dqn", "gymnax/CartPole-v1", seed=0)
  assert res.metrics["eval_return"].max() >= 400, res.metrics["eval_return"]
  assert res.metrics["eval_return"][-1] >= 300


def test_reinforce_with_value_baseline_cartpole_reaches_400():
  # 8 complete episodes per update, reward-to-go, learned V baseline; budget 1M
  # env steps stepped (masked steps after an episode's end included).
  res = jaxrl.train("reinforce", "gymnax/CartPole-v1", seed=0)
  assert res.metrics["eval_return"].max() >= 400, res.metrics["eval_return"]


def test_a2c_cartpole_reaches_400():
  # 16 envs x 8 steps, n-step returns (gae_lambda = 1), lr 1e-3; budget 500k.
  res = jaxrl.train("a2c", "gymnax/CartPole-v1", seed=0, total_steps=500_000)
  assert res.metrics["eval_return"].max() >= 400, res.metrics["eval_return"]


@pytest.mark.parametrize("algo, steps", [("reinforce", 200_000), ("a2c", 200_000)])
def test_policy_gradient_on_a_tabular_env_within_5_percent(algo, steps):
  opt = _grid_optimum()
  res = jaxrl.train(algo, "tabular/gridworld", seed=0, total_steps=steps,
                    env_kwargs=GRID_KW)
  final = float(res.evaluate(20))
  assert final >= opt - 0.05 * abs(opt), (final, opt)


def test_box_actions_and_bad_input():
  with pytest.raises(ValueError, match="DQN needs a discrete action space"):
    jaxrl.train("dqn", "gymnax/Pendulum-v1")
  with pytest.raises(ValueError, match="unknown baseline 'learned'"):
    jaxrl.train("reinforce", "gymnax/CartPole-v1", baseline="learned")
  with pytest.raises(ValueError, match="num_minibatches must be 1"):
    jaxrl.train("a2c", "gymnax/CartPole-v1", num_minibatches=2)
  with pytest.raises(ValueError, match="batch_size=256 exceeds buffer_size=100"):
    jaxrl.train("dqn", "gymnax/CartPole-v1", batch_size=256, buffer_size=100)
  # REINFORCE on a box action space runs (Gaussian policy, bounds respected).
  res = jaxrl.train("reinforce", "gymnax/Pendulum-v1", total_steps=16_000, num_envs=4,
                    num_evals=2, eval_episodes=2)
  a = res.policy(np.zeros(3, np.float32))
  assert a.shape == (1,) and -2.0 <= float(a[0]) <= 2.0
