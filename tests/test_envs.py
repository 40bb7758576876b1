"""Env API, adapters and registry."""

import gymnax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs


def test_names_cover_every_family():
  names = envs.names()
  for n in ["tabular/frozen_lake", "tabular/garnet", "brax/ant", "brax/inverted_pendulum",
            "gymnax/CartPole-v1"]:
    assert n in names
  assert all(n.startswith("brax/") for n in envs.names("brax"))


def test_unknown_names_suggest_close_ones():
  with pytest.raises(ValueError, match="did you mean 'tabular/frozen_lake'"):
    envs.make("tabular/frozen_lak")
  with pytest.raises(ValueError, match="did you mean 'gymnax/CartPole-v1'"):
    envs.make("gymnax/CartPole-v2")
  with pytest.raises(ValueError, match="unknown environment family 'brx'"):
    envs.make("brx/ant")
  with pytest.raises(ValueError, match="unknown brax backend 'mjxx'"):
    envs.make("brax/ant", backend="mjxx")
  with pytest.raises(ValueError, match="did you mean 'map_name'"):
    envs.make("tabular/frozen_lake", map_nam="8x8")


def test_tabular_env_samples_the_model():
  # Empirical transition frequencies from x=0 under every action match P.
  env, params = envs.make("tabular/frozen_lake")
  _, state = env.reset(jax.random.PRNGKey(0), params)
  n = 20_000
  keys = jax.random.split(jax.random.PRNGKey(1), n)
  for u in range(4):
    out = jax.vmap(lambda k: env.step(k, state, jnp.int32(u), params))(keys)
    freq = np.bincount(np.asarray(out.obs), minlength=16) / n
    np.testing.assert_allclose(freq, params.P[0, u], atol=0.015)
  assert float(out.reward.max()) == 0.0


def test_inverse_cdf_sampling_never_draws_a_state_of_zero_probability():
  from envs.tabular_env import invert_cdf, sample_index
  below_one = np.nextafter(np.float32(1), np.float32(0))
  p = jnp.array([0.0, 0.5, 0.0, 0.5, 0.0, 0.0])
  # The ends of [0, 1) and the interval edges land on states of positive mass.
  assert [int(invert_cdf(p, jnp.float32(u))) for u in (0.0, 0.4999, 0.5, below_one)] \
      == [1, 1, 3, 3]
  # float32 rows whose sum rounds below 1: the last positive state still ends it.
  q = jnp.full((7,), 1 / 7, jnp.float32).at[6].set(0.0)
  assert int(invert_cdf(q / q.sum(), jnp.float32(below_one))) == 5
  # Batched rows (vmap and leading axes) and the frequencies of many draws.
  rows = jax.random.dirichlet(jax.random.PRNGKey(0), jnp.ones(5), (3,)).at[:, 2].set(0.0)
  rows = rows / rows.sum(-1, keepdims=True)
  draws = sample_index(jax.random.PRNGKey(1), jnp.broadcast_to(rows, (40_000, 3, 5)))
  assert draws.shape == (40_000, 3) and draws.dtype == jnp.int32
  for r in range(3):
    freq = np.bincount(np.asarray(draws[:, r]), minlength=5) / 40_000
    assert freq[2] == 0.0
    np.testing.assert_allclose(freq, rows[r], atol=0.01)


def test_frozen_lake_rewards_are_per_transition():
  # Entering G pays exactly 1 (Gymnasium's reward), never an expectation.
  env, params = envs.make("tabular/frozen_lake", slippery=False)
  _, s = env.reset(jax.random.PRNGKey(0), params)
  rewards, terms = [], []
  for u in [1, 1, 2, 1, 2, 2]:  # down, down, right, down, right, right -> G
    out = env.step(jax.random.PRNGKey(0), s, jnp.int32(u), params)
    s = out.state
    rewards.append(float(out.reward))
    terms.append(bool(out.terminated))
  assert rewards == [0, 0, 0, 0, 0, 1.0] and terms == [False] * 5 + [True]
  assert int(s.inner.x) == 15


def test_tabular_onehot_observation_and_from_mdp():
  env, params = envs.from_mdp(envs.tabular.chain(5), observation="onehot", max_steps=None)
  obs, s = env.reset(jax.random.PRNGKey(0), params)
  np.testing.assert_array_equal(obs, [1, 0, 0, 0, 0])
  assert env.observation_space(params).shape == (5,)
  with pytest.raises(ValueError, match="unknown observation"):
    envs.from_mdp(envs.tabular.chain(5), observation="pixels")


def test_gymnax_cartpole_steps_as_gymnax():
  env, params = envs.make("gymnax/CartPole-v1")
  ref, ref_params = gymnax.make("CartPole-v1")
  key = jax.random.PRNGKey(3)
  obs, s = env.reset(key, params)
  ref_obs, ref_s = ref.reset(key, ref_params)
  np.testing.assert_array_equal(obs, ref_obs)
  for t in range(30):
    k = jax.random.fold_in(key, t)
    a = jnp.int32(t % 2)
    out = env.step(k, s, a, params)
    r_obs, ref_s, r_rew, r_term, r_trunc, _ = ref.step(k, ref_s, a, ref_params)
    if bool(r_term | r_trunc):  # gymnax auto-resets here; we report the final obs
      assert bool(out.terminated) == bool(r_term)
      break
    np.testing.assert_allclose(out.obs, r_obs, rtol=1e-6)
    assert float(out.reward) == float(r_rew)
    s = out.state


def test_gymnax_truncation_is_not_termination():
  env, params = envs.make("gymnax/CartPole-v1")
  params = params.replace(max_steps_in_episode=5)
  obs, s = env.reset(jax.random.PRNGKey(0), params)
  for t in range(5):
    out = env.step(jax.random.PRNGKey(t), s, jnp.int32(t % 2), params)
    s = out.state
  assert bool(out.truncated) and not bool(out.terminated)


def test_action_checks_at_trace_time():
  env, params = envs.make("gymnax/CartPole-v1")
  _, s = env.reset(jax.random.PRNGKey(0), params)
  with pytest.raises(ValueError, match=r"expects actions of shape \(\)"):
    jax.jit(env.step)(jax.random.PRNGKey(0), s, jnp.zeros(2, jnp.int32), params)
  with pytest.raises(TypeError, match="expects integer actions for Discrete\\(2\\)"):
    env.step(jax.random.PRNGKey(0), s, 0.5, params)
  benv, bparams = envs.make("brax/inverted_pendulum", backend="spring")
  _, bs = benv.reset(jax.random.PRNGKey(0), bparams)
  with pytest.raises(TypeError, match="expects float actions"):
    benv.step(jax.random.PRNGKey(0), bs, jnp.zeros(1, jnp.int32), bparams)


def test_foreign_state_and_batch_mismatch_are_caught():
  env, params = envs.make("gymnax/CartPole-v1")
  tab, tparams = envs.make("tabular/chain")
  _, ts = tab.reset(jax.random.PRNGKey(0), tparams)
  with pytest.raises(TypeError, match="not one of its own"):
    env.step(jax.random.PRNGKey(0), ts, jnp.int32(0), params)
  _, vs = envs.VecEnv(env, 4).reset(jax.random.PRNGKey(0), params)
  with pytest.raises(ValueError, match="mismatched batch sizes"):
    envs.VecEnv(env, 8).step(jax.random.PRNGKey(0), vs, jnp.zeros(8, jnp.int32), params)
  with pytest.raises(ValueError, match=r"expects actions of shape \(4,\)"):
    envs.VecEnv(env, 4).step(jax.random.PRNGKey(0), vs, jnp.zeros(8, jnp.int32), params)


def test_spaces():
  d = envs.Discrete(3)
  assert d.contains(2) and not d.contains(3)
  b = envs.Box(-1.0, 1.0, (2,))
  x = b.sample(jax.random.PRNGKey(0))
  assert x.shape == (2,) and b.contains(x) and b.bounded
  assert repr(d) == "Discrete(3)"


def test_wrapped_step_traces_reset_once_for_its_state_check():
  """Only the outermost step checks its state, not every wrapper layer, against the
  shapes of that env's own reset (one jax.eval_shape of reset where it never reset):
  on a Brax pipeline each reset trace costs about a second."""
  env, params = envs.make("gymnax/CartPole-v1")
  calls = []
  base = env.unwrapped if isinstance(env, envs.Wrapper) else env

  class Counting(type(base)):
    def _reset(self, key, params):
      calls.append(1)
      return super()._reset(key, params)

  base.__class__ = Counting
  stack = lambda: envs.NormalizeObservation(envs.EpisodeStats(envs.AutoReset(
      envs.VecEnv(env, 4), "pool")))
  venv = stack()
  _, s = venv.reset(jax.random.PRNGKey(0), params)
  calls.clear()
  jax.jit(venv.step).trace(jax.random.PRNGKey(1), s, jnp.zeros(4, jnp.int32), params)
  # The stack was reset: its state check has the shapes, and the only reset traced
  # is the pool's refill.
  assert len(calls) == 1, len(calls)
  # A stack never reset (its state from another one) traces its reset once for the
  # check (AutoReset's reset draws the first states alone: 1 base reset; the pool
  # starts spent), the refill 1 more. Every layer checking its own state traced 9.
  calls.clear()
  jax.jit(stack().step).trace(jax.random.PRNGKey(1), s, jnp.zeros(4, jnp.int32), params)
  assert len(calls) == 2, len(calls)
  # and a state of another batch size is still caught, at the outermost layer
  _, s8 = envs.NormalizeObservation(envs.EpisodeStats(envs.AutoReset(
      envs.VecEnv(env, 8), "pool"))).reset(jax.random.PRNGKey(0), params)
  with pytest.raises(ValueError, match="mismatched batch sizes"):
    venv.step(jax.random.PRNGKey(1), s8, jnp.zeros(4, jnp.int32), params)
