"""jaxrl.policy_io.export: a trained policy as one StableHLO file, reloaded without jaxrl."""

import dataclasses
import json
import os
import subprocess
import sys

import jax
import numpy as np
import pytest

import envs
import jaxrl
from jaxrl.policy_io import export
from jaxrl.algorithms import ALGORITHMS, as_leaves, split_settings
from _scripts import script_env

# A fresh Python that loads jaxrl/policy_io/export.py by path and acts with it: jaxrl, envs
# and the learners' libraries must stay unimported (the file ships without them).
LOADER_SCRIPT = """
import importlib.util, json, sys
import numpy as np
spec = importlib.util.spec_from_file_location("policy_loader", sys.argv[1])
loader = importlib.util.module_from_spec(spec)
spec.loader.exec_module(loader)
out = {}
for name in sys.argv[2:]:
  policy = loader.load_policy(name + ".jaxpolicy")
  out[name] = policy(np.load(name + ".obs.npy")).tolist()
heavy = sorted(m for m in ("jaxrl", "envs", "flax", "optax", "chex", "brax", "gymnax")
               if m in sys.modules)
print("RESULT" + json.dumps({"actions": out, "heavy": heavy}))
"""


def untrained(algo, env_name, num_seeds=1, **settings):
  """A TrainResult at the learner's initial state (no training: a cheap compile)."""
  spec = ALGORITHMS[algo]
  env, params = envs.make(env_name)
  config, hp = split_settings(spec, settings)
  init = spec.make_program(config, env, params).init
  keys = jax.random.split(jax.random.PRNGKey(0), num_seeds)
  state = jax.jit(jax.vmap(init, in_axes=(0, None)))(keys, as_leaves(hp))
  if num_seeds == 1:
    state = jax.tree.map(lambda x: x[0], state)
  return jaxrl.TrainResult(algo, env_name, config, hp, state, {}, num_seeds, env,
                           params, spec)


# Observation statistics far from the initial (0, 1): a file that dropped the
# normaliser would act differently.
STATS = envs.RunningStats(np.float32([4.0, -3.0, 6.0]),
                          np.float32([100.0, 900.0, 25.0]) * 50, np.float32(50))


@pytest.fixture(scope="module")
def q_result():
  """Tabular Q-learning with a Q table of random values (any table is a policy)."""
  r = untrained("q_learning", "tabular/frozen_lake")
  q = np.random.default_rng(1).normal(size=(16, 4)).astype(np.float32)
  r.state = r.state._replace(q=jax.numpy.asarray(q))
  return r


@pytest.fixture(scope="module")
def ppo_box_result():
  """PPO on Pendulum (a Box action space mapped onto [-2, 2]) with two seeds and
  the observation normaliser on, its statistics set to `STATS`."""
  r = untrained("ppo", "gymnax/Pendulum-v1", num_seeds=2, hidden=(16,),
                normalize_obs=True, num_envs=2)
  stats = jax.tree.map(lambda x: np.stack([x, x]), STATS)
  r.state = r.state._replace(env_state=r.state.env_state._replace(stats=stats))
  return r


def box_obs(n, dim, scale=3.0):
  return (scale * np.random.default_rng(0).normal(size=(n, dim))).astype(np.float32)


def test_fresh_process_gives_identical_actions(q_result, ppo_box_result, tmp_path):
  dqn = untrained("dqn", "gymnax/CartPole-v1", hidden=(16,))
  box = STATS.mean + np.sqrt(STATS.var) * box_obs(33, 3, 1.0)
  # SAC keeps its observation statistics in the train state (obs_stats), not the env's
  sac = untrained("sac", "gymnax/Pendulum-v1", hidden=(16,), normalize_obs=True,
                  total_steps=1000, learning_starts=100)
  sac.state = sac.state._replace(obs_stats=STATS)
  cases = {"q": (q_result, np.arange(16, dtype=np.int32), {}),
           "ppo_box": (ppo_box_result, box, {"seed_index": 1}),
           "dqn": (dqn, box_obs(40, 4, 0.5), {}),
           "sac": (sac, box, {})}
  expected = {}
  for name, (result, obs, kw) in cases.items():
    result.export(str(tmp_path / f"{name}.jaxpolicy"), **kw)   # TrainResult.export
    np.save(tmp_path / f"{name}.obs.npy", obs)
    acts = result.policy(obs)
    expected[name] = acts[kw["seed_index"]] if "seed_index" in kw else acts
  script = tmp_path / "load.py"
  script.write_text(LOADER_SCRIPT)
  env = script_env()
  proc = subprocess.run([sys.executable, str(script), export.__file__, *cases],
                        cwd=tmp_path, capture_output=True, text=True, timeout=300,
                        env=env)
  assert proc.returncode == 0, proc.stderr[-3000:]
  out = json.loads(proc.stdout.split("RESULT", 1)[1])
  assert out["heavy"] == []
  for name, want in expected.items():
    got = np.asarray(out["actions"][name])
    np.testing.assert_array_equal(got, want, err_msg=name)
  # The policies are not constant, the two
  # PPO seeds act differently (the file really holds seed 1) and the statistics
  # matter (without them the same weights act otherwise).
  for name in ("q", "dqn", "sac"):
    assert len(set(np.ravel(expected[name]).tolist())) > 1, name
  assert np.abs(expected["sac"]).max() <= 2.0     # Pendulum's torque bounds
  assert not np.array_equal(ppo_box_result.policy(box)[0], expected["ppo_box"])
  r = ppo_box_result
  plain = r.spec.make_policy(dataclasses.replace(r.config, normalize_obs=False), r.env,
                             r.env_params)
  seed1 = jax.tree.map(lambda x: x[1], r.state)
  assert np.abs(np.asarray(plain(seed1, box)) - expected["ppo_box"]).max() > 1e-4


def test_header_spaces_and_single_observations(ppo_box_result, tmp_path):
  path = export.export_policy(ppo_box_result, tmp_path / "sub" / "p.jaxpolicy")
  policy = export.load_policy(path)
  assert policy.metadata["algo"] == "ppo" and policy.metadata["seed_index"] == 0
  assert policy.metadata["observation_space"]["type"] == "box"
  assert policy.observation_space.shape == (3,)   # a gymnasium Box (installed here)
  np.testing.assert_array_equal(policy.action_space.low, [-2.0])
  np.testing.assert_array_equal(policy.action_space.high, [2.0])
  obs = box_obs(5, 3, 30.0)
  batch = policy(obs)
  assert batch.shape == (5, 1) and batch.dtype == np.float32
  assert np.all(np.abs(batch) <= 2.0)
  np.testing.assert_array_equal(policy(obs[2]), batch[2])
  with pytest.raises(ValueError, match=r"shape \(3,\)"):
    policy(np.zeros((5, 4), np.float32))


def test_discrete_observations_checked(q_result, tmp_path):
  policy = export.load_policy(export.export_policy(q_result, tmp_path / "q.jaxpolicy"))
  assert policy.metadata["observation_space"] == {"type": "discrete", "n": 16,
                                                  "shape": [], "dtype": "int32"}
  assert int(policy(5)) == int(q_result.policy(np.int32(5)))
  with pytest.raises(ValueError, match=r"\[0, 16\)"):
    policy(np.array([3, 16]))


def test_seed_index_validated(ppo_box_result, q_result, tmp_path):
  with pytest.raises(ValueError, match=r"seed_index must be in \[0, 2\).*got 2"):
    export.export_policy(ppo_box_result, tmp_path / "p", seed_index=2)
  with pytest.raises(TypeError, match="seed_index must be an integer"):
    export.export_policy(q_result, tmp_path / "p", seed_index=0.5)
  with pytest.raises(TypeError, match="TrainResult"):
    export.export_policy({"q": 1}, tmp_path / "p")
  with pytest.raises(ValueError, match="is a directory"):
    export.export_policy(q_result, tmp_path)
  with pytest.raises(ValueError, match="platforms"):
    export.export_policy(q_result, tmp_path / "p", platforms=("gpu3",))
  assert not os.path.exists(tmp_path / "p")


def test_missing_and_corrupt_files(q_result, tmp_path):
  with pytest.raises(FileNotFoundError, match="no policy file"):
    export.load_policy(tmp_path / "absent.jaxpolicy")
  (tmp_path / "text.jaxpolicy").write_text("hello")
  with pytest.raises(export.PolicyFileError, match="not a jaxrl policy file"):
    export.load_policy(tmp_path / "text.jaxpolicy")
  good = open(export.export_policy(q_result, tmp_path / "q.jaxpolicy"), "rb").read()
  (tmp_path / "cut.jaxpolicy").write_bytes(good[:20])
  with pytest.raises(export.PolicyFileError, match="truncated"):
    export.load_policy(tmp_path / "cut.jaxpolicy")
  head = len(export.MAGIC) + 4 + int.from_bytes(good[8:12], "little")
  (tmp_path / "bad.jaxpolicy").write_bytes(good[:head] + b"\x00garbage" * 8)
  with pytest.raises(export.PolicyFileError, match="corrupt"):
    export.load_policy(tmp_path / "bad.jaxpolicy")
