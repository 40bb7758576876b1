"""Stochastic acting, `res.policy(obs, deterministic=False, key=...)`, and custom
networks (`network=`, a factory of a flax module, as Brax's network_factory)."""

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
import jaxrl
from jaxrl.runtime import compiled
from jaxrl.deep import policy as pol

TINY_PPO = dict(total_steps=16, num_envs=2, num_steps=8, num_minibatches=1,
                update_epochs=1, num_evals=1, eval_episodes=0)


class PriorNet(nn.Module):
  """An actor-critic of one's own: logits = a learned vector that starts at
  log(0.2, 0.8) plus a zero-initialised linear term; a linear value."""
  action_dim: int
  discrete: bool

  @nn.compact
  def __call__(self, obs):
    prior = self.param("prior", lambda k, s: jnp.log(jnp.array([0.2, 0.8])), (2,))
    logits = nn.Dense(self.action_dim, kernel_init=nn.initializers.zeros)(obs) + prior
    return logits, nn.Dense(1)(obs)[..., 0]


@pytest.fixture(scope="module")
def custom_ppo():
  return jaxrl.train("ppo", "gymnax/CartPole-v1", network=PriorNet, **TINY_PPO)


def _observations(env_name: str, n: int) -> np.ndarray:
  env, params = envs.make(env_name)
  keys = jax.random.split(jax.random.PRNGKey(3), n)
  # jitted: an eager vmap dispatches (and compiles) every primitive of reset alone
  return np.asarray(jax.jit(jax.vmap(lambda k: env.reset(k, params)[0]))(keys))


def test_discrete_draws_follow_the_softmax(custom_ppo):
  res = custom_ppo
  x = _observations("gymnax/CartPole-v1", 3)                       # [3, 4]
  logits = pol.make_network(pol.policy_spec(res.env, res.env_params), res.config).apply(
      res.params, jnp.asarray(x))[0]
  probs = np.asarray(jax.nn.softmax(logits))                       # [3, 2], ~(0.2, 0.8)
  assert np.all(np.abs(probs[:, 1] - 0.8) < 0.05)
  n = 8_000
  a = res.policy(np.repeat(x, n, axis=0), deterministic=False, key=jax.random.PRNGKey(0))
  freq = np.stack([np.bincount(a[i * n:(i + 1) * n], minlength=2) / n for i in range(3)])
  # binomial std at p = 0.8, n = 8000: 0.0045; 5 sigma
  np.testing.assert_allclose(freq, probs, atol=0.023)
  again = res.policy(x, deterministic=False, key=jax.random.PRNGKey(0))
  np.testing.assert_array_equal(again, res.policy(x, deterministic=False,
                                                  key=jax.random.PRNGKey(0)))
  np.testing.assert_array_equal(res.policy(x), np.argmax(probs, axis=-1))


def test_gaussian_draws_have_the_policy_mean_and_std():
  res = jaxrl.train("ppo", "gymnax/Pendulum-v1", log_std_init=-1.5, **TINY_PPO)
  x = _observations("gymnax/Pendulum-v1", 1)                       # [1, 3]
  net = pol.make_network(pol.policy_spec(res.env, res.env_params), res.config)
  mean, log_std = (np.asarray(v)[0, 0] for v in net.apply(res.params, jnp.asarray(x))[0])
  # Pendulum's torque bounds are [-2, 2]: the env action is 2 u for u in [-1, 1],
  # u ~ N(mean, exp(log_std)^2), std ~ 0.22: clipping at |u| = 1 is > 3.5 sigma away.
  n = 20_000
  a = res.policy(np.repeat(x, n, axis=0), deterministic=False,
                 key=jax.random.key(1))[:, 0]
  std = 2 * np.exp(log_std)
  assert abs(a.mean() - 2 * mean) < 5 * std / np.sqrt(n)
  assert abs(a.std() - std) < 5 * std / np.sqrt(2 * n)
  np.testing.assert_allclose(res.policy(x)[0, 0], 2 * np.clip(mean, -1, 1), atol=1e-6)


def test_epsilon_greedy_draws_per_seed_and_clear_errors():
  res = jaxrl.train("q_learning", "tabular/frozen_lake", num_seeds=2, total_steps=2_000,
                    num_envs=4, num_evals=1, eval_episodes=1, epsilon=0.5)
  n = 8_000
  a = res.policy(np.zeros(n, np.int32), deterministic=False, key=jax.random.PRNGKey(2))
  assert a.shape == (2, n)                        # a leading seed axis
  for s in range(2):
    probs = np.asarray(jaxrl.epsilon_greedy_probs(jnp.asarray(res.q[s, 0]), 0.5))
    np.testing.assert_allclose(np.bincount(a[s], minlength=4) / n, probs, atol=0.025)
  assert not np.array_equal(a[0], a[1])           # the key is split over seeds
  with pytest.raises(ValueError, match="draws actions at random: pass key="):
    res.policy(np.zeros(3, np.int32), deterministic=False)
  with pytest.raises(ValueError, match="key is for policy"):
    res.policy(np.zeros(3, np.int32), key=jax.random.PRNGKey(0))
  with pytest.raises(TypeError, match="key must be one PRNG key"):
    res.policy(np.zeros(3, np.int32), deterministic=False, key=7)
  with pytest.raises(TypeError, match="deterministic must be True or False"):
    res.policy(np.zeros(3, np.int32), deterministic="no")


def test_custom_network_is_used_and_keys_compiled_programs(custom_ppo):
  res = custom_ppo
  assert "prior" in res.params["params"]
  # Same factory, other traced hyperparameters: the kept program runs again.
  traces = compiled.traces("train")
  jaxrl.train("ppo", "gymnax/CartPole-v1", network=PriorNet, lr=1e-3, **TINY_PPO)
  assert compiled.traces("train") == traces
  # Factories key programs by identity: another factory is another program.
  other = lambda action_dim, discrete: PriorNet(action_dim, discrete)
  assert compiled.fingerprint(res.config) != compiled.fingerprint(
      jaxrl.ALGORITHMS["ppo"].config_cls(network=other, **{
          k: getattr(res.config, k) for k in TINY_PPO}))


@pytest.mark.parametrize("algo, network, error, match", [
    ("ppo", "mlp", TypeError, "network must be a factory"),
    ("ppo", lambda a, d: 3, TypeError, "must return a flax.linen.Module"),
    ("ppo", lambda a, d: nn.Dense(a), ValueError, "a policy-gradient learner needs"),
    ("dqn", lambda a: PriorNet(a, True), ValueError, "DQN needs Q values"),
    ("dqn", lambda a, b: nn.Dense(a), TypeError, r"network\(num_actions\) failed"),
])
def test_bad_networks_are_refused_before_anything_compiles(algo, network, error, match):
  before = compiled.info()["misses"]
  with pytest.raises(error, match=match):
    jaxrl.train(algo, "gymnax/CartPole-v1", network=network)
  assert compiled.info()["misses"] == before


def test_dqn_takes_a_custom_q_network():
  from jaxrl.functional import make_train

  class Q(nn.Module):
    num_actions: int

    @nn.compact
    def __call__(self, obs):
      return nn.Dense(self.num_actions, name="mine")(obs)

  fns = make_train("dqn", "gymnax/CartPole-v1", network=Q)
  state = jax.eval_shape(fns.init, jax.random.PRNGKey(0), fns.hparams)
  assert state.learner.params["params"]["mine"]["kernel"].shape == (4, 2)


def test_sweeps_refuse_a_network():
  with pytest.raises(ValueError, match="not for sweeps"):
    jaxrl.sweep("ppo", "gymnax/CartPole-v1", None, network=PriorNet)


# ---------------------------------------------------------- SAC and TD3: (actor, critic)
class BiasActor(nn.Module):
  """A Gaussian actor of one's own (SAC): a linear mean, a learned log std vector."""
  action_dim: int

  @nn.compact
  def __call__(self, obs):
    mean = nn.Dense(self.action_dim, name="mean")(obs)
    log_std = self.param("log_std", nn.initializers.constant(-1.0), (self.action_dim,))
    return mean, jnp.broadcast_to(log_std, mean.shape)


class TanhActor(nn.Module):
  """A deterministic actor of one's own (TD3)."""
  action_dim: int

  @nn.compact
  def __call__(self, obs):
    return jnp.tanh(nn.Dense(self.action_dim, name="mu")(obs))


class TwinLinearQ(nn.Module):
  """Two linear Q heads on [obs, action]: [B, 2]."""

  @nn.compact
  def __call__(self, obs, action):
    return nn.Dense(2, name="twin")(jnp.concatenate([obs, action], axis=-1))


class OneQ(nn.Module):
  """One Q head: not the twin pair SAC and TD3 take the minimum of."""

  @nn.compact
  def __call__(self, obs, action):
    return nn.Dense(1)(jnp.concatenate([obs, action], axis=-1))


OFF = dict(total_steps=600, learning_starts=200, batch_size=32, num_evals=2,
           eval_episodes=1)


def test_sac_trains_with_its_own_actor_and_critic():
  res = jaxrl.train("sac", "gymnax/Pendulum-v1", **OFF,
                    network=lambda d: (BiasActor(d), TwinLinearQ()))
  learner = res.params
  assert learner.actor["params"]["mean"]["kernel"].shape == (3, 1)
  assert learner.actor["params"]["log_std"].shape == (1,)
  assert learner.critic["params"]["twin"]["kernel"].shape == (4, 2)
  assert np.isfinite(res.metrics["eval_return"][-1])
  # the policy acts with the same actor: tanh of its mean, on Pendulum's [-2, 2]
  x = _observations("gymnax/Pendulum-v1", 2)
  mean = BiasActor(1).apply(learner.actor, jnp.asarray(x))[0]
  np.testing.assert_allclose(res.policy(x), 2 * np.tanh(np.asarray(mean)), atol=1e-5)


def test_td3_builds_its_own_actor_and_critic():
  from jaxrl.functional import make_train
  fns = make_train("td3", "gymnax/Pendulum-v1", **OFF,
                   network=lambda d: (TanhActor(d), TwinLinearQ()))
  state = jax.eval_shape(fns.init, jax.random.PRNGKey(0), fns.hparams)
  assert state.learner.actor["params"]["mu"]["kernel"].shape == (3, 1)
  assert state.learner.target_critic["params"]["twin"]["kernel"].shape == (4, 2)


@pytest.mark.parametrize("algo, network, error, match", [
    ("sac", lambda d: BiasActor(d), TypeError, r"must return \(actor, critic\)"),
    ("sac", lambda d, e: (BiasActor(d), TwinLinearQ()), TypeError,
     r"network\(action_dim\) failed"),
    ("sac", lambda d: (TanhActor(d), TwinLinearQ()), ValueError,
     "SAC needs the pre-tanh Gaussian's"),
    ("td3", lambda d: (TanhActor(d), OneQ()), ValueError, "TD3 needs twin Q values"),
    ("td3", "mlp", TypeError, "network must be a factory"),
])
def test_bad_actor_critic_pairs_are_refused_before_anything_compiles(algo, network, error,
                                                                      match):
  before = compiled.info()["misses"]
  with pytest.raises(error, match=match):
    jaxrl.train(algo, "gymnax/Pendulum-v1", network=network)
  assert compiled.info()["misses"] == before
