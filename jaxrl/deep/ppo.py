"""PPO: clipped surrogate actor-critic (Schulman et al., 2017), PureJaxRL-style.

The actor-critic of the lecture notes (3.3.3) with a learned V_phi baseline, GAE
advantages that bootstrap through time-limit truncation but not termination,
minibatch epochs over each rollout, optional value clipping, gradient clipping,
learning-rate annealing and running observation (and reward) normalisation.

Read top to bottom: `rollout` (shared, `jaxrl.deep.rollout`) -> `advantages` ->
`ppo_loss` -> `minibatch_step` / `update_epochs` -> `update` -> `chunk`.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import chex
import jax
import jax.numpy as jnp
from flax import struct

from jaxrl.deep import common
from jaxrl.deep import policy as pol
from jaxrl.deep import rollout as ro
from jaxrl.deep import shuffle
from jaxrl.deep.common import TrainState
from jaxrl.deep.gae import gae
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
  value_clipping: bool = False  # PPO2's clipped value loss (clipped by clip_eps)
  normalize_advantages: bool = True  # advantages scaled to mean 0, std 1 per minibatch
  num_evals: int = 10           # points on the learning curve
  eval_episodes: int = 8        # deterministic-policy episodes per point (0: none)
  # Your own flax module, as Brax's network_factory: network(action_dim, discrete)
  # -> a module mapping observations [B, ...] to the actor-critic's output
  # (`jaxrl.deep.policy.check_network`); None: the MLPs of hidden and activation.
  network: Any = None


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


# Continuous control (Brax). One set for every `brax/*` env, tuned on
# inverted_pendulum (`jaxrl/sweeps/default.toml` reruns its lr axis), and per env,
# over it, the settings where that set falls short, each found with `jaxrl sweep`
# (benchmarks/tuning/ppo_brax_<env>*.toml).
_BRAX = {"total_steps": 1_000_000, "num_envs": 64, "num_steps": 32,
         "update_epochs": 4, "num_minibatches": 4, "normalize_obs": True,
         "lr": 1e-3, "ent_coef": 0.0, "gae_lambda": 0.95, "num_evals": 10}
# Brax's notebook set for halfcheetah scaled to this machine: 2,048 envs, gamma 0.97
# (Brax 0.95), 8 epochs; 256x256 networks (PureJaxRL's Brax size; the physics, not
# the networks, dominates a step here); reward normalisation and a smaller initial
# std (log_std_init -0.5). Measured on halfcheetah: 1527 after 0.98M steps.
_LOCOMOTION = {
    "total_steps": 3_000_000, "num_envs": 2048, "num_steps": 16, "update_epochs": 8,
    "num_minibatches": 16, "hidden": (256, 256), "normalize_reward": True,
    "lr": 3e-4, "gamma": 0.97, "log_std_init": -0.5, "num_evals": 12,
    "eval_episodes": 4}
_BRAX_ENV = {
    # benchmarks/tuning/ppo_brax_pendulum*.toml (generalized, 5 + 10 seeds): 8-step
    # rollouts hold 1000 where 32 steps dip until the annealed lr is small; with 128
    # envs every one of 10 seeds was at 1000 from 100k steps to the end of 500k
    # (64 envs: one seed stalled to 450k). 43k steps/s here against 30k for the
    # family's 64 x 32, so the whole run takes ~36 s with its compile.
    "inverted_pendulum": {"num_envs": 128, "num_steps": 8, "total_steps": 500_000},
    # Nine stages (ppo_brax_double_pendulum*.toml, spring). Stages 1-5 (seeds 0-2):
    # the pendulum set ended at 1137; raw advantages with reward normalisation
    # reached the ~9340 maximum (with normalised advantages balanced runs fell back:
    # near-equal advantages scaled up to noise). That set (lr 3e-3, gamma 0.97,
    # clip 0.1) ended at 1969 on race seed 1000, so stages 6-9 ran on fresh tuning
    # seeds 3-8: smaller steps helped (lr 2e-3, clip 0.05: 4 of 6 seeds holding
    # 9000 at 2M), an entropy bonus hurt (0 of 6), and a longer discount fixed the
    # slow fall a 33-step horizon cannot see: with gamma 0.995 at lr 2e-3 every
    # seed held 9000 from its crossing (0.41-0.61M steps) to 2M (stage 9).
    "inverted_double_pendulum": {
        "total_steps": 2_000_000, "num_envs": 128, "num_steps": 32,
        "normalize_reward": True,
        "normalize_advantages": False, "gamma": 0.995, "clip_eps": 0.05, "lr": 2e-3,
        "num_evals": 20},
    "halfcheetah": _LOCOMOTION,
    # On positional (on spring every config of ppo_brax_hopper.toml stalled near
    # 400). Stage 2: the halfcheetah set with Brax's hopper discount (0.99) and std
    # 1 at start stood on the ~1080 plateau (staying up) by 1M steps and fell back
    # (905 at 5M). Stage 3 (ppo_brax_hopper_3.toml): 32-step rollouts and 4 epochs
    # (4x fewer gradient steps per sample) at lr 3e-4 climb past the plateau after
    # 4M steps (1294 at 5M with entropy bonus 0.003); 7M steps fit Brax's 600 s here.
    "hopper": {**_LOCOMOTION, "total_steps": 7_000_000, "num_steps": 32,
               "update_epochs": 4, "gamma": 0.99, "log_std_init": 0.0,
               "ent_coef": 0.003, "num_evals": 14},
    # The halfcheetah set (Brax's notebook trains ant with gamma 0.97 too).
    # Measured in one trial (spring, 1.57M steps): 1998 at 0.79M, 2304 at 1.31M.
    "ant": _LOCOMOTION,
    # Five stages (ppo_brax_reacher*.toml, spring): with one physics step per action
    # nothing learned; with Brax's notebook's action_repeat 4 (`env_defaults`) lr
    # 1e-3 and gamma 0.95 climbed -145 -> -37 in 2M actions (stage 4) and held
    # -25..-50 to 8M (stage 5); Brax's own trainer passed -60 at ~880 s here.
    "reacher": {"total_steps": 3_000_000, "num_envs": 256, "num_steps": 32,
                "num_minibatches": 8, "normalize_reward": True, "gamma": 0.95,
                "lr": 1e-3, "num_evals": 10, "eval_episodes": 16},
}
# envs.make arguments per env (`env_defaults`), under the user's env_kwargs.
_BRAX_ENV_MAKE = {"reacher": {"action_repeat": 4}}


def defaults(env_name: str) -> dict:
  """Tuned settings per env family: PureJaxRL's CartPole settings (the Config and
  HParams defaults) for gymnax; for `brax/<env>`, `_BRAX` updated by
  `_BRAX_ENV[env]` where that env has its own."""
  if env_name.startswith("brax/"):
    return {**_BRAX, **common.per_robot(_BRAX_ENV, env_name)}
  return {}


def env_defaults(env_name: str) -> dict:
  """The `envs.make` arguments the tuned settings train `env_name` with (brax/reacher:
  action_repeat 4, one decision per 4 physics steps, as Brax's notebook trains it);
  a user's env_kwargs override them (`jaxrl.algorithms.env_arguments`)."""
  return common.per_robot(_BRAX_ENV_MAKE, env_name)


def validate(config: Config, hp: HParams, env, params) -> None:
  common.validate(config, hp, ("total_steps", "num_envs", "num_steps", "update_epochs",
                               "num_minibatches", "num_evals", "eval_episodes"))
  batch = config.num_envs * config.num_steps
  if batch % config.num_minibatches:
    raise ValueError(f"num_minibatches={config.num_minibatches} must divide "
                     f"num_envs * num_steps = {batch}")
  common.validate_rollout_budget(config)
  pol.check_network(pol.policy_spec(env, params), config, env, params)


# ------------------------------------------------------------------ pure losses
def clipped_surrogate(logp: chex.Array, logp_old: chex.Array, adv: chex.Array,
                      clip_eps: chex.Array) -> chex.Array:
  """-E[min(rho A, clip(rho, 1 - eps, 1 + eps) A)], rho = pi/pi_old (PPO eq. 7).

  logp, logp_old, adv: [B]; clip_eps: [].
  """
  chex.assert_rank([logp, logp_old, adv], 1)
  ratio = jnp.exp(logp - logp_old)
  clipped = jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps)
  return -jnp.mean(jnp.minimum(ratio * adv, clipped * adv))


def value_loss(v: chex.Array, v_old: chex.Array, target: chex.Array,
               clip_eps: chex.Array, clip: bool) -> chex.Array:
  """0.5 E[(V - target)^2], or PPO2's clipped form max of both errors. All [B]."""
  chex.assert_rank([v, v_old, target], 1)
  err = (v - target) ** 2
  if clip:
    v_clip = v_old + jnp.clip(v - v_old, -clip_eps, clip_eps)
    err = jnp.maximum(err, (v_clip - target) ** 2)
  return 0.5 * jnp.mean(err)


def normalized(adv: chex.Array) -> chex.Array:
  """Advantages scaled to mean 0, std 1 over the batch."""
  return (adv - adv.mean()) / (adv.std() + 1e-8)


# ------------------------------------------------------------------ the steps
class Batch(NamedTuple):
  """A flattened rollout [B = N T] with its advantages and value targets."""
  obs: chex.Array
  action: chex.Array
  log_prob: chex.Array
  value: chex.Array
  advantage: chex.Array
  target: chex.Array


def advantages(ac: ro.ActorCritic, p: Any, traj: ro.Transition,
               hp: HParams) -> tuple[chex.Array, chex.Array]:
  """GAE advantages and value targets [T, N], bootstrapping from V(final_obs)."""
  return gae(traj.reward, traj.value, ro.next_values(ac, p, traj), traj.terminated,
             traj.truncated, hp.gamma, hp.gae_lambda)


def flatten(traj: ro.Transition, adv: chex.Array, target: chex.Array) -> Batch:
  data = Batch(traj.obs, traj.action, traj.log_prob, traj.value, adv, target)
  return jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]), data)


def ppo_loss(ac: ro.ActorCritic, config: Config, p: Any, mb: Batch, hp: HParams):
  """(total loss, (policy loss, value loss, entropy)) on one minibatch."""
  pi, v = ac.net.apply(p, mb.obs)
  adv = normalized(mb.advantage) if config.normalize_advantages else mb.advantage
  pg = clipped_surrogate(pol.log_prob(ac.spec, pi, mb.action), mb.log_prob, adv,
                         hp.clip_eps)
  vl = value_loss(v, mb.value, mb.target, hp.clip_eps, config.value_clipping)
  ent = pol.entropy(ac.spec, pi).mean()
  return pg + hp.vf_coef * vl - hp.ent_coef * ent, (pg, vl, ent)


def minibatch_step(ac, config, opt, hp, lr, carry, mb: Batch):
  """One clipped-Adam step on one minibatch: ((params, opt_state), losses)."""
  p, opt_state = carry
  (loss, aux), grads = jax.value_and_grad(
      lambda q: ppo_loss(ac, config, q, mb, hp), has_aux=True)(p)
  return common.apply_lr(opt, grads, opt_state, p, lr), (loss, *aux)


def update_epochs(ac, config, opt, hp, lr, p, opt_state, data: Batch, key):
  """`update_epochs` passes over `data` in `num_minibatches` shuffled minibatches."""
  batch = data.obs.shape[0]
  mb_size = batch // config.num_minibatches

  def epoch(carry, k):
    perm = shuffle.permutation(k, batch)
    mbs = jax.tree.map(lambda x: x[perm].reshape((config.num_minibatches, mb_size)
                                                 + x.shape[1:]), data)
    return jax.lax.scan(lambda c, mb: minibatch_step(ac, config, opt, hp, lr, c, mb),
                        carry, mbs)

  keys = jax.random.split(ro.fused_key(key), config.update_epochs)
  return jax.lax.scan(epoch, (p, opt_state), keys)


def update(ac: ro.ActorCritic, config: Config, num_updates: int, hp: HParams,
           state: TrainState) -> tuple[TrainState, dict]:
  """Rollout, advantages, epochs of minibatch steps, guard: one PPO update."""
  carry, traj = common.rollout(ac, state, config.num_steps)
  adv, target = advantages(ac, state.params, traj, hp)
  key, k_epochs = jax.random.split(carry.key)
  lr = common.annealed_lr(hp, config.anneal_lr, state.update, num_updates)
  (p, opt_state), losses = update_epochs(ac, config, common.clipped_adam_direction(hp), hp, lr,
                                         state.params, state.opt_state,
                                         flatten(traj, adv, target), k_epochs)
  loss, pg, vl, ent = (x.mean() for x in losses)
  batch = config.num_envs * config.num_steps
  new = common.guarded(state, loss, p, opt_state, carry._replace(key=key), batch)
  return new, {"loss": loss, "policy_loss": pg, "value_loss": vl, "entropy": ent,
               **common.rollout_stats(traj)}


def make_program(config: Config, env, params) -> Program:
  """The learner as `Program(init, chunk, num_evals)` (see `jaxrl.program`)."""
  return common.rollout_program(config, env, params, update)
