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
from typing import Any, NamedTuple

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
  took from its own (checked) one, and each check traces `reset` once
  (`jax.eval_shape`), which on a Brax pipeline costs about a second per layer.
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
    return self._reset(key, params)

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
    """Shapes of this env's states (traced once per params structure, cached)."""
    leaves, treedef = jax.tree.flatten(params)
    sig = (treedef, tuple((jnp.shape(x), jnp.result_type(x)) for x in leaves))
    cache = self.__dict__.setdefault("_state_shape_cache", {})
    if sig not in cache:
      cache[sig] = jax.eval_shape(lambda k, p: self._reset(k, p)[1], key, params)
    return cache[sig]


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
