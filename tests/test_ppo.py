"""PPO through jaxrl.train: learning, seeds, determinism, bad input."""

import numpy as np
import pytest

import jaxrl


@pytest.fixture(scope="module")
def cartpole():
  # PureJaxRL's reference settings are the gymnax defaults: 4 envs x 128 steps,
  # 4 epochs, 4 minibatches, lr 2.5e-4 annealed, 500k steps.
  return jaxrl.train("ppo", "gymnax/CartPole-v1", seed=0)


@pytest.mark.optimized
def test_ppo_cartpole_reaches_475(cartpole):
  # PureJaxRL's ppo.py settings (jaxrl's CartPole defaults) reach 475 within 500k
  # steps, but do not hold it on every seed: measured 2026-12-19 (AMD Zen 4), seeds
  # 0-5 each reached 500 at some curve point and ended, over 20 episodes, at 384,
  # 245, 480, 500, 500 and 367; PureJaxRL's own 16 seeds end at 462 on average
  # (benchmarks/reference/purejaxrl_same_day.json). Which seed dips is decided by
  # the CPU's float rounding, so the test asserts reaching, and a final policy far
  # above random play (about 22), not the end of one seed's curve.
  assert cartpole.metrics["step"][-1] <= 510_000
  assert cartpole.metrics["eval_return"].max() >= 475, cartpole.metrics["eval_return"]
  assert float(cartpole.evaluate(20)) >= 200
  assert (cartpole.metrics["diverged_at"] == -1).all()


def test_policy_numpy_in_numpy_out(cartpole):
  obs = np.zeros((5, 4), np.float32)
  a = cartpole.policy(obs)
  assert isinstance(a, np.ndarray) and a.shape == (5,) and a.dtype.kind == "i"
  with pytest.raises(ValueError, match=r"have shape \(4,\)"):
    cartpole.policy(np.zeros((5, 3)))


@pytest.mark.optimized
def test_ppo_brax_inverted_pendulum_defaults_learn():
  # Tuned defaults (128 envs x 8 steps, obs normalisation, lr 1e-3): 1000 from
  # 100k steps on 10 of 10 seeds in the tuning sweep; the test allows 200k of 500k
  # (points at 100k and 200k; the lr anneals over the shorter run).
  res = jaxrl.train("ppo", "brax/inverted_pendulum", seed=0, total_steps=200_000,
                    num_evals=2)
  assert res.metrics["eval_return"].max() >= 950, res.metrics["eval_return"]
  a = res.policy(np.zeros(4, np.float32))
  assert a.shape == (1,) and -3.0 <= float(a[0]) <= 3.0


def test_seed_sweep_matches_separate_runs():
  kw = dict(total_steps=8_192, num_envs=4, num_steps=64, num_evals=2, eval_episodes=2)
  sweep = jaxrl.train("ppo", "gymnax/CartPole-v1", seed=10, num_seeds=4, **kw)
  assert sweep.metrics["eval_return"].shape == (4, 2)
  for i in range(4):
    one = jaxrl.train("ppo", "gymnax/CartPole-v1", seed=10 + i, **kw)
    np.testing.assert_allclose(sweep.metrics["loss"][i], one.metrics["loss"], rtol=1e-4,
                               atol=1e-5)
    np.testing.assert_allclose(sweep.metrics["eval_return"][i], one.metrics["eval_return"])


def test_same_seed_bit_identical():
  kw = dict(total_steps=4_096, num_envs=4, num_steps=32, num_evals=2, eval_episodes=2)
  a = jaxrl.train("ppo", "gymnax/CartPole-v1", seed=1, **kw)
  b = jaxrl.train("ppo", "gymnax/CartPole-v1", seed=1, **kw)
  for k in a.metrics:
    np.testing.assert_array_equal(a.metrics[k], b.metrics[k])
  la, lb = (np.concatenate([np.ravel(x) for x in __import__("jax").tree.leaves(r.params)])
            for r in (a, b))
  np.testing.assert_array_equal(la, lb)


@pytest.mark.parametrize("kwargs, match", [
    ({"lr": 0.0}, r"lr must lie in \(0, inf\)"),
    ({"gamma": 1.0}, r"gamma must lie in \[0, 1\)"),
    ({"clip_eps": 0.0}, r"clip_eps must lie in \(0, inf\]"),
    ({"num_minibatches": 3}, "must divide num_envs \\* num_steps = 512"),
    ({"learning_rate": 1e-3}, "unknown setting 'learning_rate'"),
    ({"activation": "sigmoid"}, "unknown activation"),
])
def test_bad_settings_rejected_before_tracing(kwargs, match):
  with pytest.raises(ValueError, match=match):
    jaxrl.train("ppo", "gymnax/CartPole-v1", **kwargs)


def test_divergence_stops_updates_and_reports_the_step():
  with pytest.warns(jaxrl.DivergenceWarning, match="non-finite at env step"):
    res = jaxrl.train("ppo", "gymnax/CartPole-v1", total_steps=4_096, num_envs=4,
                      num_steps=32, num_evals=2, eval_episodes=2, lr=1e30)
  assert res.diverged_at is not None and res.diverged_at > 0
  import jax
  assert all(np.isfinite(np.asarray(x)).all() for x in jax.tree.leaves(res.params))


def test_anneal_clip_shrinks_the_clip_range_after_the_first_update():
  # anneal_clip scales clip_eps by the share of the run still to come (SB3's
  # clip_range "lin_0.2"): the first update clips at the full clip_eps, so after
  # one update the learner's state is the constant-clip run's bit for bit; later
  # updates clip tighter, so after three it is elsewhere. One program per setting,
  # one update per chunk (4 envs x 32 steps of a 384-step run).
  import jax  # pylint: disable=import-outside-toplevel
  import envs  # pylint: disable=import-outside-toplevel
  from jaxrl import algorithms  # pylint: disable=import-outside-toplevel
  spec = algorithms.ALGORITHMS["ppo"]
  env, params = envs.make("gymnax/CartPole-v1")
  leaves = lambda s: np.concatenate([np.ravel(x) for x in jax.tree.leaves(s)])
  after = {}
  for anneal in (False, True):
    config, hp = algorithms.split_settings(spec, dict(
        total_steps=384, num_envs=4, num_steps=32, num_evals=3, eval_episodes=0,
        clip_eps=0.05, update_epochs=8, lr=3e-3, anneal_lr=False, anneal_clip=anneal))
    program = spec.make_program(config, env, params)
    hp = algorithms.as_leaves(hp)
    chunk = jax.jit(program.chunk)
    state = program.init(jax.random.PRNGKey(3), hp)
    after[anneal] = []
    for c in range(3):
      state, m = chunk(state, hp, jax.numpy.int32(c))
      after[anneal].append(leaves(state.params))
    assert int(m["step"]) == 384
  np.testing.assert_array_equal(after[False][0], after[True][0])
  assert not np.array_equal(after[False][2], after[True][2])
