"""What SAC and TD3 share beyond the off-policy loop (`jaxrl.deep.offpolicy`): their
validation, the (actor, critic) pair a `network` factory builds, one Adam step and
the twin critics' step on a TD target.
"""

from __future__ import annotations

from typing import Any, Callable

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp
import optax

from jaxrl.deep import common, offpolicy
from jaxrl.deep import networks as nets
from jaxrl.deep.offpolicy import BoxSpec, Transition


def validate(config: Any, env, params, algo: str) -> BoxSpec:
  """The checks SAC and TD3 share on top of `common.validate`."""
  common.validate_replay(config)
  if config.learning_starts >= config.total_steps:
    raise ValueError(f"learning_starts={config.learning_starts} is not below "
                     f"total_steps={config.total_steps}: the run would never learn")
  return offpolicy.box_spec(env, params, algo)


def networks(config: Any, action_dim: int, default: Callable) -> tuple:
  """(actor, critic): the two flax modules the Config's `network` factory builds,
  `network(action_dim) -> (actor, critic)` (as Brax's network_factory), else
  `default()`'s MLPs."""
  if config.network is None:
    return default()
  factory = config.network
  if not callable(factory):
    raise TypeError("network must be a factory network(action_dim) -> (actor, critic) "
                    f"of flax.linen.Modules, got {factory!r}")
  try:
    pair = factory(action_dim)
  except TypeError as e:   # most often a factory of other arguments
    raise TypeError(f"network(action_dim) failed for network({action_dim}): {e}") from e
  if not (isinstance(pair, tuple) and len(pair) == 2
          and all(isinstance(m, nn.Module) for m in pair)):
    raise TypeError("network(action_dim) must return (actor, critic), two "
                    f"flax.linen.Modules; {getattr(factory, '__qualname__', factory)!r}"
                    f"({action_dim}) returned {type(pair).__name__}")
  return pair


def check_networks(config: Any, env, params, spec: BoxSpec, make: Callable,
                   actor_shapes: Any, actor_what: str, algo: str) -> None:
  """A custom `network` factory's actor maps observations [B, ...] to
  `actor_shapes` (with B = 2) and its critic (observations [B, ...], actions
  [B, D]) to twin Q values [B, 2] (checked abstractly, before anything compiles)."""
  if config.network is None:
    return
  actor, critic = make(config, spec.action_dim)
  obs = jax.eval_shape(env.reset, jax.random.PRNGKey(0), params)[0]
  x = jnp.zeros((2,) + tuple(obs.shape), jnp.float32)
  u = jnp.zeros((2, spec.action_dim), jnp.float32)
  for module, inputs, want, what in ((actor, (x,), actor_shapes, actor_what),
                                     (critic, (x, u), (2, 2), "twin Q values [B, 2]")):
    got = jax.tree.map(lambda s: tuple(s.shape), nets.output_shapes(module, *inputs))
    if got != want:
      shapes = ", ".join(str(tuple(v.shape)) for v in inputs)
      raise ValueError(f"network: {type(module).__name__} maps inputs of shape {shapes} "
                       f"to shapes {got}; {algo} needs {what}, here {want}")


def adam_step(hp: Any, grads: Any, opt_state: Any, params: Any) -> tuple[Any, Any]:
  """(params, opt_state) after one Adam step at hp.lr along `grads` (no clipping, per
  leaf: `common.optimizer(hp, clip=False, flat=False)`, every network of SAC and TD3
  and SAC's temperature)."""
  upd, opt_state = common.optimizer(hp, clip=False, flat=False).update(grads, opt_state,
                                                                       params)
  return optax.apply_updates(params, upd), opt_state


def td_target(batch: Transition, bootstrap: chex.Array, hp: Any) -> chex.Array:
  """y = reward_scale r + gamma [not terminated] bootstrap (a time-limit cut
  bootstraps); an n-step transition's r is its n-step return and its discount
  gamma^m (`offpolicy.discount`)."""
  return hp.reward_scale * batch.reward + offpolicy.discount(batch, hp.gamma) * jnp.where(
      batch.terminated, 0.0, bootstrap)


def critic_step(critic: Any, hp: Any, params: Any, opt_state: Any, batch: Transition,
                y: chex.Array):
  """One step of the twin critics on 1/2 sum_i (Q_i(x, u) - y)^2:
  (params, opt_state, loss, Q [B, 2])."""
  y = jax.lax.stop_gradient(y)

  def loss(cp):
    q = critic.apply(cp, batch.obs, batch.action)
    return 0.5 * jnp.mean(jnp.sum((q - y[:, None]) ** 2, axis=-1)), q

  (value, q), grads = jax.value_and_grad(loss, has_aux=True)(params)
  params, opt_state = adam_step(hp, grads, opt_state, params)
  return params, opt_state, value, q
