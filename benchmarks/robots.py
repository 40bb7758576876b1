"""Robots suite (issues 11, 16, 36): jaxrl's PPO and SAC raced against Brax's own
trainers, robot by robot, under the fixed rules of `benchmarks/race.py`.

    python -m benchmarks.robots --only-rung inverted_pendulum --out DIR   # one rung
    python -m benchmarks.robots [--rungs a,b] --out DIR        # the ladder, rung by rung
    python -m benchmarks.robots --algo sac --only-rung hopper --out DIR   # a SAC rung
    python -m benchmarks.robots --quick [--out DIR]   # inverted_pendulum, 1 seed, (a)
    python -m benchmarks.robots --report-only --out DIR        # rebuild the report
    JAXRL_ROBOTS_RUNGS=hopper python -m benchmarks --only robots --out DIR

A rung is a Brax env on one backend with a fixed threshold (race.THRESHOLDS) and a
fixed wall cap. Per rung, in one invocation, seed by seed over race.REPORT_SEEDS,
the order alternating:
- (a) each trainer's own best settings: jaxrl's documented defaults
  (`jaxrl.deep.<algo>.defaults`, the settings `jaxrl.train(algo, "brax/<env>",
  env_kwargs={"backend": B}, seed=s)` uses) against Brax's published set (BRAX_PPO,
  BRAX_SAC, each with its source), each run to its budget or its first curve point
  past the cap;
- (b) same settings: Brax's trainer given jaxrl's settings, mapped one to one
  (race.brax_ppo_kwargs / brax_sac_kwargs), for race.SHARE of jaxrl's budget;
- (c) the reverse: jaxrl given Brax's published set (race.jaxrl_ppo_settings /
  jaxrl_sac_settings), for race.SHARE of Brax's budget.
Every curve point of every run is evaluated by one protocol (`Evaluator`): the
deterministic policy over the same race.EVAL_EPISODES fresh episodes, timed apart.
The clocks are training seconds from the start of each call, compile included,
evaluation excluded. A rung's time to threshold is a sustained crossing (two
evaluations running). The zero-action baseline is measured first: a threshold not
above it stops the rung with an error. `--user-call` also runs the documented call
itself, `jaxrl.train(algo, "brax/<env>", num_seeds=3, seed=1000, env_kwargs=
{"backend": B})`, seeds vmapped, and records each seed's `.evaluate(16)`.
robots<tag>_<env>.json is rewritten after every run (a ladder split across sessions
keeps what finished); robots.json and robots_report.md gather every rung file of the
mode in --out (`benchmarks/robots_report.py`). --smoke: tiny budgets, plumbing only.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
import time
from typing import Callable, NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np

import envs
from benchmarks import common, race, robots_trainers
from benchmarks.robots_trainers import (BRAX_TRAINERS, Evaluator, brax_run, jaxrl_run,
                                        jaxrl_settings)
from envs import checks, registry


class Rung(NamedTuple):
  """One rung: its backend and wall cap (fixed with the thresholds, 2026-12-20).

  cap_s: training seconds after which a run stops at its next curve point (None:
  the whole budget); columns (b) and (c) also stop at race.SHARE of their budget
  in env steps.
  brax_evals: Brax's num_evals in column (a) where its published count leaves too
  few curve points inside the cap (same training: Brax only evaluates more often)."""
  backend: str
  cap_s: Optional[float] = None
  brax_evals: Optional[int] = None


# Backends: spring where Brax accepts it and the task is unchanged (3x faster
# stepping here); inverted_pendulum keeps generalized (on spring neither trainer
# reached 950 within 120 s, 2026-12-13: the spring joints change the task); hopper
# runs on positional (on spring every PPO config stalled at 380-490). Caps: Brax's
# published budgets (20M-60M steps) take hours per run here, so every rung stops
# each (a) run at a wall cap, fixed on 2026-12-20 with the thresholds.
RUNGS = {
    "inverted_pendulum": Rung("generalized", cap_s=150.0),
    "inverted_double_pendulum": Rung("spring", cap_s=720.0),
    "reacher": Rung("spring", cap_s=900.0, brax_evals=100),
    "hopper": Rung("positional", cap_s=600.0, brax_evals=120),
    "halfcheetah": Rung("spring", cap_s=600.0, brax_evals=100),
    "ant": Rung("spring", cap_s=600.0, brax_evals=100),
}
SAC_RUNGS = {
    "hopper": Rung("positional", cap_s=1800.0, brax_evals=300),
    "halfcheetah": Rung("spring", cap_s=600.0, brax_evals=200),
}

# Brax's published PPO hyperparameters. NOTEBOOK is notebooks/training.ipynb of
# github.com/google/brax at 5294163 (2026-01-14, the newest stored); its `seed` is
# replaced by the race's. Keys Brax does not list keep train()'s defaults
# (clipping_epsilon=0.3, gae_lambda=0.95, max_grad_norm=None, policy/value MLPs
# 4x32 / 5x256 swish, tanh-normal policy).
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
        max_devices_per_host=8)),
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
    "ant": (NOTEBOOK + ", notebook seed=1", dict(
        num_timesteps=50_000_000, num_evals=10, reward_scaling=10, episode_length=1000,
        normalize_observations=True, action_repeat=1, unroll_length=5,
        num_minibatches=32, num_updates_per_batch=4, discounting=0.97,
        learning_rate=3e-4, entropy_cost=1e-2, num_envs=4096, batch_size=2048)),
}
# Brax's notebook publishes SAC sets for hopper and walker2d only.
_BRAX_SAC_HOPPER = dict(
    num_timesteps=6_553_600, num_evals=20, reward_scaling=30, episode_length=1000,
    normalize_observations=True, action_repeat=1, discounting=0.997,
    learning_rate=6e-4, num_envs=128, batch_size=512, grad_updates_per_step=64,
    max_devices_per_host=1, max_replay_size=1048576, min_replay_size=8192)
BRAX_SAC = {
    "hopper": (NOTEBOOK + ", notebook seed=1", _BRAX_SAC_HOPPER),
    "halfcheetah": (NOTEBOOK + "'s walker2d SAC set (Brax publishes none for "
                    "halfcheetah), notebook seed=1", dict(
                        _BRAX_SAC_HOPPER, num_timesteps=7_864_320, reward_scaling=5,
                        batch_size=128, grad_updates_per_step=32)),
}
JAXRL_SOURCE = "jaxrl.deep.{algo}.defaults('{env}') (documented defaults, unchanged)"

QUICK_CAP_S = 180.0
SMOKE_JAXRL = {"total_steps": 8192, "num_evals": 2}
SMOKE_JAXRL_SAC = {"total_steps": 4096, "num_evals": 2, "learning_starts": 1024}
SMOKE_BRAX = {"num_timesteps": 10_240, "num_evals": 3, "num_envs": 64, "batch_size": 32,
              "num_minibatches": 4, "num_eval_envs": 8}
SMOKE_SAC = {"num_timesteps": 4_096, "num_evals": 3, "num_envs": 16, "batch_size": 32,
             "grad_updates_per_step": 2, "min_replay_size": 256, "num_eval_envs": 8,
             "max_replay_size": 8192}
RUNGS_ENV = "JAXRL_ROBOTS_RUNGS"
COLUMNS = ("a", "b", "c")
# trainer key -> (column, who trains, whose settings)
TRAINERS = {"jaxrl": ("a", "jaxrl", "jaxrl's defaults"),
            "brax": ("a", "brax", "Brax's published set"),
            "brax_same": ("b", "brax", "jaxrl's defaults, mapped"),
            "jaxrl_brax_set": ("c", "jaxrl", "Brax's published set, mapped")}


class Algo(NamedTuple):
  """One algorithm's ladder: its rungs, Brax's published sets and trainer module,
  the mappings of race.py, the tag of its files, and its --smoke budgets."""
  rungs: dict
  brax_sets: dict
  trainer: str
  to_brax: Callable
  to_jaxrl: Callable
  tag: str
  smoke_jaxrl: dict
  smoke_brax: dict


ALGOS = {"ppo": Algo(RUNGS, BRAX_PPO, BRAX_TRAINERS["ppo"],
                     race.brax_ppo_kwargs, race.jaxrl_ppo_settings, "",
                     SMOKE_JAXRL, SMOKE_BRAX),
         "sac": Algo(SAC_RUNGS, BRAX_SAC, BRAX_TRAINERS["sac"],
                     race.brax_sac_kwargs, race.jaxrl_sac_settings, "_sac",
                     SMOKE_JAXRL_SAC, SMOKE_SAC)}


def zero_action_return(env: str, backend: str, episodes: int = race.EVAL_EPISODES,
                       env_kwargs: Optional[dict] = None) -> dict:
  """The do-nothing baseline of a rung: the race's evaluation of the policy that
  always acts the middle of the action box (zero torque on every Brax robot).
  brax/hopper on positional stands still for the whole episode: 1012 over 8
  episodes (2026-12-19), so its threshold must lie above that."""
  t0 = time.perf_counter()
  ev = Evaluator(env, {**robots_trainers.backend_kwargs(backend), **(env_kwargs or {})},
                 episodes)
  middle = jnp.asarray((ev.low.astype(np.float32) + ev.high.astype(np.float32)) / 2)
  ret = ev(ev.build(lambda p, obs: jnp.broadcast_to(p, obs.shape[:-1] + p.shape)), middle)
  return {"zero_action_return": ret, "episodes": episodes,
          "seconds": time.perf_counter() - t0}


def user_call(env: str, backend: str, algo: str, seeds: tuple, threshold: float) -> dict:
  """The documented call a user makes, seeds vmapped in one program, and each seed's
  final `.evaluate(16)`: do the defaults learn as called?"""
  import jaxrl  # pylint: disable=import-outside-toplevel
  t0 = time.perf_counter()
  name, kw = robots_trainers.env_name(env), robots_trainers.backend_kwargs(backend)
  res = jaxrl.train(algo, name, seed=seeds[0], num_seeds=len(seeds), env_kwargs=kw)
  train_s = time.perf_counter() - t0
  finals = [float(x) for x in np.atleast_1d(res.evaluate(16))]
  return {"call": f"jaxrl.train({algo!r}, {name!r}, seed={seeds[0]}, "
                  f"num_seeds={len(seeds)}, env_kwargs={kw!r}).evaluate(16)",
          "train_s": train_s, "evaluate_16": finals,
          "every_seed_at_threshold": all(f >= threshold for f in finals)}


# ------------------------------------------------------------------ one rung
def run_rung(env: str, rung: Rung, out: str, tag: str, algo: str = "ppo",
             seeds: tuple = race.REPORT_SEEDS, columns: tuple = COLUMNS,
             cap_s: Optional[float] = None, smoke: bool = False,
             with_user_call: bool = False, threshold: Optional[float] = None,
             brax_set: Optional[tuple] = None) -> dict:
  """Every column's trainers on one rung, seed by seed in alternating order, the
  rung's JSON rewritten after every run. `cap_s` (--quick) replaces the rung's;
  `threshold` and `brax_set` ((source, Brax's settings)) those of race.THRESHOLDS
  and the algo's published sets (another ladder's: benchmarks.dmc_race)."""
  a = ALGOS[algo]
  threshold = race.THRESHOLDS[algo][env] if threshold is None else threshold
  source, hyper = a.brax_sets[env] if brax_set is None else brax_set
  if rung.brax_evals and not smoke:
    hyper = {**hyper, "num_evals": rung.brax_evals}
    source += f"; num_evals={rung.brax_evals} (more curve points, same training)"
  hyper = {**hyper, **(a.smoke_brax if smoke else {})}
  cap_s = cap_s or rung.cap_s
  own = jaxrl_settings(env, rung.backend, a.smoke_jaxrl if smoke else {}, algo)
  jobs, unmapped = _jobs(env, rung, algo, own, hyper, columns, cap_s)
  env_kwargs = own["env_kwargs"]
  rec = {"env": env, "algo": algo, "backend": rung.backend, "threshold": threshold,
         "rules": _rules(), "cap_s": cap_s, "seeds": list(seeds),
         "columns": list(columns), "brax_source": source,
         "jaxrl_source": JAXRL_SOURCE.format(
             algo=algo, env=robots_trainers.env_name(env)), "unmapped": unmapped,
         "smoke": smoke, "machine": common.machine(), "runs": {k: [] for k in jobs},
         "started": datetime.datetime.now().isoformat(timespec="seconds")}
  # Measured before any trainer runs, so it times nothing of theirs.
  rec["baseline"] = zero_action_return(env, rung.backend, env_kwargs={
      k: v for k, v in (env_kwargs or {}).items() if k != "backend"})
  print(f"  {env}: threshold {threshold:g}, zero-action return "
        f"{rec['baseline']['zero_action_return']:.1f}", flush=True)
  race.check_threshold(env, threshold, rec["baseline"]["zero_action_return"])
  evaluators = {}
  for i, seed in enumerate(seeds):
    order = list(jobs) if i % 2 == 0 else list(jobs)[::-1]
    for who in order:
      r = jobs[who](seed, evaluators)
      rec["runs"][who].append(r)
      hit = race.sustained_crossing(r["curve"], threshold)[1]
      last = r["curve"]["eval_return"][-1] if r["curve"]["eval_return"] else float("nan")
      print(f"  {env} {who} seed {seed}: final {last:.1f} at "
            f"{r['curve']['step'][-1] if r['curve']['step'] else 0:,} steps, train "
            f"{r['train_s'] or 0:.0f} s, eval {r['eval_s']:.0f} s; to {threshold:g} "
            f"(sustained): {'-' if hit is None else f'{hit:.0f} s'}", flush=True)
      common.write_json(rung_path(out, env, tag), _finish(rec, False))
  if with_user_call:
    rec["user_call"] = user_call(env, rung.backend, algo, tuple(seeds), threshold)
  rec = _finish(rec, True)
  from benchmarks import robots_report  # pylint: disable=import-outside-toplevel
  rec["plot"] = robots_report.plot_rung(rec, rung_path(out, env, tag, "png"))
  common.write_json(rung_path(out, env, tag), rec)
  return rec


def _jobs(env: str, rung: Rung, algo: str, own: dict, hyper: dict, columns: tuple,
          cap_s: Optional[float]) -> tuple[dict, dict]:
  """(trainer key -> run(seed, evaluators), column -> what its mapping left out)."""
  a = ALGOS[algo]
  jobs, unmapped = {}, {}

  def evaluator(evaluators, env_kwargs):
    key = json.dumps(env_kwargs or {}, sort_keys=True)
    if key not in evaluators:
      evaluators[key] = Evaluator(env, env_kwargs)
    return evaluators[key]

  def brax_kwargs(h):
    return {**(own["env_kwargs"] or {}), "action_repeat": h.get("action_repeat", 1)}

  # (b) and (c) stop at race.SHARE of their budget in steps (the mappings cut it);
  # the rung's cap stays their safety net.
  if "a" in columns:
    jobs["brax"] = lambda seed, ev: brax_run(
        env, rung.backend, seed, hyper, cap_s, evaluator(ev, brax_kwargs(hyper)), algo)
    jobs["jaxrl"] = lambda seed, ev: jaxrl_run(
        env, own, seed, cap_s, evaluator(ev, own["env_kwargs"]), algo)
  if "b" in columns:
    same, unmapped["b"] = a.to_brax(own, race.SHARE)
    jobs["brax_same"] = lambda seed, ev: brax_run(
        env, rung.backend, seed, same, cap_s, evaluator(ev, brax_kwargs(same)), algo)
  if "c" in columns:
    mapped, unmapped["c"] = a.to_jaxrl(hyper, race.SHARE)
    mapped.setdefault("env_kwargs", {})["action_repeat"] = hyper.get("action_repeat", 1)
    used = jaxrl_settings(env, rung.backend, mapped, algo, own_defaults=False)
    jobs["jaxrl_brax_set"] = lambda seed, ev: jaxrl_run(
        env, used, seed, cap_s, evaluator(ev, used["env_kwargs"]), algo)
  return jobs, unmapped


def _rules() -> dict:
  return {"fixed": race.RULES_FIXED, "crossing": "two consecutive evaluations",
          "eval_episodes": race.EVAL_EPISODES, "eval_seed": race.EVAL_SEED,
          "deterministic": True, "share_b_c": race.SHARE,
          "clock": "training seconds from the call's start, compile included, "
                   "evaluation excluded"}


def summarize(runs: list[dict], threshold: float) -> dict:
  """Per-seed times and steps to the sustained crossing, with their spread
  (a seed that never crossed counts as infinite); finals; steps/s."""
  hits = [race.sustained_crossing(r["curve"], threshold) for r in runs]
  finals = [r["curve"]["eval_return"][-1] if r["curve"]["eval_return"] else None
            for r in runs]
  sps = [r["steps_per_s"] for r in runs]
  gps = [r.get("grad_steps_per_s") for r in runs]
  fin = [x for x in sps if x]
  return {"runs": len(runs), "crossed": sum(t is not None for _, t in hits),
          "seconds": [t for _, t in hits], "steps": [s for s, _ in hits],
          "seconds_spread": race.spread(t for _, t in hits),
          # Unreached seeds at their last point's seconds: a lower bound on the
          # median time to the threshold.
          "seconds_lower_bound": race.spread(
              t if t is not None else (r["curve"]["seconds"] or [None])[-1]
              for (_, t), r in zip(hits, runs))["median"],
          "finals": finals, "final_steps": [r["curve"]["step"][-1] if r["curve"]["step"]
                                            else None for r in runs],
          "steps_per_s": sps, "steps_per_s_median": float(np.median(fin)) if fin else None,
          "grad_steps_per_s": gps, "train_s": [r["train_s"] for r in runs],
          "eval_s": [r["eval_s"] for r in runs]}


def _finish(rec: dict, complete: bool) -> dict:
  """The record with its summaries, ratios and column comparisons brought up to date."""
  thr = rec["threshold"]
  s = {k: summarize(v, thr) for k, v in rec["runs"].items()}
  out = {**rec, "complete": complete, "summary": s,
         "date": datetime.datetime.now().isoformat(timespec="seconds")}
  if "jaxrl" in s and "brax" in s:
    out["column_a"] = _column_a(s["jaxrl"], s["brax"])
  if "brax_same" in s and "jaxrl" in s:
    out["column_b"] = _equal_steps(rec["runs"]["jaxrl"], rec["runs"]["brax_same"],
                                   s["jaxrl"], s["brax_same"])
  if "jaxrl_brax_set" in s and "brax" in s:
    out["column_c"] = _equal_steps(rec["runs"]["jaxrl_brax_set"], rec["runs"]["brax"],
                                   s["jaxrl_brax_set"], s["brax"])
  return out


def _column_a(j: dict, b: dict) -> dict:
  """jaxrl's median time to threshold over Brax's, passing only if every jaxrl seed
  crossed; when Brax's median never crossed, an upper bound from its lower bound."""
  a, x = j["seconds_spread"]["median"], b["seconds_spread"]["median"]
  low = b["seconds_lower_bound"]
  every = j["runs"] > 0 and j["crossed"] == j["runs"]
  ratio = a / x if a is not None and x else None
  below = a / low if a is not None and x is None and low else None
  met = every and ((ratio is not None and ratio <= 0.5) or
                   (below is not None and below <= 0.5))
  return {"ratio": ratio, "ratio_below": below, "every_jaxrl_seed_crossed": every,
          "target_met": bool(met)}


def return_at(curve: dict, step: int) -> Optional[float]:
  """The return at the curve's last point at or before `step` (None before its
  first point)."""
  best = None
  for s, r in zip(curve["step"], curve["eval_return"]):
    if s <= step:
      best = r
  return best


def _equal_steps(jax_runs: list, brax_runs: list, j: dict, b: dict) -> dict:
  """Columns (b) and (c): steps/s of both trainers at the same settings, and each
  seed's return at the shorter run's last step (the cut run's)."""
  pairs = []
  for rj, rb in zip(jax_runs, brax_runs):
    step = min(rj["curve"]["step"][-1], rb["curve"]["step"][-1]) if (
        rj["curve"]["step"] and rb["curve"]["step"]) else 0
    pairs.append({"seed": rj["seed"], "step": step,
                  "jaxrl": return_at(rj["curve"], step),
                  "brax": return_at(rb["curve"], step)})
  js, bs = j["steps_per_s_median"], b["steps_per_s_median"]
  jr = [p["jaxrl"] for p in pairs if p["jaxrl"] is not None]
  br = [p["brax"] for p in pairs if p["brax"] is not None]
  return {"jaxrl_steps_per_s": js, "brax_steps_per_s": bs,
          "speedup": js / bs if js and bs else None, "at_equal_steps": pairs,
          # within seed noise: the two ranges of per-seed returns overlap, or jaxrl's
          # is above
          "returns_overlap_or_better": bool(jr and br and max(jr) >= min(br))}


def rung_path(out: str, env: str, tag: str, ext: str = "json") -> str:
  return os.path.join(out, f"robots{tag}_{env.replace('/', '_')}.{ext}")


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
        seeds: Optional[int] = None, smoke: bool = False, algo: str = "ppo",
        columns: tuple = COLUMNS, with_user_call: bool = False) -> dict:
  """Runs the chosen rungs; returns every rung of this mode found in `out`."""
  jax.config.update("jax_compilation_cache_dir", None)  # compile time is measured
  race.check_seed_split()
  names = chosen_rungs(rungs, quick or smoke, algo)
  n = seeds or (1 if quick or smoke else len(race.REPORT_SEEDS))
  checks.int_at_least(n, "seeds", 1)
  seed_list = tuple(race.REPORT_SEEDS[0] + i for i in range(n))
  tag = _tag(quick, smoke, algo)
  for env in names:
    run_rung(env, ALGOS[algo].rungs[env], out, tag, algo, seed_list,
             ("a",) if quick else columns, QUICK_CAP_S if quick and not smoke else None,
             smoke, with_user_call)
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


def report(res: dict) -> str:
  """The suite's report (benchmarks/robots_report.py), for `python -m benchmarks`."""
  from benchmarks import robots_report  # pylint: disable=import-outside-toplevel
  return robots_report.report(res)


def _parse(argv):
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--quick", action="store_true",
                 help="inverted_pendulum, one seed, column (a), each run capped at "
                      f"{QUICK_CAP_S:.0f} s: a first look, not a race")
  p.add_argument("--algo", default="ppo", choices=list(ALGOS),
                 help="ppo: RUNGS against Brax PPO; sac: SAC_RUNGS against Brax SAC")
  p.add_argument("--out", default=os.path.join("benchmarks", "results", "latest"))
  p.add_argument("--rungs", default=None, help=f"comma-separated, out of "
                 f"{', '.join(RUNGS)} (sac: {', '.join(SAC_RUNGS)}; default: "
                 f"${RUNGS_ENV}, else all)")
  p.add_argument("--only-rung", default=None, help="one rung alone")
  p.add_argument("--seeds", type=int, default=None,
                 help=f"the first N of the reporting seeds {race.REPORT_SEEDS} "
                      "(default: all three; the rules ask for three)")
  p.add_argument("--columns", default=",".join(COLUMNS),
                 help="which of a (own settings), b (Brax at jaxrl's), c (jaxrl at "
                      "Brax's) to run")
  p.add_argument("--user-call", action="store_true",
                 help="also run jaxrl.train(algo, 'brax/<env>', num_seeds=3) as a "
                      "user calls it and record each seed's evaluate(16)")
  p.add_argument("--smoke", action="store_true", help="tiny budgets: plumbing only")
  p.add_argument("--report-only", action="store_true",
                 help="run nothing: gather the rung files in --out into the report")
  args = p.parse_args(argv)
  names = args.only_rung or args.rungs
  args.names = [n.strip() for n in names.split(",") if n.strip()] if names else None
  args.columns = tuple(c.strip() for c in args.columns.split(",") if c.strip())
  for c in args.columns:
    checks.one_of(c, "column", COLUMNS)
  return args


def main(argv=None) -> None:
  args = _parse(argv)
  tag = _tag(args.quick, args.smoke, args.algo)
  if args.report_only:
    ran = {"smoke": args.smoke, "algo": args.algo, "ran": [],
           "rungs": gather(args.out, tag, args.algo)}
  else:
    ran = run(args.quick, args.out, args.names, args.seeds, args.smoke, args.algo,
              args.columns, args.user_call)
  where = "report_built_on" if args.report_only else "machine"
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
