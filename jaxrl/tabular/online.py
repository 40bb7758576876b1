"""Online tabular Q-learning and SARSA with epsilon-greedy exploration.

The notes' Q-learning update (Algorithm 4) applied to transitions as N vectorised
environments produce them, behaving epsilon-greedily (section 3.4). SARSA
bootstraps from the action the behaviour policy takes next instead of the max.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

import envs
from envs import checks
from jaxrl import schedules
from jaxrl.evaluation import evaluate_policy
from jaxrl.program import Program, ceil_div, mean_episode_return, take_eval_key
from jaxrl.actions import epsilon_greedy, greedy


@dataclasses.dataclass(frozen=True)
class Config:
  """Static settings: they fix shapes and loop counts."""
  total_steps: int = 200_000   # env steps, all envs together (rounded up to a
                               # multiple of num_envs * num_evals)
  num_envs: int = 16           # envs stepped in parallel
  num_evals: int = 20          # points on the learning curve
  eval_episodes: int = 100     # greedy-policy episodes per point
  alpha_schedule: str = "constant"    # the step size's: "constant", "linear" or
                                      # "exponential" from alpha to alpha_end
  epsilon_schedule: str = "constant"  # the exploration rate's, as alpha_schedule


@struct.dataclass
class HParams:
  """Traced hyperparameters (pytree leaves: vmap over them is a sweep)."""
  alpha: Any = 0.1             # step size of the TD update (at the start)
  alpha_end: Any = 0.01        # step size after the decay
  alpha_decay_steps: Any = 100_000.0   # env steps from alpha to alpha_end
  epsilon: Any = 0.1           # exploration rate (at the start)
  epsilon_end: Any = 0.01      # exploration rate after the decay
  epsilon_decay_steps: Any = 100_000.0   # env steps from epsilon to epsilon_end
  gamma: Any = 0.99            # discount
  q_init: Any = 0.0            # every entry of the initial Q table


class State(NamedTuple):
  q: chex.Array            # [S, A]
  env_state: Any
  obs: chex.Array          # [N]
  action: chex.Array       # [N] next action (SARSA)
  key: chex.PRNGKey
  t: chex.Array            # env steps so far


def defaults(env_name: str) -> dict:
  """Tuned settings per env family (none beyond the Config/HParams defaults)."""
  del env_name
  return {}


def learned(state: State) -> chex.Array:
  """What `TrainResult.params` returns: the Q table [S, A]."""
  return state.q


def validate(config: Config, hp: HParams, env, params) -> None:
  for name in ("total_steps", "num_envs", "num_evals", "eval_episodes"):
    checks.int_at_least(getattr(config, name), name, 1)
  if config.total_steps < config.num_envs * config.num_evals:
    raise ValueError(f"total_steps={config.total_steps} is less than num_envs * "
                     f"num_evals = {config.num_envs * config.num_evals}")
  _schedules(config, hp)
  checks.float_in_range(hp.gamma, "gamma", 0.0, 1.0, high_open=True)
  checks.float_in_range(hp.q_init, "q_init", -np.inf, np.inf)
  act, obs = env.action_space(params), env.observation_space(params)
  if not isinstance(act, envs.Discrete):
    raise ValueError(f"tabular learners need a discrete action space; {env.name} has "
                     f"{act}")
  if not (isinstance(obs, envs.Discrete) or (isinstance(obs, envs.Box) and
                                             len(obs.shape) == 1)):
    raise ValueError(f"tabular learners need discrete (index or one-hot) "
                     f"observations; {env.name} has {obs}")


def _schedules(config: Config, hp: HParams):
  alpha = schedules.make("alpha", config.alpha_schedule, hp.alpha, hp.alpha_end,
                         hp.alpha_decay_steps, low=0.0, high=np.inf, low_open=True)
  eps = schedules.make("epsilon", config.epsilon_schedule, hp.epsilon, hp.epsilon_end,
                       hp.epsilon_decay_steps, low=0.0, high=1.0)
  return alpha, eps


def num_states(env, params) -> int:
  space = env.observation_space(params)
  return space.n if isinstance(space, envs.Discrete) else space.shape[0]


def _index(obs):
  return obs.astype(jnp.int32) if jnp.issubdtype(obs.dtype, jnp.integer) else \
      jnp.argmax(obs, axis=-1).astype(jnp.int32)


class Setup(NamedTuple):
  """Static facts the steps close over."""
  config: Any
  venv: envs.Environment
  params: Any               # env params
  num_states: int
  num_actions: int
  sarsa: bool


def averaged_update(q: chex.Array, x: chex.Array, u: chex.Array, delta: chex.Array,
                    alpha: chex.Array) -> chex.Array:
  """q[x, u] += alpha * mean of the TD errors of the envs that visited (x, u) this
  step (one averaged update per pair). q: [S, A]; x, u, delta: [N]."""
  chex.assert_rank([q, x, u, delta], [2, 1, 1, 1])
  total = jnp.zeros_like(q).at[x, u].add(delta)
  count = jnp.zeros_like(q).at[x, u].add(1.0)
  return q + alpha * total / jnp.maximum(count, 1.0)


def step(setup: Setup, hp: HParams, state: State, _=None):
  """One step of every env and the Q-learning (or SARSA) update of its transitions."""
  alpha_s, eps_s = _schedules(setup.config, hp)
  key, k_step, k_next = jax.random.split(state.key, 3)
  eps, alpha = eps_s(state.t), alpha_s(state.t)
  x, u = _index(state.obs), state.action
  out = setup.venv.step(k_step, state.env_state, u, setup.params)
  x_next = _index(out.info["final_obs"])
  u_next = epsilon_greedy(k_next, state.q[x_next], eps)
  bootstrap = state.q[x_next, u_next] if setup.sarsa else jnp.max(state.q[x_next], -1)
  target = out.reward + hp.gamma * jnp.where(out.terminated, 0.0, bootstrap)
  delta = target - state.q[x, u]
  q = averaged_update(state.q, x, u, delta, alpha)
  done = out.terminated | out.truncated
  # After a reset the next action is drawn at the new episode's first state.
  u_reset = epsilon_greedy(jax.random.fold_in(k_next, 1), q[_index(out.obs)], eps)
  action = jnp.where(done, u_reset, u_next) if setup.sarsa else \
      epsilon_greedy(jax.random.fold_in(k_next, 2), q[_index(out.obs)], eps)
  new = State(q, out.state, out.obs, action, key, state.t + setup.config.num_envs)
  return new, (out.info["episode_return"].sum(), out.info["episode_done"].sum(),
               jnp.abs(delta).mean())


def chunk_metrics(setup: Setup, hp: HParams, state: State, stats,
                  eval_return: chex.Array) -> dict:
  alpha_s, eps_s = _schedules(setup.config, hp)
  ret_sum, n_done, td = stats
  n = n_done.sum()
  return {"step": state.t, "train_return": mean_episode_return(ret_sum.sum(), n),
          "episodes": n, "eval_return": eval_return, "td_error": td.mean(),
          "epsilon": eps_s(state.t), "alpha": alpha_s(state.t)}


def make_program(config: Config, env, params, *, sarsa: bool = False) -> Program:
  """The learner as `Program(init, chunk, num_evals)` (see `jaxrl.program`)."""
  venv = envs.learner_env(env, config.num_envs)
  setup = Setup(config, venv, params, num_states(env, params),
                env.action_space(params).n, sarsa)
  # Whole iterations of N env steps per learning-curve point, rounded up.
  iters = ceil_div(config.total_steps, config.num_envs * config.num_evals)
  evaluate = make_evaluate(env, params, config.eval_episodes)

  def init(key, hp: HParams) -> State:
    _, eps_s = _schedules(config, hp)
    key, k_reset, k_act = jax.random.split(key, 3)
    obs, env_state = venv.reset(k_reset, params)
    q = jnp.full((setup.num_states, setup.num_actions), hp.q_init, jnp.float32)
    action = epsilon_greedy(k_act, q[_index(obs)], eps_s(0))
    return State(q, env_state, obs, action, key, jnp.int32(0))

  def chunk(state: State, hp: HParams, c):
    del c
    state, stats = jax.lax.scan(lambda s, _: step(setup, hp, s), state, None, iters)
    state, k_eval = take_eval_key(state)
    return state, chunk_metrics(setup, hp, state, stats, evaluate(k_eval, state.q))

  return Program(init, chunk, config.num_evals)


def make_evaluate(env, params, episodes: int):
  """evaluate(key, q) -> mean return of the greedy policy over `episodes` episodes."""
  return lambda key, q: evaluate_policy(env, params, episodes,
                                        lambda obs: greedy(q[_index(obs)]), key)


def make_policy(config: Config, env, params):
  """policy(train_state, raw_obs) -> greedy actions (lowest index on ties)."""
  del config, env, params
  return lambda state, obs: greedy(state.q[_index(jnp.asarray(obs))])


def make_sample_policy(config: Config, env, params):
  """policy(train_state, hparams, raw_obs, key) -> epsilon-greedy actions, epsilon the
  schedule's value at the state's env step (as the learner explores)."""
  del env, params

  def policy(state: State, hp: HParams, obs, key):
    eps = _schedules(config, hp)[1](state.t)
    return epsilon_greedy(key, state.q[_index(jnp.asarray(obs))], eps)
  return policy
