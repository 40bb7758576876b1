"""PPO: clipped surrogate actor-critic (Schulman et al., 2017), PureJaxRL-style.

The actor-critic of the lecture notes (3.3.3) with a learned V_phi baseline, GAE
advantages that bootstrap through time-limit truncation but not termination,
minibatch epochs over each rollout, optional value clipping, gradient clipping,
learning-rate annealing and running observation normalisation.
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
from jaxrl.deep.gae import gae
from jaxrl.deep.guard import guard_update
from jaxrl.evaluation import evaluate_policy
from jaxrl.program import Program


@dataclasses.dataclass(frozen=True)
class Config:
  """Static settings (shapes and loop counts)."""
  total_steps: int = 500_000
  num_envs: int = 4
  num_steps: int = 128          # rollout length per env and update
  update_epochs: int = 4
  num_minibatches: int = 4
  hidden: tuple = (64, 64)
  activation: str = "tanh"
  normalize_obs: bool = False
  anneal_lr: bool = True
  value_clipping: bool = False
  normalize_advantages: bool = True
  surrogate: str = "clip"       # "clip" (PPO) or "pg" (plain policy gradient, A2C)
  num_evals: int = 10           # points on the learning curve
  eval_episodes: int = 8


@struct.dataclass
class HParams:
  """Traced hyperparameters."""
  lr: Any = 2.5e-4
  gamma: Any = 0.99
  gae_lambda: Any = 0.95
  clip_eps: Any = 0.2
  ent_coef: Any = 0.01
  vf_coef: Any = 0.5
  max_grad_norm: Any = 0.5


class TrainState(NamedTuple):
  params: Any
  opt_state: Any
  env_state: Any
  obs: chex.Array
  key: chex.PRNGKey
  update: chex.Array        # updates done
  diverged_at: chex.Array   # env step of the first non-finite update, -1 if none


def defaults(env_name: str) -> dict:
  """Tuned settings per env family: PureJaxRL's CartPole settings (the Config and
  HParams defaults) for gymnax; a Brax-tuned set for `brax/*`."""
  if env_name.startswith("brax/"):
    return {"total_steps": 1_000_000, "num_envs": 64, "num_steps": 32,
            "update_epochs": 4, "num_minibatches": 4, "normalize_obs": True,
            "lr": 1e-3, "ent_coef": 0.0, "gae_lambda": 0.95, "num_evals": 10}
  return {}


def learned(state: TrainState) -> Any:
  """What `TrainResult.params` returns: the network parameters."""
  return state.params


def validate(config: Config, hp: HParams, env, params) -> None:
  for name in ("total_steps", "num_envs", "num_steps", "update_epochs",
               "num_minibatches", "num_evals", "eval_episodes"):
    checks.int_at_least(getattr(config, name), name, 1)
  checks.one_of(config.activation, "activation", nets.ACTIVATIONS)
  checks.one_of(config.surrogate, "surrogate", ("clip", "pg"))
  if not config.hidden or any(int(h) < 1 for h in config.hidden):
    raise ValueError(f"hidden must be a non-empty list of layer widths >= 1, got "
                     f"{config.hidden}")
  batch = config.num_envs * config.num_steps
  if batch % config.num_minibatches:
    raise ValueError(f"num_minibatches={config.num_minibatches} must divide "
                     f"num_envs * num_steps = {batch}")
  if config.total_steps < batch * config.num_evals:
    raise ValueError(f"total_steps={config.total_steps} is less than one update "
                     f"({batch} steps) per learning-curve point (num_evals="
                     f"{config.num_evals})")
  checks.float_in_range(hp.lr, "lr", 0.0, np.inf, low_open=True, high_open=True)
  checks.float_in_range(hp.gamma, "gamma", 0.0, 1.0, high_open=True)
  checks.float_in_range(hp.gae_lambda, "gae_lambda", 0.0, 1.0)
  checks.float_in_range(hp.clip_eps, "clip_eps", 0.0, np.inf, low_open=True)
  checks.float_in_range(hp.ent_coef, "ent_coef", 0.0, np.inf)
  checks.float_in_range(hp.vf_coef, "vf_coef", 0.0, np.inf)
  checks.float_in_range(hp.max_grad_norm, "max_grad_norm", 0.0, np.inf, low_open=True)
  pol.policy_spec(env, params)


def clipped_surrogate(logp: chex.Array, logp_old: chex.Array, adv: chex.Array,
                      clip_eps: chex.Array) -> chex.Array:
  """-E[min(rho A, clip(rho, 1 - eps, 1 + eps) A)], rho = pi/pi_old (PPO eq. 7)."""
  ratio = jnp.exp(logp - logp_old)
  clipped = jnp.clip(ratio, 1.0 - clip_eps, 1.0 + clip_eps)
  return -jnp.mean(jnp.minimum(ratio * adv, clipped * adv))


def value_loss(v: chex.Array, v_old: chex.Array, target: chex.Array,
               clip_eps: chex.Array, clip: bool) -> chex.Array:
  """0.5 E[(V - target)^2], or PPO2's clipped form max of both errors."""
  err = (v - target) ** 2
  if clip:
    v_clip = v_old + jnp.clip(v - v_old, -clip_eps, clip_eps)
    err = jnp.maximum(err, (v_clip - target) ** 2)
  return 0.5 * jnp.mean(err)


def training_env(env, config):
  venv = envs.EpisodeStats(envs.AutoReset(envs.VecEnv(env, config.num_envs)))
  return envs.NormalizeObservation(venv) if config.normalize_obs else venv


def observation_stats(env_state, config):
  """The normaliser statistics inside a training env state (None when off)."""
  return env_state.stats if config.normalize_obs else None


def make_train(config: Config, env, params):
  """A pure train(key, hparams) -> (TrainState, metrics), whole loop under one scan."""
  return make_program(config, env, params).train


def _optimizer(hp: HParams):
  return optax.chain(optax.clip_by_global_norm(hp.max_grad_norm),
                     optax.scale_by_adam(eps=1e-5))


def make_program(config: Config, env, params) -> Program:
  """The learner as `Program(init, chunk, num_evals)` (see `jaxrl.program`)."""
  spec = pol.policy_spec(env, params)
  net = pol.make_network(spec, config.hidden, config.activation)
  venv = training_env(env, config)
  N, T = config.num_envs, config.num_steps
  batch = N * T
  updates_per_eval = -(-config.total_steps // (batch * config.num_evals))
  num_updates = updates_per_eval * config.num_evals
  mb_size = batch // config.num_minibatches
  evaluate = make_evaluate(env, params, config, spec, net)

  def init(key, hp: HParams) -> TrainState:
    key, k_net, k_env = jax.random.split(key, 3)
    obs, env_state = venv.reset(k_env, params)
    net_params = net.init(k_net, obs)
    return TrainState(net_params, _optimizer(hp).init(net_params), env_state, obs, key,
                      jnp.int32(0), jnp.int32(-1))

  def chunk(state: TrainState, hp: HParams, c):
    del c
    opt = _optimizer(hp)

    def env_step(carry, _):
      p, obs, env_state, key = carry
      key, k_act, k_env = jax.random.split(key, 3)
      pi, value = net.apply(p, obs)
      a, logp = pol.sample(spec, k_act, pi)
      out = venv.step(k_env, env_state, pol.env_action(spec, a), params)
      tr = (obs, a, logp, value, out.reward, out.terminated, out.truncated,
            out.info["final_obs"], out.info["episode_return"], out.info["episode_done"])
      return (p, out.obs, out.state, key), tr

    def loss_fn(p, mb, hp):
      obs, a, logp_old, v_old, adv, target = mb
      pi, v = net.apply(p, obs)
      if config.normalize_advantages:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
      logp = pol.log_prob(spec, pi, a)
      pg = clipped_surrogate(logp, logp_old, adv, hp.clip_eps) \
          if config.surrogate == "clip" else -jnp.mean(logp * adv)
      vl = value_loss(v, v_old, target, hp.clip_eps, config.value_clipping)
      ent = pol.entropy(spec, pi).mean()
      return pg + hp.vf_coef * vl - hp.ent_coef * ent, (pg, vl, ent)

    def update(state: TrainState, _):
      (p, obs, env_state, key), tr = jax.lax.scan(
          env_step, (state.params, state.obs, state.env_state, state.key), None, T)
      o, a, logp, v, r, term, trunc, final_obs, ep_ret, ep_done = tr
      # V of the observation each step really reached, in one batched pass [T, N].
      _, v_next = net.apply(p, final_obs)
      adv, target = gae(r, v, v_next, term, trunc, hp.gamma, hp.gae_lambda)
      data = jax.tree.map(lambda x: x.reshape((batch,) + x.shape[2:]),
                          (o, a, logp, v, adv, target))
      frac = 1.0 - state.update / num_updates if config.anneal_lr else 1.0
      lr = hp.lr * frac

      def epoch(carry, k):
        p, opt_state = carry
        perm = jax.random.permutation(k, batch)
        mbs = jax.tree.map(lambda x: x[perm].reshape((config.num_minibatches, mb_size)
                                                     + x.shape[1:]), data)

        def minibatch(carry, mb):
          p, opt_state = carry
          (loss, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(p, mb, hp)
          upd, opt_state = opt.update(grads, opt_state, p)
          p = optax.apply_updates(p, jax.tree.map(lambda u: -lr * u, upd))
          return (p, opt_state), (loss, *aux)
        return jax.lax.scan(minibatch, (p, opt_state), mbs)

      key, k_epochs = jax.random.split(key)
      (p_new, opt_new), losses = jax.lax.scan(
          epoch, (p, state.opt_state), jax.random.split(k_epochs, config.update_epochs))
      loss, pg, vl, ent = (x.mean() for x in losses)
      (p_next, opt_next), diverged_at = guard_update(
          loss, (p_new, opt_new), (state.params, state.opt_state),
          (state.update + 1) * batch, state.diverged_at)
      new = TrainState(p_next, opt_next, env_state, obs, key, state.update + 1,
                       diverged_at)
      n_done = ep_done.sum()
      stats = {"loss": loss, "policy_loss": pg, "value_loss": vl, "entropy": ent,
               "return_sum": ep_ret.sum(), "episodes": n_done}
      return new, stats

    state, stats = jax.lax.scan(update, state, None, updates_per_eval)
    key, k_eval = jax.random.split(state.key)
    state = state._replace(key=key)
    n = stats["episodes"].sum()
    metrics = {"step": state.update * batch,
               "eval_return": evaluate(k_eval, state.params,
                                       observation_stats(state.env_state, config)),
               "train_return": jnp.where(n > 0, stats["return_sum"].sum() /
                                         jnp.maximum(n, 1), jnp.nan),
               "episodes": n, "diverged_at": state.diverged_at,
               **{k: stats[k].mean() for k in ("loss", "policy_loss", "value_loss",
                                               "entropy")}}
    return state, metrics

  return Program(init, chunk, config.num_evals)


def make_evaluate(env, params, config, spec, net):
  """evaluate(key, net_params, obs_stats) -> mean return of the deterministic policy
  over `eval_episodes` episodes (observations normalised with `obs_stats`)."""

  def evaluate(key, p, stats):
    def act(obs):
      x = obs.astype(jnp.float32) if stats is None else envs.normalize(obs, stats)
      return pol.deterministic(spec, net.apply(p, x)[0])
    return evaluate_policy(env, params, config.eval_episodes, act, key)

  return evaluate


def make_policy(config: Config, env, params):
  """policy(train_state, raw_obs) -> deterministic action (normalisation included)."""
  spec = pol.policy_spec(env, params)
  net = pol.make_network(spec, config.hidden, config.activation)

  def policy(state: TrainState, obs):
    stats = observation_stats(state.env_state, config)
    x = obs.astype(jnp.float32) if stats is None else envs.normalize(obs, stats)
    pi, _ = net.apply(state.params, x)
    return pol.deterministic(spec, pi)

  return policy
