"""Watch a trained policy: episodes of its deterministic actions as a video.

    jaxrl.policy_io.video.render_episodes(result, "cartpole.mp4", episodes=2)   # or .gif
    jaxrl.policy_io.video.render_episodes(result, "ant.html")    # Brax: brax.io.html viewer

Each episode is rolled out under one jit (the policy's greedy or mean action, its
normaliser included, as `TrainResult.evaluate` acts), to its end or the env's
episode limit; every state from the first to the last is drawn by
`envs.rendering.Renderer` (MuJoCo's offscreen renderer for Brax and MJX, headless
through EGL; matplotlib for gymnax and tabular envs) and written as mp4 with
imageio (through imageio-ffmpeg's bundled ffmpeg) or as gif with Pillow. An
episode of T steps gives T + 1 frames.
"""

from __future__ import annotations

import os
import warnings
from typing import Any, NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np

import envs
from envs import checks, rendering
from envs.brax_env import BraxEnv
from jaxrl.policy_io.export import _check_seed_index, _one_seed

FORMATS = (".mp4", ".gif", ".html")


class Episode(NamedTuple):
  """One rolled-out episode on the host: T + 1 states, T rewards."""
  states: list          # env states (unbatched pytrees of numpy arrays), x_0 .. x_T
  observations: list    # o_0 .. o_T
  rewards: np.ndarray   # [T]


def rollout_episodes(result: Any, episodes: int = 1, seed: int = 0,
                     seed_index: int = 0) -> list[Episode]:
  """`episodes` episodes of `result`'s deterministic policy (seed `seed_index`)."""
  episodes = checks.int_at_least(episodes, "episodes", 1)
  checks.seed(seed)
  seed_index = _check_seed_index(seed_index, result.num_seeds)
  env, params = result.env, result.env_params
  policy = result.spec.make_policy(result.config, env, params)
  state = _one_seed(result.state, seed_index, result.num_seeds)
  horizon = envs.episode_limit(env, params)
  if getattr(result, "recurrent", False):   # the core carried through the episode
    carry = jax.tree.map(lambda x: x[0] if result.num_seeds > 1 else x,
                         result.initial_carry((1,)))

    def act(c, o):
      a, c = policy(state, o[None], c)
      return c, a[0]
    run = jax.jit(lambda key: _rollout(env, params, act, horizon, key, carry))
  else:
    run = jax.jit(lambda key: _rollout(env, params, lambda o: policy(state, o[None])[0],
                                       horizon, key))
  key = jax.random.PRNGKey(seed)
  return [_host_episode(*jax.device_get(run(jax.random.fold_in(key, i))))
          for i in range(episodes)]


def _rollout(env, params, act, horizon: int, key, carry=None):
  """x_0 and `horizon` steps of one episode, with the step where it ended (with
  `carry`, a recurrent policy's: act(carry, obs) -> (carry, action))."""
  k_reset, key = jax.random.split(key)
  obs0, s0 = env.reset(k_reset, params)

  def step(loop, k):
    obs, s, h = loop
    if carry is None:
      a = act(obs)
    else:
      h, a = act(h, obs)
    out = env.step(k, s, a, params)
    return (out.obs, out.state, h), (out.obs, out.state, out.reward,
                                     out.terminated | out.truncated)

  _, (obs, states, rewards, done) = jax.lax.scan(step, (obs0, s0, carry),
                                                 jax.random.split(key, horizon))
  # Episode length: up to and including the first done step (the horizon if none).
  length = jnp.where(done.any(), jnp.argmax(done) + 1, horizon)
  return obs0, s0, obs, states, rewards, length


def _host_episode(obs0, s0, obs, states, rewards, length) -> Episode:
  T = int(length)
  at = lambda tree, t: jax.tree.map(lambda x: x[t], tree)
  return Episode([s0] + [at(states, t) for t in range(T)],
                 [obs0] + [obs[t] for t in range(T)], np.asarray(rewards[:T]))


def render_episodes(result: Any, path: str | os.PathLike, episodes: int = 1, *,
                    seed: int = 0, seed_index: int = 0, fps: Optional[float] = None,
                    width: int = 320, height: int = 240) -> str:
  """Writes `episodes` episodes of `result`'s deterministic policy to `path`.

  Args:
    result: a `jaxrl.TrainResult`.
    path: ``.mp4`` or ``.gif`` (any env), or ``.html`` (Brax: brax.io.html's
      interactive viewer, which loads its script from a CDN when opened).
    episodes: episodes, one after the other.
    seed: PRNG seed of the episodes' initial states and dynamics.
    seed_index: which seed's policy when result.num_seeds > 1.
    fps: frames per second (default: real time for Brax, 30 for gymnax, 4 for
      tabular envs).
    width, height: frame size in pixels (video codecs prefer multiples of 16).
  Returns:
    The path written.
  Raises:
    ValueError: bad arguments, before anything is rolled out.
    envs.rendering.RenderError: MuJoCo found no headless OpenGL (EGL or OSMesa);
      the message says what to install.
  """
  path, ext = _check_path(path, result)
  if fps is not None:
    checks.positive_float(fps, "fps")
  if ext == ".html":
    return _write_html(result.env, rollout_episodes(result, episodes, seed, seed_index),
                       path)
  frames, _ = episode_frames(result, episodes, seed=seed, seed_index=seed_index,
                             width=width, height=height)
  return write_video(frames, path, fps or rendering.frames_per_second(result.env))


def episode_frames(result: Any, episodes: int = 1, *, seed: int = 0,
                   seed_index: int = 0, width: int = 320,
                   height: int = 240) -> tuple[list[np.ndarray], list[Episode]]:
  """The frames (uint8 [height, width, 3], T + 1 per episode of T steps) and the
  episodes of `result`'s deterministic policy; see `render_episodes`."""
  draw = rendering.Renderer(result.env, result.env_params, width, height)
  try:
    eps = rollout_episodes(result, episodes, seed, seed_index)
    frames = [draw(s, o, text=_caption(result, i, t, ep.rewards[:t].sum()))
              for i, ep in enumerate(eps)
              for t, (s, o) in enumerate(zip(ep.states, ep.observations))]
  finally:
    draw.close()
  return frames, eps


def _caption(result: Any, episode: int, t: int, ret: float) -> str:
  return f"{result.algo} on {result.env_name}  episode {episode + 1}  step {t}  " \
         f"return {ret:.4g}"


def check_video_path(path: Any) -> tuple[str, str]:
  """(path, extension) of a video file name, checked eagerly (for a CLI flag)."""
  if not isinstance(path, (str, os.PathLike)) or not os.fspath(path):
    raise TypeError(f"path must be a file path, got {path!r}")
  path = os.fspath(path)
  ext = os.path.splitext(path)[1].lower()
  checks.one_of(ext, "video format (file extension)", FORMATS)
  return path, ext


def _check_path(path: Any, result: Any) -> tuple[str, str]:
  for attr in ("spec", "state", "env", "env_params", "num_seeds"):
    if not hasattr(result, attr):
      raise TypeError(f"render_episodes expects the TrainResult that jaxrl.train "
                      f"returns, got {type(result).__name__}")
  path, ext = check_video_path(path)
  brax = isinstance(rendering.base_env(result.env), BraxEnv)
  if ext == ".html" and not brax:
    raise ValueError(f"an .html viewer is for Brax envs; {result.env_name} is not "
                     "one: write an .mp4 or .gif")
  if not rendering.can_render(result.env):
    raise ValueError(f"{result.env_name} cannot be drawn (no MuJoCo model); "
                     "write an .html viewer instead" if brax else
                     f"{result.env_name} cannot be drawn")
  return path, ext


def write_video(frames: list, path: str, fps: float) -> str:
  """Writes uint8 RGB frames [H, W, 3] as an mp4 (H.264) or gif, by extension."""
  if not frames:
    raise ValueError("no frames to write")
  try:
    import imageio.v2 as iio  # pylint: disable=import-outside-toplevel
  except ImportError:
    raise ImportError("videos need imageio and imageio-ffmpeg: pip install "
                      "'jaxrl[video]'") from None
  os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
  if path.lower().endswith(".gif"):
    from PIL import Image  # pylint: disable=import-outside-toplevel
    # Pillow's default (median cut) palette costs ~6 ms a 320x240 frame; its fast
    # octree ~1.5 ms, and comes closer to the drawn colours.
    images = [Image.fromarray(np.asarray(f, np.uint8)).quantize(
        256, method=Image.Quantize.FASTOCTREE) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:],
                   duration=1000.0 / fps, loop=0)
    return path
  with warnings.catch_warnings():
    # imageio-ffmpeg starts ffmpeg with subprocess (fork then exec at once, no JAX
    # in the child), which JAX's at-fork hook warns about regardless.
    warnings.filterwarnings("ignore", message=r"os\.fork\(\) was called",
                            category=RuntimeWarning)
    try:
      writer = iio.get_writer(path, fps=fps, codec="libx264", quality=7,
                              macro_block_size=16, ffmpeg_log_level="error")
    except (ImportError, ValueError, RuntimeError) as e:
      raise ImportError(f"writing mp4 needs imageio-ffmpeg (pip install "
                        f"'jaxrl[video]'): {e}") from None
    with writer:
      for f in frames:
        writer.append_data(np.asarray(f, np.uint8))
  return path


def _write_html(env: Any, episodes: list, path: str) -> str:
  from brax.io import html  # pylint: disable=import-outside-toplevel
  base = rendering.base_env(env)
  states = [rendering.base_state(env, s).pipeline_state
            for ep in episodes for s in ep.states]
  text = html.render(base.brax_env.sys, states)
  os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
  with open(path, "w") as f:
    f.write(text)
  return path
