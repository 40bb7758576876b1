"""envs.register_gymnasium: every registry env behind gymnasium.make and make_vec,
and a loaded policy's spaces as Gymnasium spaces."""

import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

import envs  # noqa: E402
from envs import catalog  # noqa: E402
from envs.gymnasium_env import GymnasiumVectorEnv  # noqa: E402
from envs.gymnasium_registration import gymnasium_id  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def ids():
  return envs.register_gymnasium()


def test_every_registry_name_is_registered_with_its_episode_limit(ids):
  assert ids == ["jaxrl-" + name for name in catalog.names()]
  for name, env_id in zip(catalog.names(), ids):
    spec = gym.spec(env_id)
    assert spec.kwargs == {"name": name}, env_id
    assert spec.max_episode_steps == catalog.episode_limit(name), env_id
  assert gym.spec("jaxrl-gymnax/CartPole-v1").max_episode_steps == 500
  assert gym.spec("jaxrl-brax/ant").max_episode_steps == 1000
  assert gym.spec("jaxrl-tabular/frozen_lake").max_episode_steps == 100


def test_the_catalog_limits_are_the_live_registrys():
  from envs import registry
  assert catalog.TABULAR_STEPS == registry.DEFAULT_TABULAR_STEPS
  assert catalog.BRAX_STEPS == registry.BRAX_EPISODE_LENGTH
  for name in catalog.names("tabular") + catalog.names("gymnax"):
    if name == "gymnax/MNISTBandit-bsuite":   # its constructor downloads MNIST
      continue
    limit = envs.episode_limit(*envs.make(name), default=None)
    assert limit == catalog.episode_limit(name), name


def test_registering_twice_changes_nothing(ids):
  before = {env_id: gym.spec(env_id) for env_id in ids}
  with warnings.catch_warnings():
    warnings.simplefilter("error")   # Gymnasium warns when an id is overridden
    assert envs.register_gymnasium() == ids
  assert all(gym.spec(env_id) is before[env_id] for env_id in ids)


def test_registering_imports_no_jax():
  code = ("import sys, envs; ids = envs.register_gymnasium(); import gymnasium; "
          "print(len(ids), sorted(m for m in ('jax', 'brax', 'gymnax', 'flax') "
          "if m in sys.modules))")
  out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                       text=True, timeout=120, check=True).stdout
  assert out.strip() == f"{len(catalog.names())} []"


def test_make_gymnax_env_is_to_gymnasium_under_a_time_limit(ids):
  env = gym.make("jaxrl-gymnax/CartPole-v1")
  assert env.spec.max_episode_steps == 500
  assert isinstance(env.observation_space, gym.spaces.Box)
  assert env.action_space == gym.spaces.Discrete(2)
  obs, _ = env.reset(seed=0)
  ref_obs, _ = envs.to_gymnasium("gymnax/CartPole-v1").reset(seed=0)
  np.testing.assert_array_equal(obs, ref_obs)   # the same env, seeded the same way
  obs, reward, terminated, truncated, _ = env.step(0)
  assert env.observation_space.contains(obs)
  assert reward == 1.0 and not truncated and isinstance(terminated, bool)


def test_make_tabular_env_passes_kwargs_and_truncates_at_its_limit(ids):
  # Non-slippery frozen lake, always LEFT from the start corner: never terminates,
  # so the episode is cut at the registered 100 steps (the env's own limit).
  env = gym.make("jaxrl-tabular/frozen_lake", slippery=False)
  assert env.unwrapped.spec.kwargs == {"name": "tabular/frozen_lake", "slippery": False}
  assert env.observation_space == gym.spaces.Discrete(16)
  obs, _ = env.reset(seed=0)
  for t in range(1, 101):
    obs, reward, terminated, truncated, _ = env.step(0)
    assert obs == 0 and reward == 0.0 and not terminated
    assert truncated == (t == 100), t
  short = gym.make("jaxrl-tabular/frozen_lake", slippery=False, max_episode_steps=3)
  short.reset(seed=0)
  assert [short.step(0)[3] for _ in range(3)] == [False, False, True]


def test_make_brax_env_passes_kwargs(ids):
  pytest.importorskip("brax")
  env = gym.make("jaxrl-brax/fast", episode_length=7)
  assert env.metadata["render_modes"] == []   # no physics system, nothing to draw
  assert envs.episode_limit(env.unwrapped.env, env.unwrapped.params) == 7
  assert env.unwrapped.spec.kwargs == {"name": "brax/fast", "episode_length": 7}


def test_make_vec_is_one_jitted_vector_env(ids):
  venv = gym.make_vec("jaxrl-gymnax/CartPole-v1", num_envs=3)
  assert isinstance(venv.unwrapped, GymnasiumVectorEnv) and venv.num_envs == 3
  obs, _ = venv.reset(seed=0)
  assert obs.shape == (3, 4)
  obs, reward, terminated, truncated, _ = venv.step(np.zeros(3, np.int64))
  assert obs.shape == (3, 4) and reward.shape == (3,)
  # max_episode_steps: the registered one is the env's own; a shorter one cuts
  # episodes; a longer one needs the env's own argument.
  lake = dict(num_envs=2, slippery=False)
  short = gym.make_vec("jaxrl-tabular/frozen_lake", max_episode_steps=3, **lake)
  short.reset(seed=0)
  assert [bool(short.step(np.zeros(2, np.int64))[3].all()) for _ in range(3)] == [
      False, False, True]
  with pytest.raises(ValueError, match="max_episode_steps=500 is longer than "
                     "tabular/frozen_lake's own episode limit 100"):
    gym.make_vec("jaxrl-tabular/frozen_lake", max_episode_steps=500, **lake)
  long = gym.make_vec("jaxrl-tabular/frozen_lake", max_steps=500, **lake)
  assert envs.episode_limit(long.unwrapped.env, long.unwrapped.params) == 500


def test_unknown_ids_and_arguments_are_refused_clearly(ids):
  with pytest.raises(gym.error.NameNotFound, match="Did you mean: `CartPole`"):
    gym.make("jaxrl-gymnax/CartPol-v1")
  with pytest.raises(gym.error.Error, match="Malformed environment ID"):
    gym.make("jaxrl/gymnax/CartPole-v1")   # Gymnasium ids have one "/"
  with pytest.raises(ValueError, match=r"gymnax/CartPole-v1 rejected its arguments "
                     r"\['nope'\]"):
    gym.make("jaxrl-gymnax/CartPole-v1", nope=1)
  with pytest.raises(ValueError, match="unknown environment 'gymnax/Nope'"):
    gymnasium_id("gymnax/Nope")
  assert gymnasium_id("brax/ant") == "jaxrl-brax/ant"


def test_a_loaded_policy_has_gymnasium_spaces_and_plays_a_gymnasium_env(ids, tmp_path):
  import jaxrl
  res = jaxrl.train("q_learning", "tabular/frozen_lake", env_kwargs={"slippery": False},
                    total_steps=2_000, num_envs=4, num_evals=1, eval_episodes=1)
  policy = jaxrl.load_policy(res.export(tmp_path / "lake.jaxpolicy"))
  assert policy.observation_space == gym.spaces.Discrete(16)
  assert policy.action_space == gym.spaces.Discrete(4)
  assert policy.metadata["observation_space"]["type"] == "discrete"   # the header's
  env = gym.make("jaxrl-tabular/frozen_lake", slippery=False)
  obs, _ = env.reset(seed=0)
  action = policy(obs)
  assert policy.action_space.contains(int(action))
  env.step(action)


def test_policy_spaces_are_dicts_without_gymnasium(monkeypatch):
  from jaxrl.policy_io import export
  box = {"type": "box", "shape": [2], "dtype": "float32",
         "low": np.array([-1.0, -np.inf], np.float32),
         "high": np.array([1.0, np.inf], np.float32)}
  got = export._gymnasium_space(box)
  assert got == gym.spaces.Box(box["low"], box["high"], (2,), np.float32)
  monkeypatch.setitem(sys.modules, "gymnasium", None)   # import gymnasium fails
  assert export._gymnasium_space(box) is box
  discrete = {"type": "discrete", "n": 3, "shape": [], "dtype": "int32"}
  assert export._gymnasium_space(discrete) is discrete
