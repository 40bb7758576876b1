"""Environment registry: ``envs.make(name, **kwargs) -> (env, params)``.

Names are ``tabular/<generator>``, ``brax/<env>`` (``backend=`` generalized,
positional, spring or mjx), ``gymnax/<env>`` and ``playground/<Task>`` (MuJoCo
Playground's DM Control Suite, the ``playground`` extra: `envs.playground_env`).
Brax, gymnax and Playground are imported only when one of their environments is
asked for.
"""

from __future__ import annotations

import inspect
from typing import Any, Optional

import jax

from envs import catalog, checks, playground_env, tabular
from envs.brax_env import BACKENDS, BraxEnv, quiet_brax
from envs.catalog import BRAX_BACKENDS, brax_backends
from envs.core import Environment
from envs.gymnax_env import GymnaxEnv
from envs.mdp import TabularMDP
from envs.playground_env import PlaygroundEnv
from envs.tabular_env import TabularEnv
from envs.wrappers import ActionRepeat, MaskObservation, TimeLimit

# Default episode limits: Gymnasium's for FrozenLake-v1 (the frozen lake's own per
# map), Brax training's 1000 steps.
DEFAULT_TABULAR_STEPS = tabular.FROZEN_LAKE_TIME_LIMITS["4x4"]
BRAX_EPISODE_LENGTH = 1000
# The backends each Brax environment takes (`brax_backends`, BRAX_BACKENDS) live in
# envs.catalog, which `jaxrl envs` reads without importing JAX.


def _brax_names() -> list[str]:
  with quiet_brax():
    from brax import envs as brax_envs  # pylint: disable=import-outside-toplevel
  return sorted(brax_envs._envs)  # pylint: disable=protected-access


def _gymnax_names() -> list[str]:
  import gymnax  # pylint: disable=import-outside-toplevel
  return list(gymnax.registered_envs)


def _playground_names() -> list[str]:
  """Playground's DMC tasks; without the extra, those of the pinned version
  (`envs.make` then says which extra to install)."""
  try:
    return playground_env.task_names()
  except ImportError:
    return list(catalog.PLAYGROUND)


def names(family: Optional[str] = None) -> list[str]:
  """Every registered name, or those of one family ("tabular", "brax", "gymnax",
  "playground")."""
  families = {"tabular": lambda: sorted(tabular.GENERATORS),
              "brax": _brax_names, "gymnax": _gymnax_names,
              "playground": _playground_names}
  if family is not None:
    checks.one_of(family, "env family", families)
  chosen = [family] if family else list(families)
  return [name for f in chosen
          for name in [f"{f}/{n}" for n in families[f]()] + catalog.masked_names(f)]


def make(name: str, **kwargs: Any) -> tuple[Environment, Any]:
  """Builds a registered environment and its default params.

  Args:
    name: e.g. "tabular/frozen_lake", "brax/ant", "gymnax/CartPole-v1"; a name in
      `envs.catalog.MASKED` with "-masked" after it ("gymnax/CartPole-v1-masked")
      is that env with its velocities hidden (`MaskObservation`).
    **kwargs: tabular: generator arguments plus ``observation`` ("index" or
      "onehot"), ``max_steps`` (time limit, default `DEFAULT_TABULAR_STEPS`; the
      frozen lake's per map, as Gymnasium: `tabular.FROZEN_LAKE_TIME_LIMITS`) and
      ``seed`` (garnet, default `tabular.GARNET_SEED`; its sizes default to
      `tabular.DEFAULTS`); brax: ``backend`` (default "generalized"),
      ``episode_length`` (default `BRAX_EPISODE_LENGTH`, counted in physics
      steps of the env, as Brax counts it), ``action_repeat`` (default 1: each
      action applied that many times, rewards summed; `ActionRepeat`) and Brax's
      own environment arguments; gymnax: gymnax.make's arguments; playground:
      ``impl`` (MJX's "jax" or "warp"; default "jax" on a CPU, else "warp"),
      ``config_overrides`` (Playground's flattened config keys, e.g.
      ``{"sim_dt": 0.005}``), ``episode_length`` and ``action_repeat`` (default:
      the task config's, 1000 and 1).
  Raises:
    ValueError: unknown name (with the closest names) or argument.
  """
  if not isinstance(name, str) or "/" not in name:
    raise ValueError(f"unknown environment {name!r}: names look like "
                     f"'tabular/frozen_lake', 'brax/ant', 'gymnax/CartPole-v1'")
  family, env_name = name.split("/", 1)
  builders = {"tabular": _make_tabular, "brax": _make_brax, "gymnax": _make_gymnax,
              "playground": _make_playground}
  if family not in builders:
    raise ValueError(f"unknown environment family {family!r}"
                     f"{checks.suggest(family, builders)}")
  known = names(family)
  if name not in known:
    hint = (" (playground/ serves the DM Control Suite only: Playground's locomotion "
            "and manipulation suites fetch their assets online)"
            if family == "playground" else "")
    raise ValueError(f"unknown environment {name!r}{checks.suggest(name, known)}{hint}")
  base = catalog.masked_base(name)
  if base is not None:   # a partially observed variant (envs.catalog.MASKED)
    env, params = make(base, **kwargs)
    return MaskObservation(env, catalog.MASKED[base]), params
  return builders[family](env_name, dict(kwargs))


def _make_tabular(name: str, kw: dict):
  fn = tabular.GENERATORS[name]
  observation = kw.pop("observation", "index")
  default_steps, map_name = DEFAULT_TABULAR_STEPS, kw.get("map_name")
  if name == "frozen_lake" and isinstance(map_name, str):
    default_steps = tabular.FROZEN_LAKE_TIME_LIMITS.get(map_name, default_steps)
  max_steps = kw.pop("max_steps", default_steps)
  accepted = [p for p in inspect.signature(fn).parameters if p != "key"]
  if name == "garnet":
    accepted.append("seed")
  for key in kw:
    if key not in accepted:
      raise ValueError(f"unknown argument {key!r} for tabular/{name}"
                       f"{checks.suggest(key, accepted + ['observation', 'max_steps'])}")
  checks.like_defaults(fn, kw, f"tabular/{name}")
  kw = {**tabular.DEFAULTS.get(name, {}), **kw}
  if name == "garnet":
    seed = kw.pop("seed", tabular.GARNET_SEED)
    mdp = fn(jax.random.PRNGKey(seed), **kw)
  else:
    mdp = fn(**kw)
  return from_mdp(mdp, observation=observation, max_steps=max_steps)


def _make_brax(name: str, kw: dict):
  with quiet_brax():
    from brax import envs as brax_envs  # pylint: disable=import-outside-toplevel
  backend = checks.one_of(kw.pop("backend", "generalized"), "brax backend", BACKENDS)
  episode_length = kw.pop("episode_length", BRAX_EPISODE_LENGTH)
  repeat = kw.pop("action_repeat", 1)
  if backend not in brax_backends(name):
    raise ValueError(f"brax/{name} does not support backend {backend!r} (Brax itself "
                     f"refuses it); supported: {', '.join(BRAX_BACKENDS[name])}")
  try:
    with quiet_brax():
      env = brax_envs.get_environment(name, backend=backend, **kw)
  except TypeError as e:
    raise ValueError(f"brax/{name} rejected its arguments {sorted(kw)}: {e}") from None
  wrapped, params = from_brax(env, episode_length=episode_length, name=f"{name}",
                              action_repeat=repeat)
  getattr(wrapped, "unwrapped", wrapped)._build_key = (
      "brax", name, backend, repr(sorted(kw.items())))
  return wrapped, params


def _make_gymnax(name: str, kw: dict):
  import gymnax  # pylint: disable=import-outside-toplevel
  try:
    env, params = gymnax.make(name, **kw)
  except TypeError as e:
    raise ValueError(f"gymnax/{name} rejected its arguments {sorted(kw)}: {e}") from None
  return from_gymnax(env, params, name=name)


def _make_playground(name: str, kw: dict):
  for key in kw:
    if key not in playground_env.KWARGS:
      raise ValueError(f"unknown argument {key!r} for playground/{name}"
                       f"{checks.suggest(key, playground_env.KWARGS)} (a task config "
                       "key goes in config_overrides)")
  for key in ("episode_length", "action_repeat"):   # checked before the task is built
    if key in kw:
      checks.int_at_least(kw[key], key, 1)
  env, config = playground_env.load(name, kw.get("impl"), kw.get("config_overrides"))
  wrapped = PlaygroundEnv(env, name)
  wrapped._build_key = ("playground", name, kw.get("impl"),
                        repr(sorted(dict(kw.get("config_overrides") or {}).items())))
  repeat = int(kw.get("action_repeat", config.get("action_repeat", 1)))
  if repeat != 1:
    wrapped = ActionRepeat(wrapped, repeat)
  length = int(kw.get("episode_length", config.episode_length))
  wrapped = TimeLimit(wrapped, -(-length // repeat))
  return wrapped, wrapped.default_params()


def from_mdp(mdp: TabularMDP, *, observation: str = "index",
             max_steps: Optional[int] = DEFAULT_TABULAR_STEPS):
  """A user's TabularMDP as an environment (time limit `max_steps`, None for none)."""
  env = TabularEnv(mdp, observation)
  if max_steps is not None:
    env = TimeLimit(env, max_steps)
  return env, env.default_params()


def from_brax(env, *, episode_length: Optional[int] = BRAX_EPISODE_LENGTH,
              name: str = "custom", action_repeat: int = 1):
  """A user's `brax.envs.Env` as an environment, with a time limit of
  `episode_length` inner steps (ceil(episode_length / action_repeat) actions)."""
  action_repeat = checks.int_at_least(action_repeat, "action_repeat", 1)
  wrapped = BraxEnv(env, name)
  if action_repeat != 1:
    wrapped = ActionRepeat(wrapped, action_repeat)
  if episode_length is not None:
    episode_length = checks.int_at_least(episode_length, "episode_length", 1)
    wrapped = TimeLimit(wrapped, -(-episode_length // action_repeat))
  return wrapped, wrapped.default_params()


def from_gymnax(env, params=None, *, name: Optional[str] = None):
  """A user's gymnax environment (its own time limit applies)."""
  wrapped = GymnaxEnv(env, params, name)
  return wrapped, wrapped.default_params()
