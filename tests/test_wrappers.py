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


def test_every_step_resets_take_each_envs_own_fresh_draw():
  # Mode "every_step" draws N initial states each step (the batched reset of
  # the step's second key) and a finished env takes its own: the first obs of
  # each new episode is exactly that draw, never a reused one; running episodes
  # follow the step. CartPole, 8 envs, random actions, 400 steps.
  env, params = envs.make("gymnax/CartPole-v1")
  inner = envs.VecEnv(env, 8)
  venv = envs.AutoReset(inner, "every_step")
  policy = lambda k, o: jax.random.randint(k, (8,), 0, 2)
  obs0, outs = jax.jit(lambda: _rollout(venv, params, policy, 400))()
  done = np.asarray(outs.terminated | outs.truncated)
  assert done.sum() > 60
  keys = jax.random.split(jax.random.PRNGKey(1), 400)
  drawn = jax.vmap(lambda k: inner.reset(jax.random.split(k)[1], params)[0])(keys)
  np.testing.assert_array_equal(np.asarray(outs.obs)[done], np.asarray(drawn)[done])
  np.testing.assert_array_equal(np.asarray(outs.info["final_obs"])[~done],
                                np.asarray(outs.obs)[~done])
  firsts = np.concatenate([np.asarray(obs0), np.asarray(outs.obs)[done]])
  assert len(np.unique(firsts, axis=0)) == len(firsts)
  # No branch in the step: it stays one straight-line program under vmap.
  jaxpr = jax.make_jaxpr(lambda k, s, a: venv.step(k, s, a, params))(
      jax.random.PRNGKey(0), venv.reset(jax.random.PRNGKey(0), params)[1],
      jnp.zeros(8, jnp.int32))
  assert "cond" not in str(jaxpr)
  with pytest.raises(ValueError, match="unknown AutoReset mode 'every'"):
    envs.AutoReset(inner, "every")


def test_every_step_unbatched_matches_the_episode_logic():
  # Unbatched, mode "every_step" ends and restarts episodes as the branching
  # default does (deterministic lake: the restart state is always 0).
  env, params = envs.make("tabular/frozen_lake", slippery=False, max_steps=2)
  _, outs = _rollout(envs.AutoReset(env, "every_step"), params, lambda k, o: jnp.int32(2), 6)
  np.testing.assert_array_equal(outs.truncated, [0, 1, 0, 1, 0, 1])
  np.testing.assert_array_equal(outs.info["final_obs"], [1, 2, 1, 2, 1, 2])
  np.testing.assert_array_equal(outs.obs, [1, 0, 1, 0, 1, 0])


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
  # Statistics start as SB3's/PureJaxRL's (mean 0, var 1 at weight 1e-4) and merge
  # every stepped batch, not the reset batch.
  env, params = envs.make("gymnax/CartPole-v1")
  venv = envs.NormalizeObservation(envs.AutoReset(envs.VecEnv(env, 8)))
  raw = envs.AutoReset(envs.VecEnv(env, 8))
  act = lambda k, o: jax.random.randint(k, (8,), 0, 2)
  _, outs_raw = _rollout(raw, params, act, 40)
  obs0, s = venv.reset(jax.random.PRNGKey(0), params)
  _, outs = _rollout(venv, params, act, 40)
  data = np.asarray(outs_raw.obs).reshape(-1, 4).astype(np.float64)
  n0 = envs.wrappers.PRIOR_COUNT
  n = data.shape[0] + n0
  mean = data.sum(0) / n
  var = (((data - mean) ** 2).sum(0) + n0 * (1.0 + mean ** 2)) / n
  stats = jax.tree.map(lambda x: x[-1], outs.state.stats)
  np.testing.assert_allclose(stats.mean, mean, rtol=1e-4, atol=1e-6)
  np.testing.assert_allclose(stats.var, var, rtol=1e-3, atol=1e-6)
  assert float(stats.count) == pytest.approx(n)
  # The reset observations are divided by the prior's unit variance only.
  raw0, _ = raw.reset(jax.random.PRNGKey(0), params)
  np.testing.assert_allclose(obs0, raw0, rtol=1e-5, atol=1e-6)
  # The last normalised observation uses the final statistics.
  z = (np.asarray(outs_raw.obs[-1]) - mean) / np.sqrt(var + 1e-8)
  np.testing.assert_allclose(outs.obs[-1], z, rtol=1e-3, atol=1e-3)


def test_update_stats_merges_batches_like_numpy():
  rng = np.random.default_rng(0)
  a, b = rng.normal(size=(10, 3)), rng.normal(3.0, 2.0, size=(25, 3))
  st = envs.update_stats(envs.update_stats(envs.wrappers.init_stats((3,), 0.0), a, 1), b, 1)
  both = np.concatenate([a, b])
  np.testing.assert_allclose(st.mean, both.mean(0), rtol=1e-5)
  np.testing.assert_allclose(st.var, both.var(0), rtol=1e-5)


def test_masked_update_stats_counts_only_live_samples():
  # 2 of 8 envs alive: the statistics are those of the 2 live rows only (the old
  # REINFORCE merged all 8, giving var 0.30 instead of 1.0), and a NaN in a dead
  # row does not leak in. An all-False mask changes nothing.
  rng = np.random.default_rng(1)
  x = rng.normal(size=(8, 3))
  x[5] = np.nan
  alive = np.zeros(8, bool)
  alive[[1, 6]] = True
  st = envs.update_stats(envs.wrappers.init_stats((3,), 0.0), jnp.asarray(x), 1,
                         mask=jnp.asarray(alive))
  np.testing.assert_allclose(st.mean, x[alive].mean(0), rtol=1e-5)
  np.testing.assert_allclose(st.var, x[alive].var(0), rtol=1e-4)
  assert float(st.count) == 2.0
  # Over a [T, N] batch with a mask, equal to numpy on the selected rows.
  y = rng.normal(size=(5, 4, 2))
  m = rng.random((5, 4)) < 0.5
  st2 = envs.update_stats(envs.wrappers.init_stats((2,), 0.0), jnp.asarray(y), 2,
                          mask=jnp.asarray(m))
  np.testing.assert_allclose(st2.var, y[m].var(0), rtol=1e-4)
  same = envs.update_stats(st, jnp.asarray(x), 1, mask=jnp.zeros(8, bool))
  for a, b in zip(same, st):
    np.testing.assert_array_equal(a, b)


def test_normalize_reward_matches_numpy():
  # R_t = gamma R_{t-1} + r_t per env (0 after an episode ends); rewards divided by
  # the running std of all R so far (SB3/Gymnasium's NormalizeReward).
  env, params = envs.make("gymnax/CartPole-v1")
  gamma = 0.9
  venv = envs.NormalizeReward(envs.AutoReset(envs.VecEnv(env, 4)), gamma=gamma)
  raw = envs.AutoReset(envs.VecEnv(env, 4))
  act = lambda k, o: jax.random.randint(k, (4,), 0, 2)
  _, outs = _rollout(venv, params, act, 60)
  _, outs_raw = _rollout(raw, params, act, 60)
  r = np.asarray(outs_raw.reward, np.float64)
  done = np.asarray(outs_raw.terminated | outs_raw.truncated)
  assert done.any()
  np.testing.assert_array_equal(outs.info["raw_reward"], outs_raw.reward)
  ret, seen = np.zeros(4), []
  n0 = envs.wrappers.PRIOR_COUNT
  for t in range(60):
    ret = gamma * ret + r[t]
    seen.extend(ret)
    arr = np.asarray(seen)
    n = arr.size + n0
    mean = arr.sum() / n
    var = (((arr - mean) ** 2).sum() + n0 * (1 + mean ** 2)) / n
    np.testing.assert_allclose(outs.reward[t], np.clip(r[t] / np.sqrt(var + 1e-8), -10, 10),
                               rtol=2e-4)
    ret = np.where(done[t], 0.0, ret)
  with pytest.raises(ValueError, match="gamma in \\[0, 1\\)"):
    envs.NormalizeReward(raw, gamma=1.0)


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


def test_action_repeat_sums_rewards_and_stops_at_the_episode_end():
  env, params = envs.make("gymnax/CartPole-v1")
  key = jax.random.PRNGKey(3)
  _, s0 = env.reset(key, params)
  a = jnp.int32(1)   # always push right: the pole falls within a few dozen steps
  manual, s = [], s0
  for i in range(60):
    out = env.step(jax.random.PRNGKey(i), s, a, params)
    manual.append(out)
    s = out.state
    if bool(out.terminated):
      break
  end = len(manual)            # the step (1-based) that terminates
  assert 5 < end < 60
  rep = envs.ActionRepeat(env, 3)
  # from the start: the first 3 steps, rewards summed
  out = jax.jit(rep.step)(jax.random.PRNGKey(0), s0, a, params)
  np.testing.assert_allclose(out.obs, manual[2].obs, rtol=1e-5, atol=1e-6)
  assert float(out.reward) == 3.0 and not bool(out.terminated)
  # from two steps before the end: stops at the ending step, reward 2, not 3
  out = rep.step(jax.random.PRNGKey(0), manual[end - 3].state, a, params)
  assert bool(out.terminated) and float(out.reward) == 2.0
  np.testing.assert_allclose(out.obs, manual[end - 1].obs, rtol=1e-5, atol=1e-6)
  # batched, under the usual wrappers: each env its own stopping point
  venv = envs.VecEnv(rep, 2)
  states = jax.tree.map(lambda x, y: jnp.stack([x, y]), s0, manual[end - 3].state)
  out = venv.step(jax.random.PRNGKey(0), states, jnp.ones(2, jnp.int32), params)
  np.testing.assert_array_equal(out.reward, [3.0, 2.0])
  np.testing.assert_array_equal(out.terminated, [False, True])
  with pytest.raises(ValueError, match="action_repeat must be >= 1"):
    envs.ActionRepeat(env, 0)
  with pytest.raises(TypeError, match="action_repeat must be an integer"):
    envs.ActionRepeat(env, "2")


def test_brax_action_repeat_counts_its_episode_in_inner_steps():
  env, params = envs.make("brax/reacher", backend="spring", action_repeat=4)
  assert envs.wrappers.episode_limit(env, params) == 250   # 1000 inner steps / 4
  base, _ = envs.make("brax/reacher", backend="spring")
  # jitted: Brax's reset and step run eagerly dispatch every primitive alone
  _, s = jax.jit(base.reset)(jax.random.PRNGKey(0), params)
  _, sr = jax.jit(env.reset)(jax.random.PRNGKey(0), params)
  a = jnp.array([0.5, -0.3], jnp.float32)
  total, inner = 0.0, s
  base_step = jax.jit(base.step)
  for _ in range(4):
    o = base_step(jax.random.PRNGKey(1), inner, a, params)
    total, inner = total + float(o.reward), o.state
  out = jax.jit(env.step)(jax.random.PRNGKey(1), sr, a, params)
  np.testing.assert_allclose(float(out.reward), total, rtol=1e-5)
  np.testing.assert_allclose(out.obs, o.obs, rtol=1e-5, atol=1e-6)
  with pytest.raises(ValueError, match="action_repeat must be >= 1"):
    envs.make("brax/reacher", backend="spring", action_repeat=0)


def test_mask_observation_shows_only_the_kept_entries():
  env, params = envs.make("gymnax/CartPole-v1")
  masked, mparams = envs.make("gymnax/CartPole-v1-masked")   # x and theta, no velocities
  assert masked.observation_space(mparams).shape == (2,)
  np.testing.assert_array_equal(masked.observation_space(mparams).high,
                                env.observation_space(params).high[[0, 2]])
  key = jax.random.PRNGKey(0)
  obs, state = env.reset(key, params)
  mobs, mstate = masked.reset(key, mparams)
  np.testing.assert_array_equal(mobs, obs[jnp.array([0, 2])])
  for t in range(3):   # the same dynamics, rewards and ends: only the observation differs
    k = jax.random.PRNGKey(t + 1)
    out, mout = env.step(k, state, 1, params), masked.step(k, mstate, 1, mparams)
    np.testing.assert_array_equal(mout.obs, out.obs[jnp.array([0, 2])])
    assert (float(mout.reward), bool(mout.terminated)) == (float(out.reward),
                                                           bool(out.terminated))
    state, mstate = out.state, mout.state
  # behind an auto-reset of N envs, the final observation is the masked one too
  venv = envs.learner_env(envs.MaskObservation(env, (0, 2)), 3)
  o, s = venv.reset(key, params)
  out = venv.step(key, s, jnp.ones(3, jnp.int32), params)
  assert o.shape == out.obs.shape == out.info["final_obs"].shape == (3, 2)
  assert "gymnax/Pendulum-v1-masked" in envs.names("gymnax")
  assert "brax/inverted_pendulum-masked" in envs.names("brax")
  pend, pparams = envs.make("gymnax/Pendulum-v1-masked")
  assert pend.observation_space(pparams).shape == (2,)
  # its space is the kept entries' bounds (CartPole's are arrays); behind observation
  # normalisation, which reads that space, it resets
  space, full = masked.observation_space(mparams), env.observation_space(params)
  np.testing.assert_array_equal(space.high, np.asarray(full.high)[[0, 2]])
  norm = envs.NormalizeObservation(envs.learner_env(envs.MaskObservation(env, (0, 2)), 3))
  assert norm.reset(key, params)[0].shape == (3, 2)


def test_mask_observation_refuses_bad_indices():
  env, _ = envs.make("gymnax/CartPole-v1")
  with pytest.raises(ValueError, match=r"keep must be distinct indices in \[0, 4\)"):
    envs.MaskObservation(env, (0, 4))
  with pytest.raises(ValueError, match="keep must be distinct indices"):
    envs.MaskObservation(env, (1, 1))
  with pytest.raises(TypeError, match="keep must be a list of observation indices"):
    envs.MaskObservation(env, 2)
  tab, _ = envs.make("tabular/frozen_lake")
  with pytest.raises(ValueError, match="needs a 1-D Box observation space"):
    envs.MaskObservation(tab, (0,))
