"""A TabularMDP as an environment that samples transitions from P."""

from __future__ import annotations

from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp

from envs import checks
from envs.core import Environment, Step
from envs.mdp import TabularMDP
from envs.spaces import Box, Discrete

OBSERVATIONS = ("index", "onehot")


class TabularState(NamedTuple):
  x: chex.Array  # int32 state index


class TabularEnv(Environment):
  """Samples x' ~ p(. | x, u) and pays R(x, u, x') (or R(x, u) when the MDP has no
  per-successor rewards). Entering a terminal state terminates the episode.

  The params pytree is the TabularMDP itself, so dynamics, rewards and gamma can
  be vmapped. Observations are the state index (int32) or its one-hot vector.
  """

  def __init__(self, mdp: TabularMDP, observation: str = "index"):
    if not isinstance(mdp, TabularMDP):
      raise TypeError(f"expected an envs.TabularMDP, got {type(mdp).__name__}")
    if mdp.batch_shape:
      raise ValueError(f"an environment needs one MDP, got a batch of shape "
                       f"{mdp.batch_shape}; index it (mdp[i]) or vmap over params")
    self.observation = checks.one_of(observation, "observation", OBSERVATIONS)
    self.mdp = mdp

  @property
  def name(self) -> str:
    return f"tabular/{self.mdp.meta.name}"

  def default_params(self) -> TabularMDP:
    return self.mdp

  def observation_space(self, params: TabularMDP):
    S = params.num_states
    return Discrete(S) if self.observation == "index" else Box(0.0, 1.0, (S,))

  def action_space(self, params: TabularMDP):
    return Discrete(params.num_actions)

  def _obs(self, x, params):
    return x if self.observation == "index" else jax.nn.one_hot(x, params.num_states)

  def _reset(self, key, params):
    x = jax.random.categorical(key, jnp.log(params.initial)).astype(jnp.int32)
    return self._obs(x, params), TabularState(x)

  def _step(self, key, state, action, params):
    x, u = state.x, action
    if params.is_sparse:
      k = jax.random.categorical(key, jnp.log(params.probs[x, u]))
      x_next = params.next_states[x, u, k]
      r = params.R[x, u] if params.R_next is None else params.R_next[x, u, k]
    else:
      x_next = jax.random.categorical(key, jnp.log(params.P[x, u])).astype(jnp.int32)
      r = params.R[x, u] if params.R_next is None else params.R_next[x, u, x_next]
    return Step(self._obs(x_next, params), TabularState(x_next), r.astype(jnp.float32),
                params.terminal[x_next], jnp.bool_(False), {})
