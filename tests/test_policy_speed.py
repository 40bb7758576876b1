"""Acting after training: TrainResult.policy and .evaluate trace once, then dispatch.

No timings here (a shared CI machine makes them noise): the jitted functions'
Python traces are counted instead (`jaxrl.runtime.compiled.traces`), and JAX's backend
compiles through its monitoring events. A trace per call was the bug: 61-132 ms
per `policy(obs)`.
"""

import collections
import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax._src import dispatch

from jaxrl import algorithms
from jaxrl.runtime import compiled
from jaxrl.result import TrainResult

_events = collections.Counter()
jax.monitoring.register_event_duration_secs_listener(
    lambda event, duration, **kw: _events.update([event]))


def compiles() -> int:
  return _events[dispatch.BACKEND_COMPILE_EVENT]


@functools.lru_cache(maxsize=None)
def _initial(algo: str, env_name: str) -> TrainResult:
  spec = algorithms.ALGORITHMS[algo]
  name, env, params = algorithms.resolve_env(env_name, None)
  config, hp = algorithms.split_settings(spec, spec.defaults(name))
  init = spec.make_program(config, env, params).init
  state = jax.jit(init)(jax.random.PRNGKey(0), algorithms.as_leaves(hp))
  return TrainResult(algo, name, config, hp, state, {}, 1, env, params, spec)


def initial_result(algo: str, env_name: str, num_seeds: int = 1) -> TrainResult:
  """A fresh TrainResult holding the learner's initial state (no training: only
  `init` is compiled, once per module), built as `jaxrl.sweep` builds its results
  (no env key); with num_seeds > 1 the state repeated along a seed axis."""
  res = _initial(algo, env_name)
  state = res.state if num_seeds == 1 else jax.tree.map(
      lambda x: jnp.stack([x] * num_seeds), res.state)
  return dataclasses.replace(res, state=state, num_seeds=num_seeds)


def observations(env_name: str, n: int) -> list:
  if env_name.startswith("tabular/"):
    return [np.int32(i % 6) for i in range(n)]
  dim = {"gymnax/CartPole-v1": 4, "gymnax/Pendulum-v1": 3}[env_name]
  return [np.linspace(-0.1, 0.1, dim, dtype=np.float32) * (i % 7) for i in range(n)]


# One per policy implementation: online.make_policy (Q-learning and SARSA),
# common.make_policy (PPO, A2C, REINFORCE; discrete and Box), dqn.make_policy.
LEARNERS = [("q_learning", "tabular/chain"), ("ppo", "gymnax/CartPole-v1"),
            ("dqn", "gymnax/CartPole-v1"), ("a2c", "gymnax/Pendulum-v1")]


@pytest.mark.parametrize("algo,env_name", LEARNERS)
def test_policy_traces_once_then_each_call_is_one_dispatch(algo, env_name):
  compiled.clear()
  res = initial_result(algo, env_name)
  reference = res.spec.make_policy(res.config, res.env, res.env_params)
  obs = observations(env_name, 40)
  actions = [res.policy(o) for o in obs]
  assert compiled.traces("policy") == 1
  n = compiles()
  actions += [res.policy(o) for o in obs]
  assert compiled.traces("policy") == 1 and compiles() == n
  # A batch is one call, traced once for its shape, and acts like single calls.
  batch = np.stack(obs[:7])
  for _ in range(10):
    batched = res.policy(batch)
  assert compiled.traces("policy") == 2
  np.testing.assert_array_equal(batched, np.stack(actions[:7]))
  np.testing.assert_array_equal(batched, jax.jit(reference)(res.state, batch))
  # Another result of the same static setting shares the program.
  twin = initial_result(algo, env_name)
  n = compiles()
  twin.policy(obs[0])
  assert compiled.traces("policy") == 2 and compiles() == n


def test_a_multi_seed_policy_traces_once_and_keeps_the_seed_axis():
  compiled.clear()
  res = initial_result("ppo", "gymnax/CartPole-v1", num_seeds=2)
  obs = observations("gymnax/CartPole-v1", 20)
  out = [res.policy(o) for o in obs]
  assert out[0].shape == (2,) and compiled.traces("policy") == 1
  assert res.policy(np.stack(obs[:3])).shape == (2, 3)


def test_policy_input_is_still_checked():
  res = initial_result("q_learning", "tabular/chain")
  with pytest.raises(ValueError, match=r"state indices in \[0, 6\)"):
    res.policy(np.int32(6))
  with pytest.raises(ValueError, match=r"have shape \(4,\), got \(3,\)"):
    initial_result("dqn", "gymnax/CartPole-v1").policy(np.zeros(3, np.float32))


def test_evaluate_compiles_once_per_episode_count():
  compiled.clear()
  res = initial_result("q_learning", "tabular/chain")
  first = res.evaluate(6)
  assert compiled.traces("evaluate") == 1
  n = compiles()
  assert res.evaluate(6) == first                 # same seed, same episodes
  res.evaluate(6, seed=3)
  assert compiled.traces("evaluate") == 1 and compiles() == n
  res.evaluate(9)                                  # a new shape: a new program
  assert compiled.traces("evaluate") == 2
  with pytest.raises(ValueError, match="episodes must be >= 1"):
    res.evaluate(0)
  with pytest.raises(TypeError, match="seed must be an integer"):
    res.evaluate(6, seed="a")


def test_evaluate_on_a_box_action_space():
  # The policy is built outside the trace: Box bounds stay concrete.
  res = initial_result("a2c", "gymnax/Pendulum-v1")
  ret = res.evaluate(2)
  assert ret.shape == () and np.isfinite(ret) and ret < 0


def test_a_replaced_result_does_not_reuse_the_old_policy():
  res = initial_result("q_learning", "tabular/chain")
  res.policy(np.int32(0))
  q = np.zeros_like(np.asarray(res.state.q))
  q[:, 1] = 1.0                                  # action 1 everywhere
  other = dataclasses.replace(res, state=res.state._replace(q=q), num_seeds=1)
  np.testing.assert_array_equal(other.policy(np.arange(6)), np.ones(6))
  two = dataclasses.replace(other, state=jax.tree.map(lambda x: jnp.stack([x, x]),
                                                      other.state), num_seeds=2)
  assert two.policy(np.int32(3)).shape == (2,)
