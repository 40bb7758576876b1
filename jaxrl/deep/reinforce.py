"""REINFORCE with a baseline: the likelihood-ratio policy gradient (Williams, 1992).

Lecture notes 3.3.2: grad J(theta) ~ sum_t grad log pi_theta(u_t | x_t)
(r(tau) - b(x_0)), from episodes of the current policy. Each update steps N
auto-reset envs for T steps (the shared rollout, `jaxrl.deep.rollout`), so every
stepped transition is real: no budget goes to padding after an episode's end.
Returns are Monte-Carlo inside the rollout,

  G_t = r_t + gamma [not terminated_t] (V(x'_t) if the episode is cut at t else G_{t+1}),

cut = a time limit or the rollout's last step: V_phi only fills in the part of an
episode the rollout did not see, never a termination. Variants:
- ``reward_to_go`` (default): weight step t by G_t; ``False``: the notes' r(tau),
  every step of an episode segment weighted by the return G_s from the segment's
  first step s in this rollout (the episode's start when it started inside it);
- ``baseline``: "none"; "mean" (leave-one-out mean of the other envs' weights at
  the same step); or "value", V_phi(x_t) for reward-to-go and V_phi(x_s), the
  notes' b(x_0), for whole returns.
V_phi is always fitted to the reward-to-go targets G_t (it bootstraps the cuts).

Read top to bottom: `rollout` -> `reward_to_go` / `segment_start` -> `weights`
-> `reinforce_loss` -> `update` (the program is `common.rollout_program`).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import chex
import jax
import jax.numpy as jnp
from flax import struct

from envs import checks
from jaxrl.deep import common, losses
from jaxrl.deep import policy as pol
from jaxrl.deep import rollout as ro
from jaxrl.deep import tuned
from jaxrl.deep.common import TrainState
from jaxrl.program import Program

BASELINES = ("none", "mean", "value")


# Read by jaxrl.algorithms.from_module: the shared policy-gradient versions.
learned = common.learned
make_policy = common.make_policy
make_sample_policy = common.make_sample_policy


@dataclasses.dataclass(frozen=True)
class Config:
  """Static settings (shapes and loop counts)."""
  total_steps: int = 500_000    # env steps, all real transitions (rounded up to
                                # whole updates per learning-curve point)
  num_envs: int = 8             # envs stepped in parallel
  num_steps: int = 256          # rollout length per env and update
  hidden: tuple = (64, 64)      # the MLPs' hidden widths
  value_hidden: tuple = ()      # the value MLP's widths (empty: hidden's)
  activation: str = "tanh"      # "tanh", "relu", "elu" or "swish"
  baseline: str = "value"       # subtracted from the weights: "none", "mean" or "value"
  reward_to_go: bool = True     # weight step t by G_t (False: by the segment's return)
  normalize_obs: bool = False   # observations scaled by running mean and std
  normalize_reward: bool = False  # rewards scaled by a running std of the return
  normalize_advantages: bool = False  # weights minus baseline to mean 0, std 1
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
  ent_coef: Any = 0.0           # weight of the entropy bonus
  vf_coef: Any = 0.5            # weight of the value loss (V_phi fits G_t)
  max_grad_norm: Any = 1.0      # gradients clipped to this global norm
  log_std_init: Any = 0.0       # Gaussian policies: initial log standard deviation


def defaults(env_name: str) -> dict:
  """Tuned settings per env family (`jaxrl/deep/tuned/reinforce.toml`, with the sweeps
  that found them): the Config/HParams defaults for gymnax classic control; one set
  for `brax/*`."""
  return tuned.defaults("reinforce", env_name)


def validate(config: Config, hp: HParams, env, params) -> None:
  common.validate(config, hp, ("total_steps", "num_envs", "num_steps", "num_evals",
                               "eval_episodes"))
  checks.one_of(config.baseline, "baseline", BASELINES)
  common.validate_rollout_budget(config)
  pol.check_network(pol.policy_spec(env, params), config, env, params)


# ------------------------------------------------------------------ pure ops
def segment_start(x_t: chex.Array, start_t: chex.Array) -> chex.Array:
  """x at the first step of each step's episode segment: x_s for s <= t the last
  step with start_s (start_0 must be True). x_t, start_t: [T]."""
  chex.assert_rank([x_t, start_t], 1)

  def fwd(prev, x):
    v, start = x
    out = jnp.where(start, v, prev)
    return out, out

  _, out = jax.lax.scan(fwd, x_t[0], (x_t, start_t))
  return out


def leave_one_out_mean(w: chex.Array) -> chex.Array:
  """b_i = mean of the other entries of w [N] (0 when N = 1)."""
  n = w.shape[0]
  return (w.sum() - w) / (n - 1) if n > 1 else jnp.zeros_like(w)


# ------------------------------------------------------------------ the steps
def returns(traj: ro.Transition, v_next: chex.Array, gamma: chex.Array) -> chex.Array:
  """G_t [T, N] of a rollout (`losses.reward_to_go` per env)."""
  discount = jnp.where(traj.terminated, 0.0, gamma)
  cut = (traj.terminated | traj.truncated).at[-1].set(True)
  return jax.vmap(losses.reward_to_go, in_axes=1, out_axes=1)(traj.reward, discount,
                                                             v_next, cut)


def weights(config: Config, traj: ro.Transition, g: chex.Array,
            v: chex.Array) -> tuple[chex.Array, chex.Array]:
  """(w_t, b_t) [T, N]: the policy-gradient weights and the baseline subtracted."""
  done = traj.terminated | traj.truncated
  start = jnp.concatenate([jnp.ones_like(done[:1]), done[:-1]], axis=0)
  at_start = jax.vmap(segment_start, in_axes=1, out_axes=1)
  w = g if config.reward_to_go else at_start(g, start)
  if config.baseline == "none":
    b = jnp.zeros_like(w)
  elif config.baseline == "mean":
    b = jax.vmap(leave_one_out_mean)(w)
  else:
    b = v if config.reward_to_go else at_start(v, start)
  return w, b


def loss_fn(ac: ro.ActorCritic, config: Config, p: Any, traj: ro.Transition,
            g: chex.Array, hp: HParams, core0: Any = None):
  """(total loss, (policy loss, value loss, entropy)) on one rollout."""
  # [T, N]: one pass, or (recurrent) the envs' segments replayed from core0
  pi, v = (ro.replay(ac, p, core0, traj.obs, traj.first) if ac.recurrent else
           ac.net.apply(p, traj.obs))
  w, b = weights(config, traj, g, jax.lax.stop_gradient(v))
  adv = (w - b).reshape(-1)
  adv = losses.normalized(adv) if config.normalize_advantages else adv
  logp = pol.log_prob(ac.spec, pi, traj.action).reshape(-1)   # [T N]
  pg = losses.policy_gradient_loss(logp, adv, jnp.zeros_like(adv))
  vl = 0.5 * jnp.mean((v - g) ** 2)
  ent = pol.entropy(ac.spec, pi).mean()
  return pg + hp.vf_coef * vl - hp.ent_coef * ent, (pg, vl, ent)


def update(ac: ro.ActorCritic, config: Config, num_updates: int, hp: HParams,
           state: TrainState) -> tuple[TrainState, dict]:
  """Rollout, Monte-Carlo returns, one gradient step, guard: one REINFORCE update."""
  # The loss recomputes log-probabilities and values: the rollout's are not kept.
  carry, traj = common.rollout(ac, state, config.num_steps, drop=("log_prob", "value"))
  g = returns(traj, ro.next_values(ac, state.params, traj), hp.gamma)
  return common.gradient_step(config, num_updates, hp, state, carry, traj,
                              lambda q: loss_fn(ac, config, q, traj, g, hp, state.core))


def make_program(config: Config, env, params) -> Program:
  """The learner as `Program(init, chunk, num_evals)` (see `jaxrl.program`)."""
  return common.rollout_program(config, env, params, update)
