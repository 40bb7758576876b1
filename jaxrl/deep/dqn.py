"""Deep Q-learning (Mnih et al., 2015) on an experience set.

The lecture notes' update theta <- theta + alpha (r_t + gamma max_u' Q_theta(x_t+1,
u') - Q_theta(x_t, u_t)) grad Q_theta(x_t, u_t), by SGD on minibatches drawn from a
replay buffer (the experience set S_exp, kept in the jitted state), with a target
network (hard copies or Polyak averaging), epsilon-greedy exploration on a
schedule, Huber or squared loss and an optional double-DQN target (van Hasselt et
al., 2016). Transitions cut by a time limit bootstrap; terminal ones do not.

The loop (a uniform warm-up of learning_starts env steps, N envs per step,
updates_per_step gradient steps every train_every steps, replay, optional
observation normalisation, the divergence guard) is `jaxrl.deep.offpolicy`'s, which
SAC and TD3 share; DQN plugs in as its `Agent`.

Read top to bottom: `q_loss` (on `losses.td_targets`) -> `update` (one SGD step and
the target's copy) -> `make_agent`.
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

from envs import checks
from jaxrl import schedules
from jaxrl.actions import epsilon_greedy, greedy
from jaxrl.deep import common, losses, offpolicy
from jaxrl.deep import networks as nets

LOSSES = ("huber", "mse")


# Read by jaxrl.algorithms.from_module.
defaults = common.no_defaults


@dataclasses.dataclass(frozen=True)
class Config:
  """Static settings (shapes and loop counts)."""
  total_steps: int = 500_000        # env steps, all envs together (rounded up to a
                                    # multiple of num_envs x num_evals)
  num_envs: int = 10                # envs stepped in parallel
  buffer_size: int = 10_000         # replay capacity in transitions
  batch_size: int = 128             # replayed transitions per gradient step
  learning_starts: int = 10_000     # env steps of uniform random actions first
  train_every: int = 1              # vectorised steps between rounds of updates
  updates_per_step: int = 1         # gradient steps per round
  n_step: int = 1                   # steps summed in each TD target (n-step returns)
  target_every: int = 50            # vectorised steps between target updates (after
                                    # a round of updates on such a step)
  hidden: tuple = (120, 84)         # the Q-network's hidden widths
  activation: str = "relu"          # "tanh", "relu", "elu" or "swish"
  normalize_obs: bool = False       # observations scaled by running mean and std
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


class Learner(NamedTuple):
  params: Any               # Q_theta
  target: Any               # the target network's parameters
  opt_state: Any


INFO = ("loss",)


def learned(state: offpolicy.TrainState) -> Any:
  """What `TrainResult.params` returns: the Q-network's parameters."""
  return state.learner.params


def validate(config: Config, hp: HParams, env, params) -> None:
  common.validate(config, hp, ("total_steps", "num_envs", "buffer_size", "batch_size",
                               "train_every", "updates_per_step", "n_step",
                               "target_every", "num_evals", "eval_episodes"))
  common.validate_replay(config)
  checks.one_of(config.loss, "loss", LOSSES)
  _epsilon(config, hp)
  n = offpolicy.discrete_spec(env, params, "dqn").num_actions
  if config.network is not None:
    net = nets.custom(config.network, (n,), "network(num_actions)")
    obs = jax.eval_shape(env.reset, jax.random.PRNGKey(0), params)[0]
    x = jnp.zeros((2,) + tuple(obs.shape), jnp.float32)
    shape = jax.tree.map(lambda s: tuple(s.shape), nets.output_shapes(net, x))
    if shape != (2, n):
      raise ValueError(f"network: {type(net).__name__} maps observations of shape "
                       f"{x.shape} to shapes {shape}; DQN needs Q values [B, "
                       f"num_actions], here {(2, n)}")


def q_network(config: Config, num_actions: int) -> nn.Module:
  """Q_theta: the module `config.network(num_actions)` builds, else the MLP of hidden
  and activation."""
  if config.network is not None:
    return config.network(num_actions)
  return nets.QNetwork(num_actions, tuple(config.hidden), config.activation)


def _epsilon(config, hp):
  return schedules.make("epsilon", config.epsilon_schedule, hp.epsilon, hp.epsilon_end,
                        hp.epsilon_decay_steps, low=0.0, high=1.0)


# ------------------------------------------------------------------ pure ops
def q_loss(net: nn.Module, config: Config, p: Any, target: Any,
           batch: offpolicy.Transition, hp: HParams) -> chex.Array:
  """Mean Huber or squared TD error of Q_theta(x_t, u_t) on a minibatch."""
  q = jnp.take_along_axis(net.apply(p, batch.obs), batch.action[:, None], -1)[:, 0]
  y = losses.td_targets(net.apply(target, batch.next_obs), net.apply(p, batch.next_obs),
                        batch.reward, batch.terminated,
                        offpolicy.discount(batch, hp.gamma), config.double)
  err = q - jax.lax.stop_gradient(y)
  return jnp.mean(optax.huber_loss(err) if config.loss == "huber" else 0.5 * err ** 2)


def syncs_target(config: Config, g: chex.Array) -> chex.Array:
  """Whether gradient step g moves the target: the last step of a round whose loop
  index i is a multiple of target_every. The rounds run at i = i_1, i_1 +
  train_every, ... (i_1: the first multiple of train_every at or past
  `offpolicy.first_learning_step`), updates_per_step steps each, so g's round runs at
  i_1 + (g // updates_per_step) train_every: g, like i, is the same in every run of
  a sweep, and the `lax.cond` on it stays a branch under vmap."""
  ups, te = config.updates_per_step, config.train_every
  first = offpolicy.ceil_div(offpolicy.first_learning_step(config), te) * te
  i = first + (g // ups) * te
  return (i % config.target_every == 0) & (g % ups == ups - 1)


def update(net: nn.Module, config: Config, learner: Learner,
           batch: offpolicy.Transition, hp: HParams, g: chex.Array):
  """One SGD step on a replayed minibatch, then the target's Polyak step (tau = 1: a
  copy) where `syncs_target`: (learner, loss, stats)."""
  loss, grads = jax.value_and_grad(q_loss, argnums=2)(net, config, learner.params,
                                                       learner.target, batch, hp)
  upd, opt_state = common.optimizer(hp).update(grads, learner.opt_state, learner.params)
  params = optax.apply_updates(learner.params, upd)
  target = jax.lax.cond(syncs_target(config, g),
                        lambda: losses.polyak(learner.target, params, hp.tau),
                        lambda: learner.target)
  # The guard checks the loss and the gradient's norm, not every leaf of the new
  # parameters and Adam moments (see `guard.guard_update`).
  return (Learner(params, target, opt_state), loss,
          {"loss": loss, "grad_norm": optax.tree.norm(grads)})


def make_agent(config: Config, spec: offpolicy.DiscreteSpec) -> offpolicy.Agent:
  net = q_network(config, spec.num_actions)

  def init(key, x, action_dim, hp):
    del action_dim
    p = net.init(key, x)
    return Learner(p, p, common.optimizer(hp).init(p))

  def explore(learner, x, key, hp, t):
    return epsilon_greedy(key, net.apply(learner.params, x), _epsilon(config, hp)(t))

  def learn(learner, batch, key, hp, g):
    del key
    return update(net, config, learner, batch, hp, g)

  def act(learner, x):
    return greedy(net.apply(learner.params, x))

  def metrics(learner, hp, t):
    del learner
    return {"epsilon": _epsilon(config, hp)(t)}

  return offpolicy.Agent(init, explore, learn, act, INFO, metrics)


make_program, make_policy, make_sample_policy = offpolicy.entry_points(
    "dqn", make_agent, offpolicy.discrete_spec)
