"""A2C: synchronous advantage actor-critic (Mnih et al., 2016).

The lecture notes' actor-critic (3.3.3): the policy gradient
sum_t grad log pi_theta(u_t | x_t) A_t with a learned critic V_phi, A_t from
n-step returns (gae_lambda = 1: n runs to the rollout's end or the episode's) or
GAE, an entropy bonus, and one gradient step on each rollout of N envs x T steps.

Read top to bottom: `rollout` (shared, `jaxrl.deep.rollout`) -> `common.advantages`
(GAE) -> `a2c_loss` -> `update` -> `chunk`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp
from flax import struct

from jaxrl.deep import common, losses
from jaxrl.deep import policy as pol
from jaxrl.deep import rollout as ro
from jaxrl.deep import tuned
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
  num_envs: int = 16            # envs stepped in parallel
  num_steps: int = 8            # rollout length per env and update
  hidden: tuple = (64, 64)      # the MLPs' hidden widths
  value_hidden: tuple = ()      # the value MLP's widths (empty: hidden's)
  activation: str = "tanh"      # "tanh", "relu", "elu" or "swish"
  normalize_obs: bool = False   # observations scaled by running mean and std
  normalize_reward: bool = False  # rewards scaled by a running std of the return
  normalize_advantages: bool = False  # advantages scaled to mean 0, std 1 per rollout
  anneal_lr: bool = False       # lr decays linearly to 0 over the run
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
  lr: Any = 1e-3                # Adam's learning rate
  gamma: Any = 0.99             # discount
  gae_lambda: Any = 1.0         # GAE's lambda (1: n-step returns to the rollout's end)
  ent_coef: Any = 0.01          # weight of the entropy bonus
  vf_coef: Any = 0.5            # weight of the value loss
  max_grad_norm: Any = 0.5      # gradients clipped to this global norm
  log_std_init: Any = 0.0       # Gaussian policies: initial log standard deviation


def defaults(env_name: str) -> dict:
  """Tuned settings per env family (`jaxrl/deep/tuned/a2c.toml`, with the sweeps
  that found them): the Config/HParams defaults for gymnax classic control; one set
  for `brax/*`."""
  return tuned.defaults("a2c", env_name)


def validate(config: Config, hp: HParams, env, params) -> None:
  common.validate(config, hp, ("total_steps", "num_envs", "num_steps", "num_evals",
                               "eval_episodes"))
  common.validate_rollout_budget(config)
  pol.check_network(pol.policy_spec(env, params), config, env, params)


def a2c_loss(ac: ro.ActorCritic, config: Config, p: Any, data: common.Batch,
             hp: HParams):
  """(total loss, (policy loss, value loss, entropy)) on the whole rollout."""
  pi, v, data = common.outputs(ac, p, data)
  adv = losses.normalized(data.advantage) if config.normalize_advantages \
      else data.advantage
  pg = losses.policy_gradient_loss(pol.log_prob(ac.spec, pi, data.action), adv)
  vl = 0.5 * jnp.mean((v - data.target) ** 2)
  ent = pol.entropy(ac.spec, pi).mean()
  return pg + hp.vf_coef * vl - hp.ent_coef * ent, (pg, vl, ent)


def update(ac: ro.ActorCritic, config: Config, num_updates: int, hp: HParams,
           state: TrainState) -> tuple[TrainState, dict]:
  """Rollout, advantages, one gradient step, guard: one A2C update."""
  # The loss recomputes log-probabilities: the rollout's are not kept.
  carry, traj = common.rollout(ac, state, config.num_steps, drop=("log_prob",))
  adv, target = common.advantages(ac, state.params, traj, hp)
  data = common.batch(ac, traj, adv, target, state.core)
  return common.gradient_step(config, num_updates, hp, state, carry, traj,
                              lambda q: a2c_loss(ac, config, q, data, hp))


def make_program(config: Config, env, params) -> Program:
  """The learner as `Program(init, chunk, num_evals)` (see `jaxrl.program`)."""
  return common.rollout_program(config, env, params, update)
