"""Known-value tests of the deep learners' pieces (derivations in comments)."""

import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from jaxrl.deep import networks as nets
from jaxrl.deep import losses
from jaxrl.deep.losses import gae


def test_gae_with_truncation_and_termination():
  # gamma 0.9, lambda 0.5; step 1 is truncated (bootstrap from V(final obs) = 0.9,
  # trace cut), step 3 terminated (no bootstrap).
  # d0 = 1 + .9*.6 - .5 = 1.04, d1 = 1 + .9*.9 - .6 = 1.21, d2 = 1 + .9*.8 - .7 = 1.02,
  # d3 = 1 - .8 = 0.2; A3 = .2, A2 = 1.02 + .45*.2 = 1.11, A1 = 1.21 (cut),
  # A0 = 1.04 + .45*1.21 = 1.5845.
  r = jnp.ones(4)
  v = jnp.array([0.5, 0.6, 0.7, 0.8])
  v_next = jnp.array([0.6, 0.9, 0.8, 0.9])
  term = jnp.array([False, False, False, True])
  trunc = jnp.array([False, True, False, False])
  adv, target = gae(r, v, v_next, term, trunc, 0.9, 0.5)
  np.testing.assert_allclose(adv, [1.5845, 1.21, 1.11, 0.2], rtol=1e-6)
  np.testing.assert_allclose(target, adv + v, rtol=1e-6)
  # Treating the truncation as a termination would lose the 0.9 * 0.9 bootstrap.
  adv_wrong, _ = gae(r, v, v_next, term | trunc, jnp.zeros(4, bool), 0.9, 0.5)
  assert float(adv_wrong[1]) == pytest.approx(0.4)


def test_gae_is_nan_safe_at_terminations():
  # V of a terminal observation is never used: a NaN there (0 x NaN = NaN under
  # masking by multiplication) leaves every advantage finite and unchanged.
  r = jnp.ones(3)
  v = jnp.array([0.5, 0.6, 0.7])
  term = jnp.array([False, True, False])
  no = jnp.zeros(3, bool)
  v_next = jnp.array([0.6, 0.0, 0.9])
  adv, _ = gae(r, v, v_next, term, no, 0.9, 0.95)
  adv_nan, _ = gae(r, v, v_next.at[1].set(jnp.nan), term, no, 0.9, 0.95)
  assert np.all(np.isfinite(adv_nan))
  np.testing.assert_array_equal(adv, adv_nan)


def test_log_std_init_sets_the_gaussian_policy_std():
  import jaxrl
  res = jaxrl.train("ppo", "gymnax/Pendulum-v1", total_steps=2048, num_envs=4,
                    num_steps=64, num_evals=1, eval_episodes=1, log_std_init=-1.5,
                    lr=1e-12)
  np.testing.assert_allclose(res.params["params"]["log_std"], -1.5, atol=1e-6)


def test_gae_batched_over_envs():
  r = jnp.ones((3, 2))
  v = jnp.zeros((3, 2))
  adv, _ = gae(r, v, v, jnp.zeros((3, 2), bool), jnp.zeros((3, 2), bool), 1.0, 1.0)
  np.testing.assert_allclose(adv[:, 0], [3, 2, 1])


def test_ppo_clipped_surrogate():
  # rho = 1.5, eps = 0.2: A = +1 gives min(1.5, 1.2) = 1.2; A = -1 gives
  # min(-1.5, -1.2) = -1.5; loss = -mean(1.2, -1.5) = 0.15.
  logp_old = jnp.zeros(2)
  logp = jnp.log(jnp.array([1.5, 1.5]))
  adv = jnp.array([1.0, -1.0])
  assert float(losses.clipped_surrogate(logp, logp_old, adv, 0.2)) == pytest.approx(0.15)
  # Inside the clip range it is the plain surrogate -rho A.
  assert float(losses.clipped_surrogate(jnp.log(jnp.array([1.1])), jnp.zeros(1),
                                     jnp.array([2.0]), 0.2)) == pytest.approx(-2.2)


def test_ppo_value_clipping():
  # v_old = 0, v = 1, target = 2, eps = 0.2: unclipped error 1, clipped (0.2 - 2)^2
  # = 3.24; the max is taken: 0.5 * 3.24 = 1.62.
  args = (jnp.array([1.0]), jnp.array([0.0]), jnp.array([2.0]), 0.2)
  assert float(losses.value_loss(*args, clip=True)) == pytest.approx(1.62)
  assert float(losses.value_loss(*args, clip=False)) == pytest.approx(0.5)


def test_gaussian_log_prob_and_entropy():
  mean = jnp.array([0.0, 1.0])
  log_std = jnp.log(jnp.array([2.0, 0.5]))
  x = jnp.array([1.0, 0.0])
  expected = stats.norm.logpdf(1.0, 0, 2.0) + stats.norm.logpdf(0.0, 1.0, 0.5)
  assert float(nets.gaussian_log_prob(mean, log_std, x)) == pytest.approx(expected, rel=1e-6)
  expected_h = stats.norm.entropy(0, 2.0) + stats.norm.entropy(0, 0.5)
  assert float(nets.gaussian_entropy(log_std)) == pytest.approx(expected_h, rel=1e-6)


def test_categorical_log_prob_and_entropy():
  logits = jnp.log(jnp.array([0.2, 0.3, 0.5]))
  assert float(nets.categorical_log_prob(logits, jnp.int32(2))) == pytest.approx(np.log(0.5))
  h = -(0.2 * np.log(0.2) + 0.3 * np.log(0.3) + 0.5 * np.log(0.5))
  assert float(nets.categorical_entropy(logits)) == pytest.approx(h, rel=1e-6)


def test_actions_mapped_to_bounds():
  low, high = jnp.array([-2.0, 0.0]), jnp.array([2.0, 10.0])
  np.testing.assert_allclose(nets.to_bounds(jnp.array([0.0, 1.0]), low, high), [0, 10])
  np.testing.assert_allclose(nets.to_bounds(jnp.array([-5.0, 0.5]), low, high), [-2, 7.5])


def test_the_guard_checks_the_gradient_norm_in_place_of_every_leaf():
  import jax.numpy as jnp
  from jaxrl.deep.guard import guard_update
  old = (jnp.ones(3), jnp.zeros(2))
  new = (jnp.full(3, 2.0), jnp.full(2, jnp.nan))   # a leaf the norm check does not read
  kept, at = guard_update(jnp.float32(1.0), new, old, jnp.int32(7), jnp.int32(-1),
                          grad_norm=jnp.float32(jnp.inf))
  assert int(at) == 7 and all(bool((a == b).all()) for a, b in zip(kept, old))
  taken, at = guard_update(jnp.float32(1.0), new, old, jnp.int32(7), jnp.int32(-1),
                           grad_norm=jnp.float32(3.0))
  assert int(at) == -1 and bool((taken[0] == 2.0).all())
  # without a norm every leaf is checked
  _, at = guard_update(jnp.float32(1.0), new, old, jnp.int32(7), jnp.int32(-1))
  assert int(at) == 7
  # a run already stopped keeps its old state and its first step
  kept, at = guard_update(jnp.float32(1.0), new, old, jnp.int32(9), jnp.int32(7),
                          grad_norm=jnp.float32(3.0))
  assert int(at) == 7 and bool((kept[0] == 1.0).all())


def test_dqn_divergence_stops_updates_and_keeps_finite_parameters():
  import jax
  import jaxrl
  with pytest.warns(jaxrl.DivergenceWarning, match="non-finite at env step"):
    res = jaxrl.train("dqn", "gymnax/CartPole-v1", total_steps=3_000, learning_starts=500,
                      num_evals=2, eval_episodes=2, lr=1e30)
  assert res.diverged_at is not None and res.diverged_at > 500
  assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(res.params))
