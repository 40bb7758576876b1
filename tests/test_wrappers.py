"""Wrappers: auto-reset, final observations, time limits, normalisation, actions."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs


def _rollout(env, params, actions_fn, steps, key=0):
  obs, s = env.reset(jax.random.PRNGKey(key), params)

  def f(carry, k):
    obs, s = carry
    out = env.step(k, s, actions_fn(k, obs), params)
    return (out.obs, out.state), out
  _, outs = jax.lax.scan(f, (obs, s), jax.random.split(jax.random.PRNGKey(key + 1), steps))
  return obs, outs


def test_auto_reset_draws_fresh_initial_states():
  # Garnet with a uniform initial distribution and a 1-step limit: every step
  # resets, and the new first states must vary (no cached first state).
  env, params = envs.make("tabular/garnet", num_states=50, max_steps=1)
  venv = envs.AutoReset(envs.VecEnv(env, 4))
  _, outs = jax.jit(lambda: _rollout(venv, params, lambda k, o: jnp.zeros(4, jnp.int32),
                                     50))()
  firsts = np.asarray(outs.obs)  # obs after each step = first obs of a new episode
  assert np.asarray(outs.truncated).all()
  assert len(np.unique(firsts[:, 0])) > 20


def test_pooled_resets_hand_out_every_fresh_draw_once():
  # CartPole's initial state is uniform in [-0.05, 0.05]^4: two equal first
  # observations would mean a state was reused. 8 envs, random actions, 400 steps:
  # ~100 episodes, so the pool of 8 is redrawn many times.
  env, params = envs.make("gymnax/CartPole-v1")
  venv = envs.AutoReset(envs.VecEnv(env, 8))
  policy = lambda k, o: jax.random.randint(k, (8,), 0, 2)
  obs0, outs = jax.jit(lambda: _rollout(venv, params, policy, 400))()
  done = np.asarray(outs.terminated | outs.truncated)
  firsts = np.asarray(outs.obs)[done]               # first obs of each new episode
  assert done.sum() > 60
  everything = np.concatenate([np.asarray(obs0), firsts])
  assert len(np.unique(everything, axis=0)) == len(everything)
  assert np.abs(firsts).max() <= 0.05
  # Continuing episodes are untouched: where no env finished, obs follows the step.
  np.testing.assert_array_equal(np.asarray(outs.info["final_obs"])[~done],
                                np.asarray(outs.obs)[~done])


def test_final_obs_at_episode_end_and_truncation_not_termination():
  # Deterministic lake, 2-step limit, always RIGHT: 0 -> 1 -> 2, truncated at 2.
  env, params = envs.make("tabular/frozen_lake", slippery=False, max_steps=2)
  venv = envs.AutoReset(env)
  _, outs = _rollout(venv, params, lambda k, o: jnp.int32(2), 6)
  np.testing.assert_array_equal(outs.truncated, [0, 1, 0, 1, 0, 1])
  assert not np.asarray(outs.terminated).any()
  np.testing.assert_array_equal(outs.info["final_obs"], [1, 2, 1, 2, 1, 2])
  np.testing.assert_array_equal(outs.obs, [1, 0, 1, 0, 1, 0])


def test_terminated_episode_reports_final_obs():
  env, params = envs.make("tabular/frozen_lake", slippery=False)
  venv = envs.AutoReset(env)
  acts = jnp.array([1, 1, 2, 1, 2, 2], jnp.int32)
  obs, s = venv.reset(jax.random.PRNGKey(0), params)
  for u in acts:
    out = venv.step(jax.random.PRNGKey(0), s, u, params)
    s = out.state
  assert bool(out.terminated) and int(out.info["final_obs"]) == 15 and int(out.obs) == 0


def test_time_limit_counts_steps():
  env, params = envs.make("tabular/chain", max_steps=4)
  _, outs = _rollout(env, params, lambda k, o: jnp.int32(0), 4)
  np.testing.assert_array_equal(outs.truncated, [0, 0, 0, 1])
  with pytest.raises(ValueError, match="max_steps must be >= 1"):
    envs.TimeLimit(env, 0)


def test_episode_stats():
  env, params = envs.make("tabular/chain", num_states=4, max_steps=5)
  venv = envs.EpisodeStats(envs.AutoReset(envs.VecEnv(env, 3)))
  _, outs = _rollout(venv, params, lambda k, o: jnp.zeros(3, jnp.int32), 12)
  done = np.asarray(outs.info["episode_done"])
  lengths = np.asarray(outs.info["episode_length"])[done]
  assert done.sum() == 6 and (lengths == 5).all()
  # LEFT from state 0 always pays 0.005 and stays: return 5 * 0.005.
  np.testing.assert_allclose(np.asarray(outs.info["episode_return"])[done], 0.025,
                             rtol=1e-5)


def test_normaliser_matches_numpy():
  env, params = envs.make("gymnax/CartPole-v1")
  venv = envs.NormalizeObservation(envs.AutoReset(envs.VecEnv(env, 8)))
  raw = envs.AutoReset(envs.VecEnv(env, 8))
  act = lambda k, o: jax.random.randint(k, (8,), 0, 2)
  obs0_raw, outs_raw = _rollout(raw, params, act, 40)
  _, s = venv.reset(jax.random.PRNGKey(0), params)
  _, outs = _rollout(venv, params, act, 40)
  data = np.concatenate([np.asarray(obs0_raw)[None], np.asarray(outs_raw.obs)]).reshape(-1, 4)
  stats = jax.tree.map(lambda x: x[-1], outs.state.stats)
  np.testing.assert_allclose(stats.mean, data.mean(0), rtol=1e-4, atol=1e-6)
  np.testing.assert_allclose(stats.var, data.var(0), rtol=1e-3, atol=1e-6)
  assert float(stats.count) == data.shape[0]
  # The last normalised observation uses the final statistics.
  z = (np.asarray(outs_raw.obs[-1]) - data.mean(0)) / np.sqrt(data.var(0) + 1e-8)
  np.testing.assert_allclose(outs.obs[-1], z, rtol=1e-3, atol=1e-3)


def test_update_stats_merges_batches_like_numpy():
  rng = np.random.default_rng(0)
  a, b = rng.normal(size=(10, 3)), rng.normal(3.0, 2.0, size=(25, 3))
  st = envs.update_stats(envs.update_stats(envs.wrappers.init_stats((3,)), a, 1), b, 1)
  both = np.concatenate([a, b])
  np.testing.assert_allclose(st.mean, both.mean(0), rtol=1e-5)
  np.testing.assert_allclose(st.var, both.var(0), rtol=1e-5)


def test_action_clip_and_rescale():
  env, params = envs.make("gymnax/MountainCarContinuous-v0")
  space = env.action_space(params)
  assert isinstance(space, envs.Box)
  clipped = envs.ClipAction(env)
  _, s = clipped.reset(jax.random.PRNGKey(0), params)
  a = clipped.step(jax.random.PRNGKey(0), s, jnp.array([5.0]), params)
  b = env.step(jax.random.PRNGKey(0), s, jnp.array([float(space.high[0])]), params)
  np.testing.assert_allclose(a.obs, b.obs)
  scaled = envs.RescaleAction(env, 0.0, 1.0)
  assert float(scaled.action_space(params).low[0]) == 0.0
  c = scaled.step(jax.random.PRNGKey(0), s, jnp.array([1.0]), params)
  np.testing.assert_allclose(c.obs, b.obs)
  with pytest.raises(ValueError, match="bounded Box"):
    envs.RescaleAction(envs.make("gymnax/CartPole-v1")[0])
