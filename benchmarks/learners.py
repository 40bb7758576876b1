"""Deep-learner suite: PPO throughput against PureJaxRL, Brax wall time, curves.

    python -m benchmarks.learners [--quick] [--out DIR]

1. PPO on gymnax/CartPole-v1 with PureJaxRL's reference settings, two views:
   (a) the compiled program only: compile time, env steps/s for 1 seed and 16
   seeds vmapped, final return; (b) the repeated user call: `jaxrl.train` called
   as a user calls it (num_envs=4, num_steps=128, 500k steps), the first call and
   the median of 3 repeated calls with new seeds (0 traces expected: the program
   is kept in process), once with training's evaluation minimal and once as
   called, evaluation episodes reported on their own line. Baseline: PureJaxRL's
   ppo.py run the same day (benchmarks/reference/run_purejaxrl.py writes
   benchmarks/reference/purejaxrl_same_day.json), else the older reference
   figures in benchmarks/reference/purejaxrl_ppo_cartpole.json (PureJaxRL cannot
   be installed beside jaxrl). Target: >= 1.5x its throughput in both views.
2. PPO on brax/inverted_pendulum: wall time (compile included) to an evaluation
   return of 950, tuned default and 2,048 envs. Target: <= 1/4 of Brax's own PPO
   (~160 s to 1,000 here).
3. Learning curves of every algorithm on CartPole and inverted_pendulum (PNG).
4. Throughput of DQN (gymnax/CartPole-v1, PureJaxRL's dqn.py settings as jaxrl's
   defaults hold them; 1 and 16 seeds) and tabular Q-learning (tabular/frozen_lake,
   1 and 1,024 seeds): the compiled program only, training's evaluation cut to one
   point of one episode, env steps/s summed over seeds; and DQN as a repeated user
   call, as PPO in 1(b). Baseline: PureJaxRL's dqn.py run the same day
   (`run_purejaxrl.py --algo dqn` writes
   benchmarks/reference/purejaxrl_dqn_same_day.json).
5. PPO's minibatch gradient steps alone (`ppo_gradient_floor`): the bound that
   the dots of those steps put on any PPO's throughput ratio over PureJaxRL here,
   and with a bare rollout beside them; DQN's gradient steps alone
   (`dqn_gradient_floor`), the same kind of bound for DQN.
"""

from __future__ import annotations

import json
import os
import time

import jax
import numpy as np

import envs
from benchmarks import common
import jaxrl
from jaxrl import algorithms, compiled

REFERENCE = os.path.join(os.path.dirname(__file__), "reference",
                         "purejaxrl_ppo_cartpole.json")
SAME_DAY = os.path.join(os.path.dirname(__file__), "reference",
                        "purejaxrl_same_day.json")
SAME_DAY_DQN = os.path.join(os.path.dirname(__file__), "reference",
                            "purejaxrl_dqn_same_day.json")
# PureJaxRL's ppo.py settings as a user passes them (jaxrl's PPO defaults too).
PUREJAXRL_SETTINGS = {"num_envs": 4, "num_steps": 128, "total_steps": 500_000}
# Training's evaluation cut to one point of one episode: the call trains only.
MINIMAL_EVAL = {"num_evals": 1, "eval_episodes": 1}


def same_day(view: str, seeds: int, algo: str = "ppo"):
  """PureJaxRL's same-day figures of `algo` ("ppo": ppo.py, "dqn": dqn.py) for
  `view` ("compiled_program", "repeated_call") and `seeds`, or None where
  benchmarks/reference/ holds none."""
  path = {"ppo": SAME_DAY, "dqn": SAME_DAY_DQN}.get(algo)
  if path is None:
    return None
  try:
    with open(path) as f:
      return (json.load(f).get(view) or {}).get(f"seeds_{seeds}")
  except (OSError, ValueError):
    return None


def _compiled(algo, env_name, num_seeds, settings):
  """(compiled program, args, config) of jaxrl.train's program, compiled apart."""
  spec = algorithms.ALGORITHMS[algo]
  _, env, params = algorithms.resolve_env(env_name, None)
  config, hp = algorithms.split_settings(spec, {**spec.defaults(env_name), **settings})
  spec.validate(config, hp, env, params)
  fn = spec.make_train(config, env, params)
  keys = jax.random.split(jax.random.PRNGKey(0), num_seeds)
  hp = algorithms.as_leaves(hp)
  prog = jax.jit(jax.vmap(fn, in_axes=(0, None))) if num_seeds > 1 else jax.jit(fn)
  args = (keys, hp) if num_seeds > 1 else (keys[0], hp)
  compiled, compile_s = common.compile_timed(prog, *args)
  return compiled, args, config, compile_s


def ppo_cartpole(reps: int, total_steps=None, total_steps_16=None) -> dict:
  ref = json.load(open(REFERENCE))
  out = {"reference": ref}
  # Evaluation kept to one point of one episode so the figure is training throughput.
  settings = {"num_evals": 1, "eval_episodes": 1}
  if total_steps:  # --quick: fewer steps, same per-step work (steady-state steps/s)
    settings["total_steps"] = total_steps
  for label, seeds, ref_key in (("one_seed", 1, "one_seed"), ("sixteen_seeds", 16,
                                                               "sixteen_seeds")):
    if seeds > 1 and total_steps_16:
      settings = {**settings, "total_steps": total_steps_16}
    compiled, args, config, compile_s = _compiled("ppo", "gymnax/CartPole-v1", seeds,
                                                  settings)
    t = common.timeit(lambda: compiled(*args), reps=reps)
    _, metrics = compiled(*args)
    steps = int(np.max(np.asarray(metrics["step"]))) * seeds
    sps = steps / t["median_s"]
    out[label] = {"seeds": seeds, "compile_s": compile_s, **t, "env_steps_per_s": sps,
                  "final_train_return": float(np.mean(np.asarray(metrics["train_return"])[..., -1])),
                  "ratio_throughput": sps / ref[ref_key]["env_steps_per_s"],
                  "ratio_compile": compile_s / ref[ref_key]["compile_s"]}
    print(f"  ppo cartpole {seeds} seed(s): {sps:,.0f} steps/s, compile {compile_s:.1f}s",
          flush=True)
  return out


# (algo, env, seed counts, settings, quick settings): the throughput rows.
THROUGHPUT = (
    ("dqn", "gymnax/CartPole-v1", (1, 16), {"total_steps": 500_000},
     {"total_steps": 50_000}),
    ("q_learning", "tabular/frozen_lake", (1, 1024), {"total_steps": 1_000_000},
     {"total_steps": 100_000}),
)


def throughput(reps: int, quick: bool) -> list[dict]:
  """Env steps/s of each THROUGHPUT program, compiled apart, median of `reps` runs
  after a warm-up run whose metrics give the step count (the 1,024-seed Q-learning
  rows run 1/8 of the steps per seed)."""
  rows = []
  for algo, env, seed_counts, settings, quick_settings in THROUGHPUT:
    for seeds in seed_counts:
      st = {**MINIMAL_EVAL, **(quick_settings if quick else settings)}
      if seeds > 64:
        st["total_steps"] = max(st["total_steps"] // 8, 10_000)
      compiled, args, _, compile_s = _compiled(algo, env, seeds, st)
      _, metrics = compiled(*args)   # the warm-up run, read for its step count
      steps = int(np.max(np.asarray(metrics["step"]))) * seeds
      t = common.timeit(lambda: compiled(*args), reps=reps, warmup=0)
      row = {"algo": algo, "env": env, "seeds": seeds,
             "steps per seed": steps // seeds, "compile s": compile_s,
             "run s (median)": t["median_s"], "env steps/s": steps / t["median_s"],
             "spread s": f"{t['min_s']:.2f}-{t['max_s']:.2f} ({t['reps']} reps)"}
      pjr = same_day("compiled_program", seeds, algo)
      if pjr:   # its steps/s at its own budget (steady state; --quick runs fewer)
        row["PureJaxRL same day steps/s"] = pjr["env_steps_per_s"]
        row["ratio"] = f"{row['env steps/s'] / pjr['env_steps_per_s']:.2f}x"
      rows.append(row)
      print(f"  {algo} {env} {seeds} seed(s): {steps / t['median_s']:,.0f} steps/s, "
            f"compile {compile_s:.1f}s", flush=True)
  return rows


def ppo_cartpole_repeated(reps: int, total_steps=None, seeds_list=(1, 16)) -> dict:
  """PPO on CartPole with PureJaxRL's ppo.py settings, as `repeated_call` times it."""
  return repeated_call("ppo", PUREJAXRL_SETTINGS, reps, total_steps, seeds_list)


def repeated_call(algo: str, settings: dict, reps: int, total_steps=None,
                  seeds_list=(1, 16), env_name: str = "gymnax/CartPole-v1",
                  variants=("evaluation_minimal", "as_called")) -> dict:
  """`jaxrl.train` as a user calls it, repeated: per seed count, the first call
  (trace, compile, run) and the median of `reps` calls with new seeds, with
  training's evaluation minimal and as called (`variants`, either or both).
  Evaluation is reported on its own where both ran: the env steps it stepped and
  its seconds (the difference of the two medians)."""
  unknown = set(variants) - {"evaluation_minimal", "as_called"}
  if unknown or not variants:
    raise ValueError(f"variants must be a non-empty subset of ('evaluation_minimal', "
                     f"'as_called'), got {variants!r}")
  out = {"algo": algo, "settings": dict(settings),
         "persistent_cache_dir": jax.config.jax_compilation_cache_dir or None}
  env, params = envs.make(env_name)
  horizon = envs.episode_limit(env, params)
  for seeds in seeds_list:
    rows = {}
    for variant, extra in (("evaluation_minimal", MINIMAL_EVAL), ("as_called", {})):
      if variant not in variants:
        continue
      st = {**settings, **extra}
      if total_steps:
        st["total_steps"] = total_steps
      call = lambda i: jaxrl.train(algo, env_name, seed=1000 * i, num_seeds=seeds, **st)
      traces = compiled.traces("train")
      t0 = time.perf_counter()
      first = call(0)
      first_s = time.perf_counter() - t0
      traces_first = compiled.traces("train") - traces
      times = [common.seconds(lambda: call(i).state) for i in range(1, reps + 1)]
      steps = int(np.max(first.metrics["step"])) * seeds
      median = float(np.median(times))
      c = first.config
      rows[variant] = {
          "seeds": seeds, "first_call_s": first_s, "median_s": median,
          "min_s": min(times), "max_s": max(times), "reps": reps,
          "traces_first_call": traces_first,
          "traces_repeated_calls": compiled.traces("train") - traces - traces_first,
          "train_env_steps": steps, "train_env_steps_per_s": steps / median,
          "eval_points": c.num_evals, "eval_episodes": c.eval_episodes,
          # At most: the evaluation loop steps all its episodes until the last one
          # ends or the env's limit. Not in train_env_steps.
          "eval_env_steps_at_most": c.num_evals * c.eval_episodes * horizon * seeds,
          "final_train_return": float(np.mean(first.metrics["train_return"][..., -1])),
          "final_eval_return": float(np.mean(first.metrics["eval_return"][..., -1]))}
      print(f"  {algo} {env_name} repeated call, {seeds} seed(s), {variant}: "
            f"{rows[variant]['train_env_steps_per_s']:,.0f} train steps/s, first call "
            f"{first_s:.1f} s, {rows[variant]['traces_repeated_calls']} traces after "
            "the first", flush=True)
    if len(rows) == 2:
      m, a = rows["evaluation_minimal"], rows["as_called"]
      rows["evaluation"] = {"env_steps_at_most": a["eval_env_steps_at_most"]
                                                 - m["eval_env_steps_at_most"],
                            "seconds": a["median_s"] - m["median_s"]}
    out[f"seeds_{seeds}"] = rows
  return out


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
  import gymnax
  from jaxrl.deep import common as dcommon, policy as pol, ppo, rollout as ro
  # Both loops run inside a loop of one trip, as Program.train runs a one-chunk
  # program: at the top of a program XLA:CPU spreads small kernels over its threads.
  from jaxrl.deep._xla import one_trip
  env, params = envs.make(env_name)
  config = ppo.Config(**PUREJAXRL_SETTINGS)
  hp = ppo.HParams()
  ac = ro.make_actor_critic(env, params, config)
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

  def rollout_inputs(key):
    return dcommon.init_actor_critic(ac, dcommon.optimizer(hp, step=False, eps=1e-5), key, hp)

  def rollouts(state):
    def one(state, _):
      carry, traj = dcommon.rollout(ac, state, config.num_steps)
      adv, target = dcommon.advantages(ac, state.params, traj, hp)
      return state._replace(obs=carry.obs, env_state=carry.env_state, key=carry.key), (
          adv.sum() + target.sum())
    return one_trip(lambda s: jax.lax.scan(one, s, None, updates), state)[1]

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

  out = {"what": ppo_gradient_floor.__doc__.split("\n\n")[0], "updates": updates,
         "minibatch_steps_per_update": steps, "minibatch_size": mb}
  for seeds in seeds_list:
    per_update = _timed(sgd_inputs, sgd_steps, seeds, reps) / updates
    row = {"seeds": seeds, "ms_per_update": 1e3 * per_update, "reps": reps,
           "rollout_ms_per_update": (1e3 * _timed(rollout_inputs, rollouts, seeds, reps)
                                     / updates),
           "bare_rollout_ms_per_update": (
               1e3 * _timed(bare_inputs, bare_rollouts, seeds, reps) / updates),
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
  from jaxrl.deep import dqn, networks as nets
  from jaxrl.deep._xla import one_trip
  env, params = envs.make(env_name)
  config, hp = dqn.Config(), dqn.HParams()
  net = nets.QNetwork(env.action_space(params).n, tuple(config.hidden), config.activation)
  setup = dqn.Setup(config, net, None, params)
  obs_shape = (config.batch_size,) + env.observation_space(params).shape
  n_actions = env.action_space(params).n

  def inputs(key):
    k_net, k_obs, k_next, k_act, k_r = jax.random.split(key, 5)
    obs = jax.random.normal(k_obs, obs_shape)
    batch = dqn.Transition(obs, jax.random.randint(k_act, obs_shape[:1], 0, n_actions),
                           jax.random.normal(k_r, obs_shape[:1]),
                           jax.random.normal(k_next, obs_shape), obs[:, 0] > 1.5)
    p = net.init(k_net, obs)
    return p, p, batch

  def sgd_steps(args):
    p, target, batch = args

    def sgd(q, _):
      g = jax.grad(dqn.q_loss, argnums=1)(setup, q, target, batch, hp)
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


def dqn_floor_report(f: dict) -> str:
  rows = [{"seeds": v["seeds"], f"SGD step alone (batch {f['batch_size']}), us":
           v["us_per_step"], "as env steps/s": v["env_steps_per_s_if_nothing_else"],
           "PureJaxRL same day, env steps/s": v.get("purejaxrl_env_steps_per_s",
                                                   "not run"),
           "ratio bound": (f"{v['ratio_bound']:.2f}x" if "ratio_bound" in v else "")}
          for k, v in sorted(f.items()) if k.startswith("seeds_")]
  return common.table(rows, list(rows[0]))


def floor_report(f: dict) -> str:
  rows = [{"seeds": v["seeds"],
           f"{f['minibatch_steps_per_update']} SGD steps alone, ms/update": v["ms_per_update"],
           "as env steps/s": v["env_steps_per_s_if_nothing_else"],
           "jaxrl rollout + GAE alone, ms/update": v["rollout_ms_per_update"],
           "bare rollout alone, ms/update": v.get("bare_rollout_ms_per_update", ""),
           "PureJaxRL same day, ms/update": v.get("purejaxrl_ms_per_update", "not run"),
           "ratio bound": (f"{v['ratio_bound']:.2f}x" if "ratio_bound" in v else ""),
           "bound with the bare rollout": (f"{v['ratio_bound_with_rollout']:.2f}x"
                                           if "ratio_bound_with_rollout" in v else "")}
          for k, v in sorted(f.items()) if k.startswith("seeds_")]
  return common.table(rows, list(rows[0]))


def brax_time_to_950(num_envs_list, total_steps: int) -> list[dict]:
  rows = []
  for n in num_envs_list:
    settings = {"total_steps": total_steps if n else total_steps // 2, "num_evals": 20}
    if n is not None:  # many envs: shorter rollouts keep the number of updates up
      settings.update(num_envs=n, num_steps=8)
    t0 = time.perf_counter()
    compiled, args, config, compile_s = _compiled("ppo", "brax/inverted_pendulum", 1,
                                                  settings)
    t1 = time.perf_counter()
    _, metrics = jax.block_until_ready(compiled(*args))
    run_s = time.perf_counter() - t1
    step, ret = np.asarray(metrics["step"]), np.asarray(metrics["eval_return"])
    hit = np.nonzero(ret >= 950)[0]
    # The program is one scan, so the time to a curve point is interpolated at the
    # measured (constant) throughput: compile + run_s * step / total.
    to_950 = compile_s + run_s * step[hit[0]] / step[-1] if hit.size else None
    rows.append({"num_envs": config.num_envs, "num_steps": config.num_steps,
                 "compile_s": compile_s, "run_s": run_s,
                 "env_steps_per_s": step[-1] / run_s,
                 "steps_to_950": int(step[hit[0]]) if hit.size else None,
                 "seconds_to_950": to_950, "final_eval_return": float(ret[-1]),
                 "curve": {"step": step.tolist(), "eval_return": ret.tolist()},
                 "total_s": time.perf_counter() - t0})
    print(f"  ppo inverted_pendulum N={config.num_envs}: to 950 in "
          f"{to_950 if to_950 is None else round(to_950, 1)} s", flush=True)
  return rows


# (algo, budget target in env steps): the Pendulum targets, each with its
# documented defaults (jaxrl.deep.sac / td3 defaults("gymnax/Pendulum-v1")).
OFFPOLICY_PENDULUM = (("sac", 20_000), ("td3", 30_000))
PENDULUM_THRESHOLD = -200.0


def offpolicy_pendulum(seeds: int) -> list[dict]:
  """SAC and TD3 on gymnax/Pendulum-v1 with their defaults, `seeds` seeds in one
  vmapped program: each seed's final evaluation (`evaluate(10)`, the deterministic
  policy), the first curve point at >= -200, and wall time with compile."""
  rows = []
  for algo, target_steps in OFFPOLICY_PENDULUM:
    compiled.clear()
    t0 = time.perf_counter()
    res = jaxrl.train(algo, "gymnax/Pendulum-v1", seed=0, num_seeds=seeds)
    wall = time.perf_counter() - t0
    final = np.ravel(res.evaluate(10))
    steps = np.atleast_2d(res.metrics["step"])
    ret = np.atleast_2d(res.metrics["eval_return"])
    first = [int(st[np.argmax(r >= PENDULUM_THRESHOLD)]) if (r >= PENDULUM_THRESHOLD).any()
             else None for st, r in zip(steps, ret)]
    ok = sum(f >= PENDULUM_THRESHOLD for f in final)
    rows.append({"algo": algo, "seeds": seeds, "total_steps": int(steps[0, -1]),
                 "final evaluate(10) per seed": [round(float(f), 1) for f in final],
                 "seeds >= -200 at the end": f"{ok}/{seeds}",
                 "first point >= -200 (steps)": first,
                 "target": f">= -200 within {target_steps:,} steps, 5 of 5 seeds",
                 "wall s (compile included)": round(wall, 1)})
    print(f"  {algo} on Pendulum-v1: finals {rows[-1]['final evaluate(10) per seed']} "
          f"({wall:.0f} s)", flush=True)
  return rows


def offpolicy_table(rows: list[dict]) -> str:
  return "\n".join(["### SAC and TD3 on gymnax/Pendulum-v1, documented defaults, seeds "
                    "vmapped in one program (final: `evaluate(10)`, deterministic policy)",
                    common.table(rows, list(rows[0]))])


def curves(quick: bool) -> dict:
  runs = {"gymnax/CartPole-v1": ["ppo", "a2c", "reinforce", "dqn"],
          "brax/inverted_pendulum": ["ppo", "a2c", "reinforce"]}
  if quick:  # every Brax compile costs 20-50 s here
    runs = {"gymnax/CartPole-v1": ["ppo", "dqn"]}
  # Brax: every learner with its documented Brax defaults and budget (None).
  budgets = {"gymnax/CartPole-v1": {"ppo": 500_000, "a2c": 500_000, "reinforce": 500_000,
                                    "dqn": 500_000},
             "brax/inverted_pendulum": {"ppo": 400_000, "a2c": None, "reinforce": None}}
  out = {}
  for env_name, algos in runs.items():
    for algo in algos:
      steps = budgets[env_name][algo]
      steps = steps // (8 if quick else 1) if steps else None
      t0 = time.perf_counter()
      res = jaxrl.train(algo, env_name, seed=0, total_steps=steps)
      out[f"{env_name}:{algo}"] = {"step": res.metrics["step"].tolist(),
                                   "eval_return": res.metrics["eval_return"].tolist(),
                                   "seconds": time.perf_counter() - t0}
      print(f"  {algo} on {env_name}: final eval {res.metrics['eval_return'][-1]:.1f} "
            f"({out[f'{env_name}:{algo}']['seconds']:.0f} s)", flush=True)
  return out


def plot_curves(data: dict, path: str) -> str:
  env_names = sorted({k.split(":")[0] for k in data})
  fig, axes = common.pyplot().subplots(1, len(env_names), figsize=(5 * len(env_names), 3.6))
  for ax, env_name in zip(np.atleast_1d(axes), env_names):
    for key, c in data.items():
      if key.startswith(env_name + ":"):
        ax.plot(c["step"], c["eval_return"], "o-", ms=3, label=key.split(":")[1])
    ax.set_title(env_name, fontsize=9)
    ax.set_xlabel("env steps")
    ax.set_ylabel("evaluation return")
    ax.legend(fontsize=7)
  return common.save_plot(fig, path)


def run(quick: bool = False, out: str = ".") -> dict:
  res = {"ppo_cartpole": ppo_cartpole(2 if quick else 3, 131_072 if quick else None,
                                      32_768 if quick else None)}
  # --quick: one seed, a short run (the 16-seed first call alone is ~1 min here).
  res["ppo_cartpole_repeated"] = ppo_cartpole_repeated(
      2 if quick else 3, 32_768 if quick else None, (1,) if quick else (1, 16))
  res["ppo_gradient_floor"] = ppo_gradient_floor(2 if quick else 3,
                                                 (1,) if quick else (1, 16))
  # One Brax PPO compile costs ~50 s here: full mode only.
  res["brax_ppo"] = [] if quick else brax_time_to_950([None, 2048], 2_000_000)
  res["throughput"] = throughput(2 if quick else 3, quick)
  # 1 seed only: 16 seeds of DQN take ~150 s per call here (the compiled-program
  # row above has them), and this view's two variants x 4 calls would add ~20 min.
  res["dqn_cartpole_repeated"] = repeated_call(
      "dqn", {"total_steps": 500_000}, 2 if quick else 3, 50_000 if quick else None, (1,))
  res["dqn_gradient_floor"] = dqn_gradient_floor(2 if quick else 3,
                                                 steps=100 if quick else 400)
  res["offpolicy_pendulum"] = offpolicy_pendulum(2 if quick else 5)
  res["curves"] = curves(quick)
  res["plot"] = plot_curves(res["curves"], os.path.join(out, "learning_curves.png"))
  return res


def report(res: dict) -> str:
  c = res["ppo_cartpole"]
  ref = c["reference"]
  rows = []
  for key in ("one_seed", "sixteen_seeds"):
    r = c[key]
    rows.append({"seeds": r["seeds"], "jaxrl steps/s": r["env_steps_per_s"],
                 "PureJaxRL steps/s (ref)": ref[key]["env_steps_per_s"],
                 "ratio": f"{r['ratio_throughput']:.2f}x (target >= 1.5x)",
                 "jaxrl compile s": r["compile_s"],
                 "PureJaxRL compile s (ref)": ref[key]["compile_s"],
                 "final train return": r["final_train_return"],
                 "spread s": f"{r['min_s']:.2f}-{r['max_s']:.2f} ({r['reps']} reps)"})
  for row, key in zip(rows, ("one_seed", "sixteen_seeds")):
    pjr = same_day("compiled_program", c[key]["seeds"])
    row["PureJaxRL same day steps/s"] = pjr["env_steps_per_s"] if pjr else "not run"
    row["ratio same day"] = (f"{c[key]['env_steps_per_s'] / pjr['env_steps_per_s']:.2f}x"
                             if pjr else "")
  lines = ["### PPO on gymnax/CartPole-v1, PureJaxRL settings: compiled program only "
           f"(baseline: reference figures, {ref['date']}, {ref['machine']}; same day: "
           "benchmarks/reference/purejaxrl_same_day.json)",
           common.table(rows, list(rows[0]))]
  if "ppo_cartpole_repeated" in res:
    lines += ["\n### PPO on gymnax/CartPole-v1, PureJaxRL settings: repeated user call "
              "(`jaxrl.train` as a user calls it; median of repeated calls after a "
              "first one; train steps/s counts training env steps only)",
              repeated_report(res["ppo_cartpole_repeated"])]
  if "ppo_gradient_floor" in res:
    lines += ["\n### PPO's minibatch gradient steps alone: a bound on the ratio "
              "(plain SGD on jaxrl's PPO loss and network, PureJaxRL's minibatch "
              "shapes; no rollout, GAE, shuffle, Adam or guard. PureJaxRL's whole "
              "update over this is the most any PPO with these networks gains on it "
              "here; over this plus a bare rollout of raw gymnax envs, the most any "
              "PPO that also steps the envs gains)", floor_report(res["ppo_gradient_floor"])]
  b = [{"num_envs": r["num_envs"], "compile s": r["compile_s"],
        "env steps/s": r["env_steps_per_s"], "steps to 950": r["steps_to_950"],
        "seconds to 950": r["seconds_to_950"],
        "Brax PPO s to 1000 (ref)": ref["brax_ppo_inverted_pendulum_seconds_to_1000"],
        "target": "<= 40 s"} for r in res["brax_ppo"]]
  brax = [common.table(b, list(b[0]))] if b else [
      "Skipped in --quick mode (one Brax PPO compile alone takes ~50 s here); run the "
      "full mode for this figure."]
  if res.get("throughput"):
    cols = list(dict.fromkeys(k for r in res["throughput"] for k in r))
    lines += ["\n### DQN and tabular Q-learning throughput: compiled program only "
              "(env steps/s summed over seeds; DQN against PureJaxRL's dqn.py, same "
              "day: benchmarks/reference/purejaxrl_dqn_same_day.json)",
              common.table(res["throughput"], cols)]
  if "dqn_cartpole_repeated" in res:
    lines += ["\n### DQN on gymnax/CartPole-v1, PureJaxRL's dqn.py settings (jaxrl's "
              "defaults): repeated user call", repeated_report(res["dqn_cartpole_repeated"])]
  if "dqn_gradient_floor" in res:
    lines += ["\n### DQN's gradient steps alone: a bound on the ratio (plain SGD on "
              "jaxrl's DQN loss and network, PureJaxRL's batch; no acting, env step, "
              "replay, Adam or guard; one step per vectorised step of the envs)",
              dqn_floor_report(res["dqn_gradient_floor"])]
  if res.get("offpolicy_pendulum"):
    lines += ["", offpolicy_table(res["offpolicy_pendulum"])]
  lines += ["\n### PPO on brax/inverted_pendulum (generalized): wall time to eval return "
            "950, compile included (interpolated along the one-program run)", *brax,
            "\n### Learning curves", common.table(
                [{"run": k, "final eval return": v["eval_return"][-1],
                  "steps": v["step"][-1], "seconds": v["seconds"]}
                 for k, v in res["curves"].items()],
                ["run", "final eval return", "steps", "seconds"]),
            f"\nPlot: {res['plot']}"]
  return "\n".join(lines)


def repeated_report(r: dict) -> str:
  """The repeated-user-call table: per seed count, the call with training's
  evaluation minimal, the call as made, and the evaluation's own line."""
  rows = []
  for key in sorted(k for k in r if k.startswith("seeds_")):
    v = r[key]
    seeds = next(x["seeds"] for x in v.values() if "seeds" in x)
    pjr = same_day("repeated_call", seeds, r.get("algo", "ppo"))
    for variant in ("evaluation_minimal", "as_called"):
      if variant not in v:
        continue
      x = v[variant]
      rows.append({
          "seeds": x["seeds"], "call": (f"train, evaluation {x['eval_points']} x "
                                        f"{x['eval_episodes']} episode(s)"),
          "first call s": x["first_call_s"],
          "median call s": f"{x['median_s']:.3g} ({x['min_s']:.3g}-{x['max_s']:.3g}, "
                           f"{x['reps']} reps)",
          "train env steps": x["train_env_steps"],
          "train steps/s": x["train_env_steps_per_s"],
          "eval env steps (at most)": x["eval_env_steps_at_most"],
          "traces after first": x["traces_repeated_calls"],
          "final train return": x["final_train_return"],
          "PureJaxRL same day steps/s": (pjr["env_steps_per_s"] if pjr else "not run")
          if variant == "evaluation_minimal" else "",
          "ratio": f"{x['train_env_steps_per_s'] / pjr['env_steps_per_s']:.2f}x"
                   + (" (target >= 1.5x)" if r.get("algo", "ppo") == "ppo" else "")
                   if pjr and variant == "evaluation_minimal" else ""})
    if "evaluation" in v:
      e = v["evaluation"]
      rows.append({"seeds": seeds, "call": "evaluation alone (as called - minimal)",
                   "median call s": f"{e['seconds']:.3g}",
                   "eval env steps (at most)": e["env_steps_at_most"]})
  return common.table(rows, list(rows[0]))


def main() -> None:
  common.main("learners", __doc__, run, report)


if __name__ == "__main__":
  main()
