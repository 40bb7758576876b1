"""Deep Q-learning (Mnih et al., 2015) on an experience set.

The lecture notes' update theta <- theta + alpha (r_t + gamma max_u' Q_theta(x_t+1,
u') - Q_theta(x_t, u_t)) grad Q_theta(x_t, u_t), by SGD on minibatches drawn from a
replay buffer (the experience set S_exp, kept in the jitted state), with a target
network (hard copies or Polyak averaging), epsilon-greedy exploration on a
schedule, Huber or squared loss and an optional double-DQN target (van Hasselt et
al., 2016). Transitions cut by a time limit bootstrap; terminal ones do not.

Read top to bottom: `act_and_store` (one env step into the replay buffer) ->
`td_targets` / `q_loss` -> `learn` -> `step` -> `chunk`.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp
import optax
from flax import struct

import envs
from envs import checks
from jaxrl import schedules
from jaxrl.actions import epsilon_greedy, greedy
from jaxrl.deep import common, losses, replay
from jaxrl.deep import networks as nets
from jaxrl.deep.guard import guard_update
from jaxrl.evaluation import evaluate_policy
from jaxrl.program import Program

LOSSES = ("huber", "mse")


# Read by jaxrl.algorithms.from_module.
learned = common.learned
defaults = common.no_defaults


@dataclasses.dataclass(frozen=True)
class Config:
  """Static settings (shapes and loop counts)."""
  total_steps: int = 500_000        # env steps, all envs together (rounded up to a
                                    # multiple of num_envs x num_evals)
  num_envs: int = 10                # envs stepped in parallel
  buffer_size: int = 10_000         # replay capacity in transitions
  batch_size: int = 128             # replayed transitions per gradient step
  learning_starts: int = 10_000     # env steps before the first update
  train_every: int = 1              # vectorised steps between updates
  target_every: int = 50            # vectorised steps between target updates
  hidden: tuple = (120, 84)         # the Q-network's hidden widths
  activation: str = "relu"          # "tanh", "relu", "elu" or "swish"
  double: bool = False              # double-DQN target (online argmax, target value)
  loss: str = "mse"                 # TD loss, "mse" or "huber" (PureJaxRL's mse:
                                    # huber diverged here at these rates)
  epsilon_schedule: str = "linear"  # "constant", "linear" or "exponential" decay
  num_evals: int = 10               # points on the learning curve
  eval_episodes: int = 8            # greedy-policy episodes per point (0: none)
  # Your own flax module: network(num_actions) -> a module mapping observations
  # [B, ...] to Q values [B, num_actions]; None: the MLP of hidden and activation.
  network: Any = None


@struct.dataclass
class HParams:
  """Traced hyperparameters."""
  lr: Any = 2.5e-4                  # Adam's learning rate
  gamma: Any = 0.99                 # discount
  epsilon: Any = 1.0                # exploration rate at the start
  epsilon_end: Any = 0.05           # exploration rate after the decay
  epsilon_decay_steps: Any = 250_000.0  # env steps from epsilon to epsilon_end
  tau: Any = 1.0                    # target update rate: 1 = hard copy
  max_grad_norm: Any = 10.0         # gradients clipped to this global norm


class Transition(NamedTuple):
  """One stored transition (leaves [N] or [capacity] once batched)."""
  obs: chex.Array
  action: chex.Array
  reward: chex.Array
  next_obs: chex.Array      # the observation reached (final_obs at an episode's end)
  terminated: chex.Array


class TrainState(NamedTuple):
  params: Any
  target: Any
  opt_state: Any
  buffer: replay.Buffer
  env_state: Any
  obs: chex.Array
  key: chex.PRNGKey
  t: chex.Array             # env steps so far
  diverged_at: chex.Array


class Setup(NamedTuple):
  """Static facts the steps close over."""
  config: Any
  net: nets.QNetwork
  venv: envs.Environment
  params: Any               # env params


def validate(config: Config, hp: HParams, env, params) -> None:
  common.validate(config, hp, ("total_steps", "num_envs", "buffer_size", "batch_size",
                               "train_every", "target_every", "num_evals",
                               "eval_episodes"))
  common.validate_replay(config)
  checks.one_of(config.loss, "loss", LOSSES)
  _epsilon(config, hp)
  space = env.action_space(params)
  if not isinstance(space, envs.Discrete):
    raise ValueError(f"DQN needs a discrete action space; {env.name} has {space} "
                     "(use ppo, a2c or reinforce for continuous actions)")
  if config.network is not None:
    net = nets.custom(config.network, (space.n,), "network(num_actions)")
    obs = jax.eval_shape(env.reset, jax.random.PRNGKey(0), params)[0]
    x = jnp.zeros((2,) + tuple(obs.shape), jnp.float32)
    shape = jax.tree.map(lambda s: tuple(s.shape), nets.output_shapes(net, x))
    if shape != (2, space.n):
      raise ValueError(f"network: {type(net).__name__} maps observations of shape "
                       f"{x.shape} to shapes {shape}; DQN needs Q values [B, "
                       f"num_actions], here {(2, space.n)}")


def q_network(config: Config, env, params) -> nn.Module:
  """Q_theta: the module `config.network(num_actions)` builds, else the MLP of hidden
  and activation."""
  n = env.action_space(params).n
  if config.network is not None:
    return config.network(n)
  return nets.QNetwork(n, tuple(config.hidden), config.activation)


def _epsilon(config, hp):
  return schedules.make("epsilon", config.epsilon_schedule, hp.epsilon, hp.epsilon_end,
                        hp.epsilon_decay_steps, low=0.0, high=1.0)


def q_loss(setup: Setup, p: Any, target: Any, batch: Transition, hp: HParams):
  """Mean Huber or squared TD error of Q_theta(x_t, u_t) on a minibatch."""
  net, config = setup.net, setup.config
  q = jnp.take_along_axis(net.apply(p, batch.obs), batch.action[:, None], -1)[:, 0]
  y = losses.td_targets(net.apply(target, batch.next_obs), net.apply(p, batch.next_obs),
                 batch.reward, batch.terminated, hp.gamma, config.double)
  err = q - jax.lax.stop_gradient(y)
  return jnp.mean(optax.huber_loss(err) if config.loss == "huber" else 0.5 * err ** 2)


# ------------------------------------------------------------------ the steps
def act_and_store(setup: Setup, state: TrainState, epsilon: chex.Array,
                  k_act: chex.PRNGKey, k_env: chex.PRNGKey) -> tuple[TrainState, Any]:
  """One epsilon-greedy step of all envs, its transitions written to the buffer."""
  obs = state.obs.astype(jnp.float32)
  a = epsilon_greedy(k_act, setup.net.apply(state.params, obs), epsilon)
  out = setup.venv.step(k_env, state.env_state, a, setup.params)
  tr = Transition(obs, a, out.reward, out.info["final_obs"].astype(jnp.float32),
                  out.terminated)
  state = state._replace(buffer=replay.add(state.buffer, tr), env_state=out.state,
                         obs=out.obs, t=state.t + setup.config.num_envs)
  return state, out.info


def learn(setup: Setup, state: TrainState, hp: HParams, key: chex.PRNGKey):
  """One SGD step on a replayed minibatch: (params, opt_state, loss, gradient norm)."""
  batch = replay.sample(state.buffer, key, setup.config.batch_size)
  loss, grads = jax.value_and_grad(q_loss, argnums=1)(setup, state.params, state.target,
                                                       batch, hp)
  upd, opt_state = common.optimizer(hp).update(grads, state.opt_state, state.params)
  return optax.apply_updates(state.params, upd), opt_state, loss, optax.tree.norm(grads)


def step(setup: Setup, hp: HParams, state: TrainState, i: chex.Array):
  """Act, store, maybe learn (guarded) and maybe move the target: one iteration."""
  config = setup.config
  key, k_act, k_env, k_learn = jax.random.split(state.key, 4)
  state, info = act_and_store(setup, state._replace(key=key),
                              _epsilon(config, hp)(state.t), k_act, k_env)
  # From the loop index i (the same in every run of a sweep), not from state.t: the
  # sweep vmaps the chunk over batched states, and a cond whose predicate reads the
  # state becomes a select that runs the gradient step on every iteration (warm-up
  # and train_every included) and then discards it. state.t is (i + 1) num_envs here.
  do_learn = (((i + 1) * config.num_envs >= config.learning_starts)
              & (i % config.train_every == 0))
  p_new, opt_new, loss, grad_norm = jax.lax.cond(
      do_learn, lambda s: learn(setup, s, hp, k_learn),
      lambda s: (s.params, s.opt_state, jnp.float32(0.0), jnp.float32(0.0)), state)
  # The guard checks the loss and the gradient's norm, not every leaf of the new
  # parameters and Adam moments (see `guard.guard_update`).
  (p, opt_state), diverged_at = guard_update(
      loss, (p_new, opt_new), (state.params, state.opt_state), state.t, state.diverged_at,
      grad_norm)
  # A cond, not a select over the target's leaves every step: its predicate reads
  # only the loop index, so under vmap over seeds the target moves only on its steps.
  sync = (i % config.target_every == 0) & do_learn
  target = jax.lax.cond(
      sync, lambda: losses.polyak(state.target, p, hp.tau), lambda: state.target)
  state = state._replace(params=p, opt_state=opt_state, target=target,
                         diverged_at=diverged_at)
  return state, (loss, do_learn, info["episode_return"].sum(), info["episode_done"].sum())


def chunk_metrics(state: TrainState, stats, epsilon: chex.Array,
                  eval_return: chex.Array) -> dict:
  loss, learned_, ret, n = stats
  return {"step": state.t, "eval_return": eval_return,
          "train_return": common.mean_episode_return(ret.sum(), n.sum()),
          "loss": loss.sum() / jnp.maximum(learned_.sum(), 1),
          "epsilon": epsilon, "diverged_at": state.diverged_at}


def make_program(config: Config, env, params) -> Program:
  """The learner as `Program(init, chunk, num_evals)` (see `jaxrl.program`)."""
  net = q_network(config, env, params)
  venv = envs.learner_env(env, config.num_envs)
  setup = Setup(config, net, venv, params)
  iters = common.ceil_div(config.total_steps, config.num_envs * config.num_evals)
  evaluate = make_evaluate(env, params, config, net)

  def init(key, hp: HParams) -> TrainState:
    key, k_net, k_env = jax.random.split(key, 3)
    obs, env_state = venv.reset(k_env, params)
    x = obs[0].astype(jnp.float32)
    p = net.init(k_net, obs.astype(jnp.float32))
    buf = replay.init(Transition(x, jnp.int32(0), jnp.float32(0), x, jnp.bool_(False)),
                      config.buffer_size)
    return TrainState(p, p, common.optimizer(hp).init(p), buf, env_state, obs, key,
                      jnp.int32(0), jnp.int32(-1))

  def chunk(state: TrainState, hp: HParams, c):
    state, stats = jax.lax.scan(lambda s, i: step(setup, hp, s, i), state,
                                c * iters + jnp.arange(iters))
    state, k_eval = common.take_eval_key(state)
    return state, chunk_metrics(state, stats, _epsilon(config, hp)(state.t),
                                evaluate(k_eval, state.params))

  return Program(init, chunk, config.num_evals)


def make_evaluate(env, params, config, net):
  """evaluate(key, net_params) -> mean return of the greedy policy."""
  return lambda key, p: evaluate_policy(
      env, params, config.eval_episodes,
      lambda obs: greedy(net.apply(p, obs.astype(jnp.float32))), key)


def make_policy(config: Config, env, params):
  """policy(train_state, raw_obs) -> the greedy action."""
  net = q_network(config, env, params)
  return lambda state, obs: greedy(net.apply(state.params, obs.astype(jnp.float32)))


def make_sample_policy(config: Config, env, params):
  """policy(train_state, hparams, raw_obs, key) -> an epsilon-greedy action, epsilon
  the schedule's value at the state's env step (as the learner explores)."""
  net = q_network(config, env, params)

  def policy(state: TrainState, hp: HParams, obs, key):
    q = net.apply(state.params, obs.astype(jnp.float32))
    return epsilon_greedy(key, q, _epsilon(config, hp)(state.t))
  return policy
