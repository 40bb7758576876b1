"""The functional environment API every jaxrl learner uses.

    obs, state = env.reset(key, params)
    obs, state, reward, terminated, truncated, info = env.step(key, state, action, params)

All methods are pure and jittable; environment constants live in the `params`
pytree (gymnax's ``EnvParams``), so dynamics can be vmapped like any other input.
`terminated` (the MDP reached a terminal state: do not bootstrap) and `truncated`
(the episode was cut, e.g. by a time limit: bootstrap from the final observation)
are kept apart everywhere.
"""

from __future__ import annotations

import abc
import threading
from typing import Any, Callable, NamedTuple

import chex
import jax
import jax.numpy as jnp

from envs.spaces import Box, Discrete, Space


class Step(NamedTuple):
  """What `Environment.step` returns (a tuple: it unpacks like gymnax 1.0)."""
  obs: chex.ArrayTree
  state: Any
  reward: chex.Array
  terminated: chex.Array
  truncated: chex.Array
  info: dict


class Environment(abc.ABC):
  """A functional environment. Subclasses implement `_reset` and `_step`.

  `step` checks, at trace time, that the action has the action space's shape
  (plus `batch_shape`) and kind of dtype, and that the state has the structure and
  batch shape of this environment's states; then it calls `_step`. The state is
  checked by the outermost `step` only: a wrapper hands its inner env a state it
  took from its own (checked) one. The shapes it checks against are those `reset`
  gave on this object (a learner resets, then steps, one env stack); an env never
  reset with such params traces `reset` for them once (`jax.eval_shape`), which on a
  Brax pipeline costs about a second per layer.
  """

  batch_shape: tuple = ()

  @property
  def name(self) -> str:
    return type(self).__name__

  @abc.abstractmethod
  def default_params(self) -> Any:
    """The params pytree of the standard task."""

  @abc.abstractmethod
  def observation_space(self, params: Any) -> Space:
    """Space of one (unbatched) observation."""

  @abc.abstractmethod
  def action_space(self, params: Any) -> Space:
    """Space of one (unbatched) action."""

  @abc.abstractmethod
  def _reset(self, key: chex.PRNGKey, params: Any) -> tuple[Any, Any]:
    ...

  @abc.abstractmethod
  def _step(self, key: chex.PRNGKey, state: Any, action: chex.Array,
            params: Any) -> Step:
    ...

  def reset(self, key: chex.PRNGKey, params: Any) -> tuple[Any, Any]:
    """Draws an initial state: (obs, state)."""
    obs, state = self._reset(key, params)
    # What `step`'s state check compares against: known now, without tracing reset
    # again (a learner resets, then steps, the same env object).
    cache = self.__dict__.setdefault("_state_shape_cache", {})
    sig = _params_signature(params)
    if sig not in cache:
      cache[sig] = jax.tree.map(_shape_of, state)
    return obs, state

  def step(self, key: chex.PRNGKey, state: Any, action: chex.Array,
           params: Any) -> Step:
    """One transition: (obs, state, reward, terminated, truncated, info)."""
    action = check_action(self.action_space(params), action, self.batch_shape, self.name)
    depth = getattr(_NESTING, "depth", 0)
    if depth == 0:
      self._check_state(state, key, params)
    _NESTING.depth = depth + 1
    try:
      return self._step(key, state, action, params)
    finally:
      _NESTING.depth = depth

  def _check_state(self, state: Any, key: chex.PRNGKey, params: Any) -> None:
    expected = self._state_shapes(key, params)
    got_def, want_def = jax.tree.structure(state), jax.tree.structure(expected)
    if got_def != want_def:
      raise TypeError(f"{self.name}.step got a state that is not one of its own "
                      f"(structure {_short(got_def)}, expected {_short(want_def)}); "
                      "pass the state returned by this env's reset/step")
    for got, want in zip(jax.tree.leaves(state), jax.tree.leaves(expected)):
      if jnp.shape(got) != want.shape:
        raise ValueError(f"{self.name}.step got a state leaf of shape {jnp.shape(got)} "
                         f"where this env has {want.shape} (batch shape "
                         f"{self.batch_shape}); mismatched batch sizes?")


  def _state_shapes(self, key: chex.PRNGKey, params: Any) -> Any:
    """Shapes of this env's states, per params structure: those of this object's
    first reset with such params (`reset` keeps them), else reset traced once."""
    sig = _params_signature(params)
    cache = self.__dict__.setdefault("_state_shape_cache", {})
    if sig not in cache:
      cache[sig] = jax.eval_shape(lambda k, p: self._reset(k, p)[1], key, params)
    return cache[sig]


def _params_signature(params: Any) -> tuple:
  leaves, treedef = jax.tree.flatten(params)
  return treedef, tuple((jnp.shape(x), jnp.result_type(x)) for x in leaves)


def _shape_of(x: Any) -> jax.ShapeDtypeStruct:
  return jax.ShapeDtypeStruct(jnp.shape(x), jnp.result_type(x))


# Observation sizes of the envs the registry builds, per build (name and arguments,
# the env's `_build_key`): a Brax or Playground env's comes from a traced reset (1-2 s
# on a Brax pipeline), the same for every build with those arguments in a process.
_BUILT_OBS_SIZES: dict = {}


def observation_size(env: Any, compute: Callable[[], int]) -> int:
  """`compute()`, once per process for the envs the registry built with the same
  arguments (`env._build_key`; None for a user's own env object: computed here)."""
  key = getattr(env, "_build_key", None)
  if key is None:
    return compute()
  if key not in _BUILT_OBS_SIZES:
    _BUILT_OBS_SIZES[key] = compute()
  return _BUILT_OBS_SIZES[key]


# How many `Environment.step` calls are being traced on this thread, one inside the
# other (a wrapper's step calling its inner env's): only the outermost checks state.
_NESTING = threading.local()


def _short(treedef) -> str:
  text = str(treedef)
  return text if len(text) < 120 else text[:117] + "..."


def check_action(space: Space, action: Any, batch_shape: tuple, env_name: str):
  """Checks an action's shape and dtype kind against `space` at trace time."""
  action = jnp.asarray(action)
  want = tuple(batch_shape) + tuple(space.shape)
  if action.shape != want:
    raise ValueError(f"{env_name}.step expects actions of shape {want} "
                     f"({'batch ' + str(tuple(batch_shape)) + ' + ' if batch_shape else ''}"
                     f"action space {space}), got shape {action.shape}")
  if isinstance(space, Discrete) and not jnp.issubdtype(action.dtype, jnp.integer):
    raise TypeError(f"{env_name}.step expects integer actions for {space}, got dtype "
                    f"{action.dtype}")
  if isinstance(space, Box) and not jnp.issubdtype(action.dtype, jnp.floating):
    raise TypeError(f"{env_name}.step expects float actions for a Box space, got "
                    f"dtype {action.dtype}")
  return action
