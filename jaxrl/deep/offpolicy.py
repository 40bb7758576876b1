"""What the off-policy continuous-control learners (SAC, TD3) share: the replayed
transition, the train state, acting into the replay buffer, the loop of one chunk,
evaluation and the deterministic policy.

A learner plugs in as an `Agent` (its networks, exploration, one gradient step and
its deterministic action); everything else is here:

    state = init(key, hp)                  # networks, empty buffer, first observations
    per vectorised step i:
      u_t = uniform in [-1, 1]^D  (before learning_starts)  or  agent.explore(...)
      x_t+1 = env.step(x_t, low + (u_t + 1) (high - low) / 2)   # N envs at once
      buffer <- (x_t, u_t, r_t, x'_t, terminated_t)   # x'_t: final_obs at an episode end
      every train_every steps past learning_starts: updates_per_step gradient steps,
        each on a minibatch drawn uniformly from the buffer (guarded)

Observations are stored raw and normalised when read (with the running statistics
of every observation stepped so far, `normalize_obs`), so replayed data never goes
stale when the statistics move. Actions are stored in the policy's [-1, 1] space.
A time-limit cut bootstraps from Q(x'_t), a termination does not.

Whether a step learns is decided by the loop index (the same for every seed and
config), so under `jax.vmap` the warm-up's `lax.cond` stays a branch and skips the
gradient steps instead of computing and discarding them.
"""

from __future__ import annotations

import functools
from typing import Any, Callable, NamedTuple

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

import envs
from jaxrl.deep import common, replay
from jaxrl.deep import networks as nets
from jaxrl.deep import rollout as ro
from jaxrl.deep.guard import guard_update
from jaxrl.evaluation import evaluate_policy
from jaxrl.program import Program, ceil_div, mean_episode_return, take_eval_key


class Transition(NamedTuple):
  """One stored transition (leaves [N] or [capacity] once batched)."""
  obs: chex.Array           # x_t, raw
  action: chex.Array        # u_t in [-1, 1]^D (the policy's space)
  reward: chex.Array        # r_t, raw
  next_obs: chex.Array      # x'_t, raw: the observation step t reached (final_obs)
  terminated: chex.Array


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


class Agent(NamedTuple):
  """The learner-specific part (all pure; `x` are normalised observations [B, obs],
  actions live in [-1, 1]^D).

  init(key, x, action_dim, hp) -> learner
  explore(learner, x, key, hp) -> actions [B, D] for acting
  update(learner, batch, key, hp, g) -> (learner, loss, stats): one gradient step on
    a Transition minibatch whose observations are normalised; `g` (int32) is the
    index of this gradient step in the run, computed from the loop index so that it
    is the same unbatched value in every run of a sweep: a `lax.cond` on it (TD3's
    delayed actor, SAC's `actor_every`) stays a branch under `jax.vmap`, where one
    on a counter in the learner would become a select that runs both sides. `loss`
    (a scalar that sums the agent's losses) feeds the divergence guard; `stats` is a
    dict of scalars averaged over a chunk's steps.
  act(learner, x) -> the deterministic action [B, D]
  info: the names of the `stats` that `update` returns
  """
  init: Callable
  explore: Callable
  update: Callable
  act: Callable
  info: tuple


class BoxSpec(NamedTuple):
  action_dim: int
  low: Any                  # numpy [D]
  high: Any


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


def networks(config: Any, action_dim: int, default: Callable) -> tuple:
  """(actor, critic): the two flax modules the Config's `network` factory builds,
  `network(action_dim) -> (actor, critic)` (as Brax's network_factory), else
  `default()`'s MLPs."""
  if config.network is None:
    return default()
  factory = config.network
  if not callable(factory):
    raise TypeError("network must be a factory network(action_dim) -> (actor, critic) "
                    f"of flax.linen.Modules, got {factory!r}")
  try:
    pair = factory(action_dim)
  except TypeError as e:   # most often a factory of other arguments
    raise TypeError(f"network(action_dim) failed for network({action_dim}): {e}") from e
  if not (isinstance(pair, tuple) and len(pair) == 2
          and all(isinstance(m, nn.Module) for m in pair)):
    raise TypeError("network(action_dim) must return (actor, critic), two "
                    f"flax.linen.Modules; {getattr(factory, '__qualname__', factory)!r}"
                    f"({action_dim}) returned {type(pair).__name__}")
  return pair


def check_networks(config: Any, env, params, spec: BoxSpec, make: Callable,
                   actor_shapes: Any, actor_what: str, algo: str) -> None:
  """A custom `network` factory's actor maps observations [B, ...] to
  `actor_shapes` (with B = 2) and its critic (observations [B, ...], actions
  [B, D]) to twin Q values [B, 2] (checked abstractly, before anything compiles)."""
  if config.network is None:
    return
  actor, critic = make(config, spec.action_dim)
  obs = jax.eval_shape(env.reset, jax.random.PRNGKey(0), params)[0]
  x = jnp.zeros((2,) + tuple(obs.shape), jnp.float32)
  u = jnp.zeros((2, spec.action_dim), jnp.float32)
  for module, inputs, want, what in ((actor, (x,), actor_shapes, actor_what),
                                     (critic, (x, u), (2, 2), "twin Q values [B, 2]")):
    got = jax.tree.map(lambda s: tuple(s.shape), nets.output_shapes(module, *inputs))
    if got != want:
      shapes = ", ".join(str(tuple(v.shape)) for v in inputs)
      raise ValueError(f"network: {type(module).__name__} maps inputs of shape {shapes} "
                       f"to shapes {got}; {algo} needs {what}, here {want}")


def to_bounds(spec: BoxSpec, u: chex.Array) -> chex.Array:
  """An action in [-1, 1]^D mapped affinely onto the env's [low, high]
  (`networks.to_bounds`)."""
  return nets.to_bounds(u, spec.low, spec.high)


def validate(config: Any, env, params, algo: str) -> BoxSpec:
  """The checks SAC and TD3 share on top of `common.validate`."""
  common.validate_replay(config)
  if config.learning_starts >= config.total_steps:
    raise ValueError(f"learning_starts={config.learning_starts} is not below "
                     f"total_steps={config.total_steps}: the run would never learn")
  return box_spec(env, params, algo)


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
  spec: BoxSpec
  agent: Agent
  iters: int               # vectorised steps per chunk


def _make_program(config: Any, env: envs.Environment, params: Any, spec: BoxSpec,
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
  learner = loop.agent.init(k_learner, _normalized(config, stats, obs), spec.action_dim,
                            hp)
  x = obs[0]
  example = Transition(x, jnp.zeros(spec.action_dim, jnp.float32), jnp.float32(0), x,
                       jnp.bool_(False))
  return TrainState(learner, replay.init(example, capacity(config)), env_state, obs,
                    stats, key, jnp.int32(0), jnp.int32(0), jnp.int32(-1))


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
    (learner,), diverged_at = guard_update(loss, (new,), (learner,), state.t,
                                           diverged_at)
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


def _step(loop: _Loop, state: TrainState, hp: Any, i: chex.Array):
  """Act (uniform during the warm-up), store, maybe learn: one vectorised step."""
  config, spec, n = loop.config, loop.spec, loop.config.num_envs
  key, k_act, k_rand, k_env, k_learn = jax.random.split(state.key, 5)
  x = _normalized(config, state.obs_stats, state.obs)
  warm = i * n < config.learning_starts      # i: the loop index, the same in every run
  u = jnp.where(warm, jax.random.uniform(k_rand, (n, spec.action_dim), minval=-1.0,
                                         maxval=1.0),
                loop.agent.explore(state.learner, x, k_act, hp))
  out = loop.venv.step(k_env, state.env_state, to_bounds(spec, u), loop.params)
  tr = Transition(state.obs, u, out.reward, out.info["final_obs"], out.terminated)
  stats = (envs.update_stats(state.obs_stats, out.obs, 1) if config.normalize_obs
           else state.obs_stats)
  state = state._replace(buffer=replay.add(state.buffer, tr), env_state=out.state,
                         obs=out.obs, obs_stats=stats, key=key, t=state.t + n)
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
                 **{k: v.sum() / count for k, v in info.items()}}


def act(config: Any, spec: BoxSpec, agent: Agent, state: TrainState,
        obs: chex.Array) -> chex.Array:
  """The deterministic action in the env's bounds for raw observations [..., obs]."""
  x = _normalized(config, state.obs_stats, obs)
  single = x.ndim == 1
  u = agent.act(state.learner, x[None] if single else x)
  return to_bounds(spec, u[0] if single else u)


def sample_act(config: Any, spec: BoxSpec, agent: Agent, state: TrainState, hp: Any,
               obs: chex.Array, key: chex.PRNGKey) -> chex.Array:
  """An action of the policy the learner explores with (`agent.explore`), in the env's
  bounds, for raw observations [..., obs]."""
  x = _normalized(config, state.obs_stats, obs)
  single = x.ndim == 1
  u = agent.explore(state.learner, x[None] if single else x, key, hp)
  return to_bounds(spec, u[0] if single else u)


def make_evaluate(env, params, config, spec: BoxSpec, agent: Agent) -> Callable:
  """evaluate(key, state) -> mean return of the deterministic policy."""
  return lambda key, state: evaluate_policy(
      env, params, config.eval_episodes, lambda o: act(config, spec, agent, state, o), key)


def entry_points(algo: str, make_agent: Callable) -> tuple[Callable, Callable, Callable]:
  """(make_program, make_policy, make_sample_policy) of the learner whose `Agent`
  `make_agent(config, spec)` builds, as `jaxrl.algorithms.from_module` reads them."""
  def make_program(config: Any, env, params) -> Program:
    """The learner as `Program(init, chunk, num_evals)` (see `jaxrl.program`)."""
    spec = box_spec(env, params, algo)
    return _make_program(config, env, params, spec, make_agent(config, spec))

  def make_policy(config: Any, env, params) -> Callable:
    """policy(train_state, raw_obs) -> deterministic action (normalisation included)."""
    spec = box_spec(env, params, algo)
    agent = make_agent(config, spec)
    return lambda state, obs: act(config, spec, agent, state, obs)

  def make_sample_policy(config: Any, env, params) -> Callable:
    """policy(train_state, hparams, raw_obs, key) -> an exploring action."""
    spec = box_spec(env, params, algo)
    agent = make_agent(config, spec)
    return lambda state, hp, obs, key: sample_act(config, spec, agent, state, hp, obs,
                                                  key)
  return make_program, make_policy, make_sample_policy


def adam_step(hp: Any, grads: Any, opt_state: Any, params: Any) -> tuple[Any, Any]:
  """(params, opt_state) after one Adam step at hp.lr along `grads` (no clipping, per
  leaf: `common.optimizer(hp, clip=False, flat=False)`, every network of SAC and TD3
  and SAC's temperature)."""
  upd, opt_state = common.optimizer(hp, clip=False, flat=False).update(grads, opt_state,
                                                                       params)
  return optax.apply_updates(params, upd), opt_state


def td_target(batch: Transition, bootstrap: chex.Array, hp: Any) -> chex.Array:
  """y = reward_scale r + gamma [not terminated] bootstrap (a time-limit cut bootstraps)."""
  return hp.reward_scale * batch.reward + hp.gamma * jnp.where(batch.terminated, 0.0,
                                                               bootstrap)


def critic_step(critic: Any, hp: Any, params: Any, opt_state: Any, batch: Transition,
                y: chex.Array):
  """One step of the twin critics on 1/2 sum_i (Q_i(x, u) - y)^2:
  (params, opt_state, loss, Q [B, 2])."""
  y = jax.lax.stop_gradient(y)

  def loss(cp):
    q = critic.apply(cp, batch.obs, batch.action)
    return 0.5 * jnp.mean(jnp.sum((q - y[:, None]) ** 2, axis=-1)), q

  (value, q), grads = jax.value_and_grad(loss, has_aux=True)(params)
  params, opt_state = adam_step(hp, grads, opt_state, params)
  return params, opt_state, value, q


def learned(state: TrainState) -> Any:
  """What `TrainResult.params` returns: the agent's networks."""
  return state.learner

