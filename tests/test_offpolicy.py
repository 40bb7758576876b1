"""SAC and TD3 (jaxrl.deep.sac, .td3, .offpolicy): the squashed log-probability, the
targets by hand, the temperature's direction, the delayed updates, the replay's
transitions at episode ends, bad settings, learning on Pendulum and sweeps."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
import jaxrl
from jaxrl.deep import networks as nets
from jaxrl.deep import offpolicy, replay, sac, td3, tuned

SPEC = offpolicy.BoxSpec(2, np.array([-1.0, -2.0], np.float32), np.array([1.0, 2.0], np.float32))
TINY = dict(total_steps=600, learning_starts=200, batch_size=32, hidden=[16],
            num_evals=2, eval_episodes=2)


def _batch(key, n=8, obs_dim=3, terminated=None):
  k1, k2, k3, k4 = jax.random.split(key, 4)
  term = jnp.zeros(n, bool) if terminated is None else jnp.asarray(terminated)
  return offpolicy.Transition(jax.random.normal(k1, (n, obs_dim)),
                              jax.random.uniform(k2, (n, 2), minval=-1, maxval=1),
                              jax.random.normal(k3, (n,)),
                              jax.random.normal(k4, (n, obs_dim)), term)


# ------------------------------------------------------------------ squashed Gaussian
def test_squashed_log_prob_is_the_change_of_variables():
  mean = jnp.array([0.3, -1.2, 2.0])
  log_std = jnp.array([-0.5, 0.2, 0.7])
  u = jnp.array([0.9, -2.5, 4.0])
  got = nets.squashed_log_prob(mean, log_std, u)
  # log N(u) - log |det d tanh(u) / du|, the Jacobian taken by autodiff (diagonal)
  jac = np.asarray(jax.jacobian(jnp.tanh)(u[:2]), np.float64)
  m, s, x = (np.asarray(v, np.float64) for v in (mean, log_std, u))
  gauss = -0.5 * ((x - m) / np.exp(s)) ** 2 - s - 0.5 * np.log(2 * np.pi)
  np.testing.assert_allclose(
      nets.squashed_log_prob(mean[:2], log_std[:2], u[:2]),
      gauss[:2].sum() - np.log(abs(np.linalg.det(jac))), rtol=1e-5)
  # in float64 where float32's 1 - tanh(u)^2 loses digits (u = 4: 1.3e-3)
  np.testing.assert_allclose(got, gauss.sum() - np.log(1 - np.tanh(x) ** 2).sum(),
                             rtol=1e-6)
  # the density of a = tanh(u) integrates to 1 over (-1, 1) (1-D, midpoint rule in u)
  grid = jnp.linspace(-12.0, 12.0, 200_001)
  a = jnp.tanh(grid)
  dens = jnp.exp(jax.vmap(lambda x: nets.squashed_log_prob(mean[:1], log_std[:1],
                                                           x[None]))(grid))
  np.testing.assert_allclose(float(jnp.sum(dens[:-1] * jnp.diff(a))), 1.0, atol=2e-3)
  # far in the tail the Jacobian term stays finite (no log(0))
  assert np.isfinite(float(nets.squashed_log_prob(mean[:1], log_std[:1], jnp.array([40.0]))))


def test_squashed_samples_lie_in_the_box_with_their_log_prob():
  mean, log_std = jnp.zeros((1000, 2)), jnp.full((1000, 2), 1.5)
  a, logp = nets.squashed_gaussian_sample(jax.random.PRNGKey(0), mean, log_std)
  assert float(jnp.abs(a).max()) <= 1.0 and logp.shape == (1000,)
  assert np.isfinite(np.asarray(logp)).all()


def test_actions_map_onto_the_env_bounds():
  np.testing.assert_allclose(offpolicy.to_env(SPEC, jnp.array([[-1.0, 1.0], [0.0, 0.5]])),
                             [[-1.0, 2.0], [0.0, 1.0]])


# ------------------------------------------------------------------ SAC by hand
def _sac(hp=None, **config):
  config = sac.Config(**{"hidden": (8,), **config})
  hp = hp or sac.HParams(gamma=0.9, reward_scale=2.0, init_alpha=0.5)
  agent = sac.make_agent(config, SPEC)
  learner = agent.init(jax.random.PRNGKey(1), jnp.zeros((4, 3)), 2, hp)
  return config, hp, agent, learner


def test_sac_target_masks_terminations_and_takes_the_smaller_twin():
  config, hp, _, learner = _sac()
  actor, critic = sac.networks(config, 2)
  # make the target critic differ from the online one, and its twins from each other
  learner = learner._replace(target_critic=jax.tree.map(lambda x: x + 0.3,
                                                        learner.target_critic))
  batch = _batch(jax.random.PRNGKey(2), terminated=[True, False] * 4)
  key = jax.random.PRNGKey(3)
  y = sac.critic_target(critic, actor, learner, batch, key, hp)
  mean, log_std = actor.apply(learner.actor, batch.next_obs)
  u2, logp2 = nets.squashed_gaussian_sample(key, mean, log_std)
  q2 = np.asarray(critic.apply(learner.target_critic, batch.next_obs, u2))
  assert not np.allclose(q2[:, 0], q2[:, 1])
  soft = q2.min(axis=1) - 0.5 * np.asarray(logp2)
  want = 2.0 * np.asarray(batch.reward) + 0.9 * np.where(batch.terminated, 0.0, soft)
  np.testing.assert_allclose(y, want, rtol=1e-5, atol=1e-6)
  np.testing.assert_allclose(np.asarray(y)[::2], 2.0 * np.asarray(batch.reward)[::2])


@pytest.mark.parametrize("per_dim,direction", [(-1.0, -1), (5.0, +1)])
def test_the_temperature_moves_towards_the_target_entropy(per_dim, direction):
  # the fresh policy's entropy (std ~0.22 per dimension, squashed) lies between the
  # two targets: far above -|A| (alpha falls), far below +5|A| (alpha rises)
  config, _, agent, learner = _sac()
  hp = sac.HParams(target_entropy_per_dim=per_dim, lr=1e-2)
  new, loss, stats = agent.update(learner, _batch(jax.random.PRNGKey(4)),
                                  jax.random.PRNGKey(5), hp, 0)
  assert np.sign(float(new.log_alpha - learner.log_alpha)) == direction
  assert np.isfinite(float(loss)) and float(stats["alpha"]) == pytest.approx(0.5)
  # the targets move by tau towards the stepped critic
  moved = jax.tree.map(lambda t, c, o: np.allclose(t, o + hp.tau * (c - o), atol=1e-6),
                       new.target_critic, new.critic, learner.target_critic)
  assert all(jax.tree.leaves(moved))
  # autotune off: alpha stays where it started
  config_fixed, _, agent_fixed, learner_fixed = _sac(autotune=False)
  fixed, _, _ = agent_fixed.update(learner_fixed, _batch(jax.random.PRNGKey(4)),
                                   jax.random.PRNGKey(5), hp, 0)
  assert float(fixed.log_alpha) == float(learner_fixed.log_alpha)


# ------------------------------------------------------------------ TD3 by hand
def _td3(**hp):
  config = td3.Config(hidden=(8,))
  hp = td3.HParams(**{"gamma": 0.9, **hp})
  agent = td3.make_agent(config, SPEC)
  return config, hp, agent, agent.init(jax.random.PRNGKey(1), jnp.zeros((4, 3)), 2, hp)


def test_td3_target_smoothing_is_clipped_and_terminations_masked():
  config, hp, _, learner = _td3(policy_noise=5.0, noise_clip=0.0)
  actor = nets.DeterministicActor(2, (8,))
  critic = nets.TwinQ((8,))
  batch = _batch(jax.random.PRNGKey(2), terminated=[False, True] * 4)
  y = td3.critic_target(critic, actor, learner, batch, jax.random.PRNGKey(3), hp)
  mu = actor.apply(learner.target_actor, batch.next_obs)   # noise clipped to 0
  q2 = np.asarray(critic.apply(learner.target_critic, batch.next_obs, mu)).min(axis=1)
  want = np.asarray(batch.reward) + 0.9 * np.where(batch.terminated, 0.0, q2)
  np.testing.assert_allclose(y, want, rtol=1e-5, atol=1e-6)


def test_td3_steps_the_actor_and_targets_every_policy_delay_steps():
  config, hp, agent, learner = _td3()
  batch = _batch(jax.random.PRNGKey(2))
  first, _, s1 = agent.update(learner, batch, jax.random.PRNGKey(3), hp, 0)   # step 0
  second, _, s2 = agent.update(first, batch, jax.random.PRNGKey(4), hp, 1)   # step 1
  differs = lambda a, b: any(not np.allclose(x, y) for x, y in
                             zip(jax.tree.leaves(a), jax.tree.leaves(b)))
  assert differs(first.actor, learner.actor) and differs(first.target_actor,
                                                         learner.target_actor)
  assert not differs(second.actor, first.actor)           # delayed: no actor step
  assert not differs(second.target_critic, first.target_critic)
  assert differs(second.critic, first.critic)              # the critic steps every time
  # the actor's loss is policy_delay x its value on its steps, 0 on the others
  mu = nets.DeterministicActor(2, (8,)).apply(learner.actor, batch.obs)
  q1 = nets.TwinQ((8,)).apply(first.critic, batch.obs, mu)[..., 0]
  np.testing.assert_allclose(s1["actor_loss"], -2 * np.mean(q1), rtol=1e-5)
  assert float(s2["actor_loss"]) == 0.0
  # the step index decides, not a counter in the learner
  third, _, _ = agent.update(second, batch, jax.random.PRNGKey(5), hp, 4)
  assert differs(third.actor, second.actor)


def test_sac_actor_every_steps_the_actor_and_temperature_on_its_steps_only():
  config, hp, agent, learner = _sac(actor_every=3)
  _, _, every, _ = _sac()
  batch = _batch(jax.random.PRNGKey(2))
  key = jax.random.PRNGKey(3)
  on, _, s_on = agent.update(learner, batch, key, hp, 6)
  off, _, s_off = agent.update(learner, batch, key, hp, 7)
  ref, _, s_ref = every.update(learner, batch, key, hp, 7)
  same = lambda a, b: all(np.allclose(x, y) for x, y in
                          zip(jax.tree.leaves(a), jax.tree.leaves(b)))
  # on a multiple of 3: the same step as actor_every=1, its actor stats x 3
  assert same(on, ref)
  np.testing.assert_allclose(s_on["actor_loss"], 3 * s_ref["actor_loss"], rtol=1e-5)
  np.testing.assert_allclose(s_on["entropy"], 3 * s_ref["entropy"], rtol=1e-5)
  # off it: the critic and its target step as before, the actor and alpha do not
  assert same(off.critic, ref.critic) and same(off.target_critic, ref.target_critic)
  assert same(off.actor, learner.actor) and same(off.actor_opt, learner.actor_opt)
  assert float(off.log_alpha) == float(learner.log_alpha)
  assert not same(ref.actor, learner.actor)
  assert float(s_off["actor_loss"]) == 0.0 and float(s_off["entropy"]) == 0.0
  with pytest.raises(ValueError, match="actor_every"):
    jaxrl.train("sac", "gymnax/Pendulum-v1", actor_every=0, **TINY)


@pytest.mark.parametrize("starts,n,every,ups", [(0, 1, 1, 1), (200, 1, 1, 2),
                                                (200, 16, 1, 8), (5000, 16, 3, 4),
                                                (7, 2, 2, 1), (30, 4, 5, 3)])
def test_updates_before_counts_the_loops_gradient_steps(starts, n, every, ups):
  config = td3.Config(learning_starts=starts, num_envs=n, train_every=every,
                      updates_per_step=ups)
  done = 0
  for i in range(400):
    assert int(offpolicy.updates_before(config, i)) == done, i
    assert int(offpolicy.updates_before(config, jnp.int32(i))) == done, i
    # the loop's own rule for a round of updates at step i
    if (i + 1) * n >= starts and i % every == 0:
      done += ups


def test_updates_before_matches_the_runs_counter():
  env, params = envs.make("gymnax/Pendulum-v1")
  config = sac.Config(**{**TINY, "hidden": (8,), "num_envs": 2, "train_every": 3,
                         "updates_per_step": 2, "actor_every": 2})
  program = sac.make_program(config, env, params)
  state, metrics = jax.jit(program.train)(jax.random.PRNGKey(0),
                                          jaxrl.algorithms.as_leaves(sac.HParams()))
  iters = offpolicy.ceil_div(config.total_steps, config.num_envs * config.num_evals)
  for c, updates in enumerate(np.asarray(metrics["updates"])):
    assert updates == int(offpolicy.updates_before(config, (c + 1) * iters)) > 0


def _conds(jaxpr) -> list[bool]:
  """For every `cond` in jaxpr (nested), whether a branch holds a matrix product."""
  def has_dot(j):
    return any(e.primitive.name == "dot_general" or
               any(has_dot(sub) for sub in jax.core.jaxprs_in_params(e.params))
               for e in j.eqns)
  found = []
  for eqn in jaxpr.eqns:
    if eqn.primitive.name == "cond":
      found.append(any(has_dot(b.jaxpr) for b in eqn.params["branches"]))
    for sub in jax.core.jaxprs_in_params(eqn.params):
      found += _conds(sub)
  return found


def _vmapped_chunk_conds(module, config, env_name):
  env, params = envs.make(env_name)
  program = module.make_program(config, env, params)
  hp = jaxrl.algorithms.as_leaves(module.HParams())
  hps = jax.tree.map(lambda x: jnp.stack([x, x]), hp)
  states = jax.vmap(program.init)(jax.random.split(jax.random.PRNGKey(0), 2), hps)
  chunk = jax.vmap(program.chunk, in_axes=(0, 0, None))     # as the sweep runs it
  return _conds(jax.make_jaxpr(chunk)(states, hps, jnp.int32(0)).jaxpr)


def test_gradient_steps_and_delays_stay_branches_under_vmap():
  # The sweep vmaps a chunk over batched states. A cond whose predicate reads the
  # state (a step counter) becomes a select there, which runs both branches: the
  # warm-up's gradient steps and the delayed actor's, every time. On the loop index
  # it stays a cond. Counted: the conds whose branches hold a matrix product.
  from jaxrl.deep import dqn
  small = {**TINY, "hidden": (8,)}
  sac1 = _vmapped_chunk_conds(sac, sac.Config(**small), "gymnax/Pendulum-v1")
  sac2 = _vmapped_chunk_conds(sac, sac.Config(**small, actor_every=2), "gymnax/Pendulum-v1")
  delayed = _vmapped_chunk_conds(td3, td3.Config(**small), "gymnax/Pendulum-v1")
  assert sum(sac1) == 1            # learn or skip (the warm-up)
  assert sum(sac2) == 2 and sum(delayed) == 2     # and the actor's step
  config = dqn.Config(total_steps=400, learning_starts=100, batch_size=8, hidden=(8,),
                      num_evals=2, eval_episodes=1, buffer_size=400)
  q = _vmapped_chunk_conds(dqn, config, "gymnax/CartPole-v1")
  assert sum(q) == 1 and len(q) >= 2      # learn or skip, and the target's sync


# ------------------------------------------------------------------ the loop
def test_replay_holds_final_observations_at_time_limits():
  # Pendulum never terminates; its 200-step limit truncates. The stored next_obs of a
  # cut step is the episode's last observation, not the next episode's first, and
  # is not marked terminated (so it bootstraps).
  env, params = envs.make("gymnax/Pendulum-v1")
  config = sac.Config(total_steps=420, num_envs=1, learning_starts=420 - 1, hidden=(8,),
                      num_evals=1, eval_episodes=1, batch_size=8)
  program = sac.make_program(config, env, params)
  hp = jaxrl.algorithms.as_leaves(sac.HParams())
  state = program.init(jax.random.PRNGKey(0), hp)
  state, _ = jax.jit(program.chunk)(state, hp, jnp.int32(0))
  data = replay.data(state.buffer)
  assert int(replay.size(state.buffer)) == 420 and not np.asarray(data.terminated).any()
  same = np.all(np.isclose(data.next_obs[:-1], data.obs[1:]), axis=1)
  assert not same[199] and not same[399] and same[:199].all() and same[200:399].all()
  # the stored actions are the policy's [-1, 1] ones
  assert float(np.abs(data.action).max()) <= 1.0


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_bad_settings_are_refused_before_tracing(algo):
  with pytest.raises(ValueError, match="tau"):
    jaxrl.train(algo, "gymnax/Pendulum-v1", tau=0.0, **TINY)
  with pytest.raises(ValueError, match="tau"):
    jaxrl.train(algo, "gymnax/Pendulum-v1", tau=1.5, **TINY)
  with pytest.raises(ValueError, match="batch_size=64 exceeds buffer_size=32"):
    jaxrl.train(algo, "gymnax/Pendulum-v1", **{**TINY, "batch_size": 64},
                buffer_size=32)
  with pytest.raises(ValueError, match="continuous"):
    jaxrl.train(algo, "gymnax/CartPole-v1", **TINY)
  with pytest.raises(ValueError, match="learning_starts"):
    jaxrl.train(algo, "gymnax/Pendulum-v1", **{**TINY, "learning_starts": 600})
  with pytest.raises(ValueError, match="unknown setting"):
    jaxrl.train(algo, "gymnax/Pendulum-v1", tua=0.1, **TINY)
  with pytest.raises(ValueError, match="gamma"):
    jaxrl.train(algo, "gymnax/Pendulum-v1", gamma=1.5, **TINY)


def test_td3_noise_and_sac_temperature_are_checked():
  with pytest.raises(ValueError, match="policy_noise"):
    jaxrl.train("td3", "gymnax/Pendulum-v1", policy_noise=-0.1, **TINY)
  with pytest.raises(ValueError, match="init_alpha"):
    jaxrl.train("sac", "gymnax/Pendulum-v1", init_alpha=0.0, **TINY)
  with pytest.raises(ValueError, match="policy_delay"):
    jaxrl.train("td3", "gymnax/Pendulum-v1", policy_delay=0, **TINY)


def test_the_buffer_holds_no_more_than_the_run_steps():
  assert offpolicy.capacity(sac.Config(total_steps=20_000, num_envs=4)) == 20_000
  assert offpolicy.capacity(sac.Config(total_steps=10**8, buffer_size=1000)) == 1000
  assert offpolicy.capacity(sac.Config(total_steps=100, batch_size=256, num_evals=1)) == 256


def test_the_replay_buffer_is_circular_and_samples_only_filled_slots():
  buf = replay.init({"x": jnp.float32(0), "i": jnp.int32(0)}, 5)
  assert replay.capacity(buf) == 5 and int(replay.size(buf)) == 0
  buf = replay.add(buf, {"x": jnp.arange(3.0), "i": jnp.arange(3)})
  draws = lambda b, seed: np.asarray(jax.vmap(lambda k: replay.sample(b, k, 5)["i"])(
      jax.random.split(jax.random.PRNGKey(seed), 64))).ravel()   # batch <= capacity
  got = {"i": draws(buf, 0)}
  assert int(replay.size(buf)) == 3 and set(np.asarray(got["i"]).tolist()) <= {0, 1, 2}
  buf = replay.add(buf, {"x": jnp.arange(3.0, 7.0), "i": jnp.arange(3, 7)})
  assert int(replay.size(buf)) == 5       # 7 written, the oldest two overwritten
  np.testing.assert_array_equal(replay.data(buf)["i"], [5, 6, 2, 3, 4])
  assert set(draws(buf, 1).tolist()) == {2, 3, 4, 5, 6}
  # vmapped over runs: each run its own buffer
  many = jax.vmap(lambda k: replay.add(replay.init({"v": jnp.float32(0)}, 4),
                                       {"v": jax.random.normal(k, (2,))}))(
      jax.random.split(jax.random.PRNGKey(2), 3))
  assert replay.data(jax.tree.map(lambda x: x[1], many))["v"].shape == (4,)


# ------------------------------------------------------------------ learning
@pytest.mark.optimized
@pytest.mark.parametrize("algo,steps", [("sac", 8_000), ("td3", 8_000)])
def test_learns_pendulum_on_a_small_budget(algo, steps):
  # Random actions score about -1200 to -1500; the defaults (64x64, 1k-step warm-up)
  # swing Pendulum up within a few thousand steps (measured 2026-12-13: SAC -113 ..
  # -449 over 5 seeds at 4k steps, -111 .. -162 at 20k).
  res = jaxrl.train(algo, "gymnax/Pendulum-v1", seed=0, total_steps=steps, num_evals=4)
  assert res.diverged_at is None
  assert float(np.ravel(res.evaluate(10))[0]) > -400.0
  assert res.policy(np.zeros(3, np.float32)).shape == (1,)


def test_a_sweep_over_lr_and_tau_equals_the_separate_runs():
  space = {"lr": [1e-3, 3e-3], "tau": [0.005, 0.05]}
  res = jaxrl.sweep("sac", "gymnax/Pendulum-v1", space, seeds=1, progress=False,
                    compile_cache=None, **TINY)
  for i, cfg in enumerate(res.plan.configs):
    t = jaxrl.train("sac", "gymnax/Pendulum-v1", seed=0, **cfg, **TINY)
    np.testing.assert_allclose(res.metrics["eval_return"][i, 0], t.metrics["eval_return"],
                               rtol=1e-5)
    np.testing.assert_allclose(res.metrics["critic_loss"][i, 0], t.metrics["critic_loss"],
                               rtol=1e-4)


def test_the_sweeps_memory_estimate_counts_the_replay_buffer():
  # What a sweep batches by (execute.build's memory_bytes) grows with the buffers of
  # its runs: 4 runs x 20,000 more slots x 33 bytes (obs 3 + action 1 + reward 1 +
  # next_obs 3 floats and a flag) per transition.
  from jaxrl.sweeps import execute
  env, params = envs.make("gymnax/Pendulum-v1")
  mesh = execute.make_mesh(jax.devices()[:1])
  hp = jaxrl.algorithms.as_leaves(sac.HParams())
  sizes = {}
  for buffer_size in (1_000, 21_000):
    config = sac.Config(total_steps=40_000, buffer_size=buffer_size, hidden=(8,),
                        num_evals=1, eval_episodes=1)
    exe = execute.build(sac.make_program(config, env, params), hp, mesh, 4)
    sizes[buffer_size] = exe.memory_bytes
  assert sizes[21_000] - sizes[1_000] >= 4 * 20_000 * 33


def test_td3_brax_defaults_are_per_robot():
  own = tuned._table("td3")["env"]["brax/halfcheetah"]
  cheetah = td3.defaults("brax/halfcheetah")
  assert cheetah == {k: tuple(v) if isinstance(v, list) else v for k, v in own.items()
                     if k not in ("source", "figure")}
  assert cheetah["lr"] == 1e-3 and cheetah["hidden"] == (128, 128)
  assert td3.defaults("brax/hopper") == {}          # not tuned: the class defaults
  assert td3.defaults("gymnax/Pendulum-v1")["total_steps"] == 30_000
  fields = set(td3.Config.__dataclass_fields__) | set(td3.HParams.__dataclass_fields__)
  for env in tuned._table("td3")["env"]:
    assert set(td3.defaults(env)) <= fields, env
  td3.defaults("brax/halfcheetah")["lr"] = 1.0        # a copy
  assert td3.defaults("brax/halfcheetah")["lr"] == 1e-3


def test_sac_brax_defaults_are_per_robot_over_the_family_set():
  from benchmarks import robots
  family = sac.defaults("brax/inverted_pendulum")   # no entry: the family
  assert family["hidden"] == (64, 64) and family["num_envs"] == 16
  cheetah = sac.defaults("brax/halfcheetah")
  assert {k: cheetah[k] for k in family if k not in ("hidden", "lr", "total_steps")} \
      == {k: v for k, v in family.items() if k not in ("hidden", "lr", "total_steps")}
  assert cheetah["hidden"] == (128, 128) and cheetah["lr"] == 2e-3
  hopper = sac.defaults("brax/hopper")    # keeps the wider, slower-lr set
  assert hopper["hidden"] == (256, 256) and hopper["lr"] == family["lr"]
  assert hopper["normalize_obs"] is True and hopper["num_evals"] == 20
  assert hopper["n_step"] == 5 and cheetah.get("n_step", 1) == 1   # tuned per robot
  fields = set(sac.Config.__dataclass_fields__) | set(sac.HParams.__dataclass_fields__)
  for env in tuned._table("sac")["env"]:
    assert set(sac.defaults(env)) <= fields, env
    assert env.startswith("gymnax/") or env[len("brax/"):] in robots.SAC_RUNGS, env
    assert tuned.provenance("sac", env), env
  # a copy: changing it does not change the next call's
  sac.defaults("brax/halfcheetah")["hidden"] = (1,)
  assert sac.defaults("brax/halfcheetah")["hidden"] == (128, 128)


def test_the_critic_layer_norm_normalises_each_hidden_layer():
  # LayerNorm after each hidden activation (Brax's MLP order): a critic with it has
  # one scale and bias per hidden layer per twin; its Q values still train.
  critic = nets.TwinQ((8, 8), "relu", layer_norm=True)
  x, u = jnp.ones((5, 3)), jnp.zeros((5, 1))
  p = critic.init(jax.random.PRNGKey(0), x, u)
  layers = p["params"]["q"]
  norms = [k for k in layers if k.startswith("LayerNorm")]
  assert len(norms) == 2 and layers[norms[0]]["scale"].shape == (2, 8)
  assert critic.apply(p, x, u).shape == (5, 2)
  plain = nets.TwinQ((8, 8), "relu").init(jax.random.PRNGKey(0), x, u)
  assert not [k for k in plain["params"]["q"] if k.startswith("LayerNorm")]
  res = jaxrl.train("sac", "gymnax/Pendulum-v1", total_steps=600, learning_starts=200,
                    batch_size=32, hidden=(16, 16), num_evals=2, eval_episodes=1,
                    critic_layer_norm=True)
  assert np.isfinite(res.metrics["eval_return"]).all()
  assert "LayerNorm" in str(jax.tree_util.tree_structure(res.state.learner.critic))
  # TD3 builds the same critic from its own setting
  for on in (True, False):
    agent = td3.make_agent(td3.Config(hidden=(8, 8), critic_layer_norm=on),
                           offpolicy.BoxSpec(1, np.array([-2.0]), np.array([2.0])))
    learner = agent.init(jax.random.PRNGKey(0), jnp.ones((2, 3)), 1, td3.HParams())
    assert ("LayerNorm" in str(jax.tree_util.tree_structure(learner.critic))) == on


# ------------------------------------------------------------------ n-step returns
def test_n_step_return_stops_at_the_first_episode_end():
  from jaxrl.deep import losses
  r = jnp.array([1.0, 2.0, 4.0])
  none, g = jnp.zeros(3, bool), 0.5
  ret, disc, last, term = losses.n_step_return(r, none, none, g)
  assert (float(ret), float(disc), int(last), bool(term)) == (1 + 1 + 1, 0.125, 2, False)
  # a termination at step 1: two rewards, and no bootstrap
  ended = jnp.array([False, True, False])
  ret, disc, last, term = losses.n_step_return(r, ended, ended, g)
  assert (float(ret), float(disc), int(last), bool(term)) == (2.0, 0.25, 1, True)
  # a time-limit cut at step 0 (done, not terminated): one reward, bootstrapped
  cut = jnp.array([True, False, False])
  ret, disc, last, term = losses.n_step_return(r, none, cut, g)
  assert (float(ret), float(disc), int(last), bool(term)) == (1.0, 0.5, 0, False)


def test_n_step_transitions_are_the_one_step_ones_summed_and_cut_at_time_limits():
  # The warm-up's uniform actions draw the same keys whatever n_step is, so a
  # 3-step run stores the 1-step run's steps summed: R_j = r_j + g r_j+1 + g^2 r_j+2,
  # next_obs x'_j+2, discount g^3; cut where Pendulum's 200-step limit ends an
  # episode inside the window (j = 198: two steps, j = 199: one), never across it.
  env, params = envs.make("gymnax/Pendulum-v1")
  g = 0.9

  def buffer(n):
    config = sac.Config(total_steps=420, num_envs=1, learning_starts=420 - 1,
                        hidden=(8,), num_evals=1, eval_episodes=1, batch_size=8,
                        n_step=n)
    program = sac.make_program(config, env, params)
    hp = jaxrl.algorithms.as_leaves(sac.HParams(gamma=g))
    state = program.init(jax.random.PRNGKey(0), hp)
    state, _ = jax.jit(program.chunk)(state, hp, jnp.int32(0))
    return state.buffer
  one, three = buffer(1), buffer(3)
  assert int(replay.size(one)) == 420 and int(replay.size(three)) == 418
  a, b = replay.data(one), replay.data(three)
  r = np.asarray(a.reward, np.float64)
  # The two programs compile apart, so the same actions step Pendulum to states that
  # agree to float32 rounding, drifting to ~1e-4 over an episode: compared to 1e-3.
  close = lambda x, y: np.testing.assert_allclose(x, y, rtol=1e-3, atol=1e-3)
  for j in (0, 100, 197, 200, 417):
    close(b.reward[j], r[j] + g * r[j + 1] + g * g * r[j + 2])
    close(b.next_obs[j], a.next_obs[j + 2])
    np.testing.assert_allclose(b.discount[j], g ** 3, rtol=1e-6)
  close(b.reward[198], r[198] + g * r[199])
  close(b.next_obs[198], a.next_obs[199])     # the episode's final observation
  np.testing.assert_allclose([b.discount[198], b.discount[199]], [g ** 2, g], rtol=1e-6)
  close(b.reward[199], r[199])
  close(b.obs[:418], a.obs[:418])
  np.testing.assert_allclose(b.action[:418], a.action[:418])
  assert not np.asarray(b.terminated).any()
  with pytest.raises(ValueError, match="n_step"):
    jaxrl.train("sac", "gymnax/Pendulum-v1", n_step=0, **TINY)
