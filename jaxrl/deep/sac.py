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
from jaxrl.deep import common, offpolicy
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
  actor_every: int = 1              # critic steps per actor and temperature step
  hidden: tuple = (256, 256)        # the actor's and critics' hidden widths
  critic_layer_norm: bool = False   # LayerNorm in the critic's hidden layers
  activation: str = "relu"          # "tanh", "relu", "elu" or "swish"
  normalize_obs: bool = False       # observations scaled by running mean and std
  autotune: bool = True             # learn alpha towards the target entropy
  num_evals: int = 10               # points on the learning curve
  eval_episodes: int = 8            # deterministic-policy episodes per point (0: none)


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
  """Tuned settings per env family (see `_DEFAULTS`); for `brax/<env>`, `_BRAX`
  updated by `_BRAX_ENV[env]` where that env has its own."""
  if env_name.startswith("gymnax/"):
    return dict(_DEFAULTS.get(env_name, {}))
  if env_name.startswith("brax/"):
    return {**_BRAX, **common.per_robot(_BRAX_ENV, env_name)}
  return {}


# gymnax/Pendulum-v1: RL Zoo's SAC set (lr 1e-3, 20k steps) with a 1k-step warm-up
# and 64x64 networks (16x fewer multiply-adds than 256x256 on two cores; measured
# 2026-12-13, 5 seeds: every final evaluation -111..-162).
_DEFAULTS = {"gymnax/Pendulum-v1": {"total_steps": 20_000, "lr": 1e-3,
                                    "learning_starts": 1_000, "hidden": (64, 64)}}
# Brax: one set for every `brax/*` env, tuned on inverted_pendulum (generalized;
# benchmarks/tuning/sac_brax_pendulum.toml, 2 seeds): 16 envs per step, 8 gradient
# steps per vectorised step (update-to-data 1/2), lr 1e-3, 64x64 networks: 1000 by
# 20k-30k env steps (lr 3e-4: 50k; 2 steps per vectorised step: 80k-90k).
_BRAX = {"total_steps": 100_000, "num_envs": 16, "updates_per_step": 8,
         "batch_size": 256, "learning_starts": 5_000, "lr": 1e-3, "hidden": (64, 64)}
# Per-robot sets over `_BRAX` (the robots suite's SAC rungs train with them).
_BRAX_ENV = {
    # benchmarks/tuning/sac_brax_halfcheetah.toml (spring, one seed, 200k steps):
    # 256x256 at lr 1e-3 passed 2000 at 140k steps and reached 2604 at 160k; 64x64
    # ended at 1864 (lr 1e-3) and 1435 (3e-4), 256x256 at lr 3e-4 at 1910.
    "halfcheetah": {"total_steps": 200_000, "hidden": (256, 256), "normalize_obs": True,
                    "num_evals": 10, "eval_episodes": 4},
}
# benchmarks/tuning/sac_brax_hopper_2.toml and _3.toml (positional, one seed): every
# set stands (~1000) by 20k steps and none hops steadily by 200k; halfcheetah's
# 256x256 set swung highest (1569 and 1749 at 100k and 140k, 1392 at 200k). Without
# observation normalisation both lrs stayed at 270-1090. On the robots suite's SAC
# rung (3 seeds, 2026-12-14) this set ended at 1090, 1579 and 1605 after 200k steps.
# _4.toml and _5.toml: 128x128 (lr 1e-3 and 2e-3) ended lower (735-1563 and
# 800-1130), so hopper keeps 256x256. _7.toml (batch 128, whose gradient step costs
# half of batch 256's) and _8.toml (batch 128 with Brax's gamma 0.997): one seed of
# three past 1500 within 200k steps in each, against two of three at batch 256 on
# the rung, so hopper keeps batch 256 and gamma 0.99. _9.toml (actor_every 2): one
# seed of three past 1500, at 200k, so hopper steps its actor every gradient step.
# It evaluates every 10k steps (20 points, as halfcheetah): a 1000-step hopper
# episode swings by +-500 between points, and the rung's time to 1500 is read at
# them.
_BRAX_ENV["hopper"] = dict(_BRAX_ENV["halfcheetah"], num_evals=20)
# benchmarks/tuning/sac_brax_halfcheetah_2.toml (2 seeds, 200k steps): 128x128, whose
# gradient step costs 2.5x less here, at lr 2e-3 passed 2000 on both seeds (110k and
# 70k steps); at lr 1e-3 one seed stayed near 1450.
_BRAX_ENV["halfcheetah"].update(hidden=(128, 128), lr=2e-3, num_evals=20)


def validate(config: Config, hp: HParams, env, params) -> None:
  common.validate(config, hp, ("total_steps", "num_envs", "buffer_size", "batch_size",
                               "train_every", "updates_per_step", "actor_every",
                               "num_evals", "eval_episodes"))
  checks.float_in_range(hp.init_alpha, "init_alpha", 0.0, float("inf"), low_open=True,
                        high_open=True)
  checks.float_in_range(hp.target_entropy_per_dim, "target_entropy_per_dim", -100.0,
                        100.0)
  checks.float_in_range(hp.reward_scale, "reward_scale", 0.0, float("inf"),
                        low_open=True, high_open=True)
  offpolicy.validate(config, env, params, "sac")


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
  return offpolicy.td_target(batch, q2 - jnp.exp(learner.log_alpha) * logp2, hp)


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
  critic_p, critic_opt, c_loss, q = offpolicy.critic_step(
      critic, hp, learner.critic, learner.critic_opt, batch, y)
  alpha = jnp.exp(learner.log_alpha)

  def actor_loss(ap):
    u, logp = sample_action(actor, ap, batch.obs, k_actor)
    q_pi = jnp.min(critic.apply(critic_p, batch.obs, u), axis=-1)
    return jnp.mean(alpha * logp - q_pi), logp

  def policy_step(_):
    (a_loss, logp), grads = jax.value_and_grad(actor_loss, has_aux=True)(learner.actor)
    actor_p, actor_opt = offpolicy.adam_step(hp, grads, learner.actor_opt, learner.actor)
    log_alpha, alpha_opt = learner.log_alpha, learner.alpha_opt
    gap = jax.lax.stop_gradient(jnp.mean(logp) + target_entropy)
    al_loss = -learner.log_alpha * gap
    if config.autotune:   # d al_loss / d log_alpha = -gap
      log_alpha, alpha_opt = offpolicy.adam_step(hp, -gap, learner.alpha_opt,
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
  new = Learner(actor_p, critic_p, offpolicy.polyak(learner.target_critic, critic_p, hp.tau),
                log_alpha, actor_opt, critic_opt, alpha_opt)
  loss = c_loss + a_loss + al_loss
  return new, loss, {"loss": loss, "critic_loss": c_loss, "actor_loss": a_loss,
                     "alpha": alpha, "entropy": entropy, "q": jnp.mean(q)}


def networks(config: Config, action_dim: int):
  return (nets.SquashedGaussianActor(action_dim, tuple(config.hidden), config.activation),
          nets.TwinQ(tuple(config.hidden), config.activation, config.critic_layer_norm))


def make_agent(config: Config, spec: offpolicy.BoxSpec) -> offpolicy.Agent:
  actor, critic = networks(config, spec.action_dim)
  target_entropy_dims = float(spec.action_dim)

  def init(key, x, action_dim, hp):
    k_actor, k_critic = jax.random.split(key)
    a = actor.init(k_actor, x)
    c = critic.init(k_critic, x, jnp.zeros(x.shape[:-1] + (action_dim,), jnp.float32))
    log_alpha = jnp.log(jnp.asarray(hp.init_alpha, jnp.float32))
    opt = offpolicy.optimizer(hp)
    return Learner(a, c, c, log_alpha, opt.init(a), opt.init(c), opt.init(log_alpha))

  def explore(learner, x, key, hp):
    del hp
    return sample_action(actor, learner.actor, x, key)[0]

  def learn(learner, batch, key, hp, g):
    return update(critic, actor, config, hp.target_entropy_per_dim * target_entropy_dims,
                  learner, batch, key, hp, g)

  def act(learner, x):
    return jnp.tanh(actor.apply(learner.actor, x)[0])

  return offpolicy.Agent(init, explore, learn, act, INFO)


make_program, make_policy, make_sample_policy = offpolicy.entry_points("sac",
                                                                     make_agent)
