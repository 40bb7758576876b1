"""envs.gymnasium_env: registry envs behind Gymnasium's Env and VectorEnv APIs."""

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import envs
from envs.gymnasium_env import (GymnasiumEnv, GymnasiumVectorEnv, to_gymnasium,
                                to_gymnasium_vector)

# Gymnasium's advice, not API faults: Brax observations are unbounded, Pendulum's
# torque is in [-2, 2].
ADVISORY = ("infinity", "symmetric and normalized", "Brax System", "JAXopt",
            "ncon", "Not able to test alternative render modes")


def checked(env):
  """check_env with every warning it raises turned into a failure, bar ADVISORY."""
  with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    check_env(env)
  faults = [str(w.message) for w in caught
            if not any(a in str(w.message) for a in ADVISORY)]
  assert faults == [], faults
  return env


@pytest.mark.parametrize("name,kw", [
    ("tabular/frozen_lake", {}),
    ("tabular/inventory", {"observation": "onehot"}),
    ("gymnax/CartPole-v1", {}),
    ("gymnax/Pendulum-v1", {}),
])
def test_check_env_tabular_and_gymnax(name, kw):
  env = checked(to_gymnasium(name, render_mode="rgb_array", **kw))
  frame = env.render()
  assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
  assert frame.std() > 5   # something is drawn
  base, params = envs.make(name, **kw)
  space = base.observation_space(params)
  if isinstance(space, envs.Discrete):
    assert env.observation_space == gym.spaces.Discrete(space.n)
  else:
    assert env.observation_space.dtype == np.float32
    np.testing.assert_array_equal(env.observation_space.low, space.low)
    np.testing.assert_array_equal(env.observation_space.high, space.high)


def test_check_env_brax_spring():
  env = to_gymnasium("brax/inverted_pendulum", render_mode="rgb_array",
                     backend="spring", episode_length=50)
  env.spec = None   # rebuilding it per render mode would compile Brax again
  checked(env)
  assert env.observation_space.shape == (4,)
  assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
  assert env.metadata["render_fps"] == pytest.approx(50)   # real time: dt 0.02 s on spring
  frame = env.render()   # MuJoCo's offscreen renderer (EGL here, no display)
  assert frame.shape == (240, 320, 3) and frame.std() > 5
  # Brax has no time limit of its own: the registry's 50-step TimeLimit truncates.
  env.reset(seed=0)
  for t in range(1, 51):
    _, _, term, trunc, _ = env.step(np.zeros(1, np.float32))
    if term:
      break
    assert trunc == (t == 50)


def test_known_episode_terminates_at_the_goal():
  # Non-slippery 4x4 lake: RIGHT, RIGHT, DOWN, DOWN, DOWN, RIGHT walks
  # 0 -> 1 -> 2 -> 6 -> 10 -> 14 -> 15 (G), paying 1 on entering G only.
  env = to_gymnasium("tabular/frozen_lake", slippery=False)
  obs, _ = env.reset(seed=0)
  assert obs == 0 and isinstance(obs, np.int64)
  visited, rewards, ends = [], [], []
  for a in (2, 2, 1, 1, 1, 2):
    obs, r, term, trunc, _ = env.step(a)
    visited.append(int(obs)), rewards.append(r), ends.append((term, trunc))
  assert visited == [1, 2, 6, 10, 14, 15]
  assert rewards == [0, 0, 0, 0, 0, 1.0]
  assert ends == [(False, False)] * 5 + [(True, False)]


def test_time_limit_truncates_not_terminates():
  env = to_gymnasium("tabular/chain", max_steps=5)
  env.reset(seed=1)
  ends = [env.step(1)[2:4] for _ in range(5)]
  assert ends == [(False, False)] * 4 + [(False, True)]


def test_seeding_repeats_and_differs():
  env = to_gymnasium("gymnax/CartPole-v1")

  def episode(seed):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for a in [0, 1, 1, 0, 1]:
      out.append(env.step(a)[0])
    return np.stack(out)

  np.testing.assert_array_equal(episode(3), episode(3))
  assert not np.array_equal(episode(3)[0], episode(4)[0])
  # Unseeded resets continue the seeded stream: the same after the same seed.
  env.reset(seed=5)
  first = env.reset()[0]
  env.reset(seed=5)
  np.testing.assert_array_equal(env.reset()[0], first)


def test_step_and_reset_compile_once():
  env = to_gymnasium("gymnax/CartPole-v1")
  for seed in range(3):
    env.reset(seed=seed)
    for _ in range(20):
      _, _, term, trunc, _ = env.step(env.action_space.sample())
      if term or trunc:
        break
  assert env._step_fn._cache_size() == 1 and env._reset_fn._cache_size() == 1


def test_invalid_input_is_rejected():
  env = to_gymnasium("tabular/frozen_lake")
  with pytest.raises(RuntimeError, match="reset"):
    env.step(0)
  env.reset(seed=0)
  with pytest.raises(ValueError, match=r"integer actions in \[0, 4\)"):
    env.step(4)
  with pytest.raises(ValueError, match=r"shape \(\)"):
    env.step([0, 1])
  with pytest.raises(ValueError, match="render_mode"):
    to_gymnasium("tabular/frozen_lake", render_mode="human")
  with pytest.raises(ValueError, match="unknown environment"):
    to_gymnasium("gymnax/CartPole-v9")
  with pytest.raises(TypeError, match="envs.Environment"):
    GymnasiumEnv("tabular/frozen_lake")


def test_vector_env_same_step_autoreset():
  venv = to_gymnasium_vector("gymnax/CartPole-v1", num_envs=4)
  assert isinstance(venv, gym.vector.VectorEnv)
  assert venv.metadata["autoreset_mode"] == gym.vector.AutoresetMode.SAME_STEP
  assert venv.observation_space.shape == (4, 4)
  assert venv.action_space == gym.spaces.MultiDiscrete([2, 2, 2, 2])
  obs, _ = venv.reset(seed=0)
  assert obs.shape == (4, 4) and obs.dtype == np.float32
  assert len({tuple(o) for o in obs}) == 4   # independent initial states
  # Always pushing right topples every pole within ~10-30 steps.
  seen_end = False
  for _ in range(60):
    obs, rew, term, trunc, info = venv.step(np.ones(4, np.int64))
    assert rew.shape == (4,) and rew.dtype == np.float64 and term.dtype == bool
    if term.any():
      seen_end = True
      done = info["_final_obs"]
      np.testing.assert_array_equal(done, term | trunc)
      # The final observation is past the angle limit; the returned one is a
      # fresh episode's start (|theta| <= 0.05).
      assert np.all(np.abs(info["final_obs"][done, 2]) > 0.2)
      assert np.all(np.abs(obs[done, 2]) <= 0.05)
  assert seen_end
  assert venv._step_fn._cache_size() == 1
  with pytest.raises(ValueError, match=r"shape \(4,\)"):
    venv.step(np.ones(3, np.int64))
  with pytest.raises(TypeError, match="one integer"):
    venv.reset(seed=[0, 1, 2, 3])


def test_vector_env_renders_each_copy_and_seeds():
  venv = GymnasiumVectorEnv(*envs.make("tabular/frozen_lake"), num_envs=2,
                            render_mode="rgb_array")
  a, _ = venv.reset(seed=7)
  b, _ = venv.reset(seed=7)
  np.testing.assert_array_equal(a, b)
  frames = venv.render()
  assert len(frames) == 2 and frames[0].shape == (240, 320, 3)
