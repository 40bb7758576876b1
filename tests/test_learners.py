"""DQN, REINFORCE and A2C: known values, learning tests, bad input."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
import jaxrl
from jaxrl.deep import losses, reinforce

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
  np.testing.assert_allclose(losses.td_targets(qt, qo, r, term, 0.5, False), [2.5, 1.0])
  np.testing.assert_allclose(losses.td_targets(qt, qo, r, term, 0.5, True), [1.5, 1.0])
  term = jnp.array([False, False])
  np.testing.assert_allclose(losses.td_targets(qt, qo, r, term, 0.5, True), [1.5, 1.0])


def test_reinforce_returns_bootstrap_only_at_cuts():
  # One env, T = 4, gamma 0.5: an episode of 3 steps r = (1, 2, 3) terminates at
  # step 2; a new one starts at step 3 (r = 9) and is cut by the rollout's end, where
  # V(x'_3) = 4 fills in the rest: G_3 = 9 + .5*4 = 11, G_2 = 3 (terminated: no
  # bootstrap), G_1 = 2 + .5*3 = 3.5, G_0 = 1 + .5*3.5 = 2.75.
  r = jnp.array([1.0, 2.0, 3.0, 9.0])
  term = jnp.array([False, False, True, False])
  disc = jnp.where(term, 0.0, 0.5)
  cut = jnp.array([False, False, True, True])
  v = jnp.array([7.0, 7.0, jnp.nan, 4.0])   # V at a terminal obs is never used: NaN-safe
  g = losses.reward_to_go(r, disc, v, cut)
  np.testing.assert_allclose(g, [2.75, 3.5, 3.0, 11.0])
  # A time-limit cut after step 1 with V(x'_1) = 4 bootstraps: G_1 = 2 + .5*4 = 4,
  # G_0 = 1 + .5*4 = 3.
  v1 = v.at[1].set(4.0)
  g1 = losses.reward_to_go(r, disc, v1, cut.at[1].set(True))
  np.testing.assert_allclose(g1[:2], [3.0, 4.0])
  # The notes' whole-episode weights r(tau): each step takes G at its segment start.
  start = jnp.array([True, False, False, True])
  np.testing.assert_allclose(reinforce.segment_start(g, start), [2.75, 2.75, 2.75, 11.0])


def test_reinforce_batched_returns_from_a_rollout():
  # The [T, N] form over a rollout equals the per-env op; a NaN reward after the
  # rollout's data never appears (no padding), and the last step is always cut.
  rng = np.random.default_rng(0)
  T, N = 6, 3
  term = jnp.asarray(rng.random((T, N)) < 0.2)
  trunc = jnp.asarray(rng.random((T, N)) < 0.1) & ~term
  traj = reinforce.ro.Transition(*(jnp.zeros((T, N)),) * 4, jnp.asarray(rng.normal(size=(T, N)), jnp.float32),
                                 term, trunc, jnp.zeros((T, N)), jnp.zeros((T, N)),
                                 jnp.zeros((T, N), bool))
  v_next = jnp.asarray(rng.normal(size=(T, N)), jnp.float32)
  g = reinforce.returns(traj, v_next, 0.9)
  for n in range(N):
    # numpy reference, backwards: cut at episode ends and at T - 1.
    exp, nxt = np.zeros(T), 0.0
    for t in reversed(range(T)):
      cut = bool(term[t, n] | trunc[t, n]) or t == T - 1
      tail = float(v_next[t, n]) if cut else nxt
      exp[t] = float(traj.reward[t, n]) + (0.0 if term[t, n] else 0.9 * tail)
      nxt = exp[t]
    np.testing.assert_allclose(g[:, n], exp, rtol=1e-5, atol=1e-6)


def test_reinforce_baselines_and_loss():
  # Leave-one-out mean of (1, 2, 6): ((9-1)/2, (9-2)/2, (9-6)/2) = (4, 3.5, 1.5).
  np.testing.assert_allclose(reinforce.leave_one_out_mean(jnp.array([1.0, 2.0, 6.0])),
                             [4.0, 3.5, 1.5])
  np.testing.assert_allclose(reinforce.leave_one_out_mean(jnp.array([5.0])), [0.0])
  # Loss -mean(logp (w - b)); logp = (-1, -2, -0.5), w = (2.75, 3.5, 3):
  # b = 0: -(-2.75 - 7 - 1.5)/3 = 3.75; b = 3: w - b = (-.25, .5, 0),
  # -((-1)(-.25) + (-2)(.5) + 0)/3 = 0.25.
  logp = jnp.array([-1.0, -2.0, -0.5])
  w = jnp.array([2.75, 3.5, 3.0])
  assert float(losses.policy_gradient_loss(logp, w, jnp.zeros(3))) == pytest.approx(3.75)
  assert float(losses.policy_gradient_loss(logp, w, jnp.full(3, 3.0))) == pytest.approx(0.25)


def test_reinforce_steps_only_real_transitions():
  # Every env step REINFORCE takes belongs to an episode: the lengths of the episodes
  # that ended plus those still running add up to all the steps taken (the old
  # episode-batch version stepped num_envs x episode_limit, mostly masked padding).
  # CartPole pays 1 per step, so an ended episode's length is its return.
  from jaxrl import algorithms
  spec = algorithms.ALGORITHMS["reinforce"]
  env, params = envs.make("gymnax/CartPole-v1")
  config, hp = algorithms.split_settings(spec, {"total_steps": 4 * 8 * 64,
                                                "num_envs": 8, "num_steps": 64,
                                                "num_evals": 4, "eval_episodes": 1})
  program = spec.make_program(config, env, params)
  hp = algorithms.as_leaves(hp)
  state = program.init(jax.random.PRNGKey(0), hp)
  chunk = jax.jit(program.chunk)
  ended = 0.0
  for c in range(4):
    state, m = chunk(state, hp, jnp.int32(c))
    ended += float(np.nan_to_num(m["train_return"])) * int(m["episodes"])
  running = int(state.env_state.episode_length.sum())   # EpisodeStats' state
  assert int(m["step"]) == 4 * 8 * 64
  assert int(round(ended)) + running == 4 * 8 * 64, (ended, running)


@pytest.mark.optimized
def test_dqn_cartpole_reaches_400():
  # PureJaxRL's DQN settings (10 envs, buffer 10k, batch 128, lr 2.5e-4, target copy
  # every 500 env steps, epsilon 1 -> 0.05 over 250k); budget 500k env steps.
  res = jaxrl.train("dqn", "gymnax/CartPole-v1", seed=0)
  assert res.metrics["eval_return"].max() >= 400, res.metrics["eval_return"]
  assert res.metrics["eval_return"][-1] >= 300


@pytest.mark.optimized
def test_reinforce_with_value_baseline_cartpole_reaches_400():
  # 8 envs x 256-step rollouts, reward-to-go bootstrapped only at cuts, learned V
  # baseline; default budget 500k env steps, every one a real transition.
  res = jaxrl.train("reinforce", "gymnax/CartPole-v1", seed=0)
  assert res.metrics["eval_return"].max() >= 400, res.metrics["eval_return"]


@pytest.mark.optimized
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
  # A2C has its own Config: PPO's minibatch and clipping settings do not exist there.
  with pytest.raises(ValueError, match="unknown setting 'num_minibatches' for a2c"):
    jaxrl.train("a2c", "gymnax/CartPole-v1", num_minibatches=2)
  with pytest.raises(ValueError, match="unknown setting 'clip_eps' for a2c"):
    jaxrl.train("a2c", "gymnax/CartPole-v1", clip_eps=0.2)
  with pytest.raises(ValueError, match="batch_size=256 exceeds buffer_size=100"):
    jaxrl.train("dqn", "gymnax/CartPole-v1", batch_size=256, buffer_size=100)
  # REINFORCE on a box action space runs (Gaussian policy, bounds respected).
  res = jaxrl.train("reinforce", "gymnax/Pendulum-v1", total_steps=16_000, num_envs=4,
                    num_evals=2, eval_episodes=2)
  a = res.policy(np.zeros(3, np.float32))
  assert a.shape == (1,) and -2.0 <= float(a[0]) <= 2.0


@pytest.mark.optimized
def test_reinforce_brax_inverted_pendulum_defaults_learn():
  # The tuned Brax defaults (64 envs x 64-step rollouts, lr 3e-3, log_std_init -1,
  # normalised observations and advantages, a constant lr): 5 of 5 seeds at 1000
  # after the 600k-step default budget, seed 0 past 900 at ~430k steps. With a
  # constant lr a shorter run is the longer one's prefix: 450k steps, points at
  # 150k, 300k and 450k (those of the 600k run's first three).
  res = jaxrl.train("reinforce", "brax/inverted_pendulum", seed=0, total_steps=450_000,
                    num_evals=3)
  assert res.metrics["eval_return"].max() >= 900, res.metrics["eval_return"]


@pytest.mark.optimized
def test_a2c_brax_inverted_pendulum_defaults_learn():
  # The tuned Brax defaults (64 envs x 16 steps, reward and observation
  # normalisation, lr 1e-3 annealed, log_std_init -1, GAE 0.9): the tuning sweep's
  # seeds were at 1000 from 300k steps on. The whole 600k budget: cut to 400k (lr
  # annealed over it), seed 0 stayed below 900 once the pool's first draw moved
  # (2026-12-16); on 600k seeds 0, 1 and 2 were at 1000 from 400k on.
  res = jaxrl.train("a2c", "brax/inverted_pendulum", seed=0, num_evals=6)
  assert res.metrics["eval_return"][-1] >= 900, res.metrics["eval_return"]
