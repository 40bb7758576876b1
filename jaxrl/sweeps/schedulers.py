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

Each scheduler is one `act(...)` on the sweep's one loop (`jaxrl.sweeps.population`):
after every learning-curve point it records what each run's metric line says and
may change the population (PBT: an exploit gather and new hyperparameters;
halving: the survivors' gather). A plain sweep runs the same loop with `NEVER`,
which never acts. Halving lives in `jaxrl.sweeps.halving`.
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
from jaxrl.sweeps import space as space_mod
from jaxrl.sweeps.curves import finite_score
from jaxrl.sweeps import summary as summ
from jaxrl.sweeps.halving import (RANK_BY, Halving, block_size, configs_left,
                                  rung_window, survivors, window_scores)

__all__ = ["PBT", "Halving", "NEVER", "make", "record", "ready", "pbt_step", "exploit",
           "lineage", "block_size", "configs_left", "rung_window", "window_scores",
           "survivors"]

NAMES = ("pbt", "halving")


class Never:
  """A plain sweep's scheduler: it records nothing in the metric lines and never
  changes the population."""
  name = None

  def act(self, pop, plan, c, num_evals, returns, curves) -> tuple[None, bool]:
    return None, False


NEVER = Never()


@dataclasses.dataclass(frozen=True)
class PBT:
  """Population-based training (see the module docstring)."""
  ready_every: int = 2
  fraction: float = 0.25
  resample_probability: float = 0.25
  perturb: tuple = (0.8, 1.2)
  seed: int = 0
  name: str = "pbt"

  def ready(self, c: int, num_evals: int) -> bool:
    """Whether members are ranked and replaced after point c (0-based) of a run."""
    done = c + 1
    return done < num_evals and done % self.ready_every == 0

  def check(self, plan) -> None:
    traced = [k for k in plan.swept if k not in plan.static_swept]
    if not traced:
      raise ValueError("PBT perturbs traced hyperparameters, and this space sweeps "
                       "none: add one (e.g. lr) to the space")
    for name, v in (("fraction", self.fraction),
                    ("resample_probability", self.resample_probability)):
      if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TypeError(f"{name} must be a number, got {v!r}")
    if not 0 < self.fraction <= 0.5:
      raise ValueError(f"fraction must lie in (0, 0.5] (bottom and top fractions must "
                       f"not overlap), got {self.fraction}")
    if not 0 <= self.resample_probability <= 1:
      raise ValueError(f"resample_probability must lie in [0, 1], got "
                       f"{self.resample_probability}")
    if not self.perturb or any(isinstance(f, bool) or not isinstance(f, (int, float))
                               or f <= 0 for f in self.perturb):
      raise ValueError(f"perturb must be positive factors like (0.8, 1.2), got "
                       f"{self.perturb}")
    checks.seed(self.seed, "scheduler seed")
    members = len(plan.configs) * len(plan.seeds)
    if members * self.fraction < 1:
      raise ValueError(f"PBT with {members} members and fraction {self.fraction} "
                       "replaces nobody: use more configs or seeds, or a larger fraction")
    for name in traced:
      _check_bounds(plan, name)

  def check_batch(self, size: int, runs: int) -> None:
    """PBT exploits across the whole population: one program call must hold it."""
    if size < runs:
      raise ValueError(f"a {self.name} scheduler needs every run in one program; the "
                       f"{runs} runs were split into batches of {size} (max_parallel, "
                       "or the memory estimate): use fewer configs or seeds, or give "
                       "max_parallel >= the number of runs")

  def act(self, pop, plan, c: int, num_evals: int, returns: np.ndarray,
          curves) -> tuple[dict, bool]:
    """(what each member's line records, whether it acted) after point c: every
    `ready_every` points the bottom members take a top member's state (`exploit`,
    its key folded with a salt of member and point, not of the padded batch size,
    so a copy is the same on any number of devices) and explored hyperparameters."""
    del curves
    live, extra = pop.live, pop.records(plan.swept)
    if not self.ready(c, num_evals):
      return extra, False
    current = {n: np.asarray(getattr(pop.hparams, n)) for n in plan.swept}
    src, new, copies = pbt_step(self, plan, c, returns, current, len(live))
    for i, j in copies.items():
      extra[i]["copied_from"] = [live[j][0], plan.seeds[live[j][1]]]
      extra[i]["next_hparams"] = {n: float(new[n][i]) for n in plan.swept}
    salt = np.arange(pop.size, dtype=np.uint32) + np.uint32((c * len(live)) % 2**31)
    pop.states = [pop.jit(exploit)(pop.states[0], jnp.asarray(src), jnp.asarray(salt))]
    pop.set_hparams(dataclasses.replace(pop.hparams, **new))
    return extra, True

  def rank(self, rows: list, lines: list) -> list:
    """The summary's ranking: by IQM of the final returns."""
    del lines
    return summ.rank(rows)

  def summary(self, plan, curves, lines: list) -> dict:
    """The best member, how many exploits, and its hyperparameter schedule."""
    scores = {run: (v if v is not None and np.isfinite(v) else -np.inf)
              for run, v in curves.latest.items()}
    member = max(scores, key=lambda r: (scores[r], -r[0], -r[1]))
    return {"best_member": {"config": member[0], "seed": plan.seeds[member[1]],
                            "final_return": curves.latest.get(member)},
            "exploits": sum(1 for l in lines if l.get("copied_from") is not None),
            "schedule": lineage(lines, member, plan.seeds)}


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
  sched.check(plan)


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
  return sched.ready(c, num_evals)


# --------------------------------------------------------------------- PBT
def pbt_step(sched: PBT, plan, c: int, returns: np.ndarray, hp: dict,
             real: int) -> tuple[np.ndarray, dict, dict]:
  """(src [B], new hparams name -> [B], {copier: source}) at point c.

  returns: [B] latest eval_return per member (padding last, `real` members);
  hp: name -> [B] float32, the traced values each member ran with."""
  B = len(returns)
  rng = np.random.default_rng([sched.seed, c])
  order = sorted(range(real), key=lambda i: (finite_score(returns[i]), -i))  # worst first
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
