"""MuJoCo Playground environments: its DeepMind Control Suite, in MJX.

    env, params = envs.make("playground/CartpoleBalance")    # impl "jax" on a CPU
    env, params = envs.make("playground/WalkerWalk", config_overrides={"sim_dt": 0.005})

Needs the ``playground`` extra (``pip install 'jaxrl[playground]'``: MuJoCo
Playground 0.2.0). Only the DM Control Suite is served: it ships its XML inside the
package, while Playground's locomotion and manipulation suites clone
mujoco_menagerie from GitHub on first load.

Each task is Playground's own `MjxEnv` (its ``reset`` and ``step``, unchanged) under
jaxrl's wrappers, as `envs.make` builds it:
- a `TimeLimit` of the task config's ``episode_length`` control steps (1000 in
  every DMC task), counted as Playground's training wrapper counts them: with
  ``action_repeat`` k, ceil(episode_length / k) actions;
- an `ActionRepeat` of the config's ``action_repeat`` (1 in every DMC task);
- new episodes start from a fresh draw of the task's own ``reset`` (jaxrl's
  `AutoReset`), never from a cached first state, which is what Playground's
  ``BraxAutoResetWrapper`` does unless ``full_reset=True``.

Playground's ``done`` is termination (a DMC task ends early only when the physics
turns non-finite); ``truncated`` comes from the time limit. The control step is the
config's ``ctrl_dt`` (Playground runs ``ctrl_dt / sim_dt`` physics steps per step).
Observations must be arrays; a dict observation (the vision tasks) is read from its
``"state"`` key where it has one, and refused otherwise.
"""

from __future__ import annotations

import contextlib
from typing import Any, Optional

import jax
import jax.numpy as jnp
import numpy as np

from envs import checks
from envs.brax_env import NoParams, quiet_brax, strong_state
from envs.core import Environment, Step, observation_size
from envs.spaces import Box

EXTRA_HELP = ("playground/ environments need MuJoCo Playground: pip install "
              "'jaxrl[playground]' (playground==0.2.0)")
# MJX's implementations a Playground task can be built on: "jax" (MJX in JAX, any
# backend; the default on a CPU) and "warp" (NVIDIA Warp kernels, GPU only;
# Playground's own default for every DMC task).
IMPLS = ("jax", "warp")
KWARGS = ("impl", "config_overrides", "episode_length", "action_repeat")


def load_playground():
  """mujoco_playground's registry module, or an ImportError naming the extra."""
  try:
    with quiet_brax():
      from mujoco_playground import registry  # pylint: disable=import-outside-toplevel
  except ImportError as e:
    raise ImportError(f"{EXTRA_HELP} ({e})") from None
  return registry


def task_names() -> list[str]:
  """The DM Control Suite's task names, in Playground's order."""
  return list(load_playground().dm_control_suite.ALL_ENVS)


def default_impl() -> str:
  """"jax" on a CPU (Warp needs a GPU); elsewhere Playground's own default, Warp."""
  return "jax" if jax.default_backend() == "cpu" else "warp"


def load(task: str, impl: Optional[str] = None,
         config_overrides: Optional[dict] = None):
  """Playground's task `task` built with `impl` and `config_overrides`, checked
  eagerly: (MjxEnv, its config)."""
  registry = load_playground()
  suite = registry.dm_control_suite
  checks.one_of(task, "playground task", list(suite.ALL_ENVS))
  if not isinstance(config_overrides, (dict, type(None))):
    raise TypeError(f"config_overrides must be a dict of config keys, got "
                    f"{config_overrides!r}")
  config = suite.get_default_config(task)
  overrides = dict(config_overrides or {})
  known = _flat_keys(config.to_dict())
  for key in overrides:
    if not isinstance(key, str) or key not in known:
      raise ValueError(f"unknown config key {key!r} for playground/{task}"
                       f"{checks.suggest(str(key), known)}")
  if impl is not None and "impl" in overrides and overrides["impl"] != impl:
    raise ValueError(f"impl={impl!r} and config_overrides['impl']="
                     f"{overrides['impl']!r} disagree: give one")
  impl = overrides.pop("impl", impl) or default_impl()
  checks.one_of(impl, "MJX impl", IMPLS)
  if impl == "warp" and jax.default_backend() == "cpu":
    raise ValueError("impl='warp' runs MJX on NVIDIA Warp kernels, which need a GPU; "
                     "JAX's backend here is the CPU: use impl='jax'")
  overrides["impl"] = impl
  if overrides.get("vision"):
    raise ValueError(f"playground/{task} with vision=True observes pixels: jaxrl's "
                     "learners take state observations only")
  try:
    config.update_from_flattened_dict(overrides)
  except (TypeError, KeyError, ValueError) as e:
    raise ValueError(f"playground/{task} rejected config_overrides {overrides}: "
                     f"{e}") from None
  with quiet_brax(), _reacher_fix():
    env = registry.load(task, config=config)
  return env, config


@contextlib.contextmanager
def _reacher_fix():
  """Playground 0.2.0's reacher tests ``mujoco.__version__ >= "3.3.0"`` as strings,
  so under mujoco 3.17 ("3.17.0" < "3.3.0") it calls ``MjSpec.find_body``, which
  mujoco 3.3 renamed ``MjSpec.body``: ReacherEasy and ReacherHard fail to build.
  While a task is built, the old name is given back where it is missing."""
  import mujoco  # pylint: disable=import-outside-toplevel
  if hasattr(mujoco.MjSpec, "find_body") or not hasattr(mujoco.MjSpec, "body"):
    yield
    return
  mujoco.MjSpec.find_body = mujoco.MjSpec.body
  try:
    yield
  finally:
    del mujoco.MjSpec.find_body


def _flat_keys(tree: dict, prefix: str = "") -> list[str]:
  out = []
  for k, v in tree.items():
    out.append(prefix + k)
    if isinstance(v, dict):
      out.extend(_flat_keys(v, prefix + k + "."))
  return out


def _observation(obs: Any, name: str) -> Any:
  if isinstance(obs, dict):
    if "state" not in obs:
      raise TypeError(f"{name} observes a dict with keys {sorted(obs)} and no "
                      "'state' key: jaxrl's learners take array observations")
    obs = obs["state"]
  return obs


class PlaygroundEnv(Environment):
  """Adapts a MuJoCo Playground `MjxEnv`: the state is Playground's own `State`.

  ``terminated`` is Playground's ``done``; ``truncated`` is always False here
  (wrap with `TimeLimit`, as `envs.make` does with the task's episode_length).
  Actions are the actuators' control range (``[-1, 1]`` in every DMC task)."""

  def __init__(self, env, name: str = "custom"):
    for attr in ("reset", "step", "action_size", "mj_model", "dt"):
      if not hasattr(type(env), attr):
        raise TypeError(f"PlaygroundEnv expects a mujoco_playground MjxEnv, got "
                        f"{type(env).__name__} (no attribute {attr!r})")
    self.playground_env = env
    self._name = name
    self._obs_size = None
    model = env.mj_model
    limited = np.asarray(model.actuator_ctrllimited, bool)
    ranges = np.asarray(model.actuator_ctrlrange, np.float32).reshape(-1, 2)
    self._low = np.where(limited, ranges[:, 0], -1.0).astype(np.float32)
    self._high = np.where(limited, ranges[:, 1], 1.0).astype(np.float32)

  @property
  def name(self) -> str:
    return f"playground/{self._name}"

  @property
  def dt(self) -> float:
    """The control step, seconds (the config's ctrl_dt)."""
    return float(self.playground_env.dt)

  def default_params(self) -> NoParams:
    return NoParams()

  def observation_space(self, params):
    if self._obs_size is None:
      self._obs_size = observation_size(self, self._traced_obs_size)
    return Box(-jnp.inf, jnp.inf, (self._obs_size,))

  def _traced_obs_size(self) -> int:
    state = jax.eval_shape(self.playground_env.reset, jax.random.PRNGKey(0))
    obs = _observation(state.obs, self.name)
    if len(obs.shape) != 1:
      raise TypeError(f"{self.name} observes shape {obs.shape}: jaxrl's learners "
                      "take 1-D observations")
    return int(obs.shape[0])

  def action_space(self, params):
    return Box(jnp.asarray(self._low), jnp.asarray(self._high), self._low.shape)

  def _reset(self, key, params):
    # Playground keeps a key in its state (info["rng"]): as raw uint32 data, so
    # that a state is the same pytree whichever key type reset was given (jaxrl's
    # rollouts hand typed keys to the auto-reset's resets).
    if jax.dtypes.issubdtype(key.dtype, jax.dtypes.prng_key):
      key = jax.random.key_data(key)
    state = strong_state(self.playground_env.reset(key))
    return _observation(state.obs, self.name), state

  def _step(self, key, state, action, params):
    # Playground's steps write into state.metrics (and some into info) in place:
    # fresh dicts keep the state given here as it was (an ActionRepeat that stops
    # inside its repeats, an auto-reset pool holding the same object).
    state = state.replace(metrics=dict(state.metrics), info=dict(state.info))
    s = strong_state(self.playground_env.step(state, action))
    return Step(_observation(s.obs, self.name), s, s.reward, s.done > 0,
                jnp.bool_(False), {})
