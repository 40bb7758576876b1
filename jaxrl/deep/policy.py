"""Acting with an ActorCritic network on an env's action space."""

from __future__ import annotations

from typing import Any, NamedTuple

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp

import envs
from envs import checks
from jaxrl.deep import networks as nets


class PolicySpec(NamedTuple):
  """Static facts about the action space the network acts in."""
  discrete: bool
  action_dim: int
  low: Any = None   # Box bounds, numpy
  high: Any = None


def policy_spec(env, params) -> PolicySpec:
  space = env.action_space(params)
  if isinstance(space, envs.Discrete):
    return PolicySpec(True, space.n)
  if len(space.shape) != 1 or not space.bounded:
    raise ValueError(f"policy-gradient learners need a Discrete or a bounded 1-D Box "
                     f"action space; {env.name} has {space}")
  return PolicySpec(False, space.shape[0], space.low, space.high)


def make_network(spec: PolicySpec, config: Any) -> nn.Module:
  """The actor-critic of a policy-gradient Config: the module its `network` factory
  builds, `network(action_dim, discrete)`; with a recurrent `core`,
  `nets.RecurrentActorCritic` of hidden, activation, core, core_size and
  head_hidden; else
  `nets.ActorCritic` of hidden, value_hidden and activation."""
  if config.network is not None:
    return config.network(spec.action_dim, spec.discrete)
  if recurrent(config):
    return nets.RecurrentActorCritic(spec.action_dim, spec.discrete, tuple(config.hidden),
                                     config.activation, config.core, config.core_size,
                                     tuple(config.head_hidden))
  return nets.ActorCritic(spec.action_dim, spec.discrete, tuple(config.hidden),
                          config.activation, tuple(config.value_hidden))


def recurrent(config: Any) -> bool:
  """Whether a policy-gradient Config acts with a recurrent core (core "gru"/"lstm")."""
  return getattr(config, "core", "none") != "none"


def check_network(spec: PolicySpec, config: Any, env: envs.Environment,
                  params: Any) -> None:
  """A custom `network` factory builds a flax module whose output on observations
  [B, ...] is the actor-critic's: (logits [B, A], value [B]) for Discrete actions,
  ((mean [B, D], log_std [B, D]), value [B]) for a Box (checked abstractly, before
  anything compiles). A recurrent `core` is checked here too: one of
  `nets.CORES`, core_size >= 1, and no custom network beside it."""
  core = getattr(config, "core", "none")
  checks.one_of(core, "core", nets.CORES)
  if core == "none" and tuple(getattr(config, "head_hidden", ())):
    raise ValueError(f"head_hidden={config.head_hidden} shapes a recurrent core's heads; "
                     "core='none' here (feed-forward: hidden and value_hidden)")
  if core != "none":
    checks.int_at_least(config.core_size, "core_size", 1)
    if any(isinstance(h, bool) or int(h) < 1 for h in config.head_hidden):
      raise ValueError(f"head_hidden must be a list of layer widths >= 1 (empty: linear "
                       f"heads), got {config.head_hidden}")
    if tuple(getattr(config, "value_hidden", ())):
      raise ValueError(f"value_hidden={config.value_hidden} is for the feed-forward "
                       "network's separate value MLP; with a core both heads share it: "
                       "give head_hidden")
    if config.network is not None:
      raise ValueError(f"core={core!r} builds jaxrl's recurrent actor-critic; a custom "
                       "network is feed-forward here: give one or the other")
  if config.network is None:
    return
  net = nets.custom(config.network, (spec.action_dim, spec.discrete),
                    "network(action_dim, discrete)")
  obs = jax.eval_shape(env.reset, jax.random.PRNGKey(0), params)[0]
  x = jnp.zeros((2,) + tuple(obs.shape), jnp.float32)
  out = nets.output_shapes(net, x)
  shapes = jax.tree.map(lambda s: tuple(s.shape), out)
  d = spec.action_dim
  want = ((2, d), (2,)) if spec.discrete else (((2, d), (2, d)), (2,))
  if shapes != want:
    what = ("(logits [B, A], value [B])" if spec.discrete else
            "((mean [B, D], log_std [B, D]), value [B])")
    raise ValueError(f"network: {type(net).__name__} maps observations of shape "
                     f"{x.shape} to shapes {shapes}; a policy-gradient learner needs "
                     f"{what}, here {want}")


def sample(spec: PolicySpec, key: chex.PRNGKey, pi: Any) -> tuple[chex.Array, chex.Array]:
  """(raw action, log-prob) drawn from the policy output `pi`."""
  if spec.discrete:
    a = jax.random.categorical(key, pi).astype(jnp.int32)
    return a, nets.categorical_log_prob(pi, a)
  mean, log_std = pi
  u = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape)
  return u, nets.gaussian_log_prob(mean, log_std, u)


def log_prob(spec: PolicySpec, pi: Any, a: chex.Array) -> chex.Array:
  if spec.discrete:
    return nets.categorical_log_prob(pi, a)
  return nets.gaussian_log_prob(pi[0], pi[1], a)


def entropy(spec: PolicySpec, pi: Any) -> chex.Array:
  return nets.categorical_entropy(pi) if spec.discrete else nets.gaussian_entropy(pi[1])


def env_action(spec: PolicySpec, a: chex.Array) -> chex.Array:
  """The action the env receives: the index, or the sample mapped onto the bounds."""
  return a if spec.discrete else nets.to_bounds(a, spec.low, spec.high)


def deterministic(spec: PolicySpec, pi: Any) -> chex.Array:
  """Greedy (argmax) or mean action, in the env's terms."""
  if spec.discrete:
    return jnp.argmax(pi, axis=-1).astype(jnp.int32)
  return nets.to_bounds(pi[0], spec.low, spec.high)
