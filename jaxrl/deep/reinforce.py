"""REINFORCE: the likelihood-ratio policy gradient (Williams, 1992).

Lecture notes 3.3.2: grad J(theta) ~ sum_t grad log pi_theta(u_t | x_t)
(r(tau) - b(x_0)), from complete episodes of the current policy. Each update
starts every env on a fresh episode and runs it to its end (or time limit); steps
after an episode's end are masked out. Variants:
- ``reward_to_go``: weight step t by G_t = sum_{k >= t} gamma^(k-t) r_k instead of
  the whole-episode r(tau) = G_0 (same expectation, less variance);
- ``baseline``: "none"; "mean" (the batch mean of the weights at each step t); or
  "value", a learned V_phi fitted to the returns by least squares, subtracted at
  x_t (x_0 for whole-episode returns, the notes' b(x_0)). With "value", an episode
  cut by the time limit bootstraps its return from V_phi(final observation).
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct

import envs
from envs import checks
from jaxrl.deep import networks as nets
from jaxrl.deep import policy as pol
from jaxrl.deep import ppo
from jaxrl.deep.guard import guard_update
from jaxrl.program import Program

BASELINES = ("none", "mean", "value")


@dataclasses.dataclass(frozen=True)
class Config:
  total_steps: int = 1_000_000  # env steps stepped, masked ones included
  num_envs: int = 8             # episodes per update
  hidden: tuple = (64, 64)
  activation: str = "tanh"
  baseline: str = "value"
  reward_to_go: bool = True
  normalize_obs: bool = False
  num_evals: int = 10
  eval_episodes: int = 8


@struct.dataclass
class HParams:
  lr: Any = 1e-3
  gamma: Any = 0.99
  ent_coef: Any = 0.0
  vf_coef: Any = 0.5
  max_grad_norm: Any = 1.0


class TrainState(NamedTuple):
  params: Any
  opt_state: Any
  env_state: Any   # normaliser statistics live here when normalize_obs
  key: chex.PRNGKey
  update: chex.Array
  diverged_at: chex.Array


def defaults(env_name: str) -> dict:
  """Tuned settings per env family (none beyond the Config/HParams defaults)."""
  del env_name
  return {}


def learned(state: TrainState) -> Any:
  """What `TrainResult.params` returns: the network parameters."""
  return state.params


def validate(config: Config, hp: HParams, env, params) -> None:
  for name in ("total_steps", "num_envs", "num_evals", "eval_episodes"):
    checks.int_at_least(getattr(config, name), name, 1)
  checks.one_of(config.baseline, "baseline", BASELINES)
  checks.one_of(config.activation, "activation", nets.ACTIVATIONS)
  horizon = envs.episode_limit(env, params)
  if config.total_steps < config.num_envs * horizon * config.num_evals:
    raise ValueError(f"total_steps={config.total_steps} is less than one update "
                     f"({config.num_envs} episodes of up to {horizon} steps) per "
                     f"learning-curve point (num_evals={config.num_evals})")
  checks.float_in_range(hp.lr, "lr", 0.0, np.inf, low_open=True, high_open=True)
  checks.float_in_range(hp.gamma, "gamma", 0.0, 1.0, high_open=True)
  checks.float_in_range(hp.ent_coef, "ent_coef", 0.0, np.inf)
  checks.float_in_range(hp.vf_coef, "vf_coef", 0.0, np.inf)
  checks.float_in_range(hp.max_grad_norm, "max_grad_norm", 0.0, np.inf, low_open=True)
  pol.policy_spec(env, params)


def returns(reward: chex.Array, alive: chex.Array, bootstrap: chex.Array,
            gamma: chex.Array, reward_to_go: bool) -> chex.Array:
  """Per-step weights G_t [T, N] of one batch of episodes.

  G_t = alive_t (r_t + gamma (bootstrap_t + G_{t+1})), where `bootstrap_t` is
  V(final obs) at a truncating step (else 0) and G_{t+1} is cut after the end.
  With reward_to_go=False every step of an episode gets its whole return G_0.
  """
  def back(g_next, x):
    r, a, b = x
    g = a * (r + gamma * (b + g_next))
    return g, g

  _, g = jax.lax.scan(back, jnp.zeros_like(reward[0]), (reward, alive, bootstrap),
                      reverse=True)
  return g if reward_to_go else jnp.broadcast_to(g[0], g.shape) * alive


def reinforce_loss(logp: chex.Array, weight: chex.Array, baseline: chex.Array,
                   mask: chex.Array) -> chex.Array:
  """-sum_t mask_t log pi(u_t|x_t) (G_t - b_t) / sum mask (baseline not differentiated)."""
  adv = jax.lax.stop_gradient(weight - baseline)
  return -jnp.sum(mask * logp * adv) / jnp.maximum(mask.sum(), 1.0)


def make_train(config: Config, env, params):
  """A pure train(key, hparams) -> (TrainState, metrics), whole loop under one scan."""
  return make_program(config, env, params).train


def _optimizer(hp: HParams):
  return optax.chain(optax.clip_by_global_norm(hp.max_grad_norm), optax.adam(hp.lr))


def make_program(config: Config, env, params) -> Program:
  """The learner as `Program(init, chunk, num_evals)` (see `jaxrl.program`)."""
  spec = pol.policy_spec(env, params)
  net = pol.make_network(spec, config.hidden, config.activation)
  N = config.num_envs
  T = envs.episode_limit(env, params)
  base = envs.VecEnv(env, N)
  norm = envs.NormalizeObservation(base) if config.normalize_obs else None
  updates_per_eval = -(-config.total_steps // (N * T * config.num_evals))
  ppo_like = ppo.Config(num_envs=N, hidden=config.hidden, activation=config.activation,
                        normalize_obs=config.normalize_obs,
                        eval_episodes=config.eval_episodes)
  evaluate = ppo.make_evaluate(env, params, ppo_like, spec, net)

  def episode_batch(p, stats, key):
    """N fresh episodes under the current policy, [T, N] per field."""
    k0, key = jax.random.split(key)
    obs, st = base.reset(k0, params)

    def step(carry, k):
      obs, st, alive, stats = carry
      x = obs if stats is None else envs.normalize(obs, stats)
      pi, v = net.apply(p, x)
      k_a, k_e = jax.random.split(k)
      a, _ = pol.sample(spec, k_a, pi)
      out = base.step(k_e, st, pol.env_action(spec, a), params)
      x_final = out.obs if stats is None else envs.normalize(out.obs, stats)
      _, v_final = net.apply(p, x_final)
      boot = jnp.where(out.truncated & ~out.terminated, v_final, 0.0)
      if stats is not None:
        stats = envs.update_stats(stats, jnp.where(alive[:, None], obs, stats.mean), 1)
      nxt = alive & ~(out.terminated | out.truncated)
      return (out.obs, out.state, nxt, stats), (x, a, out.reward, alive, boot)

    init = (obs, st, jnp.ones(N, bool), stats)
    (_, _, _, stats), traj = jax.lax.scan(step, init, jax.random.split(key, T))
    return traj, stats

  def init(key, hp: HParams) -> TrainState:
    key, k_net, k_env = jax.random.split(key, 3)
    obs, env_state = (norm or base).reset(k_env, params)
    p = net.init(k_net, obs if norm is None else envs.normalize(obs, env_state.stats))
    stats0 = env_state.stats if norm is not None else None
    return TrainState(p, _optimizer(hp).init(p), stats0, key, jnp.int32(0), jnp.int32(-1))

  def chunk(state: TrainState, hp: HParams, c):
    del c
    opt = _optimizer(hp)

    def loss_fn(p, traj, hp):
      x, a, r, alive, boot = traj
      mask = alive.astype(jnp.float32)
      pi, v = net.apply(p, x)
      use_value = config.baseline == "value"
      g = returns(r, mask, jax.lax.stop_gradient(boot) if use_value else 0.0 * boot,
                  hp.gamma, config.reward_to_go)
      if config.baseline == "none":
        b = jnp.zeros_like(g)
      elif config.baseline == "mean":
        b = jnp.sum(g * mask, axis=1, keepdims=True) / jnp.maximum(
            mask.sum(axis=1, keepdims=True), 1.0)
      else:
        b = v if config.reward_to_go else jnp.broadcast_to(v[0], v.shape)
      pg = reinforce_loss(pol.log_prob(spec, pi, a), g, b, mask)
      vl = 0.5 * jnp.sum(mask * (v - jax.lax.stop_gradient(g)) ** 2) / jnp.maximum(
          mask.sum(), 1.0) if use_value else 0.0
      ent = jnp.sum(mask * pol.entropy(spec, pi)) / jnp.maximum(mask.sum(), 1.0)
      ep_ret = jnp.sum(r * mask, axis=0).mean()
      return pg + hp.vf_coef * vl - hp.ent_coef * ent, (pg, vl, ent, ep_ret)

    def update(state: TrainState, _):
      key, k_ep = jax.random.split(state.key)
      traj, stats = episode_batch(state.params, state.env_state, k_ep)
      (loss, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(state.params, traj, hp)
      upd, opt_state = opt.update(grads, state.opt_state, state.params)
      p_new = optax.apply_updates(state.params, upd)
      (p_next, o_next), diverged_at = guard_update(
          loss, (p_new, opt_state), (state.params, state.opt_state),
          (state.update + 1) * N * T, state.diverged_at)
      new = TrainState(p_next, o_next, stats, key, state.update + 1, diverged_at)
      return new, (loss, *aux)

    state, (loss, pg, vl, ent, ep_ret) = jax.lax.scan(update, state, None,
                                                      updates_per_eval)
    key, k_eval = jax.random.split(state.key)
    state = state._replace(key=key)
    metrics = {"step": state.update * N * T,
               "eval_return": evaluate(k_eval, state.params, state.env_state),
               "train_return": ep_ret.mean(), "loss": loss.mean(),
               "policy_loss": pg.mean(), "value_loss": jnp.mean(vl),
               "entropy": ent.mean(), "diverged_at": state.diverged_at}
    return state, metrics

  return Program(init, chunk, config.num_evals)


def make_policy(config: Config, env, params):
  spec = pol.policy_spec(env, params)
  net = pol.make_network(spec, config.hidden, config.activation)

  def policy(state: TrainState, obs):
    x = obs.astype(jnp.float32) if state.env_state is None else envs.normalize(
        obs, state.env_state)
    pi, _ = net.apply(state.params, x)
    return pol.deterministic(spec, pi)

  return policy
