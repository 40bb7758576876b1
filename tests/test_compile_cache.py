"""jaxrl.runtime.compiled: one trace and one compile per static setting, in process.

Traces are counted by `compiled.traces` (Python calls of the jitted function) and
compiles by JAX's own monitoring event for every backend compile.
"""

import collections

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax._src import dispatch

import envs
import jaxrl
from jaxrl.runtime import compiled

_events = collections.Counter()


def _count_event(event, duration, **kwargs):
  del duration, kwargs
  _events[event] += 1


jax.monitoring.register_event_duration_secs_listener(_count_event)


def compiles() -> int:
  """Backend compiles in this process so far (every jitted program, eager ops too)."""
  return _events[dispatch.BACKEND_COMPILE_EVENT]


@pytest.fixture
def fresh_cache():
  size = compiled.size()
  compiled.clear()
  yield
  compiled.set_size(size)
  compiled.clear()


# ------------------------------------------------------------------ keys
def test_fingerprints_compare_values_and_fall_back_to_identity():
  fp = compiled.fingerprint
  assert fp({"a": [1, 2.0], "b": "x"}) == fp({"b": "x", "a": [1, 2.0]})
  assert fp((1,)) != fp((1.0,)) != fp((True,))       # types count
  assert fp(float("nan")) == fp(float("nan")) and fp(0.0) != fp(-0.0)
  assert fp(np.arange(3, dtype=np.float32)) == fp(jnp.arange(3.0))
  assert fp(np.arange(3.0)) != fp(np.arange(3.0) + 1e-7)   # contents, not shape
  assert fp(np.arange(3.0)) != fp(np.arange(3.0).astype(np.float32))
  f = lambda x: x
  g = lambda x: x
  assert fp(f) == fp(f) and fp(f) != fp(g)            # functions by identity
  rng1, rng2 = np.random.default_rng(0), np.random.default_rng(0)
  assert fp(rng1) != fp(rng2)                         # C-level state: identity
  hash(fp({"layout": ["S.", ".G"], "arr": np.ones((2, 2))}))


def test_envs_are_keyed_by_value_and_differ_where_they_behave_differently():
  fp = compiled.fingerprint
  a, _ = envs.make("tabular/chain")
  b, _ = envs.make("tabular/chain")
  c, _ = envs.make("tabular/chain", max_steps=7)
  d, _ = envs.make("tabular/chain", observation="onehot")
  assert fp(a) == fp(b) and hash(fp(a)) == hash(fp(b))
  assert fp(a) != fp(c) and fp(a) != fp(d)
  # The per-object cache Environment fills while stepping does not change the key.
  key = jax.random.PRNGKey(0)
  _, s = a.reset(key, a.default_params())
  a.step(key, s, jnp.int32(0), a.default_params())
  assert fp(a) == fp(b)
  g1, p1 = envs.make("gymnax/CartPole-v1")
  g2, p2 = envs.make("gymnax/CartPole-v1")
  assert fp(g1) == fp(g2) and fp(p1) == fp(p2)
  assert fp(p1) != fp(p1.replace(gravity=9.0))


def test_params_split_into_traced_arrays_and_static_scalars():
  _, mdp = envs.make("tabular/chain")
  split = compiled.split_params(mdp)
  traced = {np.shape(x) for x in split.traced}
  assert (6, 2, 6) in traced and (6, 2) in traced       # P, R are arguments
  assert () not in traced                               # gamma (0-d) is static
  other = compiled.split_params(mdp.replace(R=mdp.R * 2))
  assert split.key() == other.key()                     # one program for both
  assert compiled.split_params(mdp.replace(gamma=jnp.float32(0.5))).key() != split.key()
  assert compiled.split_params(mdp.replace(R=mdp.R[:, :1])).key() != split.key()


# ------------------------------------------------------------------ programs
def _scaled(params):
  return lambda x: x * params["scale"] + params["table"].sum()


def test_array_params_are_arguments_scalars_are_part_of_the_key(fresh_cache):
  p = {"scale": 2.0, "table": np.arange(3.0)}
  f = compiled.Bound("t", "k", _scaled, p)
  assert float(f(1.0)) == 2.0 + 3.0
  # New table values, same shape: the same program, the new values used.
  g = compiled.Bound("t", "k", _scaled, {"scale": 2.0, "table": np.arange(3.0) + 1})
  assert float(g(1.0)) == 2.0 + 6.0 and compiled.traces("t") == 1
  # A new scalar is a new program (it is closed over).
  h = compiled.Bound("t", "k", _scaled, {"scale": 5.0, "table": np.arange(3.0)})
  assert float(h(1.0)) == 5.0 + 3.0 and compiled.traces("t") == 2
  assert float(f(2.0)) == 4.0 + 3.0 and compiled.traces("t") == 2
  assert compiled.info()["hits"] == 1 and compiled.info()["misses"] == 2


def _reads_on_host(params):
  n = int(np.asarray(params["table"]).sum())   # fails on a tracer
  return lambda x: x + n


def test_a_program_that_reads_params_on_the_host_closes_over_their_values(fresh_cache):
  f = compiled.Bound("h", "k", _reads_on_host, {"table": np.array([1.0, 2.0])})
  assert float(f(0.0)) == 3.0
  g = compiled.Bound("h", "k", _reads_on_host, {"table": np.array([1.0, 4.0])})
  assert float(g(0.0)) == 5.0                  # not the other table's program
  n = compiled.traces("h")
  assert float(compiled.Bound("h", "k", _reads_on_host,
                              {"table": np.array([1.0, 2.0])})(1.0)) == 4.0
  assert compiled.traces("h") == n             # kept, keyed by the contents


def test_a_program_that_fails_raises_its_own_error(fresh_cache):
  def bad(params):
    del params
    return lambda x: jnp.ones(3) + jnp.ones(4)
  with pytest.raises(TypeError, match="add got incompatible shapes"):
    compiled.Bound("bad", "k", bad, {"table": np.ones(2)})(0.0)


def test_the_cache_is_bounded_lru_and_can_be_cleared(fresh_cache):
  compiled.set_size(2)
  p = {"scale": 1.0, "table": np.ones(1)}
  for k in ("a", "b", "a", "c"):                # c evicts b, the least recent
    compiled.Bound("lru", k, _scaled, p)(0.0)
  assert compiled.info()["programs"] == 2 and compiled.traces("lru") == 3
  compiled.Bound("lru", "a", _scaled, p)(0.0)
  assert compiled.traces("lru") == 3
  compiled.Bound("lru", "b", _scaled, p)(0.0)
  assert compiled.traces("lru") == 4
  compiled.set_size(0)                          # off: every call builds anew
  assert compiled.info()["programs"] == 0
  compiled.Bound("lru", "a", _scaled, p)(0.0)
  assert compiled.traces("lru") == 5
  compiled.clear()
  assert compiled.info() == {"size": 0, "programs": 0, "hits": 0, "misses": 0,
                             "traces": {}}


def test_cache_size_settings_are_validated():
  assert compiled.size_from_env(None) == compiled.DEFAULT_SIZE
  assert compiled.size_from_env(" 7 ") == 7 and compiled.size_from_env("0") == 0
  with pytest.raises(ValueError, match="JAXRL_PROGRAM_CACHE_SIZE must be a whole"):
    compiled.size_from_env("big")
  with pytest.raises(ValueError, match=">= 0"):
    compiled.size_from_env("-1")
  with pytest.raises(ValueError, match="cache size must be an integer >= 0, got 1.5"):
    compiled.set_size(1.5)


# ------------------------------------------------------------------ jaxrl.train
CHAIN = dict(total_steps=960, num_envs=16, num_evals=2, eval_episodes=4, epsilon=1.0)


@pytest.fixture(scope="module")
def chain_run():
  """One Q-learning run on the chain, compiled once for the tests below; epsilon = 1
  makes behaviour independent of Q, so the sampled path depends only on the seed."""
  compiled.clear()
  env, mdp = envs.make("tabular/chain")
  first = jaxrl.train("q_learning", (env, mdp), seed=0, **CHAIN)
  return env, mdp, first


def test_a_new_traced_hyperparameter_or_seed_neither_traces_nor_compiles(chain_run):
  env, mdp, first = chain_run
  traces, n = compiled.traces("train"), compiles()
  other = jaxrl.train("q_learning", (env, mdp), seed=3, **{**CHAIN, "alpha": 0.3,
                                                           "gamma": 0.5})
  assert compiled.traces("train") == traces and compiles() == n
  assert not np.array_equal(other.q, first.q)   # the new values were used
  again = jaxrl.train("q_learning", (env, mdp), seed=0, **CHAIN)
  np.testing.assert_array_equal(again.q, first.q)
  assert compiled.traces("train") == traces and compiles() == n


def test_two_mdps_of_one_shape_share_a_program_and_neither_bakes_in_the_other(chain_run):
  # Doubling every reward doubles every Q-learning update exactly (q_init = 0,
  # epsilon = 1, transitions unchanged; scaling by 2 is exact in floating point),
  # so Q' = 2 Q bit for bit, and so is every evaluation return.
  env, mdp, first = chain_run
  twice = mdp.replace(R=mdp.R * 2)     # (its eager multiply compiled before counting)
  traces, n = compiled.traces("train"), compiles()
  doubled = jaxrl.train("q_learning", (env, twice), seed=0, **CHAIN)
  assert compiled.traces("train") == traces and compiles() == n
  assert np.abs(first.q).max() > 0
  np.testing.assert_array_equal(doubled.q, 2 * first.q)
  np.testing.assert_array_equal(doubled.metrics["eval_return"],
                                2 * first.metrics["eval_return"])
  back = jaxrl.train("q_learning", (env, mdp), seed=0, **CHAIN)
  np.testing.assert_array_equal(back.q, first.q)


def test_a_new_static_setting_is_a_new_program(chain_run):
  env, mdp, _ = chain_run
  traces = compiled.traces("train")
  jaxrl.train("q_learning", (env, mdp), seed=0, **{**CHAIN, "num_evals": 3})
  assert compiled.traces("train") == traces + 1


def test_seeds_are_checked_before_anything_runs():
  with pytest.raises(ValueError, match="seed \\+ num_seeds - 1 .* must be < 2\\*\\*32"):
    jaxrl.train("q_learning", "tabular/chain", seed=2**32 - 1, num_seeds=2)
  with pytest.raises(TypeError, match="seed must be an integer"):
    jaxrl.train("q_learning", "tabular/chain", seed=0.5)


def test_a_second_sweep_of_the_same_static_setting_compiles_nothing():
  import jaxrl
  kw = dict(total_steps=4000, num_envs=4, num_evals=4, eval_episodes=8, progress=False,
            compile_cache=None, seeds=2)
  compiled.clear()
  jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.1, 0.3]}, **kw)
  again = jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.2, 0.5]}, **kw)
  assert again.compile_s == 0.0
  other_env = jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.2, 0.5]},
                          env_kwargs={"slippery": False}, **kw)
  assert other_env.compile_s > 0          # another env is another program
  compiled.clear()
  fresh = jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.2, 0.5]}, **kw)
  assert fresh.compile_s > 0
  for k in fresh.metrics:
    np.testing.assert_array_equal(fresh.metrics[k], again.metrics[k])
