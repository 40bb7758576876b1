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


def invert_cdf(probs: chex.Array, u: chex.Array) -> chex.Array:
  """The index i (int32) whose CDF interval [c_{i-1}, c_i) of `probs` (last axis,
  nonnegative, summing to about 1) holds u * c_last, for u in [0, 1): i ~ probs
  when u is uniform. An index of zero probability is never returned, even where
  float32 rounding puts u * c_last on the CDF's end."""
  c = jnp.cumsum(probs, axis=-1)
  v = (u * c[..., -1])[..., None]
  i = jnp.sum(c <= v, axis=-1, dtype=jnp.int32)
  last = jnp.max(jnp.where(probs > 0, jnp.arange(probs.shape[-1], dtype=jnp.int32), 0),
                 axis=-1)
  return jnp.minimum(i, last)


def sample_index(key: chex.PRNGKey, probs: chex.Array) -> chex.Array:
  """i ~ probs (last axis) from one uniform draw and S compares (`invert_cdf`).
  `jax.random.categorical` draws S Gumbels instead, two logs each: measured ~28x
  dearer per draw on XLA:CPU (16,384 draws over 16 states: 4.9 ms against 0.17
  ms), most of a vmapped tabular learner's step."""
  return invert_cdf(probs, jax.random.uniform(key, probs.shape[:-1]))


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
    x = sample_index(key, params.initial)
    return self._obs(x, params), TabularState(x)

  def _step(self, key, state, action, params):
    x, u = state.x, action
    if params.is_sparse:
      k = sample_index(key, params.probs[x, u])
      x_next = params.next_states[x, u, k]
      r = params.R[x, u] if params.R_next is None else params.R_next[x, u, k]
    else:
      x_next = sample_index(key, params.P[x, u])
      r = params.R[x, u] if params.R_next is None else params.R_next[x, u, x_next]
    return Step(self._obs(x_next, params), TabularState(x_next), r.astype(jnp.float32),
                params.terminal[x_next], jnp.bool_(False), {})
