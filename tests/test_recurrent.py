"""Recurrent policies (core "gru" / "lstm" for PPO, A2C and REINFORCE): the core's
reset at episode starts, the loss's replay equal to the rollout, the carry in
policy / evaluate / export."""

import functools
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
import jaxrl
from jaxrl import algorithms
from jaxrl.deep import common
from jaxrl.deep import networks as nets
from jaxrl.deep import policy as pol
from jaxrl.deep import rollout as ro

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = dict(total_steps=512, num_envs=4, num_steps=16, num_minibatches=2,
            update_epochs=1, num_evals=2, eval_episodes=2, core_size=8, hidden=(16,))


@functools.lru_cache(maxsize=None)     # one compile per core for the tests below
def _rollout(core: str, env_name: str = "gymnax/CartPole-v1", steps: int = 64):
  """A freshly initialised recurrent PPO and two rollouts, one after the other (the
  second's segments start mid-episode, from the cores the first left): (ac, state
  before the first, first rollout, state before the second, second rollout)."""
  spec = jaxrl.ALGORITHMS["ppo"]
  config, hp = algorithms.split_settings(spec, {**TINY, "core": core, "num_steps": steps})
  env, params = envs.make(env_name)
  ac = ro.make_actor_critic(env, params, config)
  state = common.init_actor_critic(ac, common.optimizer(hp, step=False, eps=1e-5),
                                   jax.random.PRNGKey(0), hp)
  roll = jax.jit(lambda s: common.rollout(ac, s, steps))
  carry, traj = roll(state)
  state2 = state._replace(obs=carry.obs, env_state=carry.env_state, key=carry.key,
                          core=carry.core, first=carry.first)
  return ac, state, traj, state2, roll(state2)[1]


def _same(a, b, core: str) -> None:
  """The rollout's and the replay's figures agree to float32 rounding, not bit for
  bit: the replay runs the torso and heads (and a GRU's input projections) on all
  T x B steps at once, the rollout on N envs a step, and XLA:CPU's matmuls round by
  shape (measured: at most 6e-8 apart)."""
  del core
  np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=2e-7)


@pytest.mark.parametrize("core", ["gru", "lstm"])
def test_the_core_restarts_exactly_where_an_episode_starts(core):
  ac, state, traj, _, _ = _rollout(core)
  done = np.asarray(traj.terminated | traj.truncated)
  first = np.asarray(traj.first)
  assert first[0].all()                              # the first observation of each env
  np.testing.assert_array_equal(first[1:], done[:-1])   # after every end, and only there
  assert done.any() and not first[1:].all()
  # Each step's core: from zeros on a first observation, else from the previous step's.
  zero = nets.initial_core(core, 8, (4,))
  prev = jax.tree.map(lambda z, c: jnp.concatenate([z[None], c[:-1]]), zero, traj.core)
  # step by step, each on the rollout's [N] batch (as the rollout applied it)
  step = jax.jit(lambda c, o, f: jax.lax.map(
      lambda x: ac.net.apply(state.params, *x)[0], (c, o, f)))
  again = step(prev, traj.obs, traj.first)
  for a, b in zip(jax.tree.leaves(again), jax.tree.leaves(traj.core)):
    _same(a, b, core)
  fresh = step(jax.tree.map(jnp.ones_like, prev), traj.obs, traj.first)  # garbage in
  for a, b in zip(jax.tree.leaves(fresh), jax.tree.leaves(traj.core)):
    _same(np.asarray(a)[first], np.asarray(b)[first], core)


@pytest.mark.parametrize("core", ["gru", "lstm"])
def test_the_loss_replays_the_rollouts_hidden_states(core):
  ac, _, _, state, traj = _rollout(core)     # the second rollout: mid-episode starts
  mid = ~np.asarray(traj.first[0])           # envs whose segment continues an episode
  assert mid.any()
  replay = jax.jit(lambda c0: ro.replay(ac, state.params, c0, traj.obs, traj.first))
  pi, v = replay(state.core)                 # from the core the rollout started with
  logp = pol.log_prob(ac.spec, pi, traj.action)
  _same(v, traj.value, core)
  _same(logp, traj.log_prob, core)
  _, v0 = replay(nets.initial_core(core, 8, (4,)))   # from zeros: not the rollout's
  assert not np.allclose(np.asarray(v0)[0, mid], np.asarray(traj.value)[0, mid])
  # V(x'_t), from the core after step t, is step t+1's value where t did not end
  # its episode (x'_t = x_{t+1} then)
  nv = np.asarray(jax.jit(lambda: ro.next_values(ac, state.params, traj))())
  going = ~np.asarray(traj.terminated | traj.truncated)[:-1]
  np.testing.assert_allclose(nv[:-1][going], np.asarray(traj.value)[1:][going],
                             rtol=1e-5, atol=1e-6)


@pytest.fixture(scope="module")
def gru_ppo():
  return jaxrl.train("ppo", "gymnax/CartPole-v1-masked", core="gru", **TINY)


def test_recurrent_ppo_trains_evaluates_and_acts_with_a_carry(gru_ppo):
  res = gru_ppo
  assert res.recurrent and res.state.core.shape == (4, 8)
  assert np.isfinite(res.metrics["eval_return"]).all()
  env, params = envs.make("gymnax/CartPole-v1-masked")
  obs = np.stack([np.asarray(env.reset(jax.random.PRNGKey(i), params)[0]) for i in range(3)])
  a, carry = res.policy(obs)                       # first observations
  assert a.shape == (3,) and carry[0].shape == (3, 8) and not carry[1].any()
  a2, _ = res.policy(obs, carry=carry)             # the same obs, later in the episode
  seq = np.stack([obs, obs])                       # [T=2, B=3]
  np.testing.assert_array_equal(res.policy_episode(seq), np.stack([a, a2]))
  assert np.isfinite(res.evaluate(2))
  with pytest.raises(ValueError, match="carry must be"):
    res.policy(obs, carry=res.initial_carry((2,)))
  ff = jaxrl.train("ppo", "gymnax/CartPole-v1", **{k: v for k, v in TINY.items()
                                                    if k != "core_size"})
  with pytest.raises(ValueError, match="carry is for a recurrent policy"):
    ff.policy(obs, carry=carry)


@pytest.mark.parametrize("algo", ["a2c", "reinforce"])
def test_a2c_and_reinforce_train_with_a_core(algo):
  kw = {k: v for k, v in TINY.items() if k not in ("num_minibatches", "update_epochs")}
  res = jaxrl.train(algo, "gymnax/CartPole-v1-masked", core="lstm", **kw)
  assert res.recurrent and len(res.state.core) == 2          # LSTM: (c, h)
  assert np.isfinite(res.metrics["loss"]).all()


def test_bad_cores_are_refused_before_anything_compiles():
  with pytest.raises(ValueError, match="unknown core 'rnn'"):
    jaxrl.train("ppo", "gymnax/CartPole-v1", core="rnn")
  with pytest.raises(ValueError, match="core_size"):
    jaxrl.train("ppo", "gymnax/CartPole-v1", core="gru", core_size=0)
  with pytest.raises(ValueError, match="must divide num_envs"):
    jaxrl.train("ppo", "gymnax/CartPole-v1", core="gru", num_envs=4, num_minibatches=8,
                num_steps=16)


def test_an_exported_recurrent_policy_acts_as_the_result_over_an_episode(gru_ppo,
                                                                         tmp_path):
  res = gru_ppo
  env, params = envs.make("gymnax/CartPole-v1-masked")
  obs, s = env.reset(jax.random.PRNGKey(5), params)
  seq = [np.asarray(obs)]
  for t in range(20):      # an episode's observations under some actions
    out = env.step(jax.random.PRNGKey(t), s, t % 2, params)
    s = out.state
    seq.append(np.asarray(out.obs))
  seq = np.stack(seq)
  want = res.policy_episode(seq)
  path = res.export(str(tmp_path / "gru.jaxpolicy"))
  np.save(tmp_path / "seq.npy", seq)
  exporter = os.path.join(ROOT, "jaxrl", "policy_io", "export.py")
  code = (f"import importlib.util, numpy as np\n"
          f"spec = importlib.util.spec_from_file_location('x', {exporter!r})\n"
          "m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m)\n"
          f"p = m.load_policy({path!r}); seq = np.load({str(tmp_path / 'seq.npy')!r})\n"
          "carry, out = None, []\n"
          "for o in seq:\n"
          "  a, carry = p(o, carry)\n"
          "  out.append(int(a))\n"
          "print(out, p.recurrent)\n")
  got = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       check=True).stdout
  assert got.strip() == f"{[int(a) for a in want]} {{'core': 'gru', 'core_size': 8}}"


def test_the_grus_hand_written_backward_pass_is_autodiffs():
  # The replay's GRU (input projections batched, one recurrent matmul a step, a
  # custom backward whose loop carries only dh) against flax's GRUCell stepped in a
  # plain scan and differentiated by JAX: the same outputs and gradients (params,
  # inputs, initial state), resets included.
  import flax.linen as nn
  T, B, D, H = 7, 3, 5, 6
  ks = jax.random.split(jax.random.PRNGKey(3), 5)
  cell = nn.GRUCell(H)
  params = cell.init(ks[0], jnp.zeros((B, H)), jnp.zeros((B, D)))["params"]
  x = jax.random.normal(ks[1], (T, B, D))
  h0 = jax.random.normal(ks[2], (B, H))
  first = jax.random.bernoulli(ks[3], 0.25, (T, B))
  w = jax.random.normal(ks[4], (T, B, H))

  def reference(params, x, h0):
    def step(h, xs):
      xt, f = xs
      h = jnp.where(f[:, None], 0.0, h)
      return cell.apply({"params": params}, h, xt)
    return jax.lax.scan(step, h0, (x, first))[1]

  fused = lambda params, x, h0: ro._gru_replay(params, h0, x, first)
  loss = lambda f: lambda *a: (f(*a) * w).sum()
  np.testing.assert_allclose(fused(params, x, h0), reference(params, x, h0),
                             rtol=1e-5, atol=1e-6)
  got = jax.grad(loss(fused), argnums=(0, 1, 2))(params, x, h0)
  want = jax.grad(loss(reference), argnums=(0, 1, 2))(params, x, h0)
  for g, r in zip(jax.tree.leaves(got), jax.tree.leaves(want)):
    np.testing.assert_allclose(g, r, rtol=1e-4, atol=1e-5)
  assert jax.tree.structure(got) == jax.tree.structure(want)


@pytest.mark.optimized
def test_the_masked_cartpole_defaults_learn_what_no_feed_forward_policy_can():
  # Without velocities a feed-forward policy balances ~44 steps (the memory suite: 5
  # seeds, 1M steps, 42-46). PPO's tuned default for the masked env (RL Zoo's
  # CartPoleNoVel set with a GRU 64) passes 300 on every seed within 60k steps
  # (measured seeds 0-1: best points 500 and 500); the same settings without the
  # core stay under 100.
  kw = dict(seed=0, num_seeds=2, total_steps=60_000)
  rnn = jaxrl.train("ppo", "gymnax/CartPole-v1-masked", **kw)
  assert rnn.recurrent
  assert (np.asarray(rnn.metrics["eval_return"]).max(axis=1) >= 300).all()
  ff = jaxrl.train("ppo", "gymnax/CartPole-v1-masked", core="none", hidden=(64, 64),
                   head_hidden=(), **kw)
  assert not ff.recurrent
  assert (np.asarray(ff.metrics["eval_return"]).max(axis=1) < 100).all()
