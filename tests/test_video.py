"""jaxrl.policy_io.video: episodes of a policy drawn and written as mp4/gif, read back."""

import imageio.v2 as iio
import jax
import numpy as np
import pytest

import envs
import jaxrl
from jaxrl.policy_io import video
from jaxrl.algorithms import ALGORITHMS, as_leaves, split_settings

# The shortest walk on the non-slippery 4x4 lake (SFFF/FHFH/FFFH/HFFG), LEFT 0,
# DOWN 1, RIGHT 2, UP 3: 0 -R-> 1 -R-> 2 -D-> 6 -D-> 10 -D-> 14 -R-> 15 (G).
ROUTE = [(0, 2), (1, 2), (2, 1), (6, 1), (10, 1), (14, 2)]


def untrained(algo, env_name, env_kwargs=None, **settings):
  """A TrainResult at the learner's initial state (no training)."""
  spec = ALGORITHMS[algo]
  env, params = envs.make(env_name, **(env_kwargs or {}))
  config, hp = split_settings(spec, settings)
  state = jax.jit(spec.make_program(config, env, params).init)(
      jax.random.PRNGKey(0), as_leaves(hp))
  return jaxrl.TrainResult(algo, env_name, config, hp, state, {}, 1, env, params, spec)


@pytest.fixture(scope="module")
def lake():
  """Greedy on a Q table that prefers exactly the route's actions."""
  r = untrained("q_learning", "tabular/frozen_lake", {"slippery": False})
  q = np.zeros((16, 4), np.float32)
  for x, u in ROUTE:
    q[x, u] = 1.0
  r.state = r.state._replace(q=jax.numpy.asarray(q))
  return r


def read_frames(path):
  return np.stack([f for f in iio.get_reader(path)])   # the mp4 reader has no len


def test_mp4_has_one_frame_per_state(lake, tmp_path):
  path = lake.render(tmp_path / "out" / "lake.mp4", episodes=2)   # TrainResult.render
  frames = read_frames(path)
  # 6 steps to G: states x_0 .. x_6, 7 frames per episode, two episodes.
  assert frames.shape == (14, 240, 320, 3)
  assert frames.std() > 20   # not blank
  # Below the caption (its top 32 rows: episode and step numbers) the agent moves
  # every step, beyond codec noise, and both episodes are the same walk.
  board = frames[:, 32:].astype(np.int16)
  moves = np.abs(np.diff(board[:7], axis=0)).mean(axis=(1, 2, 3))
  assert np.all(moves > 0.2), moves
  assert np.abs(board[:7] - board[7:]).mean() < 0.1 * moves.min()


def test_gif_frames_match_the_episode_length(tmp_path):
  # CartPole pays 1 per step, so an episode's return is its length T: T + 1 frames.
  r = untrained("ppo", "gymnax/CartPole-v1", hidden=(16,), num_envs=2)
  drawn, (ep,) = video.episode_frames(r, episodes=1, seed=3, width=160, height=128)
  length = int(ep.rewards.sum())
  assert len(ep.states) == length + 1 and 5 < length < 500
  path = video.write_video(drawn, str(tmp_path / "cartpole.gif"), fps=30)
  frames = iio.mimread(path)
  assert len(frames) == length + 1
  assert frames[0].shape[:2] == (128, 160)
  assert min(np.asarray(f)[..., :3].std() for f in frames) > 5


def test_bad_arguments_write_nothing(lake, tmp_path):
  with pytest.raises(ValueError, match="video format"):
    video.render_episodes(lake, tmp_path / "lake.avi")
  with pytest.raises(ValueError, match="Brax"):
    video.render_episodes(lake, tmp_path / "lake.html")
  with pytest.raises(ValueError, match="episodes"):
    video.render_episodes(lake, tmp_path / "lake.mp4", episodes=0)
  with pytest.raises(ValueError, match=r"seed_index must be in \[0, 1\)"):
    video.render_episodes(lake, tmp_path / "lake.mp4", seed_index=1)
  with pytest.raises(TypeError, match="TrainResult"):
    video.render_episodes("lake", tmp_path / "lake.mp4")
  assert list(tmp_path.iterdir()) == []


def walk(env_name, actions, env_kwargs=None):
  """The states (x_0 and one per action) of `actions` from a reset of `env_name`."""
  env, params = envs.make(env_name, **(env_kwargs or {}))
  _, s = env.reset(jax.random.PRNGKey(0), params)
  states = [s]
  for i, u in enumerate(actions):
    s = env.step(jax.random.PRNGKey(i), s, u, params).state
    states.append(s)
  return env, params, states


@pytest.mark.parametrize("env_name, actions, env_kwargs", [
    ("gymnax/CartPole-v1", [0, 0, 1, 1, 1, 0], None),
    ("tabular/frozen_lake", [u for _, u in ROUTE], {"slippery": False})])
def test_kept_figure_draws_what_a_fresh_one_does(env_name, actions, env_kwargs):
  # One Renderer keeps its figure and moves the artists; a fresh Renderer draws
  # each state on a new figure. Captions come and go (the axes move with them).
  env, params, states = walk(env_name, actions, env_kwargs)
  texts = [None if t % 3 == 0 else f"step {t}" for t in range(len(states))]
  draw = envs.rendering.Renderer(env, params, 160, 128)
  kept = [draw(s, text=txt) for s, txt in zip(states, texts)]
  for t, (s, txt) in enumerate(zip(states, texts)):
    fresh = envs.rendering.Renderer(env, params, 160, 128)(s, text=txt)
    assert fresh.shape == (128, 160, 3) and fresh.dtype == np.uint8
    assert np.array_equal(kept[t], fresh), t
  # Every step moves the cart or the agent: no frame repeats the one before it.
  assert all(not np.array_equal(a, b) for a, b in zip(kept[:-1], kept[1:]))
  # Without captions too (the caption alone would differ between steps).
  bare = [draw(s) for s in states]
  assert all(not np.array_equal(a, b) for a, b in zip(bare[:-1], bare[1:]))


def _brax_frame(draw, q):
  """A frame of a Brax model at positions q (velocities zero): the renderer reads
  only the pipeline state's q and qd."""
  from types import SimpleNamespace
  ps = SimpleNamespace(q=np.asarray(q, np.float32), qd=np.zeros(len(q), np.float32))
  return draw(SimpleNamespace(pipeline_state=ps))


def test_a_brax_model_without_floor_or_sky_gets_both_and_a_tracking_camera():
  # inverted_pendulum's model has no floor, no sky and no camera: MuJoCo alone
  # draws it on black. The frame has a sky (blue over red, not black) above and
  # a lit floor below, and the camera follows the cart along its rail.
  env, params = envs.make("brax/inverted_pendulum", backend="spring")
  base = envs.rendering.base_env(env)
  draw = envs.rendering.Renderer(base, params)
  try:
    still, moved = _brax_frame(draw, [0.0, 0.0]), _brax_frame(draw, [0.8, 0.0])
  finally:
    draw.close()
  assert still.shape == (240, 320, 3)
  assert not (~still.any(-1)).any()          # no black background left
  top, bottom = still[:10].reshape(-1, 3).mean(0), still[-10:].reshape(-1, 3).mean(0)
  assert top[2] > top[0] + 20 and top.mean() > 150, top          # sky
  assert bottom.mean() > 100 and abs(bottom[2] - bottom[0]) < 20, bottom   # grey floor
  # The pole (the darkest columns) stays at the same place in the image while the
  # cart moves 0.8 along the rail: the camera tracked it (the floor and rail move).
  dark = lambda f: np.argmax((f[:100].astype(int).sum(-1) < 200).sum(0))
  assert abs(dark(still) - dark(moved)) <= 2
  assert not np.array_equal(still, moved)


def test_a_brax_locomotion_model_keeps_its_own_camera_floor_and_sky():
  env, params = envs.make("brax/hopper", backend="spring")
  base = envs.rendering.base_env(env)
  draw = envs.rendering.Renderer(base, params)
  try:
    mj = draw._mujoco
    assert mj.camera == 0 and mj._floor is None and mj._sky is None
    assert mj.model is base.brax_env.sys.mj_model   # not copied: nothing changed
    frame = _brax_frame(draw, np.asarray(mj.model.qpos0))
  finally:
    draw.close()
  assert frame.std() > 20 and frame.mean() > 60
