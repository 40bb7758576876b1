"""Soft actor-critic (Haarnoja et al., 2018; the automatic-temperature version of
Haarnoja et al., 2018b) for bounded Box actions.

A tanh-squashed Gaussian policy pi_phi with the exact log-probability correction,
twin Q networks with Polyak-averaged targets (rate tau), and a temperature alpha
tuned towards a target entropy (default -|A|). Per gradient step, on a replayed
minibatch:

    y    = s r + gamma [not terminated] (min_i Q_targ,i(x', u') - alpha log pi(u'|x')),
           u' ~ pi(.|x')                                   (s: reward_scale)
    critic: 1/2 sum_i (Q_i(x, u) - y)^2
    actor:  alpha log pi(u~|x) - min_i Q_i(x, u~),  u~ ~ pi(.|x) (reparameterised)
    alpha:  -log alpha (log pi(u~|x) + target_entropy)

(the critic steps first; the actor reads the stepped critic, as SB3). With
actor_every = k > 1 the actor and temperature step only on every k-th gradient step
(TD3's delayed policy updates; the critic and its Polyak target step every time),
which cuts a gradient step's cost (measured 2026-12-20: 0.73x at k = 2 for
256x256 networks and minibatches of 256, two runs vmapped). The loop
(random warm-up, N envs per step, updates_per_step gradient steps every
train_every steps, replay, observation normalisation, divergence guard) is
`jaxrl.deep.offpolicy`.

Read top to bottom: `sample_action` -> `critic_target` -> `update` -> `make_agent`
(its `Agent` runs in `offpolicy.entry_points`' program).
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
  actor_every: int = 1              # critic steps per actor and temperature step
  hidden: tuple = (256, 256)        # the actor's and critics' hidden widths
  critic_layer_norm: bool = False   # LayerNorm in the critic's hidden layers
  activation: str = "relu"          # "tanh", "relu", "elu" or "swish"
  normalize_obs: bool = False       # observations scaled by running mean and std
  autotune: bool = True             # learn alpha towards the target entropy
  num_evals: int = 10               # points on the learning curve
  eval_episodes: int = 8            # deterministic-policy episodes per point (0: none)
  # Your own flax modules, as Brax's network_factory: network(action_dim) ->
  # (actor, critic); the actor maps observations [B, ...] to the pre-tanh Gaussian's
  # (mean [B, D], log_std [B, D]), the critic (observations, actions [B, D]) to twin
  # Q values [B, 2]. None: the MLPs of hidden, activation and critic_layer_norm.
  network: Any = None


@struct.dataclass
class HParams:
  """Traced hyperparameters."""
  lr: Any = 3e-4                    # actor, critic and temperature (Adam)
  gamma: Any = 0.99                 # discount
  tau: Any = 0.005                  # Polyak rate of the target critics
  init_alpha: Any = 1.0             # the temperature at start (fixed if not autotune)
  target_entropy_per_dim: Any = -1.0   # target entropy = this x |A| (SAC's -|A|)
  reward_scale: Any = 1.0           # rewards times this in the critic's target


class Learner(NamedTuple):
  actor: Any
  critic: Any
  target_critic: Any
  log_alpha: chex.Array
  actor_opt: Any
  critic_opt: Any
  alpha_opt: Any


INFO = ("loss", "critic_loss", "actor_loss", "alpha", "entropy", "q")


# Read by jaxrl.algorithms.from_module.
learned = offpolicy.learned


def defaults(env_name: str) -> dict:
  """Tuned settings per env (`jaxrl/deep/tuned/sac.toml`, each with the sweep that
  found it); {} where none was tuned (the Config/HParams defaults)."""
  return tuned.defaults("sac", env_name)


def validate(config: Config, hp: HParams, env, params) -> None:
  common.validate(config, hp, ("total_steps", "num_envs", "buffer_size", "batch_size",
                               "train_every", "updates_per_step", "n_step",
                               "actor_every", "num_evals", "eval_episodes"))
  checks.float_in_range(hp.init_alpha, "init_alpha", 0.0, float("inf"), low_open=True,
                        high_open=True)
  checks.float_in_range(hp.target_entropy_per_dim, "target_entropy_per_dim", -100.0,
                        100.0)
  checks.float_in_range(hp.reward_scale, "reward_scale", 0.0, float("inf"),
                        low_open=True, high_open=True)
  spec = continuous.validate(config, env, params, "sac")
  d = spec.action_dim
  continuous.check_networks(config, env, params, spec, networks, ((2, d), (2, d)),
                           "the pre-tanh Gaussian's (mean [B, D], log_std [B, D])", "SAC")


# ------------------------------------------------------------------ pure ops
def sample_action(actor: nets.SquashedGaussianActor, p: Any, x: chex.Array,
                  key: chex.PRNGKey) -> tuple[chex.Array, chex.Array]:
  """(u in [-1, 1]^D, log pi(u|x)) drawn from the squashed Gaussian."""
  mean, log_std = actor.apply(p, x)
  return nets.squashed_gaussian_sample(key, mean, log_std)


def critic_target(critic: nets.TwinQ, actor: nets.SquashedGaussianActor,
                  learner: Learner, batch: offpolicy.Transition, key: chex.PRNGKey,
                  hp: HParams) -> chex.Array:
  """y = s r + gamma [not terminated] (min_i Q_targ,i(x', u') - alpha log pi(u'|x'))."""
  u2, logp2 = sample_action(actor, learner.actor, batch.next_obs, key)
  q2 = jnp.min(critic.apply(learner.target_critic, batch.next_obs, u2), axis=-1)
  return continuous.td_target(batch, q2 - jnp.exp(learner.log_alpha) * logp2, hp)


def update(critic: nets.TwinQ, actor: nets.SquashedGaussianActor, config: Config,
           target_entropy: chex.Array, learner: Learner, batch: offpolicy.Transition,
           key: chex.PRNGKey, hp: HParams, g: chex.Array = 0):
  """One gradient step of the critic and its Polyak target, and of the actor and
  temperature when g (the run's gradient step index, the same in every run of a
  sweep) is a multiple of config.actor_every. The actor's stats (actor_loss, alpha
  loss in `loss`, entropy) are actor_every x their value on its steps and 0 on the
  others, so a chunk's mean over every step is their mean over the actor's steps."""
  k_target, k_actor = jax.random.split(key)
  y = critic_target(critic, actor, learner, batch, k_target, hp)
  critic_p, critic_opt, c_loss, q = continuous.critic_step(
      critic, hp, learner.critic, learner.critic_opt, batch, y)
  alpha = jnp.exp(learner.log_alpha)

  def actor_loss(ap):
    u, logp = sample_action(actor, ap, batch.obs, k_actor)
    q_pi = jnp.min(critic.apply(critic_p, batch.obs, u), axis=-1)
    return jnp.mean(alpha * logp - q_pi), logp

  def policy_step(_):
    (a_loss, logp), grads = jax.value_and_grad(actor_loss, has_aux=True)(learner.actor)
    actor_p, actor_opt = continuous.adam_step(hp, grads, learner.actor_opt, learner.actor)
    log_alpha, alpha_opt = learner.log_alpha, learner.alpha_opt
    gap = jax.lax.stop_gradient(jnp.mean(logp) + target_entropy)
    al_loss = -learner.log_alpha * gap
    if config.autotune:   # d al_loss / d log_alpha = -gap
      log_alpha, alpha_opt = continuous.adam_step(hp, -gap, learner.alpha_opt,
                                                 learner.log_alpha)
    k = config.actor_every
    return actor_p, actor_opt, log_alpha, alpha_opt, k * a_loss, k * al_loss, \
        -k * jnp.mean(logp)

  def wait(_):
    zero = jnp.zeros((), jnp.float32)
    return (learner.actor, learner.actor_opt, learner.log_alpha, learner.alpha_opt,
            zero, zero, zero)

  if config.actor_every == 1:
    out = policy_step(None)
  else:
    out = jax.lax.cond(g % config.actor_every == 0, policy_step, wait, None)
  actor_p, actor_opt, log_alpha, alpha_opt, a_loss, al_loss, entropy = out
  new = Learner(actor_p, critic_p, losses.polyak(learner.target_critic, critic_p, hp.tau),
                log_alpha, actor_opt, critic_opt, alpha_opt)
  loss = c_loss + a_loss + al_loss
  return new, loss, {"loss": loss, "critic_loss": c_loss, "actor_loss": a_loss,
                     "alpha": alpha, "entropy": entropy, "q": jnp.mean(q)}


def networks(config: Config, action_dim: int):
  """(actor, critic): the `network` factory's, else the MLPs of hidden."""
  return continuous.networks(config, action_dim, lambda: (
      nets.SquashedGaussianActor(action_dim, tuple(config.hidden), config.activation),
      nets.TwinQ(tuple(config.hidden), config.activation, config.critic_layer_norm)))


def make_agent(config: Config, spec: offpolicy.BoxSpec) -> offpolicy.Agent:
  actor, critic = networks(config, spec.action_dim)
  target_entropy_dims = float(spec.action_dim)

  def init(key, x, action_dim, hp):
    k_actor, k_critic = jax.random.split(key)
    a = actor.init(k_actor, x)
    c = critic.init(k_critic, x, jnp.zeros(x.shape[:-1] + (action_dim,), jnp.float32))
    log_alpha = jnp.log(jnp.asarray(hp.init_alpha, jnp.float32))
    opt = common.optimizer(hp, clip=False, flat=False)
    return Learner(a, c, c, log_alpha, opt.init(a), opt.init(c), opt.init(log_alpha))

  def explore(learner, x, key, hp, t):
    del hp, t
    return sample_action(actor, learner.actor, x, key)[0]

  def learn(learner, batch, key, hp, g):
    return update(critic, actor, config, hp.target_entropy_per_dim * target_entropy_dims,
                  learner, batch, key, hp, g)

  def act(learner, x):
    return jnp.tanh(actor.apply(learner.actor, x)[0])

  return offpolicy.Agent(init, explore, learn, act, INFO)


make_program, make_policy, make_sample_policy = offpolicy.entry_points("sac",
                                                                     make_agent)
