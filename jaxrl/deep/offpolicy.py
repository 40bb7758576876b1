"""The off-policy loop that DQN, SAC and TD3 share: the replayed transition, the
train state, acting into the replay buffer, one chunk of steps, evaluation and the
deterministic policy (as rejax's replay mixin serves its DQN, SAC and TD3).

A learner plugs in as an `Agent` (its networks, exploration, one gradient step and
its deterministic action); everything else is here:

    state = init(key, hp)                  # networks, empty buffer, first observations
    per vectorised step i:
      u_t = uniform (before learning_starts)  or  agent.explore(..., t)
      x_t+1 = env.step(x_t, u_t)          # N envs at once; a Box action is mapped
                                          # from [-1, 1]^D onto [low, high] first
      buffer <- (x_t, u_t, r_t, x'_t, terminated_t)   # x'_t: final_obs at an episode end
      every train_every steps past learning_starts: updates_per_step gradient steps,
        each on a minibatch drawn uniformly from the buffer (guarded)

The warm-up acts uniformly: over [-1, 1]^D for a Box action space (SAC, TD3), over
the n actions for a Discrete one (DQN, as SB3's learning_starts). Observations are
stored raw and normalised when read (with the running statistics of every
observation stepped so far, `normalize_obs`), so replayed data never goes stale
when the statistics move. Box actions are stored in the policy's [-1, 1] space,
Discrete ones as their index. A time-limit cut bootstraps from Q(x'_t), a
termination does not. With n_step = n > 1 the last n steps of every env wait in a
window (part of the state) and the buffer stores n-step transitions: from x_t, the
discounted sum of the next m <= n rewards (cut at the first episode end), x'_t+m-1
and gamma^m, so the target is R + gamma^m [not terminated] Q(x'_t+m-1)
(`losses.n_step_return`; as SB3's n_steps and FastTD3's n-step returns).

Whether a step learns is decided by the loop index (the same for every seed and
config), so under `jax.vmap` the warm-up's `lax.cond` stays a branch and skips the
gradient steps instead of computing and discarding them. SAC and TD3's shared
continuous-control pieces (their networks, Adam step, twin-critic step) are
`jaxrl.deep.continuous`.
"""

from __future__ import annotations

import functools
from typing import Any, Callable, NamedTuple, Optional, Union

import chex
import jax
import jax.numpy as jnp
import numpy as np

import envs
from jaxrl.deep import losses, replay
from jaxrl.deep import networks as nets
from jaxrl.deep import rollout as ro
from jaxrl.deep.guard import guard_update
from jaxrl.evaluation import evaluate_policy
from jaxrl.program import Program, ceil_div, mean_episode_return, take_eval_key


class Transition(NamedTuple):
  """One stored transition (leaves [N] or [capacity] once batched). With n_step > 1:
  reward is the n-step return R from x_t, next_obs the observation it reached
  (x'_t+m-1), terminated whether that step terminated, and discount gamma^m
  (`losses.n_step_return`); with n_step = 1 discount is None and targets use gamma."""
  obs: chex.Array           # x_t, raw
  action: chex.Array        # u_t in [-1, 1]^D (the policy's space), or an index
  reward: chex.Array        # r_t, raw
  next_obs: chex.Array      # x'_t, raw: the observation step t reached (final_obs)
  terminated: chex.Array
  discount: Any = None      # gamma^m of an n-step transition


def discount(batch: Transition, gamma: chex.Array) -> chex.Array:
  """The bootstrap's discount of each replayed transition: gamma, or gamma^m."""
  return gamma if batch.discount is None else batch.discount


class Window(NamedTuple):
  """The last n_step steps of every env, oldest first (leaves [n_step, N, ...])."""
  step: Transition
  done: chex.Array          # terminated or truncated


class TrainState(NamedTuple):
  learner: Any              # the agent's networks, targets and optimiser states
  buffer: replay.Buffer
  env_state: Any
  obs: chex.Array           # [N, ...] raw
  obs_stats: envs.RunningStats
  key: chex.PRNGKey
  t: chex.Array             # env steps so far (all envs)
  updates: chex.Array       # gradient steps so far
  diverged_at: chex.Array   # env step of the first non-finite update, -1 if none
  window: Any = None        # n_step > 1: a Window of the last n_step steps


class Agent(NamedTuple):
  """The learner-specific part (all pure; `x` are normalised observations [B, obs];
  Box actions live in [-1, 1]^D, Discrete ones are indices [B]).

  init(key, x, action_dim, hp) -> learner   (action_dim: D, or a Discrete's n)
  explore(learner, x, key, hp, t) -> actions [B, ...] for acting (t: env steps so
    far, for an exploration schedule)
  update(learner, batch, key, hp, g) -> (learner, loss, stats): one gradient step on
    a Transition minibatch whose observations are normalised; `g` (int32) is the
    index of this gradient step in the run, computed from the loop index so that it
    is the same unbatched value in every run of a sweep: a `lax.cond` on it (TD3's
    delayed actor, SAC's `actor_every`, DQN's target copies) stays a branch under
    `jax.vmap`, where one on a counter in the learner would become a select that
    runs both sides. `loss` (a scalar that sums the agent's losses) feeds the
    divergence guard; `stats` is a dict of scalars averaged over a chunk's steps. A
    `grad_norm` entry in `stats` (the global norm of the step's gradients) is checked
    by the guard in place of every leaf of the new learner (`guard.guard_update`),
    and not reported.
  act(learner, x) -> the deterministic action [B, ...]
  info: the names of the `stats` that `update` returns (grad_norm aside)
  metrics(learner, hp, t) -> extra scalars for a chunk's metrics (DQN's epsilon), or
    None
  """
  init: Callable
  explore: Callable
  update: Callable
  act: Callable
  info: tuple
  metrics: Optional[Callable] = None


class BoxSpec(NamedTuple):
  action_dim: int
  low: Any                  # numpy [D]
  high: Any


class DiscreteSpec(NamedTuple):
  num_actions: int


Spec = Union[BoxSpec, DiscreteSpec]


def box_spec(env: envs.Environment, params: Any, algo: str) -> BoxSpec:
  """The bounded 1-D Box action space the learner acts in (else a clear error)."""
  space = env.action_space(params)
  if not isinstance(space, envs.Box):
    raise ValueError(f"{algo} needs a continuous (Box) action space; {env.name} has "
                     f"{space} (use dqn, ppo, a2c or reinforce for discrete actions)")
  if len(space.shape) != 1 or not space.bounded:
    raise ValueError(f"{algo} needs a bounded 1-D Box action space; {env.name} has "
                     f"{space}")
  return BoxSpec(space.shape[0], np.asarray(space.low, np.float32),
                 np.asarray(space.high, np.float32))


def discrete_spec(env: envs.Environment, params: Any, algo: str) -> DiscreteSpec:
  """The Discrete action space the learner acts in (else a clear error)."""
  space = env.action_space(params)
  if not isinstance(space, envs.Discrete):
    raise ValueError(f"{algo.upper()} needs a discrete action space; {env.name} has "
                     f"{space} (use ppo, a2c or reinforce for continuous actions)")
  return DiscreteSpec(int(space.n))


def action_dim(spec: Spec) -> int:
  """What `Agent.init` is given: D for a Box, n for a Discrete."""
  return spec.action_dim if isinstance(spec, BoxSpec) else spec.num_actions


def uniform(spec: Spec, key: chex.PRNGKey, n: int) -> chex.Array:
  """n warm-up actions in the policy's space: uniform in [-1, 1]^D, or over the
  Discrete's actions."""
  if isinstance(spec, BoxSpec):
    return jax.random.uniform(key, (n, spec.action_dim), minval=-1.0, maxval=1.0)
  return jax.random.randint(key, (n,), 0, spec.num_actions)


def to_env(spec: Spec, u: chex.Array) -> chex.Array:
  """A policy action as the env takes it: a Box's [-1, 1]^D mapped affinely onto
  [low, high] (`networks.to_bounds`); a Discrete index as it is."""
  return nets.to_bounds(u, spec.low, spec.high) if isinstance(spec, BoxSpec) else u


def _example_action(spec: Spec) -> chex.Array:
  if isinstance(spec, BoxSpec):
    return jnp.zeros(spec.action_dim, jnp.float32)
  return jnp.int32(0)


def capacity(config: Any) -> int:
  """Buffer slots: buffer_size, or fewer when the whole run steps fewer transitions
  (a 20k-step run does not hold a million-slot buffer), never fewer than a batch."""
  iters = ceil_div(config.total_steps, config.num_envs * config.num_evals)
  steps = iters * config.num_evals * config.num_envs
  return int(min(config.buffer_size, max(steps, config.batch_size)))


def first_learning_step(config: Any) -> int:
  """The loop index of the first round of gradient steps: the first vectorised step
  whose (i + 1) num_envs env steps reach learning_starts."""
  return max(ceil_div(config.learning_starts, config.num_envs) - 1, 0)


def updates_before(config: Any, i: Any) -> Any:
  """Gradient steps the loop has taken before vectorised step i (int or traced):
  updates_per_step for each i' < i at or past `first_learning_step` with
  i' % train_every == 0. It equals the state's `updates` counter, but it depends on
  i alone."""
  te, i0 = config.train_every, first_learning_step(config)
  rounds = (i + te - 1) // te - (i0 + te - 1) // te
  return jnp.maximum(rounds, 0) * config.updates_per_step


def _normalized(config: Any, stats: envs.RunningStats, obs: chex.Array) -> chex.Array:
  return envs.normalize(obs, stats) if config.normalize_obs else obs.astype(jnp.float32)


class _Loop(NamedTuple):
  """What the off-policy loop closes over (static)."""
  config: Any
  venv: envs.Environment   # N auto-reset copies with episode statistics
  params: Any              # env params
  spec: Spec
  agent: Agent
  iters: int               # vectorised steps per chunk


def _make_program(config: Any, env: envs.Environment, params: Any, spec: Spec,
                  agent: Agent) -> Program:
  """The off-policy learner as `Program(init, chunk, num_evals)`."""
  venv = ro.training_env(env, config.num_envs, normalize_obs=False)
  iters = ceil_div(config.total_steps, config.num_envs * config.num_evals)
  loop = _Loop(config, venv, params, spec, agent, iters)
  evaluate = make_evaluate(env, params, config, spec, agent)
  return Program(lambda key, hp: _init(loop, key, hp),
                 lambda state, hp, c: _chunk(loop, evaluate, state, hp, c),
                 config.num_evals)


def _init(loop: _Loop, key: chex.PRNGKey, hp: Any) -> TrainState:
  config, spec = loop.config, loop.spec
  key, k_learner, k_env = jax.random.split(key, 3)
  obs, env_state = loop.venv.reset(k_env, loop.params)
  stats = envs.init_stats(obs.shape[1:])
  learner = loop.agent.init(k_learner, _normalized(config, stats, obs), action_dim(spec),
                            hp)
  x = obs[0]
  n = config.n_step
  example = Transition(x, _example_action(spec), jnp.float32(0), x, jnp.bool_(False),
                       None if n == 1 else jnp.float32(0))
  window = None
  if n > 1:   # zeros until n_step steps have filled it (nothing is stored before)
    step = Transition(*(jnp.zeros((n, config.num_envs) + jnp.shape(v),
                                  jnp.asarray(v).dtype) for v in example[:5]))
    window = Window(step, jnp.zeros((n, config.num_envs), bool))
  return TrainState(learner, replay.init(example, capacity(config)), env_state, obs,
                    stats, key, jnp.int32(0), jnp.int32(0), jnp.int32(-1), window)


def _learn(loop: _Loop, state: TrainState, hp: Any, key: chex.PRNGKey, i: chex.Array):
  """updates_per_step guarded gradient steps: (learner, updates, diverged_at, stats)."""
  config = loop.config

  def one(carry, kg):
    (learner, updates, diverged_at), (k, g) = carry, kg
    k_batch, k_update = jax.random.split(k)
    batch = replay.sample(state.buffer, k_batch, config.batch_size)
    batch = batch._replace(obs=_normalized(config, state.obs_stats, batch.obs),
                           next_obs=_normalized(config, state.obs_stats, batch.next_obs))
    new, loss, stats = loop.agent.update(learner, batch, k_update, hp, g)
    stats = dict(stats)
    (learner,), diverged_at = guard_update(loss, (new,), (learner,), state.t,
                                           diverged_at, stats.pop("grad_norm", None))
    return (learner, updates + 1, diverged_at), stats
  (learner, updates, diverged_at), stats = jax.lax.scan(
      one, (state.learner, state.updates, state.diverged_at),
      (jax.random.split(key, config.updates_per_step),
       updates_before(config, i) + jnp.arange(config.updates_per_step, dtype=jnp.int32)))
  return learner, updates, diverged_at, jax.tree.map(jnp.mean, stats)


def _skip(loop: _Loop, state: TrainState, hp: Any, key: chex.PRNGKey, i: chex.Array):
  del hp, key, i
  zeros = {k: jnp.float32(0.0) for k in loop.agent.info}
  return state.learner, state.updates, state.diverged_at, zeros


def _store(config: Any, state: TrainState, tr: Transition, done: chex.Array, hp: Any,
           i: chex.Array) -> TrainState:
  """Step i's transitions into the buffer; with n_step > 1, into the window, and the
  n-step transitions of the steps n_step - 1 back into the buffer (from the loop
  index n_step - 1 on: a `lax.cond` on it, a branch under vmap)."""
  n = config.n_step
  if n == 1:
    return state._replace(buffer=replay.add(state.buffer, tr))
  roll = lambda w, x: jnp.concatenate([w[1:], x[None]])
  window = Window(jax.tree.map(roll, state.window.step, tr), roll(state.window.done, done))
  ret, disc, last, term = jax.vmap(losses.n_step_return, in_axes=(1, 1, 1, None))(
      window.step.reward, window.step.terminated, window.done, hp.gamma)
  at_last = lambda x: jnp.take_along_axis(
      x, last.reshape((1, -1) + (1,) * (x.ndim - 2)), axis=0)[0]
  emitted = Transition(window.step.obs[0], window.step.action[0], ret,
                       at_last(window.step.next_obs), term, disc)
  buffer = jax.lax.cond(i >= n - 1, lambda b: replay.add(b, emitted), lambda b: b,
                        state.buffer)
  return state._replace(buffer=buffer, window=window)


def _step(loop: _Loop, state: TrainState, hp: Any, i: chex.Array):
  """Act (uniform during the warm-up), store, maybe learn: one vectorised step."""
  config, spec, n = loop.config, loop.spec, loop.config.num_envs
  key, k_act, k_rand, k_env, k_learn = jax.random.split(state.key, 5)
  x = _normalized(config, state.obs_stats, state.obs)
  warm = i * n < config.learning_starts      # i: the loop index, the same in every run
  u = jnp.where(warm, uniform(spec, k_rand, n),
                loop.agent.explore(state.learner, x, k_act, hp, state.t))
  out = loop.venv.step(k_env, state.env_state, to_env(spec, u), loop.params)
  tr = Transition(state.obs, u, out.reward, out.info["final_obs"], out.terminated)
  stats = (envs.update_stats(state.obs_stats, out.obs, 1) if config.normalize_obs
           else state.obs_stats)
  state = _store(config, state, tr, out.terminated | out.truncated, hp, i)
  state = state._replace(env_state=out.state, obs=out.obs, obs_stats=stats, key=key,
                         t=state.t + n)
  do_learn = (i >= first_learning_step(config)) & (i % config.train_every == 0)
  learner, updates, diverged_at, info = jax.lax.cond(
      do_learn, functools.partial(_learn, loop), functools.partial(_skip, loop), state,
      hp, k_learn, i)
  state = state._replace(learner=learner, updates=updates, diverged_at=diverged_at)
  return state, (info, do_learn, out.info["episode_return"].sum(),
                 out.info["episode_done"].sum())


def _chunk(loop: _Loop, evaluate: Callable, state: TrainState, hp: Any, c: chex.Array):
  state, (info, learned, ret, done) = jax.lax.scan(
      lambda s, i: _step(loop, s, hp, i), state, c * loop.iters + jnp.arange(loop.iters))
  state, k_eval = take_eval_key(state)
  count = jnp.maximum(learned.sum(), 1)
  episodes = done.sum()
  return state, {"step": state.t, "eval_return": evaluate(k_eval, state),
                 "train_return": mean_episode_return(ret.sum(), episodes),
                 "episodes": episodes, "updates": state.updates,
                 "diverged_at": state.diverged_at,
                 **{k: v.sum() / count for k, v in info.items()},
                 **(loop.agent.metrics(state.learner, hp, state.t)
                    if loop.agent.metrics else {})}


def act(config: Any, spec: Spec, agent: Agent, state: TrainState,
        obs: chex.Array) -> chex.Array:
  """The deterministic action (in the env's bounds) for one raw observation or a
  batch [B, ...] of them."""
  x = _normalized(config, state.obs_stats, obs)
  single = x.ndim == state.obs.ndim - 1       # one observation, not a batch [B, ...]
  u = agent.act(state.learner, x[None] if single else x)
  return to_env(spec, u[0] if single else u)


def sample_act(config: Any, spec: Spec, agent: Agent, state: TrainState, hp: Any,
               obs: chex.Array, key: chex.PRNGKey) -> chex.Array:
  """An action of the policy the learner explores with (`agent.explore`), in the env's
  bounds, for one raw observation or a batch [B, ...] of them."""
  x = _normalized(config, state.obs_stats, obs)
  single = x.ndim == state.obs.ndim - 1
  u = agent.explore(state.learner, x[None] if single else x, key, hp, state.t)
  return to_env(spec, u[0] if single else u)


def make_evaluate(env, params, config, spec: Spec, agent: Agent) -> Callable:
  """evaluate(key, state) -> mean return of the deterministic policy."""
  return lambda key, state: evaluate_policy(
      env, params, config.eval_episodes, lambda o: act(config, spec, agent, state, o), key)


def entry_points(algo: str, make_agent: Callable, spec_of: Callable = box_spec
                 ) -> tuple[Callable, Callable, Callable]:
  """(make_program, make_policy, make_sample_policy) of the learner whose `Agent`
  `make_agent(config, spec)` builds, `spec_of(env, params, algo)` its action space
  (`box_spec` or `discrete_spec`), as `jaxrl.algorithms.from_module` reads them."""
  def make_program(config: Any, env, params) -> Program:
    """The learner as `Program(init, chunk, num_evals)` (see `jaxrl.program`)."""
    spec = spec_of(env, params, algo)
    return _make_program(config, env, params, spec, make_agent(config, spec))

  def make_policy(config: Any, env, params) -> Callable:
    """policy(train_state, raw_obs) -> deterministic action (normalisation included)."""
    spec = spec_of(env, params, algo)
    agent = make_agent(config, spec)
    return lambda state, obs: act(config, spec, agent, state, obs)

  def make_sample_policy(config: Any, env, params) -> Callable:
    """policy(train_state, hparams, raw_obs, key) -> an exploring action."""
    spec = spec_of(env, params, algo)
    agent = make_agent(config, spec)
    return lambda state, hp, obs, key: sample_act(config, spec, agent, state, hp, obs,
                                                  key)
  return make_program, make_policy, make_sample_policy


def learned(state: TrainState) -> Any:
  """What `TrainResult.params` returns: the agent's networks."""
  return state.learner

