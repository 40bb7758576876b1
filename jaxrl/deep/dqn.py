"""Deep Q-learning (Mnih et al., 2015) on an experience set.

The lecture notes' update theta <- theta + alpha (r_t + gamma max_u' Q_theta(x_t+1,
u') - Q_theta(x_t, u_t)) grad Q_theta(x_t, u_t), by SGD on minibatches drawn from a
replay buffer (the experience set S_exp, kept in the jitted state), with a target
network (hard copies or Polyak averaging), epsilon-greedy exploration on a
schedule, Huber or squared loss and an optional double-DQN target (van Hasselt et
al., 2016). Transitions cut by a time limit bootstrap; terminal ones do not.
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
from jaxrl import schedules
from jaxrl.evaluation import evaluate_policy
from jaxrl.program import Program
from jaxrl.deep import networks as nets
from jaxrl.deep.guard import guard_update
from jaxrl.planning import greedy
from jaxrl.tabular.exploration import epsilon_greedy

LOSSES = ("huber", "mse")


@dataclasses.dataclass(frozen=True)
class Config:
  total_steps: int = 500_000
  num_envs: int = 10
  buffer_size: int = 10_000
  batch_size: int = 128
  learning_starts: int = 10_000     # env steps before the first update
  train_every: int = 1              # vectorised steps between updates
  target_every: int = 50            # vectorised steps between target updates
  hidden: tuple = (120, 84)
  activation: str = "relu"
  double: bool = False
  loss: str = "mse"                 # PureJaxRL; "huber" diverged here at these rates
  epsilon_schedule: str = "linear"
  num_evals: int = 10
  eval_episodes: int = 8


@struct.dataclass
class HParams:
  lr: Any = 2.5e-4
  gamma: Any = 0.99
  epsilon: Any = 1.0
  epsilon_end: Any = 0.05
  epsilon_decay_steps: Any = 250_000.0
  tau: Any = 1.0                    # target update rate: 1 = hard copy
  max_grad_norm: Any = 10.0


class Buffer(NamedTuple):
  """A circular experience set of `buffer_size` transitions."""
  obs: chex.Array
  action: chex.Array
  reward: chex.Array
  next_obs: chex.Array
  terminated: chex.Array
  size: chex.Array
  ptr: chex.Array


class TrainState(NamedTuple):
  params: Any
  target: Any
  opt_state: Any
  buffer: Buffer
  env_state: Any
  obs: chex.Array
  key: chex.PRNGKey
  t: chex.Array             # env steps so far
  diverged_at: chex.Array


def defaults(env_name: str) -> dict:
  """Tuned settings per env family (none beyond the Config/HParams defaults)."""
  del env_name
  return {}


def learned(state: TrainState) -> Any:
  """What `TrainResult.params` returns: the network parameters."""
  return state.params


def validate(config: Config, hp: HParams, env, params) -> None:
  for name in ("total_steps", "num_envs", "buffer_size", "batch_size", "train_every",
               "target_every", "num_evals", "eval_episodes"):
    checks.int_at_least(getattr(config, name), name, 1)
  checks.int_at_least(config.learning_starts, "learning_starts", 0)
  checks.one_of(config.loss, "loss", LOSSES)
  checks.one_of(config.activation, "activation", nets.ACTIVATIONS)
  if config.batch_size > config.buffer_size:
    raise ValueError(f"batch_size={config.batch_size} exceeds buffer_size="
                     f"{config.buffer_size}")
  if config.buffer_size < config.num_envs:
    raise ValueError(f"buffer_size={config.buffer_size} must hold one step of "
                     f"num_envs={config.num_envs} envs")
  if config.total_steps < config.num_envs * config.num_evals:
    raise ValueError(f"total_steps={config.total_steps} is less than num_envs * "
                     f"num_evals = {config.num_envs * config.num_evals}")
  checks.float_in_range(hp.lr, "lr", 0.0, np.inf, low_open=True, high_open=True)
  checks.float_in_range(hp.gamma, "gamma", 0.0, 1.0, high_open=True)
  checks.float_in_range(hp.tau, "tau", 0.0, 1.0, low_open=True)
  checks.float_in_range(hp.max_grad_norm, "max_grad_norm", 0.0, np.inf, low_open=True)
  _epsilon(config, hp)
  space = env.action_space(params)
  if not isinstance(space, envs.Discrete):
    raise ValueError(f"DQN needs a discrete action space; {env.name} has {space} "
                     "(use ppo, a2c or reinforce for continuous actions)")


def _epsilon(config, hp):
  return schedules.make("epsilon", config.epsilon_schedule, hp.epsilon, hp.epsilon_end,
                        hp.epsilon_decay_steps, low=0.0, high=1.0)


def td_targets(q_next_target: chex.Array, q_next_online: chex.Array, reward: chex.Array,
               terminated: chex.Array, gamma: chex.Array, double: bool) -> chex.Array:
  """r + gamma (1 - terminated) Q_target(x', u*), u* = argmax Q_target (DQN) or
  argmax Q_online (double DQN).  q_next_*: [B, A]; others [B]."""
  best = jnp.argmax(q_next_online if double else q_next_target, axis=-1)
  bootstrap = jnp.take_along_axis(q_next_target, best[:, None], -1)[:, 0]
  return reward + gamma * jnp.where(terminated, 0.0, bootstrap)


def make_train(config: Config, env, params):
  """A pure train(key, hparams) -> (TrainState, metrics), whole loop under one scan."""
  return make_program(config, env, params).train


def _optimizer(hp: HParams):
  return optax.chain(optax.clip_by_global_norm(hp.max_grad_norm), optax.adam(hp.lr))


def make_program(config: Config, env, params) -> Program:
  """The learner as `Program(init, chunk, num_evals)` (see `jaxrl.program`)."""
  A = env.action_space(params).n
  net = nets.QNetwork(A, tuple(config.hidden), config.activation)
  N = config.num_envs
  venv = envs.EpisodeStats(envs.AutoReset(envs.VecEnv(env, N)))
  iters = -(-config.total_steps // (N * config.num_evals))
  evaluate = make_evaluate(env, params, config, net)

  def init(key, hp: HParams) -> TrainState:
    key, k_net, k_env = jax.random.split(key, 3)
    obs, env_state = venv.reset(k_env, params)
    p = net.init(k_net, obs.astype(jnp.float32))
    zeros = lambda shape, dtype: jnp.zeros((config.buffer_size,) + shape, dtype)
    buf = Buffer(zeros(obs.shape[1:], jnp.float32), zeros((), jnp.int32),
                 zeros((), jnp.float32), zeros(obs.shape[1:], jnp.float32),
                 zeros((), bool), jnp.int32(0), jnp.int32(0))
    return TrainState(p, p, _optimizer(hp).init(p), buf, env_state, obs, key,
                      jnp.int32(0), jnp.int32(-1))

  def chunk(state: TrainState, hp: HParams, c):
    eps_s = _epsilon(config, hp)
    opt = _optimizer(hp)

    def loss_fn(p, target, batch):
      o, a, r, o2, term = batch
      q = jnp.take_along_axis(net.apply(p, o), a[:, None], -1)[:, 0]
      y = td_targets(net.apply(target, o2), net.apply(p, o2), r, term, hp.gamma,
                     config.double)
      err = q - jax.lax.stop_gradient(y)
      return jnp.mean(optax.huber_loss(err) if config.loss == "huber" else 0.5 * err ** 2)

    def learn(state: TrainState, key):
      idx = jax.random.randint(key, (config.batch_size,), 0, jnp.maximum(state.buffer.size, 1))
      b = state.buffer
      batch = (b.obs[idx], b.action[idx], b.reward[idx], b.next_obs[idx], b.terminated[idx])
      loss, grads = jax.value_and_grad(loss_fn)(state.params, state.target, batch)
      upd, opt_state = opt.update(grads, state.opt_state, state.params)
      return optax.apply_updates(state.params, upd), opt_state, loss

    def step(state: TrainState, i):
      key, k_act, k_env, k_learn = jax.random.split(state.key, 4)
      obs = state.obs.astype(jnp.float32)
      a = epsilon_greedy(k_act, net.apply(state.params, obs), eps_s(state.t))
      out = venv.step(k_env, state.env_state, a, params)
      b = state.buffer
      slots = (b.ptr + jnp.arange(N)) % config.buffer_size
      b = Buffer(b.obs.at[slots].set(obs), b.action.at[slots].set(a),
                 b.reward.at[slots].set(out.reward),
                 b.next_obs.at[slots].set(out.info["final_obs"].astype(jnp.float32)),
                 b.terminated.at[slots].set(out.terminated),
                 jnp.minimum(b.size + N, config.buffer_size),
                 (b.ptr + N) % config.buffer_size)
      t = state.t + N
      state = state._replace(buffer=b, env_state=out.state, obs=out.obs, key=key, t=t)
      do_learn = (t >= config.learning_starts) & (i % config.train_every == 0)
      p_new, opt_new, loss = jax.lax.cond(
          do_learn, lambda s: learn(s, k_learn),
          lambda s: (s.params, s.opt_state, jnp.float32(0.0)), state)
      (p_next, opt_next), diverged_at = guard_update(
          loss, (p_new, opt_new), (state.params, state.opt_state), t, state.diverged_at)
      sync = (i % config.target_every == 0) & do_learn
      target = jax.tree.map(lambda tg, q: jnp.where(sync, hp.tau * q + (1 - hp.tau) * tg, tg),
                            state.target, p_next)
      state = state._replace(params=p_next, opt_state=opt_next, target=target,
                             diverged_at=diverged_at)
      return state, (loss, do_learn, out.info["episode_return"].sum(),
                     out.info["episode_done"].sum())

    state, (loss, learned, ret, n) = jax.lax.scan(step, state, c * iters + jnp.arange(iters))
    key, k_eval = jax.random.split(state.key)
    state = state._replace(key=key)
    n_tot = n.sum()
    metrics = {"step": state.t, "eval_return": evaluate(k_eval, state.params),
               "train_return": jnp.where(n_tot > 0, ret.sum() / jnp.maximum(n_tot, 1),
                                         jnp.nan),
               "loss": loss.sum() / jnp.maximum(learned.sum(), 1),
               "epsilon": eps_s(state.t), "diverged_at": state.diverged_at}
    return state, metrics

  return Program(init, chunk, config.num_evals)


def make_evaluate(env, params, config, net):
  """evaluate(key, net_params) -> mean return of the greedy policy."""
  return lambda key, p: evaluate_policy(
      env, params, config.eval_episodes,
      lambda obs: greedy(net.apply(p, obs.astype(jnp.float32))), key)


def make_policy(config: Config, env, params):
  net = nets.QNetwork(env.action_space(params).n, tuple(config.hidden), config.activation)
  return lambda state, obs: greedy(net.apply(state.params, obs.astype(jnp.float32)))
