"""Every registry env under a Gymnasium id: after ``envs.register_gymnasium()``,

    gymnasium.make("jaxrl-gymnax/CartPole-v1")                # a gymnasium.Env
    gymnasium.make("jaxrl-brax/ant", backend="spring")       # envs.make's arguments
    gymnasium.make_vec("jaxrl-brax/ant", num_envs=64)        # one jitted VectorEnv

The id of registry name ``<family>/<env>`` is ``jaxrl-<family>/<env>``: a Gymnasium
id has one namespace before a single "/" (its parser refuses
"jaxrl/gymnax/CartPole-v1" as malformed), so the family joins the namespace.
`gymnasium.make` builds `envs.gymnasium_env.to_gymnasium(name, **kwargs)`;
`gymnasium.make_vec` builds `to_gymnasium_vector`, all N envs stepped in one
jitted call (Gymnasium's "sync" and "async" modes build N separate envs instead).

``max_episode_steps`` is the env's own episode limit with default arguments (the
registry's `TimeLimit`, gymnax's ``max_steps_in_episode``), so the `TimeLimit`
that `gymnasium.make` adds ends no episode before the env itself does. A shorter
``max_episode_steps=`` cuts episodes shorter. Longer episodes need both the env's
own argument (tabular ``max_steps=``, Brax ``episode_length=``) and as long a
``max_episode_steps=`` in `gymnasium.make` (which knows nothing of the first);
`gymnasium.make_vec` needs only the env's own.

Registering imports neither JAX, Brax nor gymnax: names and limits come from
`envs.catalog`, and the env is built only when `gymnasium.make` is called.
"""

from __future__ import annotations

from typing import Any, Optional

from envs import catalog

PREFIX = "jaxrl-"
ENTRY_POINT = "envs.gymnasium_env:to_gymnasium"
VECTOR_ENTRY_POINT = "envs.gymnasium_registration:make_vector"


def gymnasium_id(name: str) -> str:
  """The Gymnasium id of registry name `name` ("gymnax/CartPole-v1" ->
  "jaxrl-gymnax/CartPole-v1")."""
  catalog.episode_limit(name)   # an unknown name is refused here
  return PREFIX + name


def register_gymnasium() -> list[str]:
  """Registers every registry env with Gymnasium (see `envs.gymnasium_registration`).

  Calling it again changes nothing.

  Returns:
    The ids, e.g. "jaxrl-gymnax/CartPole-v1", "jaxrl-brax/ant", "jaxrl-tabular/chain".
  Raises:
    ImportError: gymnasium is not installed (the `gymnasium` extra).
  """
  try:
    import gymnasium as gym  # pylint: disable=import-outside-toplevel
  except ImportError as e:
    raise ImportError("envs.register_gymnasium needs gymnasium: pip install "
                      "'jaxrl[gymnasium]'") from e
  ids = []
  for name in catalog.names():
    env_id = gymnasium_id(name)
    spec = dict(entry_point=ENTRY_POINT, vector_entry_point=VECTOR_ENTRY_POINT,
                max_episode_steps=catalog.episode_limit(name), kwargs={"name": name})
    old = gym.registry.get(env_id)
    if old is None or any(getattr(old, k) != v for k, v in spec.items()):
      gym.register(env_id, **spec)
    ids.append(env_id)
  return ids


def make_vector(name: str, num_envs: int = 1, max_episode_steps: Optional[int] = None,
                **kwargs: Any):
  """`gymnasium.make_vec`'s entry point: `to_gymnasium_vector`, where the registered
  max_episode_steps (which make_vec passes when the caller gives none) and -1
  mean the env's own limit."""
  from envs.gymnasium_env import to_gymnasium_vector  # pylint: disable=import-outside-toplevel
  if max_episode_steps in (-1, catalog.episode_limit(name)):
    max_episode_steps = None
  return to_gymnasium_vector(name, num_envs, max_episode_steps=max_episode_steps,
                             **kwargs)
