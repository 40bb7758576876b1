"""Environment suite: wrapper overhead on Brax, and tabular Q-learning throughput.

    python -m benchmarks.envs [--quick] [--out DIR]

1. Env steps/s of the wrapped, vmapped env (EpisodeStats(AutoReset(VecEnv(
   TimeLimit(brax))))) against the raw ``lax.scan(vmap(brax_env.step))`` loop, for
   N = 64, 256, 1024, 4096 envs: brax/inverted_pendulum on all four backends, and
   brax/ant on positional and mjx at N = 64 and 256 (ant steps at ~1k/s here)
   (--quick: inverted_pendulum on spring, N = 1024). Random actions in all. Brax's
   own training wrappers (brax.envs.wrappers.training.wrap) are timed beside them
   for context. Target: overhead <= 10%.
   Writes envs_steps.png (steps/s against N).
2. Tabular Q-learning env steps/s on tabular/frozen_lake vmapped over 1,024 seeds.
3. Rendering: frames/s of envs.rendering.Renderer drawing gymnax/CartPole-v1
   states (320x240, captioned as jaxrl.policy_io.video captions them) and of writing them
   as a GIF, for 500 frames (--quick: 200). Target: 500 frames drawn and written
   in <= 5 s.
"""

from __future__ import annotations

import os
import tempfile

import jax

import envs
from benchmarks import common
from jaxrl import algorithms
from jaxrl.policy_io import video


CASES = [("inverted_pendulum", b) for b in ("generalized", "positional", "spring", "mjx")]
CASES += [("ant", "positional"), ("ant", "mjx")]
# --quick: every compile of a Brax program costs 20-50 s here, so one case.
QUICK_CASES = [("inverted_pendulum", "spring")]


def _random_action_loop(reset, step, final_obs, n, steps, action_size):
  """run(key): `steps` steps of N envs under uniform random actions in [-1, 1].

  reset(key) -> state; step(state, key, action) -> (state, scalar of the step's
  outputs); final_obs(state) -> the physics observation. The returned sum depends
  on the physics (inverted_pendulum's reward is a constant 1, and XLA would
  otherwise drop the whole simulation as dead code)."""
  def run(key):
    def body(state, k):
      a = jax.random.uniform(k, (n, action_size), minval=-1.0, maxval=1.0)
      return step(state, k, a)
    final, outs = jax.lax.scan(body, reset(key), jax.random.split(key, steps))
    return outs.sum() + final_obs(final).sum()
  return run


def _raw_loop(brax_env, n, steps, action_size):
  def step(state, _, a):
    s = jax.vmap(brax_env.step)(state, a)
    return s, s.reward.sum()
  return _random_action_loop(lambda key: jax.vmap(brax_env.reset)(jax.random.split(key, n)),
                             step, lambda s: s.obs, n, steps, action_size)


def _brax_wrapped_loop(brax_env, n, steps, action_size):
  """Brax's own training wrappers (Vmap, Episode(1000), AutoReset): the physics
  regime of ours (episodes restart), but a cached initial state per env."""
  from brax.envs.wrappers import training  # pylint: disable=import-outside-toplevel
  wenv = training.wrap(brax_env, episode_length=1000)

  def step(state, _, a):
    s = wenv.step(state, a)
    return s, s.reward.sum() + s.obs.sum()
  return _random_action_loop(lambda key: wenv.reset(jax.random.split(key, n)), step,
                             lambda s: s.obs, n, steps, action_size)


def _wrapped_loop(env, params, n, steps, action_size):
  venv = envs.EpisodeStats(envs.AutoReset(envs.VecEnv(env, n)))

  def step(state, k, a):
    out = venv.step(k, state, a, params)
    return out.state, out.reward.sum() + out.obs.sum()
  # EpisodeStats > AutoReset > TimeLimit > the brax state
  return _random_action_loop(lambda key: venv.reset(key, params)[1], step,
                             lambda s: s.inner.inner.inner.obs, n, steps, action_size)


def _repeated(compiled, key, times):
  def call():
    out = None
    for _ in range(times):
      out = compiled(key)
    return out
  return call


def brax_overhead(quick: bool) -> list[dict]:
  """One row per (env, backend, N). Each timed sample is `calls` back-to-back calls
  of a compiled scan of `steps` steps, with `calls` set from a warm-up so a sample
  lasts ~target_s; the three loops are timed in turns (A B C A B C ...)."""
  rows = []
  target_s = 1.0
  for name, backend in (QUICK_CASES if quick else CASES):
    reps = 5 if quick else 7
    sizes = (1024,) if quick else (64, 256) if name == "ant" else \
        (64, 256, 1024, 4096)
    env, params = envs.make(f"brax/{name}", backend=backend)
    brax_env = env.unwrapped.brax_env
    act = env.action_space(params).shape[0]
    for n in sizes:
      # ant steps at ~1k/s here: a shorter scan per call.
      steps = max(10 if name == "ant" else 20, (8_000 if name == "ant" else 100_000) // n)
      key = jax.random.PRNGKey(0)
      loops = {"raw": _raw_loop(brax_env, n, steps, act),
               "wrapped": _wrapped_loop(env, params, n, steps, act),
               "brax_wrappers": _brax_wrapped_loop(brax_env, n, steps, act)}
      compiled, compile_s = {}, {}
      for k, fn in loops.items():
        compiled[k], compile_s[k] = common.compile_timed(jax.jit(fn), key)
      calls = max(1, round(target_s / common.seconds(lambda: compiled["raw"](key))))
      t = common.timeit_interleaved(
          {k: _repeated(c, key, calls) for k, c in compiled.items()}, reps=reps)
      sps = {k: n * steps * calls / v["median_s"] for k, v in t.items()}
      rows.append({"env": name, "backend": backend, "num_envs": n, "steps": steps,
                   "calls": calls, "reps": reps, "raw_steps_per_s": sps["raw"],
                   "wrapped_steps_per_s": sps["wrapped"],
                   "brax_wrappers_steps_per_s": sps["brax_wrappers"],
                   "overhead": sps["raw"] / sps["wrapped"] - 1.0,
                   "vs_brax_wrappers": sps["brax_wrappers"] / sps["wrapped"] - 1.0,
                   "compile_s": compile_s,
                   "raw_spread_s": [t["raw"]["min_s"], t["raw"]["max_s"]],
                   "wrapped_spread_s": [t["wrapped"]["min_s"], t["wrapped"]["max_s"]]})
      print(f"  {name}/{backend} N={n}: raw {sps['raw']:,.0f}/s wrapped "
            f"{sps['wrapped']:,.0f}/s brax wrappers {sps['brax_wrappers']:,.0f}/s "
            f"overhead {rows[-1]['overhead']:+.1%} (calls {calls} x {steps} steps)",
            flush=True)
  return rows


def q_learning_throughput(num_seeds: int, total_steps: int) -> dict:
  spec = algorithms.ALGORITHMS["q_learning"]
  env, params = envs.make("tabular/frozen_lake")
  config, hparams = algorithms.split_settings(spec, {"total_steps": total_steps,
                                                    "num_envs": 1, "num_evals": 4,
                                                    "eval_episodes": 10})
  fn = jax.jit(jax.vmap(spec.make_train(config, env, params), in_axes=(0, None)))
  keys = jax.random.split(jax.random.PRNGKey(0), num_seeds)
  hp = algorithms.as_leaves(hparams)
  compiled, compile_s = common.compile_timed(fn, keys, hp)
  t = common.timeit(lambda: compiled(keys, hp), reps=3)
  steps = num_seeds * config.num_evals * -(-config.total_steps // config.num_evals)
  return {"num_seeds": num_seeds, "steps_per_seed": steps // num_seeds,
          "compile_s": compile_s, **t, "env_steps_per_s": steps / t["median_s"]}


def render_speed(frames: int, reps: int) -> dict:
  """Seconds to draw `frames` CartPole states (a pole balanced by a PD rule, so
  every frame differs) and to write them as a GIF; draw and write timed in turns."""
  env, params = envs.make("gymnax/CartPole-v1")
  step = jax.jit(lambda k, s, u: env.step(k, s, u, params))
  obs, s = env.reset(jax.random.PRNGKey(0), params)
  states = []
  for t in range(frames):
    states.append(jax.device_get(s))
    out = step(jax.random.PRNGKey(t), s, int(obs[2] + 0.5 * obs[3] > 0))
    obs, s = out.obs, out.state

  def draw():
    r = envs.rendering.Renderer(env, params)
    try:
      return [r(x, text=f"ppo on gymnax/CartPole-v1  episode 1  step {t}  return {t}")
              for t, x in enumerate(states)]
    finally:
      r.close()

  drawn = draw()   # warm-up (matplotlib's fonts) and the GIF's frames
  with tempfile.TemporaryDirectory() as tmp:
    path = os.path.join(tmp, "cartpole.gif")
    t = common.timeit_interleaved(
        {"draw": lambda: len(draw()),
         "gif": lambda: os.path.getsize(video.write_video(drawn, path, 30.0))},
        reps=reps, warmup=0)
  total = t["draw"]["median_s"] + t["gif"]["median_s"]
  return {"env": "gymnax/CartPole-v1", "frames": frames, "width": 320, "height": 240,
          "reps": reps, "draw_s": t["draw"]["median_s"], "gif_s": t["gif"]["median_s"],
          "draw_frames_per_s": frames / t["draw"]["median_s"],
          "gif_frames_per_s": frames / t["gif"]["median_s"],
          "frames_per_s": frames / total, "s_per_500_frames": 500 * total / frames,
          "cores": {k: v["cores"] for k, v in t.items()}}


def plot(rows: list[dict], path: str) -> str:
  fig, ax = common.pyplot().subplots(figsize=(7, 4.5))
  for name, backend in CASES:
    sel = [r for r in rows if r["env"] == name and r["backend"] == backend]
    if not sel:
      continue
    ns = [r["num_envs"] for r in sel]
    line, = ax.plot(ns, [r["wrapped_steps_per_s"] for r in sel], "o-",
                    label=f"{name}/{backend} wrapped")
    ax.plot(ns, [r["raw_steps_per_s"] for r in sel], "x--", color=line.get_color(),
            alpha=0.6, label=f"{name}/{backend} raw")
    if "brax_wrappers_steps_per_s" in sel[0]:
      ax.plot(ns, [r["brax_wrappers_steps_per_s"] for r in sel], "+:",
              color=line.get_color(), alpha=0.6, label=f"{name}/{backend} brax wrappers")
  ax.set_xscale("log", base=2)
  ax.set_yscale("log")
  ax.set_xlabel("number of envs N")
  ax.set_ylabel("env steps / s")
  ax.set_title("Brax stepping: ours (solid), raw lax.scan(vmap(step)) (dashed), "
               "Brax's training wrappers (dotted)",
               fontsize=9)
  ax.legend(fontsize=6, ncol=2)
  return common.save_plot(fig, path)


def run(quick: bool = False, out: str = ".") -> dict:
  rows = brax_overhead(quick)
  return {"brax": rows, "plot": plot(rows, os.path.join(out, "envs_steps.png")),
          "q_learning": q_learning_throughput(1024, 1_000 if quick else 10_000),
          "render": render_speed(200 if quick else 500, 1 if quick else 3)}


def report(res: dict) -> str:
  lines = ["### Wrapper overhead on Brax (random actions; median of `reps` samples, "
           "each `calls` calls of a `steps`-step scan, the loops timed in turns)",
           "overhead = raw / wrapped - 1 (the target); `vs brax wrappers` = Brax's "
           "own training wrappers (Vmap, Episode, AutoReset with a cached first "
           "state) / ours - 1. The raw loop never resets, so its episodes run on "
           "past their end (a fallen pendulum) and its physics can cost more or "
           "less than in a wrapped loop; Brax's wrappers share our physics regime."]
  lines.append(common.table(
      [{**r, "overhead": f"{r['overhead']:+.1%}", "target": "<= +10%",
        "vs brax wrappers": f"{r.get('vs_brax_wrappers', float('nan')):+.1%}",
        "spread s (raw; wrapped)": "{:.3f}-{:.3f}; {:.3f}-{:.3f}".format(
            *r["raw_spread_s"], *r["wrapped_spread_s"])} for r in res["brax"]],
      ["env", "backend", "num_envs", "raw_steps_per_s", "wrapped_steps_per_s",
       "brax_wrappers_steps_per_s", "overhead", "target", "vs brax wrappers",
       "steps", "calls", "reps", "spread s (raw; wrapped)"]))
  q = res["q_learning"]
  lines += [f"\n### Tabular Q-learning on tabular/frozen_lake, {q['num_seeds']} seeds "
            f"vmapped ({q['steps_per_seed']:,} steps each, median of {q['reps']})",
            common.table([{"env steps/s": q["env_steps_per_s"], "compile s": q["compile_s"],
                           "run s": q["median_s"]}], ["env steps/s", "compile s", "run s"])]
  r = res.get("render")
  if r:
    lines += [f"\n### Rendering {r['env']}: {r['frames']} frames {r['width']}x"
              f"{r['height']} drawn, then written as a GIF (median of {r['reps']})",
              common.table([{**r, "target": "<= 5 s"}],
                           ["frames_per_s", "s_per_500_frames", "target", "draw_s",
                            "gif_s", "draw_frames_per_s", "gif_frames_per_s"])]
  lines.append(f"\nPlot: {res['plot']}")
  return "\n".join(lines)


def main() -> None:
  common.main("envs", __doc__, run, report)


if __name__ == "__main__":
  main()
