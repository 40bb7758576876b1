"""Adaptive sweeps inside the compiled program: population-based training and
successive halving.

    jaxrl.sweep("ppo", "gymnax/CartPole-v1", {"lr": LogUniform(1e-4, 1e-2)},
                num_samples=8, seeds=2, scheduler="pbt")        # or PBT(ready_every=2)

Both act between learning-curve points on the sweep's one program (one static
setting: a scheduler changes traced hyperparameters only), so everything stays on
device and sharded.

**PBT** (Jaderberg et al., 2017). The population is every (config, seed) run. Every
`ready_every` points, members are ranked by their latest evaluation return; each of
the bottom `fraction` copies the full train state of a member of the top
`fraction` drawn at random (parameters, optimiser and normaliser state, replay
buffer, counters: a gather along the runs axis, bit for bit) with its PRNG key
folded with the copier's index (so copies explore apart), and explores: each swept
hyperparameter of the copy is resampled from the space with probability
`resample_probability`, else multiplied by one of `perturb` (0.8 or 1.2) and
clipped into the space's bounds. Draws come from `seed` and the point alone, so a
resumed run repeats them.

**Successive halving** (Jamieson & Talwalkar, 2016; the rungs of ASHA, Li et al.,
2020, run synchronously). Rungs at points `ready_every * eta**k`; at each, configs
are ranked by the mean over seeds of each run's mean evaluation return since the
previous rung (`rank_by="mean"`, the default: a single evaluation of a few
episodes is noisy, and one lucky point should not carry a config past a rung), or
of its latest return alone (`rank_by="latest"`, as ASHA); the top 1/eta (at least
one) go on and the rest stop: their states are dropped, so stopped runs cost
nothing after their rung (the freed share is not given to the survivors: each run
keeps its budget). Every rung runs through **one** compiled program of `block`
runs: the live runs are cut into blocks of that size (the last one padded), one
program call per block and learning-curve point. The default block is the runs
left after the last rung, so no rung compiles anything; a larger block trades
padding in the late rungs (wasted work, free on an accelerator with room to
spare) for fewer, larger calls in the early ones.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Optional, Union

import jax
import jax.numpy as jnp
import numpy as np

from envs import checks
from jaxrl import algorithms
from jaxrl.program import ceil_div
from jaxrl.sweeps import space as space_mod

NAMES = ("pbt", "halving")
RANK_BY = ("mean", "latest")


@dataclasses.dataclass(frozen=True)
class PBT:
  """Population-based training (see the module docstring)."""
  ready_every: int = 2
  fraction: float = 0.25
  resample_probability: float = 0.25
  perturb: tuple = (0.8, 1.2)
  seed: int = 0
  name: str = "pbt"


@dataclasses.dataclass(frozen=True)
class Halving:
  """Successive halving over configs (see the module docstring)."""
  ready_every: int = 1
  eta: int = 3
  block: Optional[int] = None   # runs per program call; None: those left at the end
  rank_by: str = "mean"         # "mean" since the previous rung, or "latest"
  name: str = "halving"


Scheduler = Union[PBT, Halving]


def make(scheduler: Any, plan) -> Optional[Scheduler]:
  """The scheduler from `None`, a name, a dict ({"name": "pbt", ...}, as a sweep
  file's [scheduler] table) or a PBT/Halving; checked against the plan eagerly."""
  if scheduler is None or isinstance(scheduler, (PBT, Halving)):
    sched = scheduler
  elif isinstance(scheduler, str):
    checks.one_of(scheduler, "scheduler", NAMES)
    sched = PBT() if scheduler == "pbt" else Halving()
  elif isinstance(scheduler, dict):
    kw = dict(scheduler)
    name = kw.pop("name", None)
    if name is None:
      raise ValueError(f"scheduler needs a name ({' or '.join(NAMES)}), got {scheduler}")
    checks.one_of(name, "scheduler", NAMES)
    cls = PBT if name == "pbt" else Halving
    known = [f.name for f in dataclasses.fields(cls) if f.name != "name"]
    for k in kw:
      if k not in known:
        raise ValueError(f"unknown {name} setting {k!r}{checks.suggest(k, known)}")
    if "perturb" in kw and isinstance(kw["perturb"], list):
      kw["perturb"] = tuple(kw["perturb"])
    sched = cls(**kw)
  else:
    raise TypeError(f"scheduler must be None, 'pbt', 'halving', a dict or a PBT/Halving, "
                    f"got {type(scheduler).__name__}")
  if sched is not None:
    _check(sched, plan)
  return sched


def _check(sched: Scheduler, plan) -> None:
  num_evals = plan.statics[0].num_evals
  every = checks.int_at_least(sched.ready_every, "ready_every", 1)
  if every >= num_evals:
    raise ValueError(f"ready_every={every} is not before the run's end: runs have "
                     f"{num_evals} learning-curve points (num_evals)")
  if isinstance(sched, Halving):
    checks.one_of(sched.rank_by, "rank_by", RANK_BY)
  if len(plan.groups) > 1:
    raise ValueError(f"a {sched.name} scheduler changes traced hyperparameters only; "
                     f"this space sweeps static settings {plan.static_swept} "
                     f"({len(plan.groups)} programs): fix them, or sweep without a "
                     "scheduler")
  traced = [k for k in plan.swept if k not in plan.static_swept]
  if isinstance(sched, PBT):
    if not traced:
      raise ValueError("PBT perturbs traced hyperparameters, and this space sweeps "
                       "none: add one (e.g. lr) to the space")
    for name, v in (("fraction", sched.fraction),
                    ("resample_probability", sched.resample_probability)):
      if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TypeError(f"{name} must be a number, got {v!r}")
    if not 0 < sched.fraction <= 0.5:
      raise ValueError(f"fraction must lie in (0, 0.5] (bottom and top fractions must "
                       f"not overlap), got {sched.fraction}")
    if not 0 <= sched.resample_probability <= 1:
      raise ValueError(f"resample_probability must lie in [0, 1], got "
                       f"{sched.resample_probability}")
    if not sched.perturb or any(isinstance(f, bool) or not isinstance(f, (int, float))
                                or f <= 0 for f in sched.perturb):
      raise ValueError(f"perturb must be positive factors like (0.8, 1.2), got "
                       f"{sched.perturb}")
    checks.seed(sched.seed, "scheduler seed")
    members = len(plan.configs) * len(plan.seeds)
    if members * sched.fraction < 1:
      raise ValueError(f"PBT with {members} members and fraction {sched.fraction} "
                       "replaces nobody: use more configs or seeds, or a larger fraction")
    for name in traced:
      _check_bounds(plan, name)
  else:
    eta = checks.int_at_least(sched.eta, "eta", 2)
    if len(plan.configs) < eta:
      raise ValueError(f"successive halving keeps 1/eta = 1/{eta} of the configs at each "
                       f"rung; this sweep has {len(plan.configs)} config(s)")
    if sched.block is not None:
      checks.int_at_least(sched.block, "block", 1)


def _check_bounds(plan, name: str) -> None:
  """The space's bounds of a perturbed hyperparameter are valid settings (PBT can
  move a value anywhere between them)."""
  v = plan.space[name]
  if isinstance(v, (space_mod.Uniform, space_mod.LogUniform)):
    ends = [v.low, v.high]
  elif isinstance(v, (list, tuple)) and space_mod.is_number_axis(v):
    ends = [min(v), max(v)]
  else:
    return
  for x in ends:
    try:
      config, hp = algorithms.split_settings(plan.spec, {**plan.settings[0], name: x})
      plan.spec.validate(config, hp, plan.env, plan.env_params)
    except (ValueError, TypeError) as e:
      raise ValueError(f"PBT moves {name} anywhere in its space's range "
                       f"[{ends[0]}, {ends[1]}], and {name}={x} is not valid: {e}") from None


def record(sched: Optional[Scheduler]) -> Optional[dict]:
  """The scheduler as JSON (config.json: a resume must use the same one)."""
  if sched is None:
    return None
  d = dataclasses.asdict(sched)
  return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def ready(sched: Scheduler, c: int, num_evals: int) -> bool:
  """Whether the scheduler acts after point c (0-based) of a run."""
  done = c + 1
  if done >= num_evals:
    return False
  if isinstance(sched, PBT):
    return done % sched.ready_every == 0
  k = done / sched.ready_every
  if k < 1:
    return False
  power = round(math.log(k, sched.eta))
  return sched.ready_every * sched.eta ** power == done


def _score(x) -> float:
  x = float(x)
  return x if math.isfinite(x) else -math.inf


# --------------------------------------------------------------------- PBT
def pbt_step(sched: PBT, plan, c: int, returns: np.ndarray, hp: dict,
             real: int) -> tuple[np.ndarray, dict, dict]:
  """(src [B], new hparams name -> [B], {copier: source}) at point c.

  returns: [B] latest eval_return per member (padding last, `real` members);
  hp: name -> [B] float32, the traced values each member ran with."""
  B = len(returns)
  rng = np.random.default_rng([sched.seed, c])
  order = sorted(range(real), key=lambda i: (_score(returns[i]), -i))  # worst first
  n = max(1, int(math.floor(sched.fraction * real)))
  bottom, top = order[:n], order[real - n:]
  src = np.arange(B)
  copies = {}
  for i in bottom:
    j = int(top[rng.integers(len(top))])
    src[i], copies[i] = j, j
  new = {k: np.array(v, np.float32) for k, v in hp.items()}
  for k in new:
    new[k][:real] = new[k][src[:real]]
  for i in sorted(copies):
    for name in plan.swept:
      new[name][i] = _explore(sched, plan.space[name], float(new[name][i]), rng)
  return src, new, copies


def _explore(sched: PBT, axis: Any, value: float, rng) -> np.float32:
  if rng.random() < sched.resample_probability:
    if isinstance(axis, space_mod.Distribution):
      return np.float32(axis.sample(rng))
    return np.float32(axis[rng.integers(len(axis))])
  if isinstance(axis, (space_mod.Uniform, space_mod.LogUniform)):
    low, high = axis.low, axis.high
  elif isinstance(axis, (list, tuple)) and space_mod.is_number_axis(axis):
    low, high = min(axis), max(axis)
  else:   # a Choice or a list of non-numbers: only resampled
    return np.float32(value)
  factor = sched.perturb[rng.integers(len(sched.perturb))]
  return np.float32(min(max(value * factor, low), high))


def exploit(states: Any, src: jax.Array, salt: jax.Array) -> Any:
  """Member i takes member src[i]'s whole state; a copier's PRNG key is its source's
  folded with salt[i] (members that keep their own state have src[i] = i and keep
  their key). Jittable; `states` leaves are [B, ...]."""
  new = jax.tree.map(lambda x: x[src], states)
  copied = src != jnp.arange(src.shape[0])
  folded = jax.vmap(jax.random.fold_in)(new.key, salt)
  return new._replace(key=jnp.where(copied[:, None], folded, new.key))


# ----------------------------------------------------------------- halving
def configs_left(sched: Halving, num_configs: int, num_evals: int) -> int:
  """How many configs run past the last rung."""
  n = num_configs
  for c in range(num_evals):
    if ready(sched, c, num_evals):
      n = max(1, n // sched.eta)
  return n


def block_size(sched: Halving, num_configs: int, num_seeds: int, num_evals: int,
               num_devices: int, max_parallel: Optional[int]) -> int:
  """Runs per program call of a halving sweep: `block`, or the runs left after the
  last rung, capped by `max_parallel`, rounded up to a multiple of the devices."""
  want = sched.block or configs_left(sched, num_configs, num_evals) * num_seeds
  if max_parallel:
    want = min(want, max_parallel)
  return ceil_div(want, num_devices) * num_devices


def rung_window(sched: Halving, c: int, num_evals: int) -> list:
  """The points (0-based) a rung after point c ranks runs on: those since the
  previous rung (`rank_by="mean"`), or c alone ("latest")."""
  if sched.rank_by == "latest":
    return [c]
  first = max((e + 1 for e in range(c) if ready(sched, e, num_evals)), default=0)
  return list(range(first, c + 1))


def window_scores(sched: Halving, runs: list, c: int, num_evals: int,
                  points: dict, returns: np.ndarray) -> np.ndarray:
  """[len(runs)] each run's score at the rung after point c: the mean of its
  evaluation returns over `rung_window` (`points`: (config, seed index, point) ->
  metrics of the points before c, as `Curves.points`; `returns`: point c's). A
  non-finite return in the window makes the score -inf."""
  window = rung_window(sched, c, num_evals)
  out = np.empty(len(runs))
  for i, (config, s) in enumerate(runs):
    vals = [_score(returns[i]) if e == c else
            _score(points[(config, s, e)].get("eval_return", math.nan)) for e in window]
    out[i] = float(np.mean(vals))
  return out


def survivors(sched: Halving, runs: list, returns: np.ndarray) -> list:
  """The configs that go on past a rung: the top 1/eta (at least one) of those in
  `runs` by mean over seeds of `returns` ([len(runs)], one score per run, as
  `window_scores` gives them)."""
  per: dict = {}
  for (config, _), r in zip(runs, returns):
    per.setdefault(config, []).append(_score(r))
  means = {k: float(np.mean(v)) for k, v in per.items()}
  keep = max(1, len(means) // sched.eta)
  ranked = sorted(means, key=lambda k: (-means[k], k))
  return sorted(ranked[:keep])


def lineage(lines: list, member: tuple, seeds: list) -> list:
  """The hyperparameter schedule that led to `member` = (config, seed index): for
  each point, the hyperparameters it ran with, following each copy back to the
  member it came from. [{"eval", "step", "member", "hparams"}] oldest first."""
  by = {(l["config"], l["seed"], l["eval"]): l for l in lines}
  config, s = member
  last = max((l["eval"] for l in lines if (l["config"], l["seed"]) ==
              (config, seeds[s])), default=-1)
  out, who = [], (config, seeds[s])
  for e in range(last, -1, -1):
    l = by.get((*who, e))
    if l is None:
      break
    out.append({"eval": e, "step": l["step"], "member": list(who),
                "hparams": l.get("hparams", {})})
    prev = by.get((*who, e - 1))
    if prev is not None and prev.get("copied_from") is not None:
      who = tuple(prev["copied_from"])   # before that point it was its source
  return out[::-1]
