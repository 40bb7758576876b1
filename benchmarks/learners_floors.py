"""The learners suite's cost floors: what PPO's minibatch gradient steps and DQN's
SGD steps cost with nothing else around them, a bound on any implementation's
throughput ratio over PureJaxRL with the same networks here (section 5 of
`benchmarks.learners`)."""

from __future__ import annotations

import jax
import numpy as np

import envs
from benchmarks import common
from benchmarks.purejaxrl_figures import PUREJAXRL_SETTINGS, same_day


def _timed(make_inputs, run, seeds: int, reps: int) -> float:
  """Median seconds of `reps` runs of jitted `run` over `seeds` seeds' inputs
  (`make_inputs(key)`, made once, outside the clock), after a warm-up run; one seed
  unbatched, as jaxrl.train runs it, more vmapped."""
  inputs = jax.jit(jax.vmap(make_inputs))(jax.random.split(jax.random.PRNGKey(0), seeds))
  if seeds == 1:
    inputs = jax.tree.map(lambda a: a[0], inputs)
  fn = jax.jit(run if seeds == 1 else jax.vmap(run))
  jax.block_until_ready(fn(inputs))
  return float(np.median([common.seconds(lambda: fn(inputs)) for _ in range(reps)]))


def ppo_gradient_floor(reps: int, seeds_list=(1, 16), updates: int = 40,
                       env_name: str = "gymnax/CartPole-v1") -> dict:
  """What the minibatch gradient steps of PPO updates cost with nothing else.

  Per seed count: `updates` updates' worth of PureJaxRL-setting minibatch steps
  (update_epochs x num_minibatches steps on minibatches of 128), vmapped over
  seeds as `jaxrl.train` vmaps them: jaxrl's PPO loss on jaxrl's network, plain
  SGD (p - lr g: no Adam, no gradient clipping), on a fixed random batch; no
  rollout, GAE, shuffle or guard. An update of any implementation of the same
  algorithm runs these steps' dots and more, so the update time of PureJaxRL
  divided by this one bounds the throughput ratio any PPO with these networks
  reaches over it here (`ratio_bound` in the report). Beside it, jaxrl's own
  rollout with its GAE (`rollout_ms_per_update`: the policy's forward pass, the
  draws, the env step with auto-reset and episode statistics, V(final obs)),
  under fixed network parameters; and the least rollout any PPO runs
  (`bare_rollout_ms_per_update`: the same network's forward pass and draw, then
  gymnax's own step, which resets on its own, on raw gymnax envs: no episode
  statistics, no GAE, nothing stored but sums), so that PureJaxRL's update over
  the two together (`ratio_bound_with_rollout`) bounds the ratio more tightly.
  """
  from jaxrl.deep import ppo, rollout as ro
  env, params = envs.make(env_name)
  config = ppo.Config(**PUREJAXRL_SETTINGS)
  hp = ppo.HParams()
  ac = ro.make_actor_critic(env, params, config)
  mb = config.num_envs * config.num_steps // config.num_minibatches
  steps = config.update_epochs * config.num_minibatches
  sgd = _ppo_sgd(ac, config, hp, env, params, updates)
  rollouts = _ppo_rollouts(ac, config, hp, updates)
  bare = _bare_rollouts(ac, config, env_name, updates)
  out = {"what": ppo_gradient_floor.__doc__.split("\n\n")[0], "updates": updates,
         "minibatch_steps_per_update": steps, "minibatch_size": mb}
  for seeds in seeds_list:
    per_update = _timed(*sgd, seeds, reps) / updates
    row = {"seeds": seeds, "ms_per_update": 1e3 * per_update, "reps": reps,
           "rollout_ms_per_update": 1e3 * _timed(*rollouts, seeds, reps) / updates,
           "bare_rollout_ms_per_update": 1e3 * _timed(*bare, seeds, reps) / updates,
           "env_steps_per_s_if_nothing_else": (config.num_envs * config.num_steps
                                               * seeds / per_update)}
    pjr = same_day("repeated_call", seeds)
    if pjr:
      pjr_update = config.num_envs * config.num_steps * seeds / pjr["env_steps_per_s"]
      row["purejaxrl_ms_per_update"] = 1e3 * pjr_update
      row["ratio_bound"] = pjr_update / per_update
      row["ratio_bound_with_rollout"] = pjr_update / (
          per_update + 1e-3 * row["bare_rollout_ms_per_update"])
    print(f"  PPO gradient steps alone, {seeds} seed(s): {row['ms_per_update']:.2f} ms "
          f"per update, jaxrl's rollout and GAE {row['rollout_ms_per_update']:.2f} ms, "
          f"a bare rollout {row['bare_rollout_ms_per_update']:.2f} ms"
          + (f", bound {row['ratio_bound']:.2f}x PureJaxRL ("
             f"{row['ratio_bound_with_rollout']:.2f}x with the bare rollout)" if pjr else ""),
          flush=True)
    out[f"seeds_{seeds}"] = row
  return out


def _ppo_sgd(ac, config, hp, env, params, updates: int):
  """(inputs, run): `updates` updates' minibatch steps of plain SGD on jaxrl's PPO
  loss, on a fixed random batch. Both loops run inside a loop of one trip, as
  Program.train runs a one-chunk program: at the top of a program XLA:CPU spreads
  small kernels over its threads."""
  from jaxrl.deep import common as dcommon, ppo
  from jaxrl.deep._xla import one_trip
  mb = config.num_envs * config.num_steps // config.num_minibatches
  steps = config.update_epochs * config.num_minibatches
  obs_dim = env.observation_space(params).shape
  n_actions = env.action_space(params).n

  def sgd_inputs(key):
    k_net, k_obs, k_act, k_f = jax.random.split(key, 4)
    return ac.net.init(k_net, jax.numpy.zeros((1,) + obs_dim)), dcommon.Batch(
        jax.random.normal(k_obs, (steps, mb) + obs_dim),
        jax.random.randint(k_act, (steps, mb), 0, n_actions),
        *jax.random.normal(k_f, (4, steps, mb)))

  def sgd_steps(inputs):
    net_params, data = inputs

    def sgd(p, batch):
      g = jax.grad(lambda q: ppo.ppo_loss(ac, config, q, batch, hp)[0])(p)
      return jax.tree.map(lambda w, d: w - hp.lr * d, p, g), None

    def update(p, _):
      return jax.lax.scan(sgd, p, data)[0], None
    return one_trip(lambda p: jax.lax.scan(update, p, None, updates), net_params)[0]
  return sgd_inputs, sgd_steps


def _ppo_rollouts(ac, config, hp, updates: int):
  """(inputs, run): jaxrl's own rollout and GAE for `updates` updates, under fixed
  network parameters."""
  from jaxrl.deep import common as dcommon
  from jaxrl.deep._xla import one_trip

  def rollout_inputs(key):
    return dcommon.init_actor_critic(ac, dcommon.optimizer(hp, step=False, eps=1e-5), key, hp)

  def rollouts(state):
    def one(state, _):
      carry, traj = dcommon.rollout(ac, state, config.num_steps)
      adv, target = dcommon.advantages(ac, state.params, traj, hp)
      return state._replace(obs=carry.obs, env_state=carry.env_state, key=carry.key), (
          adv.sum() + target.sum())
    return one_trip(lambda s: jax.lax.scan(one, s, None, updates), state)[1]
  return rollout_inputs, rollouts


def _bare_rollouts(ac, config, env_name: str, updates: int):
  """(inputs, run): the least rollout any PPO runs, on raw gymnax envs: the network's
  forward pass and draw, then gymnax's own step (which resets on its own); nothing
  stored but sums."""
  import gymnax
  from jaxrl.deep import policy as pol
  from jaxrl.deep._xla import one_trip
  genv, gparams = gymnax.make(env_name.split("/", 1)[1])
  vstep = jax.vmap(genv.step, (0, 0, 0, None))

  def bare_inputs(key):
    k_net, k_reset, k = jax.random.split(key, 3)
    obs, st = jax.vmap(genv.reset, (0, None))(
        jax.random.split(k_reset, config.num_envs), gparams)
    return ac.net.init(k_net, obs), (obs, st, k)

  def bare_rollouts(inputs):
    net_params, carry = inputs

    def step(c, _):
      obs, st, key = c
      key, k_act, k_env = jax.random.split(key, 3)
      pi, value = ac.net.apply(net_params, obs)
      a, logp = pol.sample(ac.spec, k_act, pi)
      obs2, st2, r, term, trunc, _ = vstep(jax.random.split(k_env, config.num_envs),
                                           st, a, gparams)
      return (obs2, st2, key), (obs.sum() + logp.sum() + value.sum() + r.sum()
                                + term.sum() + trunc.sum())

    def one(c, _):
      c, sums = jax.lax.scan(step, c, None, config.num_steps)
      return c, sums.sum()
    return one_trip(lambda c: jax.lax.scan(one, c, None, updates), carry)[1]
  return bare_inputs, bare_rollouts


def dqn_gradient_floor(reps: int, seeds_list=(1, 16), steps: int = 400,
                       env_name: str = "gymnax/CartPole-v1") -> dict:
  """What DQN's gradient steps cost with nothing else.

  Per seed count: `steps` SGD steps on jaxrl's DQN loss (its 120x84 Q network at
  jaxrl's defaults, which are PureJaxRL's dqn.py settings; the target network's
  and the online network's passes over the next observations included) on a fixed
  random minibatch, plain SGD, vmapped over seeds; no acting, env step, replay,
  Adam or guard. DQN takes one such step per vectorised step of `num_envs` envs,
  so `num_envs` env steps per step time bound any DQN's throughput with these
  networks here; over PureJaxRL's same-day rate (repeated call) that bounds the
  ratio (`ratio_bound`).
  """
  from jaxrl.deep import dqn, networks as nets, offpolicy
  from jaxrl.deep._xla import one_trip
  env, params = envs.make(env_name)
  config, hp = dqn.Config(), dqn.HParams()
  net = nets.QNetwork(env.action_space(params).n, tuple(config.hidden), config.activation)
  obs_shape = (config.batch_size,) + env.observation_space(params).shape
  n_actions = env.action_space(params).n

  def inputs(key):
    k_net, k_obs, k_next, k_act, k_r = jax.random.split(key, 5)
    obs = jax.random.normal(k_obs, obs_shape)
    batch = offpolicy.Transition(
        obs, jax.random.randint(k_act, obs_shape[:1], 0, n_actions),
        jax.random.normal(k_r, obs_shape[:1]), jax.random.normal(k_next, obs_shape),
        obs[:, 0] > 1.5)
    p = net.init(k_net, obs)
    return p, p, batch

  def sgd_steps(args):
    p, target, batch = args

    def sgd(q, _):
      g = jax.grad(dqn.q_loss, argnums=2)(net, config, q, target, batch, hp)
      return jax.tree.map(lambda w, d: w - hp.lr * d, q, g), None
    return one_trip(lambda q: (jax.lax.scan(sgd, q, None, steps)[0], None), p)[0]

  out = {"what": dqn_gradient_floor.__doc__.split("\n\n")[0], "steps": steps,
         "batch_size": config.batch_size, "num_envs": config.num_envs}
  for seeds in seeds_list:
    per_step = _timed(inputs, sgd_steps, seeds, reps) / steps
    row = {"seeds": seeds, "reps": reps, "us_per_step": 1e6 * per_step,
           "env_steps_per_s_if_nothing_else": config.num_envs * seeds / per_step}
    pjr = same_day("repeated_call", seeds, "dqn")
    if pjr:
      row["purejaxrl_env_steps_per_s"] = pjr["env_steps_per_s"]
      row["ratio_bound"] = row["env_steps_per_s_if_nothing_else"] / pjr["env_steps_per_s"]
    print(f"  DQN gradient steps alone, {seeds} seed(s): {row['us_per_step']:.0f} us per "
          f"step, at most {row['env_steps_per_s_if_nothing_else']:,.0f} env steps/s"
          + (f", bound {row['ratio_bound']:.2f}x PureJaxRL" if pjr else ""), flush=True)
    out[f"seeds_{seeds}"] = row
  return out

