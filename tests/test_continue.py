"""Save, load and train on: `res.save`, `jaxrl.policy_io.saving.load`, `jaxrl.train(init=res)`.

A run of N steps, saved, loaded and trained on for M more must be bit for bit the
run of N + M steps with the same spacing of learning-curve points, wherever that
run's first N steps do not depend on its length (constant learning rates here).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrl
from jaxrl.deep import replay
from jaxrl.policy_io.saving import load

LAKE = "tabular/frozen_lake"
LAKE_KW = dict(num_envs=4, num_evals=2, eval_episodes=4, epsilon=0.3)


def _same_run(a, b) -> None:
  """Equal configs, hparams, metrics and train states, bit for bit."""
  assert a.config == b.config and a.hparams == b.hparams
  assert sorted(a.metrics) == sorted(b.metrics)
  for k in a.metrics:
    np.testing.assert_array_equal(a.metrics[k], b.metrics[k], err_msg=k)
  leaves_a, tree_a = jax.tree.flatten(a.state)
  leaves_b, tree_b = jax.tree.flatten(b.state)
  assert tree_a == tree_b
  for x, y in zip(leaves_a, leaves_b):
    np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


@pytest.fixture(scope="module")
def lake():
  """2 seeds of Q-learning, 2,000 env steps in 2 points of 1,000."""
  return jaxrl.train("q_learning", LAKE, num_seeds=2, total_steps=2_000, **LAKE_KW)


def test_saved_loaded_and_trained_on_is_one_longer_run(lake, tmp_path):
  lake.save(tmp_path / "lake")
  back = load(tmp_path / "lake")
  _same_run(back, lake)
  assert (back.algo, back.env_name, back.num_seeds) == ("q_learning", LAKE, 2)
  on = jaxrl.train("q_learning", LAKE, init=back, total_steps=2_000)
  longer = jaxrl.train("q_learning", LAKE, num_seeds=2, total_steps=4_000,
                       **{**LAKE_KW, "num_evals": 4})
  _same_run(on, longer)
  np.testing.assert_array_equal(on.metrics["step"][0], [1000, 2000, 3000, 4000])
  # saving again over a saved result replaces it
  on.save(tmp_path / "lake")
  _same_run(load(tmp_path / "lake"), on)


def test_dqn_trains_on_with_its_replay_buffer_bit_for_bit():
  # Replay buffer, target network, Adam moments, epsilon schedule (decaying over
  # env steps, not over the run) and the loop-index counters of warm-up and
  # target syncs all carry over: 600 + 600 steps are the 1,200-step run.
  kw = dict(num_envs=4, buffer_size=400, batch_size=16, learning_starts=100,
            target_every=10, hidden=(16,), eval_episodes=0, epsilon_decay_steps=800)
  first = jaxrl.train("dqn", "gymnax/CartPole-v1", total_steps=600, num_evals=2, **kw)
  on = jaxrl.train("dqn", "gymnax/CartPole-v1", init=first, total_steps=600)
  longer = jaxrl.train("dqn", "gymnax/CartPole-v1", total_steps=1_200, num_evals=4, **kw)
  _same_run(on, longer)


def test_a2c_trains_on_with_its_normalisers_bit_for_bit():
  # The policy-gradient state (PPO's too): Adam moments, observation and reward
  # normaliser statistics inside the env state, the update counter.
  kw = dict(num_envs=2, num_steps=8, hidden=(8,), eval_episodes=0, normalize_obs=True,
            normalize_reward=True)
  first = jaxrl.train("a2c", "gymnax/CartPole-v1", total_steps=64, num_evals=2, **kw)
  on = jaxrl.train("a2c", "gymnax/CartPole-v1", init=first, total_steps=32)
  longer = jaxrl.train("a2c", "gymnax/CartPole-v1", total_steps=96, num_evals=3, **kw)
  _same_run(on, longer)
  # Settings that change the state's layout are named (before anything compiles).
  with pytest.raises(ValueError, match=r"another structure .*normalize_obs=False"):
    jaxrl.train("a2c", "gymnax/CartPole-v1", init=first, total_steps=32,
                normalize_obs=False)
  with pytest.raises(ValueError, match=r"hidden=\(16,\) \(init: \(8,\)\).*state.params"):
    jaxrl.train("a2c", "gymnax/CartPole-v1", init=first, total_steps=32, hidden=(16,))


def test_replay_grow_keeps_transitions_oldest_first():
  # A 4-slot buffer after 6 single adds (0..5) holds [4, 5, 2, 3], next write at
  # slot 2, full. Grown to 6 slots: oldest first, [2, 3, 4, 5, 0, 0], next write
  # at slot 4, not full; one more add (6) lands there.
  buf = replay.init(jnp.float32(0), 4)
  for x in range(6):
    buf = replay.add(buf, jnp.array([x], jnp.float32))
  np.testing.assert_array_equal(replay.data(buf), [4, 5, 2, 3])
  grown = replay.grow(buf, 6)
  np.testing.assert_array_equal(replay.data(grown), [2, 3, 4, 5, 0, 0])
  assert int(grown.current_index) == 4 and not bool(grown.is_full)
  assert int(replay.size(grown)) == 4
  np.testing.assert_array_equal(replay.data(replay.add(grown, jnp.array([6.0]))),
                                [2, 3, 4, 5, 6, 0])
  # A buffer that never wrapped keeps its slots where they were.
  young = replay.add(replay.init(jnp.float32(0), 4), jnp.array([7.0, 8.0]))
  np.testing.assert_array_equal(replay.data(replay.grow(young, 5)), [7, 8, 0, 0, 0])
  with pytest.raises(ValueError, match="cannot grow"):
    replay.grow(buf, 3)


@pytest.mark.parametrize("call, error, match", [
    (dict(algo="sarsa"), ValueError, "q_learning result; it cannot be trained on as"),
    (dict(env="tabular/chain"), ValueError, "trained on .tabular/frozen_lake."),
    (dict(env_kwargs={"slippery": False}), ValueError, "env_kwargs="),
    (dict(num_seeds=3), ValueError, "num_seeds=3 differs from init's 2"),
    (dict(seed=5), ValueError, "seed=5 cannot be given with init="),
    (dict(total_steps=None), ValueError, "init= needs total_steps"),
    (dict(total_steps=0), ValueError, "total_steps"),
    (dict(num_evals=3), ValueError, "num_evals cannot be set with init="),
    (dict(num_envs=8), ValueError, r"num_envs=8 \(init: 4\)"),
    (dict(alpha=-1.0), ValueError, "alpha"),
    (dict(init="lake"), TypeError, "init must be a TrainResult"),
])
def test_bad_init_is_refused_before_anything_runs(lake, call, error, match):
  call = {"algo": "q_learning", "env": LAKE, "init": lake, "total_steps": 1_000, **call}
  algo, env = call.pop("algo"), call.pop("env")
  before = jaxrl.runtime.compiled.info()["misses"]
  with pytest.raises(error, match=match):
    jaxrl.train(algo, env, **call)
  assert jaxrl.runtime.compiled.info()["misses"] == before


def test_load_refuses_what_is_not_a_saved_result(lake, tmp_path):
  with pytest.raises(ValueError, match="holds no saved TrainResult"):
    load(tmp_path / "nothing")
  (tmp_path / "busy").mkdir()
  (tmp_path / "busy" / "notes.txt").write_text("mine")
  with pytest.raises(ValueError, match="not empty and holds no saved TrainResult"):
    lake.save(tmp_path / "busy")
  (tmp_path / "file").write_text("x")
  with pytest.raises(ValueError, match="is a file"):
    lake.save(tmp_path / "file")
  assert (tmp_path / "busy" / "notes.txt").read_text() == "mine"
