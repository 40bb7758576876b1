"""Twin delayed DDPG (TD3; Fujimoto, van Hoof & Meger, 2018) for bounded Box actions.

A deterministic policy mu_phi(x) = tanh(MLP(x)), twin Q networks, target policy
smoothing and delayed actor and target updates. Per gradient step, on a replayed
minibatch:

    u' = clip(mu_targ(x') + clip(eps, -c, c), -1, 1),  eps ~ N(0, policy_noise^2)
    y  = s r + gamma [not terminated] min_i Q_targ,i(x', u')       (s: reward_scale)
    critic: 1/2 sum_i (Q_i(x, u) - y)^2
    every policy_delay-th step: actor -Q_1(x, mu(x)), then the Polyak targets of
      actor and critics (rate tau)

Acting adds N(0, exploration_noise^2) to mu(x), clipped to [-1, 1]. The loop is
`jaxrl.deep.offpolicy`'s (warm-up, N envs, replay, normalisation, guard).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import chex
import jax
import jax.numpy as jnp
from flax import struct

from envs import checks
from jaxrl.deep import common, continuous, losses, offpolicy, tuned
from jaxrl.deep import networks as nets


@dataclasses.dataclass(frozen=True)
class Config:
  """Static settings (shapes and loop counts)."""
  total_steps: int = 100_000        # env steps, all envs together (rounded up to a
                                    # multiple of num_envs x num_evals)
  num_envs: int = 1                 # envs stepped in parallel
  buffer_size: int = 1_000_000      # capped at the transitions the run steps
  batch_size: int = 256             # replayed transitions per gradient step
  learning_starts: int = 5_000      # env steps of uniform random actions first
  train_every: int = 1              # vectorised steps between rounds of updates
  updates_per_step: int = 1         # gradient steps per round
  n_step: int = 1                   # steps summed in each TD target (n-step returns)
  policy_delay: int = 2             # critic steps per actor (and target) step
  hidden: tuple = (256, 256)        # the actor's and critics' hidden widths
  critic_layer_norm: bool = False   # LayerNorm in the critic's hidden layers
  activation: str = "relu"          # "tanh", "relu", "elu" or "swish"
  normalize_obs: bool = False       # observations scaled by running mean and std
  num_evals: int = 10               # points on the learning curve
  eval_episodes: int = 8            # deterministic-policy episodes per point (0: none)
  # Your own flax modules, as Brax's network_factory: network(action_dim) ->
  # (actor, critic); the actor maps observations [B, ...] to actions [B, D] in
  # [-1, 1], the critic (observations, actions [B, D]) to twin Q values [B, 2].
  # None: the MLPs of hidden, activation and critic_layer_norm.
  network: Any = None


@struct.dataclass
class HParams:
  """Traced hyperparameters."""
  lr: Any = 3e-4                    # actor and critic (Adam)
  gamma: Any = 0.99                 # discount
  tau: Any = 0.005                  # Polyak rate of the target actor and critics
  policy_noise: Any = 0.2           # target smoothing noise std (in [-1, 1] units)
  noise_clip: Any = 0.5             # the smoothing noise clipped to [-c, c]
  exploration_noise: Any = 0.1      # acting noise std (in [-1, 1] units)
  reward_scale: Any = 1.0           # rewards times this in the critic's target


class Learner(NamedTuple):
  actor: Any
  critic: Any
  target_actor: Any
  target_critic: Any
  actor_opt: Any
  critic_opt: Any


INFO = ("loss", "critic_loss", "actor_loss", "q")

learned = offpolicy.learned


def defaults(env_name: str) -> dict:
  """Tuned settings per env (`jaxrl/deep/tuned/td3.toml`, each with the sweep that
  found it); {} where none was tuned (the Config/HParams defaults)."""
  return tuned.defaults("td3", env_name)


def validate(config: Config, hp: HParams, env, params) -> None:
  common.validate(config, hp, ("total_steps", "num_envs", "buffer_size", "batch_size",
                               "train_every", "updates_per_step", "n_step",
                               "policy_delay", "num_evals", "eval_episodes"))
  for name in ("policy_noise", "noise_clip", "exploration_noise"):
    checks.float_in_range(getattr(hp, name), name, 0.0, 10.0)
  checks.float_in_range(hp.reward_scale, "reward_scale", 0.0, float("inf"),
                        low_open=True, high_open=True)
  spec = continuous.validate(config, env, params, "td3")
  continuous.check_networks(config, env, params, spec, networks, (2, spec.action_dim),
                           "actions [B, D] in [-1, 1]", "TD3")


def critic_target(critic: nets.TwinQ, actor: nets.DeterministicActor, learner: Learner,
                  batch: offpolicy.Transition, key: chex.PRNGKey,
                  hp: HParams) -> chex.Array:
  """y = s r + gamma [not terminated] min_i Q_targ,i(x', u'), u' the smoothed target
  action."""
  mu = actor.apply(learner.target_actor, batch.next_obs)
  eps = jnp.clip(hp.policy_noise * jax.random.normal(key, mu.shape), -hp.noise_clip,
                 hp.noise_clip)
  u2 = jnp.clip(mu + eps, -1.0, 1.0)
  q2 = jnp.min(critic.apply(learner.target_critic, batch.next_obs, u2), axis=-1)
  return continuous.td_target(batch, q2, hp)


def update(critic: nets.TwinQ, actor: nets.DeterministicActor, config: Config,
           learner: Learner, batch: offpolicy.Transition, key: chex.PRNGKey,
           hp: HParams, g: chex.Array):
  """One critic step; on every policy_delay-th (g, the run's gradient step index,
  the same in every run of a sweep, so the cond skips the actor under vmap too), an
  actor step and the Polyak targets."""
  y = critic_target(critic, actor, learner, batch, key, hp)
  critic_p, critic_opt, c_loss, q = continuous.critic_step(
      critic, hp, learner.critic, learner.critic_opt, batch, y)

  def actor_loss(ap):
    return -jnp.mean(critic.apply(critic_p, batch.obs, actor.apply(ap, batch.obs))[..., 0])

  def delayed(_):   # actor_loss is policy_delay x its value (see sac.update)
    a_loss, grads = jax.value_and_grad(actor_loss)(learner.actor)
    actor_p, actor_opt = continuous.adam_step(hp, grads, learner.actor_opt, learner.actor)
    return (actor_p, actor_opt, losses.polyak(learner.target_actor, actor_p, hp.tau),
            losses.polyak(learner.target_critic, critic_p, hp.tau),
            config.policy_delay * a_loss)

  def wait(_):
    return (learner.actor, learner.actor_opt, learner.target_actor,
            learner.target_critic, jnp.float32(0.0))

  actor_p, actor_opt, target_actor, target_critic, a_loss = jax.lax.cond(
      g % config.policy_delay == 0, delayed, wait, None)
  new = Learner(actor_p, critic_p, target_actor, target_critic, actor_opt, critic_opt)
  loss = c_loss + a_loss
  return new, loss, {"loss": loss, "critic_loss": c_loss, "actor_loss": a_loss,
                     "q": jnp.mean(q)}


def networks(config: Config, action_dim: int):
  """(actor, critic): the `network` factory's, else the MLPs of hidden."""
  return continuous.networks(config, action_dim, lambda: (
      nets.DeterministicActor(action_dim, tuple(config.hidden), config.activation),
      nets.TwinQ(tuple(config.hidden), config.activation, config.critic_layer_norm)))


def make_agent(config: Config, spec: offpolicy.BoxSpec) -> offpolicy.Agent:
  actor, critic = networks(config, spec.action_dim)

  def init(key, x, action_dim, hp):
    k_actor, k_critic = jax.random.split(key)
    a = actor.init(k_actor, x)
    c = critic.init(k_critic, x, jnp.zeros(x.shape[:-1] + (action_dim,), jnp.float32))
    opt = common.optimizer(hp, clip=False, flat=False)
    return Learner(a, c, a, c, opt.init(a), opt.init(c))

  def explore(learner, x, key, hp, t):
    del t
    mu = actor.apply(learner.actor, x)
    return jnp.clip(mu + hp.exploration_noise * jax.random.normal(key, mu.shape), -1.0,
                    1.0)

  def learn(learner, batch, key, hp, g):
    return update(critic, actor, config, learner, batch, key, hp, g)

  def act(learner, x):
    return actor.apply(learner.actor, x)

  return offpolicy.Agent(init, explore, learn, act, INFO)


make_program, make_policy, make_sample_policy = offpolicy.entry_points("td3",
                                                                     make_agent)
