"""Tabular Q-learning: Algorithm 4, epsilon-greedy, online learning via jaxrl.train."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
import jaxrl


def test_epsilon_greedy_probabilities_are_exact():
  # A = 3, eps = 0.3: each action gets 0.1; the greedy mass 0.7 is split between
  # the two tied maxima: (0.1, 0.1 + 0.35, 0.1 + 0.35).
  p = jaxrl.epsilon_greedy_probs(jnp.array([1.0, 3.0, 3.0]), 0.3)
  np.testing.assert_allclose(p, [0.1, 0.45, 0.45], atol=1e-7)
  p = jaxrl.epsilon_greedy_probs(jnp.array([[0.0, 0.0], [2.0, 1.0]]), jnp.array([0.0, 1.0]))
  np.testing.assert_allclose(p, [[0.5, 0.5], [0.5, 0.5]], atol=1e-7)
  # Sampling follows those probabilities.
  a = jax.vmap(lambda k: jaxrl.epsilon_greedy(k, jnp.array([1.0, 3.0, 3.0]), 0.3))(
      jax.random.split(jax.random.PRNGKey(0), 40_000))
  np.testing.assert_allclose(np.bincount(np.asarray(a)) / 40_000, [0.1, 0.45, 0.45],
                             atol=0.01)


def test_single_update_by_hand():
  # Q(0,1) = 0.5, r = 1, gamma = 0.9, max Q(1,.) = 2: target 2.8, alpha 0.5 -> 1.65.
  q = jnp.array([[0.0, 0.5], [2.0, -1.0]])
  t = jaxrl.Transitions(jnp.int32(0), jnp.int32(1), jnp.float32(1.0), jnp.int32(1),
                        jnp.bool_(False))
  np.testing.assert_allclose(jaxrl.q_learning_update(q, t, 0.5, 0.9)[0, 1], 1.65)
  # Into a terminal state the target is r alone: 0.5 + 0.5 (1 - 0.5) = 0.75.
  t = t._replace(terminated=jnp.bool_(True))
  np.testing.assert_allclose(jaxrl.q_learning_update(q, t, 0.5, 0.9)[0, 1], 0.75)


def test_algorithm_4_converges_to_q_star_deterministic():
  # Sutton & Barto's 5x5 grid is deterministic: sweeping a sample set holding every
  # (x, u) once with alpha = 0.5 contracts to Q* exactly (error < 1e-3).
  mdp = envs.tabular.gridworld("3.5")
  S, A = 25, 4
  x, u = np.meshgrid(np.arange(S), np.arange(A), indexing="ij")
  x, u = x.ravel(), u.ravel()
  x_next = np.asarray(mdp.P).argmax(-1)[x, u]
  samples = jaxrl.Transitions(x, u, np.asarray(mdp.R)[x, u], x_next, np.zeros_like(x, bool))
  q = jaxrl.q_learning_from_samples(samples, S, A, alpha=0.5, gamma=0.9, num_sweeps=300)
  q_star = jaxrl.q_value_iteration(mdp, tol=1e-7).Q
  assert float(jnp.max(jnp.abs(q - q_star))) < 1e-3


def test_algorithm_4_converges_to_q_star_stochastic():
  # Random Garnet (S=8, A=2, K=3), 20k generative-model samples swept 30 times with
  # a small constant alpha: the table settles within the step-size noise of Q*
  # (|Q*| ~ 5; measured max error ~0.05, bound 0.15).
  mdp = envs.tabular.garnet(jax.random.PRNGKey(0), None, 8, 2, 3, gamma=0.8)
  samples = jaxrl.sample_transitions(mdp, jax.random.PRNGKey(1), 20_000)
  q = jaxrl.q_learning_from_samples(samples, 8, 2, alpha=0.005, gamma=0.8, num_sweeps=30)
  q_star = jaxrl.q_value_iteration(mdp, tol=1e-7).Q
  assert float(jnp.max(jnp.abs(q - q_star))) < 0.15
  np.testing.assert_array_equal(jaxrl.greedy(q), jaxrl.greedy(q_star))


def test_algorithm_4_batched_over_sample_sets():
  mdps = envs.tabular.garnet(jax.random.PRNGKey(2), 3, 6, 2, 2, gamma=0.7)
  samples = jaxrl.sample_transitions(mdps, jax.random.PRNGKey(3), 500)
  assert samples.x.shape == (3, 500)
  qs = jaxrl.q_learning_from_samples(samples, 6, 2, alpha=jnp.array([0.1, 0.2, 0.3]),
                                     gamma=0.7)
  for i, alpha in enumerate([0.1, 0.2, 0.3]):
    one = jax.tree.map(lambda f: f[i], samples)
    np.testing.assert_allclose(qs[i], jaxrl.q_learning_from_samples(
        one, 6, 2, alpha=alpha, gamma=0.7), rtol=1e-6, atol=1e-7)


def test_algorithm_4_bad_input():
  s = jaxrl.Transitions(np.array([0]), np.array([0]), np.array([1.0]), np.array([1]),
                        np.array([False]))
  with pytest.raises(ValueError, match="alpha"):
    jaxrl.q_learning_from_samples(s, 2, 1, alpha=0.0, gamma=0.9)
  with pytest.raises(ValueError, match="gamma"):
    jaxrl.q_learning_from_samples(s, 2, 1, alpha=0.1, gamma=1.0)
  with pytest.raises(ValueError, match=r"samples.x_next must lie in \[0, 1\)"):
    jaxrl.q_learning_from_samples(s, 1, 1, alpha=0.1, gamma=0.9)


def _success_rate(mdp, policy, horizon=100):
  """Exact probability of reaching the goal within `horizon` steps (gamma = 1)."""
  P, R = np.asarray(mdp.P, np.float64), np.asarray(mdp.R, np.float64)
  idx = np.arange(mdp.num_states)
  V = np.zeros(mdp.num_states)
  for _ in range(horizon):
    V = R[idx, policy] + P[idx, policy] @ V
  return float(mdp.initial @ V)


@pytest.mark.optimized
def test_online_q_learning_reaches_the_optimal_success_rate():
  # FrozenLake 4x4 slippery, Gymnasium's 100-step limit. The VI-optimal greedy
  # policy succeeds w.p. 0.740; budget 200k env steps per seed, 16 envs, default
  # alpha 0.1, epsilon 0.1 (measured: 0.74, 0.73, 0.73, 0.74).
  mdp = envs.tabular.frozen_lake(gamma=0.99)
  optimal = _success_rate(mdp, np.asarray(jaxrl.value_iteration(mdp).policy))
  res = jaxrl.train("q_learning", "tabular/frozen_lake", seed=0, num_seeds=4,
                    total_steps=200_000, num_envs=16)
  policies = res.policy(np.arange(16))
  assert policies.shape == (4, 16) and policies.dtype.kind == "i"
  rates = [_success_rate(mdp, p) for p in policies]
  assert sum(abs(r - optimal) <= 0.03 for r in rates) >= 3, rates
  assert res.q.shape == (4, 16, 4)
  assert res.metrics["eval_return"].shape == (4, 20)
  assert res.metrics["step"][0, -1] == 200_000


def test_sarsa_learns_frozen_lake():
  mdp = envs.tabular.frozen_lake(gamma=0.99)
  res = jaxrl.train("sarsa", "tabular/frozen_lake", seed=1, total_steps=200_000)
  assert _success_rate(mdp, res.policy(np.arange(16))) > 0.6
  assert res.evaluate(200) > 0.5


def test_same_seed_bit_identical_and_vmapped_seeds_match_single_runs():
  kw = dict(total_steps=20_000, num_envs=8, num_evals=4, eval_episodes=10)
  a = jaxrl.train("q_learning", "tabular/chain", seed=3, **kw)
  b = jaxrl.train("q_learning", "tabular/chain", seed=3, **kw)
  np.testing.assert_array_equal(a.q, b.q)
  both = jaxrl.train("q_learning", "tabular/chain", seed=3, num_seeds=2, **kw)
  c = jaxrl.train("q_learning", "tabular/chain", seed=4, **kw)
  np.testing.assert_allclose(both.q[0], a.q, rtol=1e-6, atol=1e-7)
  np.testing.assert_allclose(both.q[1], c.q, rtol=1e-6, atol=1e-7)


def test_schedules_and_onehot_observations():
  res = jaxrl.train("q_learning", "tabular/frozen_lake", total_steps=20_000, num_evals=4,
                    epsilon=1.0, epsilon_end=0.1, epsilon_schedule="linear",
                    epsilon_decay_steps=10_000, alpha=0.5, alpha_end=0.05,
                    alpha_schedule="exponential", alpha_decay_steps=20_000,
                    env_kwargs={"observation": "onehot"})
  step = res.metrics["step"]
  np.testing.assert_array_equal(step, [5008, 10016, 15024, 20032])  # 313 x 16 each
  # Linear 1 -> 0.1 over 10k steps, then held; geometric 0.5 -> 0.05 over 20k.
  np.testing.assert_allclose(res.metrics["epsilon"],
                             np.maximum(0.1, 1 - 0.9 * step / 10_000), rtol=1e-5)
  np.testing.assert_allclose(res.metrics["alpha"],
                             0.5 * 0.1 ** np.minimum(step / 20_000, 1), rtol=1e-5)
  assert res.policy(np.eye(16, dtype=np.float32)).shape == (16,)


@pytest.mark.parametrize("kwargs, error, match", [
    ({"epsilon": 1.5}, ValueError, r"epsilon must lie in \[0, 1\]"),
    ({"alpha": 0.0}, ValueError, r"alpha must lie in \(0, inf\]"),
    ({"gamma": 1.0}, ValueError, r"gamma must lie in \[0, 1\)"),
    ({"epsilon_schedule": "cosine"}, ValueError, "unknown epsilon_schedule 'cosine'"),
    ({"alpah": 0.1}, ValueError, "did you mean 'alpha'"),
    ({"num_envs": 0}, ValueError, "num_envs must be >= 1"),
])
def test_bad_hyperparameters_rejected_before_tracing(kwargs, error, match):
  with pytest.raises(error, match=match):
    jaxrl.train("q_learning", "tabular/frozen_lake", total_steps=1000, **kwargs)


def test_bad_algorithm_and_continuous_actions():
  with pytest.raises(ValueError, match="did you mean 'q_learning'"):
    jaxrl.train("q_learnin", "tabular/frozen_lake")
  with pytest.raises(ValueError, match="discrete action space"):
    jaxrl.train("q_learning", "gymnax/Pendulum-v1", total_steps=1000)
  res = jaxrl.train("q_learning", "tabular/chain", total_steps=2000, num_evals=2)
  with pytest.raises(ValueError, match="state indices in \\[0, 6\\)"):
    res.policy(np.array([7]))


def test_one_program_vmapped_over_seeds_and_hyperparameters():
  # make_train's train(key, hparams) is pure: vmap it over (alpha, gamma, epsilon)
  # configurations and seeds at once; each lane equals its own separate run.
  import jax
  from jaxrl import algorithms as train_mod
  spec = train_mod.ALGORITHMS["q_learning"]
  env, params = envs.make("tabular/chain")
  config, hp = train_mod.split_settings(spec, {"total_steps": 8_000, "num_envs": 4,
                                               "num_evals": 2, "eval_episodes": 4})
  train = spec.make_train(config, env, params)
  hps = train_mod.as_leaves(hp).replace(alpha=jnp.array([0.05, 0.5]),
                                        gamma=jnp.array([0.9, 0.99]),
                                        epsilon=jnp.array([0.1, 0.3]))
  keys = jax.random.split(jax.random.PRNGKey(0), 3)
  over_seeds = jax.vmap(train, in_axes=(0, None))
  hp_axes = jax.tree.map(lambda x: 0 if x.ndim else None, hps)  # swept leaves only
  state, metrics = jax.jit(jax.vmap(over_seeds, in_axes=(None, hp_axes)))(keys, hps)
  assert state.q.shape == (2, 3, 6, 2) and metrics["step"].shape == (2, 3, 2)
  one_hp = jax.tree.map(lambda x: x[1] if x.ndim else x, hps)
  single, _ = jax.jit(train)(keys[2], one_hp)
  np.testing.assert_allclose(state.q[1, 2], single.q, rtol=1e-5, atol=1e-6)
  assert not np.allclose(state.q[0, 2], state.q[1, 2])
