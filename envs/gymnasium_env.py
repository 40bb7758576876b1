"""Any registry environment as a Gymnasium environment, N copies as a VectorEnv.

    env = envs.to_gymnasium("gymnax/CartPole-v1")            # a gymnasium.Env
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

    venv = to_gymnasium_vector("brax/ant", num_envs=64, backend="spring")
    obs, info = venv.reset(seed=0)                           # obs [64, 27]

Spaces: `Discrete(n)` (observations as numpy int64, Gymnasium's dtype) and
`Box(low, high, shape, float32)` with the env's own bounds. `reset(seed=s)` seeds
Gymnasium's `np_random`, and every reset draws its JAX key from it, so seeded runs
repeat exactly. `terminated` is the MDP's termination, `truncated` the episode
limit (the registry's `TimeLimit` for tabular and Brax envs, gymnax's own), kept
apart as in `envs`. `render_mode="rgb_array"` draws frames with `envs.rendering`
(MuJoCo for Brax, matplotlib otherwise). Reset and step are jitted once per
instance; each call is one dispatch and one transfer to the host.

The vector env steps all N copies in one jitted call and resets finished ones in
the same step (`AutoresetMode.SAME_STEP`, through `envs.AutoReset`): the returned
observation is the next episode's first, and ``info["final_obs"]`` (with the mask
``info["_final_obs"]``) holds the last observation of the episodes that ended.

`envs.register_gymnasium()` puts every registry env behind `gymnasium.make` and
`gymnasium.make_vec`, as "jaxrl-gymnax/CartPole-v1" and so on
(`envs.gymnasium_registration`).
"""

from __future__ import annotations

import functools
from typing import Any, Optional

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium.envs.registration import EnvSpec
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from envs import checks, rendering
from envs.core import Environment
from envs.registry import make
from envs.spaces import Discrete
from envs.wrappers import AutoReset, TimeLimit, VecEnv, episode_limit

RENDER_MODES = ("rgb_array",)


def to_gymnasium(name: str, *, render_mode: Optional[str] = None,
                 **kwargs: Any) -> "GymnasiumEnv":
  """`envs.make(name, **kwargs)` as a `gymnasium.Env` (with a spec, so
  `env.spec.make()` rebuilds it)."""
  env, params = make(name, **kwargs)
  g = GymnasiumEnv(env, params, render_mode=render_mode)
  g.spec = _spec(name, kwargs, functools.partial(to_gymnasium, name))
  return g


def to_gymnasium_vector(name: str, num_envs: int, *, render_mode: Optional[str] = None,
                        max_episode_steps: Optional[int] = None,
                        **kwargs: Any) -> "GymnasiumVectorEnv":
  """`num_envs` copies of `envs.make(name, **kwargs)` as a `gymnasium.vector.VectorEnv`;
  `max_episode_steps` cuts episodes shorter than the env's own limit (None: that
  limit; a longer one is the env's own argument: tabular max_steps, Brax
  episode_length)."""
  num_envs = checks.int_at_least(num_envs, "num_envs", 1)
  env, params = make(name, **kwargs)
  if max_episode_steps is not None:
    env = _shorter(env, params, name, max_episode_steps)
  g = GymnasiumVectorEnv(env, params, num_envs, render_mode=render_mode)
  g.spec = _spec(name, kwargs, functools.partial(to_gymnasium, name))
  return g


def _shorter(env: Environment, params: Any, name: str, max_steps: Any) -> Environment:
  """`env` under a `TimeLimit` of `max_steps` (at most the env's own limit)."""
  max_steps = checks.int_at_least(max_steps, "max_episode_steps", 1)
  limit = episode_limit(env, params, default=None)   # None: the env has none
  if limit is not None and max_steps > limit:
    raise ValueError(f"max_episode_steps={max_steps} is longer than {name}'s own "
                     f"episode limit {limit}: lengthen that with the env's argument "
                     "(tabular max_steps=, Brax episode_length=)")
  return env if max_steps == limit else TimeLimit(env, max_steps)


def _spec(name: str, kwargs: dict, entry_point) -> EnvSpec:
  return EnvSpec(id=name, entry_point=entry_point, kwargs=dict(kwargs),
                 nondeterministic=False, disable_env_checker=True)


def gymnasium_space(space: Any) -> gym.Space:
  """An envs space as a Gymnasium space (bounds must be concrete)."""
  if isinstance(space, Discrete):
    return gym.spaces.Discrete(int(space.n))
  if not checks.is_concrete((space.low, space.high)):
    raise ValueError("the space's bounds depend on traced params: build the "
                     "Gymnasium env from concrete params")
  return gym.spaces.Box(np.asarray(space.low, np.float32), np.asarray(space.high,
                        np.float32), tuple(space.shape), np.float32)


def _check_env(env: Any, params: Any, render_mode: Optional[str]) -> Any:
  if not isinstance(env, Environment):
    raise TypeError(f"expected an envs.Environment, got {type(env).__name__}")
  if env.batch_shape:
    raise ValueError(f"{env.name} is already batched {env.batch_shape}; give the "
                     "single env (GymnasiumVectorEnv batches it)")
  if render_mode is not None:
    modes = RENDER_MODES if rendering.can_render(env) else ()
    checks.one_of(render_mode, f"render_mode of {env.name}", modes)
  return env.default_params() if params is None else params


def _render_metadata(env: Environment) -> dict:
  """Gymnasium's render metadata: none for an env `rendering` cannot draw (Brax's
  `fast` has no physics system, so no control step to take a frame rate from)."""
  if not rendering.can_render(env):
    return {"render_modes": [], "render_fps": None}
  return {"render_modes": list(RENDER_MODES),
          "render_fps": rendering.frames_per_second(env)}


def _strong(tree: Any) -> Any:
  """Leaves without weak types: a Brax state's info["time_out"] is weakly typed
  after reset and strongly after a step, which would compile step twice."""
  return jax.tree.map(lambda x: jnp.asarray(x, jnp.result_type(x)), tree)


def _jax_key(rng: np.random.Generator) -> jax.Array:
  return jax.random.PRNGKey(int(rng.integers(0, 2 ** 31 - 1)))


def _host_obs(obs: Any, discrete: bool) -> np.ndarray:
  obs = np.asarray(obs)
  return obs.astype(np.int64)[()] if discrete else obs.astype(np.float32, copy=False)


def _device_action(space: gym.Space, action: Any, batch: tuple = ()) -> np.ndarray:
  """A Gymnasium action (or batch of them) as the envs action, checked eagerly."""
  a = np.asarray(action)
  want = batch + tuple(space.shape)
  if a.shape != want:
    raise ValueError(f"expected an action of shape {want} for {space}, got {action!r}")
  if isinstance(space, gym.spaces.Discrete):
    if a.dtype.kind not in "iu" or (a.size and (a.min() < 0 or a.max() >= space.n)):
      raise ValueError(f"expected integer actions in [0, {space.n}), got {action!r}")
    return a.astype(np.int32)
  if not np.all(np.isfinite(a)):
    raise ValueError(f"expected finite actions for {space}, got {action!r}")
  return a.astype(np.float32)


class GymnasiumEnv(gym.Env):
  """One `envs.Environment` (unbatched) behind Gymnasium's `Env` API."""

  def __init__(self, env: Environment, params: Any = None, *,
               render_mode: Optional[str] = None, width: int = 320, height: int = 240):
    self.params = _check_env(env, params, render_mode)
    self.env = env
    self.observation_space = gymnasium_space(env.observation_space(self.params))
    self.action_space = gymnasium_space(env.action_space(self.params))
    self._discrete_obs = isinstance(self.observation_space, gym.spaces.Discrete)
    self.metadata = _render_metadata(env)
    self.render_mode = render_mode
    self._size = (width, height)
    self._renderer = None
    self._state = self._obs = self._key = None
    self._reset_fn = jax.jit(self._reset_pure)
    self._step_fn = jax.jit(self._step_pure)

  def _reset_pure(self, key, params):
    k_reset, key = jax.random.split(key)
    obs, state = self.env.reset(k_reset, params)
    return obs, _strong(state), key

  def _step_pure(self, key, state, action, params):
    k_step, key = jax.random.split(key)
    out = self.env.step(k_step, state, action, params)
    return key, out._replace(state=_strong(out.state))

  def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
    """A new episode; its JAX key comes from `np_random` (seeded by `seed`)."""
    super().reset(seed=seed)
    obs, self._state, self._key = self._reset_fn(_jax_key(self.np_random), self.params)
    self._obs = obs
    return _host_obs(jax.device_get(obs), self._discrete_obs), {}

  def step(self, action: Any):
    if self._state is None:
      raise RuntimeError("call reset() before step()")
    a = _device_action(self.action_space, action)
    self._key, out = self._step_fn(self._key, self._state, a, self.params)
    self._state, self._obs = out.state, out.obs
    obs, reward, term, trunc, info = jax.device_get(
        (out.obs, out.reward, out.terminated, out.truncated, out.info))
    return (_host_obs(obs, self._discrete_obs), float(reward), bool(term), bool(trunc),
            {k: np.asarray(v) for k, v in info.items()})

  def render(self):
    """An RGB frame of the current state (render_mode "rgb_array"), else None."""
    if self.render_mode is None:
      gym.logger.warn("render() was called without a render_mode; make the env with "
                      "render_mode='rgb_array'")
      return None
    if self._state is None:
      raise RuntimeError("call reset() before render()")
    if self._renderer is None:
      self._renderer = rendering.Renderer(self.env, self.params, *self._size)
    return self._renderer(self._state, self._obs)

  def close(self):
    if self._renderer is not None:
      self._renderer.close()
      self._renderer = None


class GymnasiumVectorEnv(VectorEnv):
  """N copies of one `envs.Environment`, stepped together in one jitted call.

  Autoreset mode SAME_STEP (see the module docstring); rewards float64,
  terminations and truncations bool, [num_envs] each.
  """

  def __init__(self, env: Environment, params: Any = None, num_envs: int = 1, *,
               render_mode: Optional[str] = None, width: int = 320, height: int = 240):
    self.params = _check_env(env, params, render_mode)
    self.num_envs = checks.int_at_least(num_envs, "num_envs", 1)
    self.env = env
    self._venv = AutoReset(VecEnv(env, self.num_envs))
    self.single_observation_space = gymnasium_space(env.observation_space(self.params))
    self.single_action_space = gymnasium_space(env.action_space(self.params))
    self.observation_space = batch_space(self.single_observation_space, self.num_envs)
    self.action_space = batch_space(self.single_action_space, self.num_envs)
    self._discrete_obs = isinstance(self.single_observation_space, gym.spaces.Discrete)
    self.metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, **_render_metadata(env)}
    self.render_mode = render_mode
    self._size = (width, height)
    self._renderer = None
    self._state = self._key = None
    self._reset_fn = jax.jit(self._reset_pure)
    self._step_fn = jax.jit(self._step_pure)

  def _reset_pure(self, key, params):
    k_reset, key = jax.random.split(key)
    obs, state = self._venv.reset(k_reset, params)
    return obs, _strong(state), key

  def _step_pure(self, key, state, action, params):
    k_step, key = jax.random.split(key)
    out = self._venv.step(k_step, state, action, params)
    return key, out._replace(state=_strong(out.state))

  def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
    """All N envs anew; `seed` is one integer (the N keys are split from it)."""
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
      raise TypeError(f"seed must be one integer or None (the N envs' keys are split "
                      f"from it), got {seed!r}")
    super().reset(seed=seed)
    obs, self._state, self._key = self._reset_fn(_jax_key(self.np_random), self.params)
    self._obs = obs
    return _host_obs(jax.device_get(obs), self._discrete_obs), {}

  def step(self, actions: Any):
    if self._state is None:
      raise RuntimeError("call reset() before step()")
    a = _device_action(self.single_action_space, actions, (self.num_envs,))
    self._key, out = self._step_fn(self._key, self._state, a, self.params)
    self._state, self._obs = out.state, out.obs
    obs, reward, term, trunc, final = jax.device_get(
        (out.obs, out.reward, out.terminated, out.truncated, out.info["final_obs"]))
    done = term | trunc
    info = {}
    if done.any():
      info = {"final_obs": _host_obs(final, self._discrete_obs), "_final_obs": done}
    return (_host_obs(obs, self._discrete_obs), reward.astype(np.float64), term, trunc,
            info)

  def render(self):
    """A tuple of N RGB frames (render_mode "rgb_array"), else None."""
    if self.render_mode is None:
      gym.logger.warn("render() was called without a render_mode")
      return None
    if self._state is None:
      raise RuntimeError("call reset() before render()")
    if self._renderer is None:
      self._renderer = rendering.Renderer(self.env, self.params, *self._size)
    inner, obs = jax.device_get((self._state.inner, self._obs))
    return tuple(self._renderer(jax.tree.map(lambda x: x[i], inner), obs[i])
                 for i in range(self.num_envs))

  def close_extras(self, **kwargs):
    if self._renderer is not None:
      self._renderer.close()
      self._renderer = None
