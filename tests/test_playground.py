"""MuJoCo Playground's DM Control Suite through `envs.make("playground/<Task>")`.

Tracing and compiling a task costs 10-50 s here (CheetahRun and the humanoids the
most), so every task's check (traced through the registry's whole stack, then two
compiled steps) runs when JAXRL_TEST_ALL_PLAYGROUND=1 (about 10 minutes), and CI
checks three: CartpoleSwingup, PointMass and ReacherEasy (whose build needs the
adapter's fix for Playground's version test).
"""

import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from envs import catalog
from envs.playground_env import PlaygroundEnv

TASKS = list(catalog.PLAYGROUND)
if os.environ.get("JAXRL_TEST_ALL_PLAYGROUND") == "1":
  CHECKED = TASKS
else:
  CHECKED = ["CartpoleSwingup", "PointMass", "ReacherEasy"]


def _load(task, **overrides):
  from mujoco_playground import registry  # pylint: disable=import-outside-toplevel
  return registry.load(task, config_overrides={"impl": "jax", **overrides})


def test_the_catalog_is_playgrounds_dm_control_suite():
  from mujoco_playground import registry  # pylint: disable=import-outside-toplevel
  assert tuple(registry.dm_control_suite.ALL_ENVS) == catalog.PLAYGROUND
  assert envs.names("playground") == [f"playground/{t}" for t in TASKS]
  assert len(TASKS) == 25


@pytest.mark.parametrize("task", CHECKED)
def test_task_traces_resets_and_steps_through_the_registry(task):
  env, params = envs.make(f"playground/{task}")
  base = env.unwrapped
  assert isinstance(base, PlaygroundEnv) and base.name == f"playground/{task}"
  if jax.default_backend() == "cpu":
    assert base.playground_env.mjx_model.impl.value == "jax"    # the CPU default
  assert envs.episode_limit(env, params) == 1000 == catalog.episode_limit(base.name)
  space, obs_space = env.action_space(params), env.observation_space(params)
  assert space.shape == (base.playground_env.action_size,)
  np.testing.assert_array_equal(space.low, -1.0)
  np.testing.assert_array_equal(space.high, 1.0)
  venv = envs.VecEnv(env, 2)
  obs, state = jax.jit(venv.reset)(jax.random.PRNGKey(0), params)
  assert obs.shape == (2,) + obs_space.shape and obs.dtype == jnp.float32
  step = jax.jit(venv.step)
  for t in range(2):
    k = jax.random.PRNGKey(t + 1)
    out = step(k, state, jax.random.uniform(k, (2,) + space.shape, minval=-1.0,
                                            maxval=1.0), params)
    assert out.obs.shape == obs.shape and np.isfinite(np.asarray(out.obs)).all()
    assert out.reward.shape == (2,) and out.reward.dtype == jnp.float32
    assert np.isfinite(np.asarray(out.reward)).all()
    assert out.terminated.dtype == jnp.bool_
    assert not np.asarray(out.terminated).any() and not np.asarray(out.truncated).any()
    # a scan carries step's state into step again: the same type as reset's
    assert jax.tree.structure(out.state) == jax.tree.structure(state)
    assert [(x.shape, x.dtype) for x in jax.tree.leaves(out.state)] == \
        [(x.shape, x.dtype) for x in jax.tree.leaves(state)]
    state = out.state
  assert step._cache_size() == 1


def test_steps_agree_with_playgrounds_own():
  # The same state and actions through envs.make's stack and through Playground's
  # own step: the same next physics state, observation and reward, step by step.
  theirs = _load("CartpoleSwingup")
  env, params = envs.make("playground/CartpoleSwingup", impl="jax")
  key = jax.random.PRNGKey(7)
  actions = jax.random.uniform(jax.random.PRNGKey(8), (40, 1), minval=-1.0, maxval=1.0)

  def ours_run(key):
    obs0, s = env.reset(key, params)
    def body(s, a):
      out = env.step(key, s, a, params)
      return out.state, (out.obs, out.reward, out.state.inner.data.qpos)
    return obs0, jax.lax.scan(body, s, actions)[1]

  def theirs_run(key):
    s = theirs.reset(key)
    def body(s, a):
      s = theirs.step(s, a)
      return s, (s.obs, s.reward, s.data.qpos)
    return s.obs, jax.lax.scan(body, s, actions)[1]

  (o0, (obs, rew, qpos)), (t0, (tobs, trew, tqpos)) = jax.jit(
      lambda k: (ours_run(k), theirs_run(k)))(key)
  np.testing.assert_array_equal(o0, t0)
  np.testing.assert_allclose(obs, tobs, rtol=0, atol=1e-6)
  np.testing.assert_allclose(rew, trew, rtol=0, atol=1e-6)
  np.testing.assert_allclose(qpos, tqpos, rtol=0, atol=1e-6)
  assert float(jnp.abs(qpos[-1] - qpos[0]).max()) > 1e-2   # the actions moved it


def test_episodes_restart_from_fresh_draws_not_a_cached_state():
  # Playground's BraxAutoResetWrapper goes back to each env's first state; the
  # registry's stack draws a new one: after a 3-step episode every env starts
  # from a cart position it has not started from before.
  env, params = envs.make("playground/CartpoleSwingup", episode_length=3)
  learner = envs.learner_env(env, 4)

  def run(key):
    obs, s = learner.reset(key, params)
    def body(s, k):
      out = learner.step(k, s, jnp.zeros((4, 1)), params)
      return out.state, (out.obs, out.truncated)
    return obs, jax.lax.scan(body, s, jax.random.split(key, 6))[1]

  first, (obs, truncated) = jax.jit(run)(jax.random.PRNGKey(3))
  truncated = np.asarray(truncated)
  assert truncated[2].all() and truncated[5].all() and truncated.sum() == 8
  starts = np.stack([np.asarray(first), np.asarray(obs[2]), np.asarray(obs[5])])
  cart = starts[..., 0]          # CartpoleSwingup observes the cart position first
  assert len(np.unique(np.round(cart, 6))) == cart.size, cart


def test_bad_arguments_are_named_before_anything_is_built():
  with pytest.raises(ValueError, match="unknown environment 'playground/CartpoleBalanse'"
                     ".*CartpoleBalance"):
    envs.make("playground/CartpoleBalanse")
  with pytest.raises(ValueError, match="DM Control Suite only"):
    envs.make("playground/Go1JoystickFlatTerrain")
  with pytest.raises(ValueError, match="unknown argument 'backend'.*config_overrides"):
    envs.make("playground/PointMass", backend="spring")
  with pytest.raises(ValueError, match="unknown config key 'sim_dtt'.*sim_dt"):
    envs.make("playground/PointMass", config_overrides={"sim_dtt": 0.01})
  with pytest.raises(TypeError, match="config_overrides must be a dict"):
    envs.make("playground/PointMass", config_overrides="impl=jax")
  with pytest.raises(ValueError, match="MJX impl.*'cuda'"):
    envs.make("playground/PointMass", impl="cuda")
  if jax.default_backend() == "cpu":
    with pytest.raises(ValueError, match="need a GPU"):
      envs.make("playground/PointMass", impl="warp")
  with pytest.raises(ValueError, match="disagree"):
    envs.make("playground/PointMass", impl="jax", config_overrides={"impl": "warp"})
  with pytest.raises(ValueError, match="vision=True observes pixels"):
    envs.make("playground/CartpoleBalance", config_overrides={"vision": True})
  with pytest.raises(ValueError, match="episode_length"):
    envs.make("playground/PointMass", episode_length=0)
  with pytest.raises(ValueError, match="rejected config_overrides"):
    envs.make("playground/PointMass", config_overrides={"episode_length": "long"})


def test_config_overrides_and_the_episode_arguments_reach_the_task():
  env, params = envs.make("playground/PointMass", config_overrides={"sim_dt": 0.01},
                          action_repeat=2, episode_length=101)
  assert env.unwrapped.playground_env.sim_dt == 0.01
  assert env.unwrapped.dt == 0.02 and envs.episode_limit(env, params) == 51
  assert isinstance(env.env, envs.ActionRepeat) and env.env.repeat == 2
  assert envs.rendering.frames_per_second(env) == pytest.approx(25.0)


def test_without_the_extra_make_names_it():
  # A Python where mujoco_playground cannot be imported: names() falls back to
  # the pinned catalog, make() says which extra to install.
  code = """if True:
    import sys
    sys.modules["mujoco_playground"] = None
    import envs
    assert len(envs.names("playground")) == 25
    try:
      envs.make("playground/PointMass")
    except ImportError as e:
      print(e)
  """
  from _scripts import script_env  # pylint: disable=import-outside-toplevel
  out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       env=script_env(), timeout=120, check=True).stdout
  assert "pip install 'jaxrl[playground]'" in out, out


def test_a_task_is_drawn_with_its_own_camera():
  env, params = envs.make("playground/CartpoleSwingup")
  _, state = jax.jit(env.reset)(jax.random.PRNGKey(0), params)
  draw = envs.rendering.Renderer(env, params)
  try:
    frame = draw(state)
    moved = draw(state._replace(inner=state.inner.replace(
        data=state.inner.data.replace(qpos=state.inner.data.qpos.at[1].set(1.5)))))
  finally:
    draw.close()
  assert frame.shape == (240, 320, 3) and frame.dtype == np.uint8
  assert frame.std() > 20 and not np.array_equal(frame, moved)   # the pole swung
  assert envs.rendering.frames_per_second(env) == pytest.approx(100.0)   # ctrl_dt 0.01


def test_gymnasium_check_env_passes_on_a_task():
  from gymnasium.utils.env_checker import check_env  # pylint: disable=import-outside-toplevel
  import warnings  # pylint: disable=import-outside-toplevel
  env = envs.to_gymnasium("playground/PointMass", render_mode="rgb_array",
                          episode_length=20)
  env.spec = None   # rebuilding it per render mode would compile the task again
  with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    check_env(env)
  advisory = ("infinity", "Not able to test alternative render modes")
  assert [str(w.message) for w in caught
          if not any(a in str(w.message) for a in advisory)] == []
  assert env.observation_space.shape == (4,) and env.action_space.shape == (2,)
  assert env.metadata["render_fps"] == pytest.approx(50.0)   # ctrl_dt 0.02
  frame = env.render()
  assert frame.shape == (240, 320, 3) and frame.std() > 5
  env.reset(seed=0)
  for t in range(1, 21):
    _, _, term, trunc, _ = env.step(np.zeros(2, np.float32))
    assert not term and trunc == (t == 20)


# PPO on CartpoleBalance, small. Doing nothing scores 696 over 8 episodes (the pole
# starts near upright and topples slowly; measured 2026-12-24): the bar lies far
# above it, near the maximum of 1000 (upright, centred, still on all 1000 steps).
# Measured at these settings: 941-981 at 300k and 990-1000 at 600k steps on both
# seeds of both learning rates; the best config's evaluate(8) 999.5 / 999.6. The
# test is compile-bound (a 1-config, 300k-step sweep compiles and runs in 80 s of
# the 4-config 600k sweep's 91 s here): the sweep's own evaluation, 8 deterministic
# episodes at its one curve point, is the check, without a second program.
LEARN = dict(total_steps=600_000, num_envs=64, num_steps=32, update_epochs=4,
             num_minibatches=4, normalize_obs=True, ent_coef=0.0, num_evals=1,
             eval_episodes=8, progress=False)
LEARN_BAR = 950


@pytest.mark.optimized
def test_ppo_learns_cartpole_balance_in_a_sweep_and_exports_the_best(tmp_path):
  # A sweep of two learning rates x two seeds in one program, on the registry's
  # playground task: the best config balances on both seeds, and its policy
  # exports, loads and acts as the trained one does.
  import jaxrl  # pylint: disable=import-outside-toplevel
  res = jaxrl.sweep("ppo", "playground/CartpoleBalance", {"lr": [1e-3, 3e-3]},
                    seeds=2, **LEARN)
  final = np.asarray(res.best_result.metrics["eval_return"])[:, -1]
  assert final.shape == (2,) and (final >= LEARN_BAR).all(), final
  path = res.best_result.export(str(tmp_path / "balance.jaxrl"))
  loaded = jaxrl.load_policy(path)
  env, params = envs.make("playground/CartpoleBalance")
  # jitted: MJX's reset run eagerly under vmap is 729 single-op programs, 35 s here
  obs = np.asarray(jax.jit(jax.vmap(lambda k: env.reset(k, params)[0]))(
      jax.random.split(jax.random.PRNGKey(5), 6)))
  np.testing.assert_allclose(loaded(obs), res.best_result.policy(obs)[0], atol=1e-5)


def test_ppo_playground_defaults_are_one_family_with_the_balance_task_its_own():
  from benchmarks import robots_trainers  # pylint: disable=import-outside-toplevel
  from jaxrl.deep import ppo, tuned  # pylint: disable=import-outside-toplevel
  family = ppo.defaults("playground/FingerSpin")          # no entry of its own
  assert family == ppo.defaults("playground/CartpoleSwingup")
  assert (family["num_envs"], family["num_steps"], family["lr"], family["gamma"],
          family["total_steps"]) == (64, 32, 3e-4, 0.99, 3_000_000)
  balance = ppo.defaults("playground/CartpoleBalance")
  assert (balance["lr"], balance["total_steps"]) == (1e-3, 1_000_000)
  assert {k: v for k, v in balance.items() if k not in ("lr", "total_steps")} == \
      {k: v for k, v in family.items() if k not in ("lr", "total_steps")}
  fields = set(ppo.Config.__dataclass_fields__) | set(ppo.HParams.__dataclass_fields__)
  assert set(family) <= fields and set(balance) <= fields
  assert len(tuned.provenance("ppo", "playground/CartpoleBalance")) == 2
  # the DMC race's jaxrl column trains with them
  own = robots_trainers.jaxrl_settings("playground/CartpoleBalance", None, {}, "ppo")
  assert {k: own[k] for k in balance} == balance, own


# ------------------------------------------------------------- the DMC ladder race
def test_dmc_race_scales_playgrounds_config_and_fixes_thresholds_once(tmp_path, monkeypatch,
                                                                     capsys):
  # Playground's own PPO config, num_envs and batch_size by one factor; a task's
  # threshold is 90% of one Playground-trainer run's best evaluation, written once
  # and never rewritten; a race refuses a task with none and gets the fixed one.
  from benchmarks import dmc_race, robots, robots_trainers  # pylint: disable=import-outside-toplevel
  from mujoco_playground.config import dm_control_suite_params as params  # pylint: disable=import-outside-toplevel
  source, hyper = dmc_race.playground_ppo_set("BallInCup")
  theirs = params.brax_ppo_config("BallInCup").to_dict()
  assert hyper["num_envs"] * 16 == theirs["num_envs"] == 2048
  assert hyper["batch_size"] * 16 == theirs["batch_size"]
  assert {k: v for k, v in hyper.items() if k not in ("num_envs", "batch_size")} == \
      {k: v for k, v in theirs.items() if k not in ("num_envs", "batch_size")}
  assert hyper["discounting"] == 0.95 and "brax_ppo_config" in source
  with pytest.raises(ValueError, match="does not divide"):
    dmc_race.playground_ppo_set("BallInCup", scale=3)
  with pytest.raises(ValueError, match="DMC ladder task"):
    dmc_race.env_of("HumanoidRun")
  assert robots_trainers.env_name("hopper") == "brax/hopper"
  assert robots_trainers.env_name("playground/PointMass") == "playground/PointMass"
  assert robots.rung_path("o", "playground/PointMass", "_dmc") == "o/robots_dmc_playground_PointMass.json"
  path = str(tmp_path / "thresholds.json")
  calls = []
  monkeypatch.setattr(robots_trainers, "Evaluator", lambda *a, **k: None)
  monkeypatch.setattr(robots_trainers, "brax_run", lambda env, backend, seed, h, cap, *a: (
      calls.append((env, backend, seed, h["num_envs"], cap)) or
      {"curve": {"step": [1, 2, 3], "eval_return": [100.0, 800.0, 700.0],
                 "seconds": [1.0, 2.0, 3.0]}}))
  with pytest.raises(ValueError, match="no threshold is fixed for PointMass"):
    dmc_race.race_task("PointMass", str(tmp_path), thresholds=path)
  rec = dmc_race.fix_threshold("PointMass", path)
  assert calls == [("playground/PointMass", None, dmc_race.THRESHOLD_SEED, 128,
                    dmc_race.CAP_S["PointMass"])]
  assert dmc_race.THRESHOLD_SEED < 1000          # a tuning seed, not a reporting one
  assert rec["threshold"] == pytest.approx(720.0) and rec["best_eval"] == 800.0
  assert dmc_race.threshold_of("PointMass", path) == pytest.approx(720.0)
  with pytest.raises(ValueError, match="never rewritten"):
    dmc_race.fix_threshold("PointMass", path)
  got = {}
  monkeypatch.setattr(robots, "run_rung", lambda env, rung, out, tag, algo, seeds,
                      columns, **kw: got.update(env=env, rung=rung, tag=tag, **kw))
  dmc_race.race_task("PointMass", str(tmp_path), thresholds=path)
  assert got["env"] == "playground/PointMass" and got["rung"].backend is None
  assert got["threshold"] == pytest.approx(720.0) and got["tag"] == "_dmc"
  assert got["brax_set"][1] == dmc_race.playground_ppo_set("PointMass")[1]
  # A trainer that never scores gives no threshold (DMC returns are >= 0, so 90% of
  # 0 lies above no policy): recorded as void, and the task is refused a race.
  monkeypatch.setattr(robots_trainers, "brax_run", lambda *a: {"curve": {
      "step": [1, 2], "eval_return": [0.0, 0.0], "seconds": [1.0, 2.0]}})
  dmc_race.main(["--fix-threshold", "FingerSpin", "--thresholds", path])
  assert "FingerSpin: threshold none: Playground's trainer scored 0" in capsys.readouterr().out
  rec = dmc_race.read_thresholds(path)["FingerSpin"]
  assert rec["threshold"] is None and "scored 0 at best" in rec["void"]
  with pytest.raises(ValueError, match="FingerSpin has no threshold, and is not raced"):
    dmc_race.race_task("FingerSpin", str(tmp_path), thresholds=path)
  with pytest.raises(ValueError, match="never rewritten"):
    dmc_race.fix_threshold("FingerSpin", path)
  # README's sentence on the thresholds comes from the file: here, PointMass's 720
  # (its best, 800, not the last point) and FingerSpin void; the rest not fixed yet.
  text = dmc_race.readme_block(dmc_race.read_thresholds(path))
  assert "PointMass 720.0 (800.0)" in text and "last evaluation" not in text
  assert "FingerSpin none (Playground's trainer scored 0 at best" in text
  assert "Not fixed yet: CartpoleBalance, CartpoleSwingup" in text


def test_the_readme_thresholds_are_generated_from_the_committed_file():
  from benchmarks import dmc_race  # pylint: disable=import-outside-toplevel
  fixed = dmc_race.read_thresholds()
  with open(dmc_race.README) as f:
    text = f.read()
  start = text.index(dmc_race.BEGIN) + len(dmc_race.BEGIN)
  assert text[start:text.index(dmc_race.END)].strip() == dmc_race.readme_block(fixed)
  for task, rec in fixed.items():
    assert rec["commit"] and rec["machine"]["cpu"] and rec["cap_s"] == dmc_race.CAP_S[task]
    if rec["threshold"] is not None:
      assert rec["threshold"] == pytest.approx(dmc_race.THRESHOLD_SHARE * rec["best_eval"])
      assert rec["best_eval"] == max(rec["run"]["curve"]["eval_return"])
  # The race block too, from the committed rung files; each raced at its task's
  # fixed threshold and cap, on the reporting seeds, with its machine recorded.
  start = text.index(dmc_race.RACE_BEGIN) + len(dmc_race.RACE_BEGIN)
  recs = dmc_race.race_files()
  assert text[start:text.index(dmc_race.RACE_END)].strip() == dmc_race.race_block(recs)
  from benchmarks import race  # pylint: disable=import-outside-toplevel
  for rec in recs:
    task = rec["env"].split("/", 1)[1]
    assert rec["threshold"] == fixed[task]["threshold"], task
    assert rec["cap_s"] == dmc_race.CAP_S[task] and rec["complete"], task
    assert rec["seeds"] == list(race.REPORT_SEEDS) and rec["machine"]["commit"], task
    assert all(len(runs) == len(rec["seeds"]) for runs in rec["runs"].values()), task
  block = dmc_race.race_block(recs)
  for rec in recs:
    assert f"{rec['env']}'s evaluation grids" in block
  # Each trainer's evaluation grid, from its curves: the first point past step 0.
  runs = [{"curve": {"step": [0, 10, 20], "seconds": [1.0, 5.0, 9.0],
                     "eval_return": [0.0, 50.0, 60.0]}},
          {"curve": {"step": [10, 20], "seconds": [7.0, 9.0], "eval_return": [40.0, 1.0]}}]
  assert dmc_race._grid("jaxrl", runs) == \
      "jaxrl's first past step 0 at 10 steps, 5-7 s, returning 40.0-50.0"
  assert dmc_race.race_block([]) == "No task raced yet."


def test_the_iqm_at_equal_wall_time_takes_the_policy_each_run_holds_then():
  from benchmarks import dmc_race  # pylint: disable=import-outside-toplevel
  c = {"step": [0, 10, 20], "eval_return": [0.0, 500.0, 900.0], "seconds": [5.0, 50.0, 80.0]}
  assert dmc_race.return_at_time(c, 4.0) is None          # nothing evaluated yet
  assert dmc_race.return_at_time(c, 50.0) == 500.0        # its last evaluation by then
  assert dmc_race.return_at_time(c, 1e4) == 900.0         # past its end: its final one
  late = {"step": [10], "eval_return": [1000.0], "seconds": [100.0]}
  recs = [{"env": "playground/A", "runs": {"jaxrl": [{"curve": c}, {"curve": c}],
                                           "brax": [{"curve": late}, {"curve": late}]}},
          {"env": "playground/B", "runs": {"jaxrl": [{"curve": late}, {"curve": c}],
                                           "brax": [{"curve": c}, {"curve": late}]}}]
  res = dmc_race.iqm_at_times(recs, (60.0, 120.0))
  at60 = res["jaxrl"][0]
  # jaxrl at 60 s: 0.5, 0.5, 0 (no policy yet counts 0), 0.5 -> IQM of the middle two
  assert at60["seconds"] == 60.0 and at60["n"] == 4 and at60["iqm"] == pytest.approx(0.5)
  assert res["brax"][0]["iqm"] == pytest.approx(0.0)       # 0, 0, 0.5, 0
  assert res["jaxrl"][1]["iqm"] == pytest.approx(0.9)      # 0.9, 0.9, 1.0, 0.9
  assert res["jaxrl"][1]["iqm_ci"][0] <= 0.9 <= res["jaxrl"][1]["iqm_ci"][1]
  line = dmc_race.iqm_line(recs, (60.0, 120.0))
  assert "over A, B (4 jaxrl and 4 Brax runs" in line and "60 s: jaxrl 0.50" in line
