"""Robots suite (issues 11, 16): jaxrl's PPO and SAC against Brax's own trainers, robot by robot.

    python -m benchmarks.robots --quick [--out DIR]      # inverted_pendulum, capped
    python -m benchmarks.robots --only-rung hopper --out DIR   # one rung alone
    python -m benchmarks.robots [--rungs a,b] [--seeds N] --out DIR   # full ladder
    python -m benchmarks.robots --algo sac --only-rung hopper --out DIR   # SAC rung
    JAXRL_ROBOTS_RUNGS=hopper python -m benchmarks --only robots --out DIR

Each rung is a Brax env on one backend with a return threshold (RUNGS). Both
trainers run in this process on the same env, alternating seed by seed:
- jaxrl: PPO with its documented defaults (`jaxrl.deep.ppo.defaults`, the settings
  `jaxrl.train("ppo", "brax/<env>", env_kwargs={"backend": B}, seed=s)` uses), run
  as its `Program`: init, then `num_evals` jitted chunks (the steps `jaxrl.train`
  runs under one scan), the wall time taken after every chunk.
- Brax: `brax.training.agents.ppo.train.train` on `brax.envs.get_environment(env,
  backend=B)` with Brax's published hyperparameters (BRAX_PPO, each with its
  source), the wall time taken at every `progress_fn` call.
Times run from the start of each call, compile included. Per rung: seconds to the
first evaluation >= threshold, the ratio jaxrl / Brax, final returns, steps/s,
robots_<env>.png (return against wall seconds) and robots_<env>.json, rewritten
after every run so a ladder split across sessions keeps what finished;
robots.json (and robots_report.md) gathers every rung file of the same mode found in
--out, SAC's and PPO's; --report-only rebuilds them without running anything.
Every rung also measures its zero-action baseline (the return of doing nothing,
`zero_action_return`) before the trainers run; the report flags a threshold that
this baseline already reaches. --baselines adds it to rung files written without it.
--algo sac races jaxrl's SAC (`jaxrl.deep.sac.defaults`) against
`brax.training.agents.sac.train` on SAC_RUNGS with BRAX_SAC; its files are
robots_sac_<env>.json and it also reports gradient steps per second and each
trainer's update-to-data ratio (gradient steps per env step).
Rungs whose published Brax budget takes hours here (RUNGS: cap_s, brax_seeds,
brax_evals) stop each run at its first curve point past a wall cap and run Brax on
fewer seeds than jaxrl. --quick: inverted_pendulum only, one seed, each trainer
stopped at its first curve point past QUICK_CAP_S seconds (about 7 minutes in
all). --smoke: tiny budgets that only check the plumbing (figures meaningless).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import sys
import time
import warnings
from typing import NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np

import envs
from benchmarks import common
from envs import checks, registry
from jaxrl import algorithms
from jaxrl.evaluation import evaluate_policy


class Rung(NamedTuple):
  """One rung of the ladder: a backend, a return threshold, seeds per trainer.

  cap_s: wall seconds after which each run stops at its next curve point (None:
  the whole budget), for rungs whose published Brax budget takes hours here.
  brax_seeds: Brax's seeds when fewer than jaxrl's (its runs are the long ones).
  brax_evals: Brax's num_evals when its published count leaves too few curve points
  inside cap_s (training is unchanged: Brax only evaluates more often).
  brax_alt: (label, overrides of the published set) for a second Brax run per
  Brax seed, trainer "brax_alt", where another set is known to be faster here; the
  rung's "fastest Brax" ratio takes the faster of the two."""
  backend: str
  threshold: float
  seeds: int = 3
  cap_s: Optional[float] = None
  brax_seeds: Optional[int] = None
  brax_evals: Optional[int] = None
  brax_alt: Optional[tuple] = None


# Thresholds: inverted_pendulum's 950 is the learners suite's; inverted_double
# pendulum's 9000 is ~96% of its ~9340 maximum; the locomotion ones are first
# guesses, each above its zero-action return (which every rung now measures).
# reacher: -60, not the notebook's plot's -5, which neither trainer nears on two
# cores: Brax's own run (notebook set, spring, one seed, 2026-12-13,
# results/example/robots-ladder/brax_reacher_probe.json) climbed -705 -> -57 at
# 879 s and -50.5 at 930 s; jaxrl's (ppo_brax_reacher_5.toml) plateaued at -25..-50. Spring is chosen
# for speed where Brax accepts it (envs.registry.brax_backends: every rung takes all
# four backends in brax 0.14.2). ant is on spring too: raw random-action stepping
# of 2,048 envs measured 14.0k steps/s on spring against 9.4k on mjx (1,024 envs:
# 7.9k spring, 6.2k mjx, 4.4k positional; 2026-12-13). inverted_pendulum stays on
# generalized, the registry's default: on spring (3x faster stepping) neither
# trainer reached 950 in its first 120 s (measured 2026-12-13: jaxrl 599 after its
# 1M default steps, Brax 103 after 1.6M), the spring joints change the task.
# hopper is on positional: on spring PPO stalled at 380-490 after 1.57M steps in
# every config of benchmarks/tuning/ppo_brax_hopper.toml, on positional one trial
# passed 1000 by 0.79M (2026-12-13). reacher's cap lets Brax pass -60 (879 s).
# Caps: Brax's published budgets (20M-60M steps) take 20 min to hours per run here
# (2.6k steps/s on halfcheetah), so those rungs stop each run at a wall cap, run
# Brax on one seed, and evaluate Brax more often (same training) so that its curve
# has points inside the cap. inverted_double_pendulum's cap lets Brax pass its 9000
# (585 s on 2026-12-13) and stops its oscillating tail (1,330 s whole).
# inverted_pendulum: the issue measured Brax's notebook set with 256 envs instead of
# 2,048 faster to 950 (93 s against 140 s), so Brax runs both and the faster counts
# (2026-12-13: 109 s with 256 envs, 102 s with the notebook's); each run stops at
# its first point past 150 s (the rest is Brax's plateau).
RUNGS = {
    "inverted_pendulum": Rung("generalized", 950.0, cap_s=150.0,
                              brax_alt=("num_envs=256", {"num_envs": 256})),
    "inverted_double_pendulum": Rung("spring", 9000.0, cap_s=720.0, brax_seeds=1),
    "reacher": Rung("spring", -60.0, cap_s=900.0, brax_seeds=1, brax_evals=100),
    # hopper: 1500, not the 1000 of its 2026-12-13 rung, which is below the
    # zero-action return (1012): read from that rung's curves, 1500 took jaxrl 325 s
    # (2 of 3 seeds) while Brax never reached it by 631 s.
    "hopper": Rung("positional", 1500.0, cap_s=600.0, brax_seeds=1, brax_evals=120),
    "halfcheetah": Rung("spring", 2000.0, cap_s=600.0, brax_seeds=1, brax_evals=100),
    "ant": Rung("spring", 2000.0, cap_s=600.0, brax_seeds=1, brax_evals=100),
}

# Brax's published PPO hyperparameters. NOTEBOOK is notebooks/training.ipynb of
# github.com/google/brax at 5294163 (2026-01-14, the newest stored); its `seed`
# (kept in the source string) is replaced by the run's seed 0, 1, ... Keys Brax
# does not list keep train()'s defaults (num_eval_envs=128, deterministic_eval=False,
# clipping_epsilon=0.3, gae_lambda=0.95, max_grad_norm=None, policy/value MLPs
# 4x32 / 5x256 swish).
NOTEBOOK = "google/brax notebooks/training.ipynb @ 5294163 (2026-01-14)"
_PENDULUM = dict(num_evals=20, reward_scaling=10, episode_length=1000,
                 normalize_observations=True, action_repeat=1, unroll_length=5,
                 num_minibatches=32, num_updates_per_batch=4, discounting=0.97,
                 learning_rate=3e-4, entropy_cost=1e-2, num_envs=2048, batch_size=1024)
BRAX_PPO = {
    "inverted_pendulum": (NOTEBOOK + ", notebook seed=1",
                          dict(num_timesteps=2_000_000, **_PENDULUM)),
    "inverted_double_pendulum": (NOTEBOOK + ", notebook seed=1",
                                 dict(num_timesteps=20_000_000, **_PENDULUM)),
    "reacher": (NOTEBOOK + ", notebook seed=1", dict(
        num_timesteps=50_000_000, num_evals=20, reward_scaling=5, episode_length=1000,
        normalize_observations=True, action_repeat=4, unroll_length=50,
        num_minibatches=32, num_updates_per_batch=8, discounting=0.95,
        learning_rate=3e-4, entropy_cost=1e-3, num_envs=2048, batch_size=256,
        max_devices_per_host=8)),  # Brax's EpisodeWrapper counts the 4 repeats:
    # 250 decisions, the reward summed over 1000 physics steps like jaxrl's episode.
    # The notebook trains hopper with SAC since 2022-06-17; its last PPO set is
    # this, from the same notebook at 9d6b7ce (2022-06-08, Brax v1's hopper).
    "hopper": ("google/brax notebooks/training.ipynb @ 9d6b7ce (2022-06-08, last "
               "PPO set; SAC since), notebook seed=0", dict(
                   num_timesteps=60_000_000, num_evals=20, reward_scaling=10,
                   episode_length=1000, normalize_observations=True, action_repeat=1,
                   unroll_length=20, num_minibatches=16, num_updates_per_batch=4,
                   discounting=0.99, learning_rate=3e-4, entropy_cost=1e-2,
                   num_envs=2048, batch_size=1024)),
    "halfcheetah": (NOTEBOOK + ", notebook seed=3", dict(
        num_timesteps=50_000_000, num_evals=20, reward_scaling=1, episode_length=1000,
        normalize_observations=True, action_repeat=1, unroll_length=20,
        num_minibatches=32, num_updates_per_batch=8, discounting=0.95,
        learning_rate=3e-4, entropy_cost=1e-3, num_envs=2048, batch_size=512)),
    # The notebook's set for ant (its backend picker defaults to positional).
    "ant": (NOTEBOOK + ", notebook seed=1", dict(
        num_timesteps=50_000_000, num_evals=10, reward_scaling=10, episode_length=1000,
        normalize_observations=True, action_repeat=1, unroll_length=5,
        num_minibatches=32, num_updates_per_batch=4, discounting=0.97,
        learning_rate=3e-4, entropy_cost=1e-2, num_envs=4096, batch_size=2048)),
}

# SAC rungs (issue 16). Brax's notebook publishes SAC sets for two envs only, hopper
# and walker2d (every other env there trains with PPO). Their update-to-data ratios
# (hopper: 64 gradient steps of batch 512 per 128-env step) make one curve point of
# the published num_evals=20 take ~170k gradient steps, tens of minutes here, so
# Brax evaluates more often (same training) and each run stops at a wall cap.
# Thresholds: halfcheetah's is the PPO rung's. hopper's is 1500, not the PPO rung's
# 1000: on positional the zero-action policy scores 1012 (8 episodes, 2026-12-19;
# every rung now measures this baseline), so 1000 is reached by standing still and
# its times measured when an evaluation happened to act near zero (2026-12-14: Brax
# 428 s, jaxrl 362-490 s; several tuning seeds scored ~1080 right after the random
# warm-up). 1500 asks for ~0.5 forward velocity over a whole 1000-step episode on top
# of the alive bonus: a hopper that hops. Brax's SAC had not reached it when its
# 600 s cap stopped it (987 at 643 s, 2026-12-14), nor at its 900 s cap on
# 2026-12-19 (513 at 956 s, 140k steps, on a host that ran it at half 12-14's
# rate), so hopper's cap is 1800 s: a Brax run that still has not reached 1500 then
# shows the half-time target for any jaxrl median up to 900 s.
SAC_RUNGS = {
    "hopper": Rung("positional", 1500.0, cap_s=1800.0, brax_seeds=1, brax_evals=300),
    "halfcheetah": Rung("spring", 2000.0, cap_s=600.0, brax_seeds=1, brax_evals=200),
}
_BRAX_SAC_HOPPER = dict(
    num_timesteps=6_553_600, num_evals=20, reward_scaling=30, episode_length=1000,
    normalize_observations=True, action_repeat=1, discounting=0.997,
    learning_rate=6e-4, num_envs=128, batch_size=512, grad_updates_per_step=64,
    max_devices_per_host=1, max_replay_size=1048576, min_replay_size=8192)
BRAX_SAC = {
    "hopper": (NOTEBOOK + ", notebook seed=1", _BRAX_SAC_HOPPER),
    # Brax publishes no SAC set for halfcheetah: the notebook's walker2d set, the
    # other 2-D walker and the cheaper one per env step (32 gradient steps of batch
    # 128 per 128-env step against hopper's 64 of 512).
    "halfcheetah": (NOTEBOOK + "'s walker2d SAC set (Brax publishes none for "
                    "halfcheetah), notebook seed=1", dict(
                        _BRAX_SAC_HOPPER, num_timesteps=7_864_320, reward_scaling=5,
                        batch_size=128, grad_updates_per_step=32)),
}
JAXRL_SOURCE = "jaxrl.deep.{algo}.defaults('brax/<env>') (documented defaults, unchanged)"

QUICK_CAP_S = 180.0
# --smoke: a few updates each, to check JSON, report and plot come out.
SMOKE_JAXRL = {"total_steps": 8192, "num_evals": 2}
SMOKE_JAXRL_SAC = {"total_steps": 4096, "num_evals": 2, "learning_starts": 1024}
SMOKE_BRAX = {"num_timesteps": 10_240, "num_evals": 3, "num_envs": 64, "batch_size": 32,
              "num_minibatches": 4, "num_eval_envs": 8}
SMOKE_SAC = {"num_timesteps": 4_096, "num_evals": 3, "num_envs": 16, "batch_size": 32,
             "grad_updates_per_step": 2, "min_replay_size": 256, "num_eval_envs": 8,
             "max_replay_size": 8192}
RUNGS_ENV = "JAXRL_ROBOTS_RUNGS"


class Algo(NamedTuple):
  """One algorithm's ladder: its rungs, Brax's published sets and trainer module,
  the tag of its files, and its --smoke budgets (jaxrl's settings, Brax's)."""
  rungs: dict
  brax_sets: dict
  trainer: str
  tag: str
  smoke_jaxrl: dict
  smoke_brax: dict


ALGOS = {"ppo": Algo(RUNGS, BRAX_PPO, "brax.training.agents.ppo.train", "",
                     SMOKE_JAXRL, SMOKE_BRAX),
         "sac": Algo(SAC_RUNGS, BRAX_SAC, "brax.training.agents.sac.train", "_sac",
                     SMOKE_JAXRL_SAC, SMOKE_SAC)}


class _Capped(Exception):
  """Raised from Brax's progress_fn to stop a run past its time cap."""


def _curve() -> dict:
  return {"step": [], "eval_return": [], "seconds": []}


def _add(curve: dict, step, ret, t0: float) -> float:
  """Appends one curve point stamped with the seconds since t0; returns them."""
  curve["step"].append(int(step))
  curve["eval_return"].append(float(ret))
  curve["seconds"].append(time.perf_counter() - t0)
  return curve["seconds"][-1]


# ------------------------------------------------------------------ the two trainers
def _jaxrl_program(env: str, backend: str, settings: dict, algo: str = "ppo"):
  """(Program, hparams leaves, settings used) as `jaxrl.train` builds them."""
  spec = algorithms.ALGORITHMS[algo]
  name = f"brax/{env}"
  env_kwargs = algorithms.env_arguments(spec, name, {"backend": backend})
  _, e, params = algorithms.resolve_env(name, env_kwargs)
  config, hp = algorithms.split_settings(spec, {**spec.defaults(name), **settings})
  spec.validate(config, hp, e, params)
  used = {**dataclasses.asdict(config), **dataclasses.asdict(hp),
          "env_kwargs": env_kwargs}
  return spec.make_program(config, e, params), algorithms.as_leaves(hp), used


def jaxrl_run(env: str, backend: str, seed: int, settings: dict,
              cap_s: Optional[float] = None, algo: str = "ppo") -> dict:
  """One jaxrl run of `algo`, chunk by chunk: its curve with the wall time at each
  point.

  The key is jaxrl.train's (PRNGKey(seed)); init and chunk are jitted once each and
  compiled before the first chunk (compile_s). Off-policy learners also give their
  gradient steps (`updates`): grad_steps_per_s is those over the chunks' run time."""
  t0 = time.perf_counter()
  program, hp, used = _jaxrl_program(env, backend, settings, algo)
  key = jax.random.PRNGKey(seed)
  t_compile = time.perf_counter()
  init, _ = common.compile_timed(jax.jit(program.init), key, hp)
  state = init(key, hp)
  chunk, _ = common.compile_timed(jax.jit(program.chunk), state, hp, jnp.int32(0))
  compile_s = time.perf_counter() - t_compile
  curve, run_s, stopped, diverged = _curve(), 0.0, None, -1
  for c in range(program.num_evals):
    t = time.perf_counter()
    state, m = chunk(state, hp, jnp.int32(c))
    m = jax.tree.map(np.asarray, m)  # blocks until the chunk is done
    run_s += time.perf_counter() - t
    diverged = int(m["diverged_at"])
    if _add(curve, m["step"], m["eval_return"], t0) > (cap_s or np.inf) and (
        c < program.num_evals - 1):
      stopped = f"capped at {cap_s:.0f} s"
      break
  grads = int(m["updates"]) if "updates" in m else None
  return {"trainer": "jaxrl", "seed": seed, "curve": curve, "compile_s": compile_s,
          "run_s": run_s, "steps_per_s": curve["step"][-1] / run_s,
          "grad_steps": grads, "grad_steps_per_s": grads / run_s if grads else None,
          "total_s": time.perf_counter() - t0, "stopped": stopped,
          "diverged_at": diverged if diverged >= 0 else None, "settings": used}


def brax_run(env: str, backend: str, seed: int, hyper: dict,
             cap_s: Optional[float] = None, algo: str = "ppo") -> dict:
  """One run of Brax's own trainer for `algo`, the wall time taken at each
  progress_fn call.

  steps_per_s is env steps over wall seconds from the second trained curve point to
  the last, evaluation included: on jax 0.9.2 Brax compiles its training epoch (and
  eval unroll) twice, at the first and at the second epoch (the replicated state's
  sharding changes after the first pmap call), so the first two trained points hold
  compiles. brax_sps is Brax's own training/sps of the last epoch (no evaluation).
  SAC: its env steps include the min_replay_size prefill; grad_steps_per_s is
  steps_per_s x grad_updates_per_step / (num_envs x action_repeat), the rate of its
  training epochs past the prefill."""
  # pylint: disable=import-outside-toplevel
  import importlib
  from brax import envs as brax_envs
  trainer = importlib.import_module(ALGOS[algo].trainer)
  t0 = time.perf_counter()
  curve, sps = _curve(), []

  def progress(step, metrics):
    if "training/sps" in metrics:
      sps.append(float(metrics["training/sps"]))
    if _add(curve, step, metrics["eval/episode_reward"], t0) > (cap_s or np.inf) and (
        step < hyper["num_timesteps"]):
      raise _Capped

  stopped = None
  with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter("always")
    environment = brax_envs.get_environment(env, backend=backend)
    try:
      trainer.train(environment=environment, progress_fn=progress, seed=seed, **hyper)
    except _Capped:
      stopped = f"capped at {cap_s:.0f} s"
  s, t = curve["step"], curve["seconds"]
  i = 2 if len(s) > 3 else 1  # s[0] is the untrained step-0 evaluation
  steady = (s[-1] - s[i]) / (t[-1] - t[i]) if len(s) > i + 1 else None
  utd = brax_update_to_data(hyper)
  return {"trainer": "brax", "seed": seed, "curve": curve, "steps_per_s": steady,
          "grad_steps_per_s": steady * utd if steady and utd else None,
          "brax_sps": sps[-1] if sps else None, "first_trained_point_s":
          t[1] if len(t) > 1 else None, "total_s": time.perf_counter() - t0,
          "stopped": stopped, "settings": hyper,
          "warnings": sorted({f"{w.category.__name__}: {str(w.message)[:200]}"
                              for w in caught})}


def brax_update_to_data(hyper: dict) -> Optional[float]:
  """Brax SAC's gradient steps per env step past its prefill (None for PPO)."""
  if "grad_updates_per_step" not in hyper:
    return None
  return hyper["grad_updates_per_step"] / (hyper["num_envs"] * hyper.get(
      "action_repeat", 1))


def jaxrl_update_to_data(settings: dict) -> Optional[float]:
  """jaxrl's off-policy gradient steps per env step past its warm-up (None for PPO)."""
  if "updates_per_step" not in settings:
    return None
  return settings["updates_per_step"] / (settings["num_envs"] * settings["train_every"])


BASELINE_EPISODES = 8


def zero_action_return(env: str, backend: str, episodes: int = BASELINE_EPISODES,
                       seed: int = 0) -> dict:
  """The do-nothing baseline of a rung: the mean return of the policy that always
  acts the middle of the action box (zero torque on every Brax robot), over
  `episodes` episodes by jaxrl's evaluation. A threshold at or below it is reached
  without learning anything (brax/hopper on positional stands still for the whole
  episode: 1012 over 8 episodes, 2026-12-19)."""
  t0 = time.perf_counter()
  e, params = envs.make(f"brax/{env}", backend=backend)
  space = e.action_space(params)
  middle = (np.asarray(space.low, np.float32) + np.asarray(space.high, np.float32)) / 2
  act = lambda obs: jnp.broadcast_to(jnp.asarray(middle), obs.shape[:-1] + middle.shape)
  ret = jax.jit(lambda k: evaluate_policy(e, params, episodes, act, k))(
      jax.random.PRNGKey(seed))
  return {"zero_action_return": float(ret), "episodes": episodes,
          "seconds": time.perf_counter() - t0}


def threshold_warning(rec: dict) -> Optional[str]:
  """A line for the report when the rung's threshold is no more than its
  zero-action baseline (None when it is above it, or no baseline was measured)."""
  base = (rec.get("baseline") or {}).get("zero_action_return")
  if base is None or rec["threshold"] > base:
    return None
  return (f"{rec['env']}: the threshold {rec['threshold']:g} is at or below the return "
          f"of the zero-action policy ({base:.0f}): reaching it shows no learning, and "
          "the times to it measure when an evaluation happened to act near zero.")


# ------------------------------------------------------------------ one rung
def time_to(curve: dict, threshold: float) -> tuple[Optional[int], Optional[float]]:
  """(env steps, wall seconds) at the first curve point >= threshold, or Nones."""
  for step, ret, sec in zip(curve["step"], curve["eval_return"], curve["seconds"]):
    if ret >= threshold:
      return step, sec
  return None, None


def summarize(runs: list[dict], threshold: float) -> dict:
  """Medians over seeds (a seed that never reached the threshold counts as inf)."""
  hits = [time_to(r["curve"], threshold) for r in runs]
  secs = [t if t is not None else np.inf for _, t in hits]
  med = float(np.median(secs)) if runs else np.inf
  sps = [r["steps_per_s"] for r in runs if r["steps_per_s"]]
  gps = [r["grad_steps_per_s"] for r in runs if r.get("grad_steps_per_s")]
  return {"runs": len(runs), "reached": sum(t is not None for _, t in hits),
          "seconds_to_threshold": med if np.isfinite(med) else None,
          "steps_to_threshold": [s for s, _ in hits],
          # The median with every unreached seed at its last point's seconds: a
          # lower bound of the median time to the threshold (those seeds would
          # reach it later, if ever).
          "seconds_lower_bound": float(np.median(
              [t if t is not None else r["curve"]["seconds"][-1]
               for (_, t), r in zip(hits, runs)])) if runs else None,
          "final_return": float(np.mean([r["curve"]["eval_return"][-1] for r in runs]))
                          if runs else None,
          "final_step": int(np.median([r["curve"]["step"][-1] for r in runs]))
                        if runs else None,
          "steps_per_s": float(np.median(sps)) if sps else None,
          "grad_steps_per_s": float(np.median(gps)) if gps else None}


def rung_path(out: str, env: str, tag: str, ext: str = "json") -> str:
  return os.path.join(out, f"robots{tag}_{env}.{ext}")


def _rung_record(env: str, rung: Rung, runs: dict, brax_source: str, complete: bool,
                 cap_s, algo: str = "ppo", measured: Optional[dict] = None) -> dict:
  """The rung's JSON record; `measured`: what run_rung measured once per rung (its
  zero-action baseline and the machine), stored as given."""
  s = {k: summarize(v, rung.threshold) for k, v in runs.items()}
  a = s["jaxrl"]["seconds_to_threshold"]
  braxes = [s[k]["seconds_to_threshold"] for k in ("brax", "brax_alt") if k in s]
  b, fastest = braxes[0], min((t for t in braxes if t), default=None)
  return {"env": env, "algo": algo, "backend": rung.backend,
          "threshold": rung.threshold, "complete": complete, "cap_s": cap_s,
          "brax_source": brax_source,
          "brax_alt": rung.brax_alt[0] if rung.brax_alt else None,
          "jaxrl_source": JAXRL_SOURCE.format(algo=algo), "summary": s,
          "ratio_jaxrl_over_brax": a / b if a is not None and b else None,
          "ratio_jaxrl_over_fastest_brax":
              a / fastest if a is not None and fastest else None,
          # jaxrl reached the threshold and Brax did not (median over seeds) by
          # the end of its runs: the ratio is below this.
          "ratio_jaxrl_over_brax_below": _ratio_below(a, b, s["brax"]),
          "baseline": None, "machine": None, **(measured or {}),
          "date": datetime.datetime.now().isoformat(timespec="seconds"), "runs": runs}


def _ratio_below(a: Optional[float], b: Optional[float], brax: dict) -> Optional[float]:
  """jaxrl's median seconds to the threshold over the lower bound of Brax's, when
  only jaxrl's median reached it; None otherwise."""
  low = brax.get("seconds_lower_bound")
  return a / low if a is not None and b is None and low else None


def run_rung(env: str, rung: Rung, out: str, tag: str, cap_s=None,
             jaxrl_settings=None, brax_overrides=None, algo: str = "ppo") -> dict:
  """Both trainers of `algo` on one rung, seed by seed (order alternating; past
  `rung.brax_seeds`, jaxrl alone), the rung's JSON rewritten after every run and its
  plot drawn at the end. `cap_s` (--quick) replaces the rung's own cap."""
  source, hyper = ALGOS[algo].brax_sets[env]
  if rung.brax_evals and not brax_overrides:
    hyper = {**hyper, "num_evals": rung.brax_evals}
    source += f"; num_evals={rung.brax_evals} (more curve points, same training)"
  hyper = {**hyper, **(brax_overrides or {})}
  cap_s = cap_s or rung.cap_s
  brax_seeds = min(rung.seeds, rung.brax_seeds or rung.seeds)
  # Measured once, before either trainer runs, so it times nothing of theirs.
  baseline = zero_action_return(env, rung.backend)
  measured = {"baseline": baseline, "machine": common.machine()}
  print(f"  {env} zero-action return: {baseline['zero_action_return']:.1f} "
        f"({baseline['episodes']} episodes)", flush=True)
  runs = {"jaxrl": [], "brax": []}
  trainers = ("jaxrl", "brax")
  if rung.brax_alt:
    runs["brax_alt"], trainers = [], ("jaxrl", "brax", "brax_alt")
  for seed in range(rung.seeds):
    order = trainers if seed % 2 == 0 else trainers[::-1]
    if seed >= brax_seeds:
      order = ("jaxrl",)
    for who in order:
      if who == "jaxrl":
        r = jaxrl_run(env, rung.backend, seed, jaxrl_settings or {}, cap_s, algo=algo)
      elif who == "brax":
        r = brax_run(env, rung.backend, seed, hyper, cap_s, algo=algo)
      else:
        r = brax_run(env, rung.backend, seed,
                     {**hyper, **rung.brax_alt[1], **(brax_overrides or {})}, cap_s,
                     algo=algo)
      runs[who].append(r)
      hit = time_to(r["curve"], rung.threshold)[1]
      print(f"  {env} {who} seed {seed}: final {r['curve']['eval_return'][-1]:.1f} at "
            f"{r['curve']['step'][-1]:,} steps, {r['total_s']:.0f} s; to "
            f"{rung.threshold:g}: {'-' if hit is None else f'{hit:.0f} s'}", flush=True)
      common.write_json(rung_path(out, env, tag), _rung_record(
          env, rung, runs, source, False, cap_s, algo, measured))
  rec = _rung_record(env, rung, runs, source, True, cap_s, algo, measured)
  rec["plot"] = plot_rung(rec, rung_path(out, env, tag, "png"))
  common.write_json(rung_path(out, env, tag), rec)
  return rec


def plot_rung(rec: dict, path: str) -> str:
  """Evaluation return against wall seconds (compile included), both trainers."""
  fig, ax = common.pyplot().subplots(figsize=(6, 3.8))
  name = rec.get("algo", "ppo").upper()
  for who, color in (("jaxrl", "tab:blue"), ("brax", "tab:orange"),
                     ("brax_alt", "tab:green")):
    label = (f"brax {name}, {rec.get('brax_alt')}" if who == "brax_alt" else
             f"{who} {name}")
    for i, r in enumerate(rec["runs"].get(who, [])):
      c = r["curve"]
      ax.plot(c["seconds"], c["eval_return"], "o-", ms=3, color=color, alpha=0.8,
              label=label if i == 0 else None)
  ax.axhline(rec["threshold"], ls="--", color="gray", lw=1,
             label=f"threshold {rec['threshold']:g}")
  ax.set_xlim(left=0)
  ax.set_title(f"brax/{rec['env']} ({rec['backend']})", fontsize=9)
  ax.set_xlabel("wall seconds from the call's start (compile included)")
  ax.set_ylabel("evaluation return")
  ax.legend(fontsize=7)
  return common.save_plot(fig, path)


# ------------------------------------------------------------------ the suite
def chosen_rungs(names: Optional[list], one: bool, algo: str = "ppo") -> list[str]:
  """The rungs to run: `names`, else $JAXRL_ROBOTS_RUNGS, else all (quick: one)."""
  checks.one_of(algo, "robots algo", ALGOS)
  rungs = ALGOS[algo].rungs
  if names is None and os.environ.get(RUNGS_ENV):
    names = [n.strip() for n in os.environ[RUNGS_ENV].split(",") if n.strip()]
  if names is None:
    return [next(iter(rungs))] if one else list(rungs)
  for n in names:
    checks.one_of(n, f"robots rung of {algo}", rungs)
    checks.one_of(rungs[n].backend, f"backend of brax/{n}", registry.brax_backends(n))
  return names


def _tag(quick: bool, smoke: bool, algo: str = "ppo") -> str:
  return ALGOS[algo].tag + ("_smoke" if smoke else "_quick" if quick else "")


def run(quick: bool = False, out: str = ".", rungs: Optional[list] = None,
        seeds: Optional[int] = None, smoke: bool = False, algo: str = "ppo") -> dict:
  """Runs the chosen rungs; returns every rung of this mode found in `out`."""
  jax.config.update("jax_compilation_cache_dir", None)  # compile time is measured
  names = chosen_rungs(rungs, quick or smoke, algo)
  seeds = seeds or (1 if quick or smoke else None)
  tag, cap_s = _tag(quick, smoke, algo), QUICK_CAP_S if quick and not smoke else None
  a = ALGOS[algo]
  table = a.rungs
  for env in names:
    rung = table[env]._replace(seeds=seeds or table[env].seeds)
    run_rung(env, rung, out, tag, cap_s,
             a.smoke_jaxrl if smoke else None, a.smoke_brax if smoke else None, algo)
  return {"smoke": smoke, "algo": algo, "ran": names, "rungs": gather(out, tag, algo)}


def gather(out: str, tag: str, algo: str = "ppo") -> dict:
  """Every rung JSON of this mode in `out` (the ladder may be run rung by rung)."""
  found = {}
  for env in ALGOS[algo].rungs:
    path = rung_path(out, env, tag)
    if os.path.exists(path):
      with open(path) as f:
        found[env] = json.load(f)
  return found


def add_baselines(out: str, tag: str, algo: str = "ppo") -> list[str]:
  """Measures the zero-action baseline of every rung file of this mode in `out`
  written without one, and writes it in; returns the rungs it measured."""
  done = []
  for env, rec in gather(out, tag, algo).items():
    if rec.get("baseline") is None:
      rec["baseline"] = zero_action_return(env, rec["backend"])
      common.write_json(rung_path(out, env, tag), rec)
      done.append(env)
  return done


def _fmt_s(s: dict) -> str:
  t = s["seconds_to_threshold"]
  return f"{t:.0f} ({s['reached']}/{s['runs']})" if t is not None else (
      f"not reached ({s['reached']}/{s['runs']})")


def _rung_row(rec: dict) -> dict:
  a, b = rec["summary"]["jaxrl"], rec["summary"]["brax"]
  alt = rec["summary"].get("brax_alt")
  ratio, fastest = rec["ratio_jaxrl_over_brax"], rec.get("ratio_jaxrl_over_fastest_brax")
  base = (rec.get("baseline") or {}).get("zero_action_return")
  return {"env": rec["env"], "backend": rec["backend"], "threshold": rec["threshold"],
          "zero-action return": f"{base:.0f}" if base is not None else "not measured",
          "jaxrl s to thr (reached)": _fmt_s(a), "Brax s to thr (reached)": _fmt_s(b),
          "jaxrl / Brax": f"{ratio:.2f}x" if ratio else (
              f"< {rec['ratio_jaxrl_over_brax_below']:.2f}x (Brax not reached by "
              f"{b['seconds_lower_bound']:.0f} s)"
              if rec.get("ratio_jaxrl_over_brax_below") else "-"),
          "Brax alt set: s to thr (reached)":
              f"{rec['brax_alt']}: {_fmt_s(alt)}" if alt else "-",
          "jaxrl / fastest Brax": f"{fastest:.2f}x" if alt and fastest else "-",
          "jaxrl final": a["final_return"], "Brax final": b["final_return"],
          "jaxrl steps": a["final_step"], "Brax steps": b["final_step"],
          "jaxrl steps/s": a["steps_per_s"], "Brax steps/s": b["steps_per_s"],
          **(_grad_columns(rec) if rec.get("algo", "ppo") != "ppo" else {}),
          "run": "complete" if rec["complete"] else "PARTIAL",
          "stopped early": ", ".join(sorted({f"{who} {r['stopped']}" for who, rs in
                                             rec["runs"].items() for r in rs
                                             if r["stopped"]})) or "-",
          "date": rec["date"]}


def _grad_columns(rec: dict) -> dict:
  """Off-policy rows: gradient steps per second and per env step, both trainers."""
  a, b = rec["summary"]["jaxrl"], rec["summary"]["brax"]
  j, x = rec["runs"]["jaxrl"], rec["runs"]["brax"]
  return {"jaxrl grad steps/s": a.get("grad_steps_per_s"),
          "Brax grad steps/s": b.get("grad_steps_per_s"),
          "jaxrl grad steps per env step": jaxrl_update_to_data(j[0]["settings"])
                                          if j else None,
          "Brax grad steps per env step": brax_update_to_data(x[0]["settings"])
                                         if x else None}


def report(res: dict) -> str:
  """The rungs of res["algo"], then those of the other algorithms in res["also"]."""
  parts = [_report(res["rungs"], res.get("algo"), res.get("smoke"))]
  parts += [_report(rungs, algo, res.get("smoke"))
            for algo, rungs in (res.get("also") or {}).items() if rungs]
  return "\n\n".join(parts)


def _report(rungs: dict, algo: Optional[str], smoke: bool) -> str:
  recs = list(rungs.values())
  if not recs:
    return "No rung has results yet."
  rows = [_rung_row(r) for r in recs]
  lines = (["**SMOKE TEST: tiny budgets, the figures mean nothing.**", ""]
           if smoke else [])
  name = (algo or recs[0].get("algo", "ppo")).upper()
  lines += [f"### {name} on Brax robots: wall seconds to the threshold, compile included "
            "(median over seeds; a seed that never reached it counts as infinite)",
            common.table(rows, list(rows[0])), "",
            "Ratio < 1: jaxrl reaches the threshold sooner; 'fastest Brax' takes the "
            "faster of Brax's published set and the rung's alternative set (Brax alt; "
            "Brax final and steps are the published set's). Steps/s: env steps per "
            "wall second after compile, evaluation included (jaxrl: chunks' run time; "
            "Brax: from its second trained curve point to its last, past its two "
            "compiles)." + (" Grad steps/s: gradient steps per wall second (jaxrl: "
            "its update count over the chunks' run time, warm-up included; Brax: its "
            "steps/s times its gradient steps per env step)." if name != "PPO" else ""),
            "",
            "### Settings (the first seed's; seeds are 0, 1, ...)", common.table(
                [_settings_row(r) for r in recs], ["env", "jaxrl", "Brax"]), ""]
  lines += _notes(recs)
  lines += [f"Plot: {r['plot']}" for r in recs if r.get("plot")]
  return "\n".join(lines)


_JAXRL_SHOWN = ("env_kwargs", "total_steps", "num_envs", "num_steps", "update_epochs",
                "num_minibatches", "num_evals", "eval_episodes", "hidden",
                "normalize_obs", "normalize_reward", "normalize_advantages", "lr",
                "gamma", "gae_lambda", "clip_eps", "ent_coef", "log_std_init",
                "updates_per_step", "train_every", "batch_size", "learning_starts",
                "tau", "reward_scale", "target_entropy_per_dim")


def _settings_row(rec: dict) -> dict:
  """Each trainer's source and the settings its first run used."""
  fmt = lambda d: ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                            for k, v in d.items())
  j, b = rec["runs"]["jaxrl"], rec["runs"]["brax"]
  js = {k: j[0]["settings"][k] for k in _JAXRL_SHOWN if k in j[0]["settings"]} if j else {}
  alt = f"; alternative set (Brax alt): {rec['brax_alt']}" if rec.get("brax_alt") else ""
  return {"env": rec["env"], "jaxrl": f"{rec['jaxrl_source']}: {fmt(js)}",
          "Brax": f"{rec['brax_source']}: {fmt(b[0]['settings']) if b else ''}{alt}"}


def _notes(recs: list) -> list:
  warns = sorted({w for r in recs for b in r["runs"]["brax"] for w in b["warnings"]})
  out = ["Evaluation differs by trainer's own protocol: jaxrl's eval_return is the "
         "deterministic policy over eval_episodes fresh episodes; Brax's "
         "eval/episode_reward averages num_eval_envs (128 unless Settings say) episodes "
         "of its stochastic "
         "policy (deterministic_eval=False). Brax also evaluates once before training "
         "(its step-0 point)."]
  out.append("Zero-action return: the mean return over "
             f"{BASELINE_EPISODES} episodes of the policy acting the middle of the "
             "action box (zero torque), measured in the rung's invocation before the "
             "trainers run (`--baselines` adds it to rung files written without it).")
  for r in recs:
    warning = threshold_warning(r)
    if warning:
      out.append("**" + warning + "**")
    js = r["runs"]["jaxrl"][0]["settings"] if r["runs"]["jaxrl"] else {}
    repeat = (js.get("env_kwargs") or {}).get("action_repeat", 1)
    if repeat > 1:
      out.append(f"{r['env']}: jaxrl's defaults train with action_repeat {repeat} "
                 f"(`jaxrl.deep.ppo.env_defaults`), as Brax's set does: jaxrl's steps "
                 f"count decisions ({repeat} physics steps each), Brax's count physics "
                 "steps; returns are on the same scale (rewards summed over the "
                 "repeats, 1,000 physics steps per episode).")
    if r["cap_s"]:
      out.append(f"{r['env']}: each run stopped at its first curve point past "
                 f"{r['cap_s']:.0f} s (final return and steps are where it stopped; "
                 "'stopped early' says which runs the cap cut).")
  if warns:
    out.append("Warnings while Brax's trainer ran: " + "; ".join(warns))
  return [x for line in out for x in (line, "")]


def _parse(argv):
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--quick", action="store_true")
  p.add_argument("--algo", default="ppo", choices=list(ALGOS),
                 help="ppo: RUNGS against Brax PPO; sac: SAC_RUNGS against Brax SAC")
  p.add_argument("--out", default=os.path.join("benchmarks", "results", "latest"))
  p.add_argument("--rungs", default=None, help=f"comma-separated, out of "
                 f"{', '.join(RUNGS)} (sac: {', '.join(SAC_RUNGS)}; default: "
                 f"${RUNGS_ENV}, else all)")
  p.add_argument("--only-rung", default=None, help="one rung alone")
  p.add_argument("--seeds", type=int, default=None, help="seeds per trainer per rung")
  p.add_argument("--smoke", action="store_true", help="tiny budgets: plumbing only")
  p.add_argument("--report-only", action="store_true",
                 help="run nothing: gather the rung files in --out into the report")
  p.add_argument("--baselines", action="store_true",
                 help="run no trainer: measure the zero-action baseline of the rung "
                      "files in --out that lack one, then report as --report-only")
  args = p.parse_args(argv)
  names = args.only_rung or args.rungs
  args.names = [n.strip() for n in names.split(",") if n.strip()] if names else None
  return args


def main(argv=None) -> None:
  args = _parse(argv)
  if args.baselines:
    for a in ALGOS:
      add_baselines(args.out, _tag(args.quick, args.smoke, a), a)
  if args.report_only or args.baselines:
    ran = {"smoke": args.smoke, "algo": args.algo, "ran": [], "rungs": gather(
        args.out, _tag(args.quick, args.smoke, args.algo), args.algo)}
  else:
    ran = run(args.quick, args.out, args.names, args.seeds, args.smoke, args.algo)
  # A report built from earlier rung files was not measured here: each rung file
  # written since 2026-12-19 carries the machine it ran on.
  where = "report_built_on" if args.report_only or args.baselines else "machine"
  res = {"suite": "robots", "quick": args.quick, where: common.machine(), **ran,
         "also": {a: gather(args.out, _tag(args.quick, args.smoke, a), a)
                  for a in ALGOS if a != args.algo}}
  text = report(res)
  print(text)
  print("wrote", common.write_json(os.path.join(args.out, "robots.json"), res))
  with open(os.path.join(args.out, "robots_report.md"), "w") as f:
    f.write(text + "\n")


if __name__ == "__main__":
  main(sys.argv[1:])
