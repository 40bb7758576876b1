"""PPO: clipped surrogate actor-critic (Schulman et al., 2017), PureJaxRL-style.

The actor-critic of the lecture notes (3.3.3) with a learned V_phi baseline, GAE
advantages that bootstrap through time-limit truncation but not termination,
minibatch epochs over each rollout, optional value clipping, gradient clipping,
learning-rate annealing and running observation (and reward) normalisation.

Read top to bottom: `rollout` (shared, `jaxrl.deep.rollout`) -> `common.advantages`
(GAE, `jaxrl.deep.losses`) -> `ppo_loss` -> `minibatch_step` / `update_epochs` ->
`update` -> `chunk`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from jaxrl.deep import common
from jaxrl.deep import policy as pol
from jaxrl.deep import rollout as ro
from jaxrl.deep import _xla, losses, tuned
from jaxrl.deep.common import TrainState
from jaxrl.program import Program


# Read by jaxrl.algorithms.from_module: the shared policy-gradient versions.
learned = common.learned
make_policy = common.make_policy
make_sample_policy = common.make_sample_policy


@dataclasses.dataclass(frozen=True)
class Config:
  """Static settings (shapes and loop counts)."""
  total_steps: int = 500_000    # env steps, all envs together (rounded up to whole
                                # updates per learning-curve point)
  num_envs: int = 4             # envs stepped in parallel
  num_steps: int = 128          # rollout length per env and update
  update_epochs: int = 4        # passes over each rollout
  num_minibatches: int = 4      # minibatches per pass; divides num_envs x num_steps
  hidden: tuple = (64, 64)      # the MLPs' hidden widths
  value_hidden: tuple = ()      # the value MLP's widths (empty: hidden's)
  activation: str = "tanh"      # "tanh", "relu", "elu" or "swish"
  normalize_obs: bool = False   # observations scaled by running mean and std
  normalize_reward: bool = False  # rewards scaled by a running std of the return
  anneal_lr: bool = True        # lr decays linearly to 0 over the run
  anneal_clip: bool = False     # clip_eps decays linearly to 0 over the run (SB3's
                                # clip_range "lin_0.2"; value clipping follows it)
  value_clipping: bool = False  # PPO2's clipped value loss (clipped by clip_eps)
  normalize_advantages: bool = True  # advantages scaled to mean 0, std 1 per minibatch
  num_evals: int = 10           # points on the learning curve
  eval_episodes: int = 8        # deterministic-policy episodes per point (0: none)
  # Your own flax module, as Brax's network_factory: network(action_dim, discrete)
  # -> a module mapping observations [B, ...] to the actor-critic's output
  # (`jaxrl.deep.policy.check_network`); None: jaxrl's networks of hidden,
  # activation and (with a core) core, core_size and head_hidden.
  network: Any = None
  core: str = "none"            # memory: "gru" or "lstm" (flax's cells) after the torso
  core_size: int = 128          # the recurrent core's hidden width
  head_hidden: tuple = ()       # with a core: its policy and value heads' widths


@struct.dataclass
class HParams:
  """Traced hyperparameters."""
  lr: Any = 2.5e-4              # Adam's learning rate
  gamma: Any = 0.99             # discount
  gae_lambda: Any = 0.95        # GAE's lambda (1: Monte-Carlo advantages)
  clip_eps: Any = 0.2           # the ratio's clip range [1 - eps, 1 + eps]
  ent_coef: Any = 0.01          # weight of the entropy bonus
  vf_coef: Any = 0.5            # weight of the value loss
  max_grad_norm: Any = 0.5      # gradients clipped to this global norm
  log_std_init: Any = 0.0       # Gaussian policies: initial log standard deviation


def defaults(env_name: str) -> dict:
  """Tuned settings per env (`jaxrl/deep/tuned/ppo.toml`, each with the sweep that
  found it): PureJaxRL's CartPole settings (the Config and HParams defaults) for
  gymnax; for `brax/<env>` and `playground/<task>`, one family set updated by the
  env's own."""
  return tuned.defaults("ppo", env_name)


def env_defaults(env_name: str) -> dict:
  """The `envs.make` arguments the tuned settings train `env_name` with (brax/reacher:
  action_repeat 4, one decision per 4 physics steps, as Brax's notebook trains it);
  a user's env_kwargs override them (`jaxrl.algorithms.env_arguments`)."""
  return tuned.env_defaults("ppo", env_name)


def validate(config: Config, hp: HParams, env, params) -> None:
  common.validate(config, hp, ("total_steps", "num_envs", "num_steps", "update_epochs",
                               "num_minibatches", "num_evals", "eval_episodes"))
  pol.check_network(pol.policy_spec(env, params), config, env, params)
  batch = config.num_envs * config.num_steps
  if pol.recurrent(config) and config.num_envs % config.num_minibatches:
    raise ValueError(f"num_minibatches={config.num_minibatches} must divide num_envs="
                     f"{config.num_envs}: a recurrent core's minibatches are whole "
                     "envs' rollout segments")
  if batch % config.num_minibatches:
    raise ValueError(f"num_minibatches={config.num_minibatches} must divide "
                     f"num_envs * num_steps = {batch}")
  common.validate_rollout_budget(config)


# ------------------------------------------------------------------ the steps
def ppo_loss(ac: ro.ActorCritic, config: Config, p: Any, mb: common.Batch,
             hp: HParams):
  """(total loss, (policy loss, value loss, entropy)) on one minibatch."""
  pi, v, mb = common.outputs(ac, p, mb)
  adv = losses.normalized(mb.advantage) if config.normalize_advantages else mb.advantage
  pg = losses.clipped_surrogate(pol.log_prob(ac.spec, pi, mb.action), mb.log_prob, adv,
                                hp.clip_eps)
  vl = losses.value_loss(v, mb.value, mb.target, hp.clip_eps, config.value_clipping)
  ent = pol.entropy(ac.spec, pi).mean()
  return pg + hp.vf_coef * vl - hp.ent_coef * ent, (pg, vl, ent)


def minibatch_step(ac, config, opt, hp, lr, carry, mb: common.Batch):
  """One clipped-Adam step on one minibatch: ((params, opt_state), losses)."""
  p, opt_state = carry
  (loss, aux), grads = jax.value_and_grad(
      lambda q: ppo_loss(ac, config, q, mb, hp), has_aux=True)(p)
  return common.apply_lr(opt, grads, opt_state, p, lr), (loss, *aux)


def update_epochs(ac, config, opt, hp, lr, p, opt_state, data: common.Batch, key):
  """`update_epochs` passes over `data` in `num_minibatches` shuffled minibatches
  (of transitions; with a recurrent core, of whole envs' segments, never split in
  time)."""
  M = config.num_minibatches

  def epoch(carry, k):
    if data.core0 is None:
      batch = data.obs.shape[0]
      perm = _xla.permutation(k, batch)
      mbs = jax.tree.map(lambda x: x[perm].reshape((M, batch // M) + x.shape[1:]), data)
    else:   # envs shuffled: [T, N, ...] -> [M, T, N / M, ...], core0 [M, N / M, ...]
      n = data.obs.shape[1]
      perm = _xla.permutation(k, n)
      seq = lambda x: jnp.moveaxis(x[:, perm].reshape((x.shape[0], M, n // M)
                                                      + x.shape[2:]), 1, 0)
      mbs = jax.tree.map(seq, data._replace(core0=None))._replace(
          core0=jax.tree.map(lambda x: x[perm].reshape((M, n // M) + x.shape[1:]),
                             data.core0))
    return jax.lax.scan(lambda c, mb: minibatch_step(ac, config, opt, hp, lr, c, mb),
                        carry, mbs)

  keys = jax.random.split(_xla.fused_key(key), config.update_epochs)
  return jax.lax.scan(epoch, (p, opt_state), keys)


def update(ac: ro.ActorCritic, config: Config, num_updates: int, hp: HParams,
           state: TrainState) -> tuple[TrainState, dict]:
  """Rollout, advantages, epochs of minibatch steps, guard: one PPO update."""
  carry, traj = common.rollout(ac, state, config.num_steps)
  adv, target = common.advantages(ac, state.params, traj, hp)
  key, k_epochs = jax.random.split(carry.key)
  lr = common.annealed_lr(hp, config.anneal_lr, state.update, num_updates)
  if config.anneal_clip:
    hp = hp.replace(clip_eps=hp.clip_eps * common.remaining(state.update, num_updates))
  (p, opt_state), per_step = update_epochs(
      ac, config, common.optimizer(hp, step=False, eps=1e-5), hp, lr, state.params,
      state.opt_state, common.batch(ac, traj, adv, target, state.core), k_epochs)
  loss, pg, vl, ent = (x.mean() for x in per_step)
  batch = config.num_envs * config.num_steps
  new = common.guarded(state, loss, p, opt_state, carry._replace(key=key), batch)
  return new, {"loss": loss, "policy_loss": pg, "value_loss": vl, "entropy": ent,
               **common.rollout_stats(traj)}


def make_program(config: Config, env, params) -> Program:
  """The learner as `Program(init, chunk, num_evals)` (see `jaxrl.program`)."""
  return common.rollout_program(config, env, params, update)
