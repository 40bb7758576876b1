"""`make_train`: a learner's pure functions, jitted and vmapped by hand, give what
`jaxrl.train` gives (PureJaxRL's make_train(config) pattern)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrl
from jaxrl.runtime import compiled
from jaxrl.functional import make_train

LAKE = "tabular/frozen_lake"
KW = dict(total_steps=2_000, num_envs=4, num_evals=2, eval_episodes=4, epsilon=0.3)


def test_hand_vmapped_over_seeds_is_train_with_num_seeds():
  fns = make_train("q_learning", LAKE, **KW)
  assert fns.num_evals == 2 and fns.config.num_envs == 4
  assert fns.hparams.epsilon.dtype == jnp.float32
  keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(5, 8))           # seeds 5, 6, 7
  state, metrics = jax.jit(jax.vmap(fns.train, in_axes=(0, None)))(keys, fns.hparams)
  res = jaxrl.train("q_learning", LAKE, seed=5, num_seeds=3, **KW)
  for k in res.metrics:
    np.testing.assert_array_equal(np.asarray(metrics[k]), res.metrics[k], err_msg=k)
  np.testing.assert_array_equal(np.asarray(state.q), res.q)
  # train is init, then chunk per learning-curve point
  s = fns.init(keys[0], fns.hparams)
  for c in range(fns.num_evals):
    s, m = jax.jit(fns.chunk)(s, fns.hparams, jnp.int32(c))
  np.testing.assert_array_equal(np.asarray(s.q), res.q[0])
  np.testing.assert_array_equal(np.asarray(m["eval_return"]),
                                res.metrics["eval_return"][0, -1])


def test_vmapped_over_hparams_is_a_sweep():
  fns = make_train("q_learning", LAKE, **KW)
  alphas = jnp.array([0.05, 0.5])
  hps = jax.tree.map(lambda x: jnp.full(2, x), fns.hparams).replace(alpha=alphas)
  state, _ = jax.jit(jax.vmap(fns.train, in_axes=(None, 0)))(jax.random.PRNGKey(0), hps)
  for i, alpha in enumerate([0.05, 0.5]):
    q = jaxrl.train("q_learning", LAKE, alpha=alpha, **KW).q
    np.testing.assert_allclose(np.asarray(state.q[i]), q, rtol=1e-6, atol=1e-7)


def test_make_train_validates_eagerly():
  before = compiled.info()["misses"]
  with pytest.raises(ValueError, match="unknown setting 'alhpa'"):
    make_train("q_learning", LAKE, alhpa=0.1)
  with pytest.raises(ValueError, match="gamma"):
    make_train("q_learning", LAKE, gamma=1.5)
  with pytest.raises(ValueError, match="unknown algorithm"):
    make_train("q_lerning", LAKE)
  assert compiled.info()["misses"] == before
