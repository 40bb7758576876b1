"""A sweep validated and resolved before anything compiles: `make_plan` -> `Plan`.

Every config of the space is checked (names, types, ranges) and split into its
static `Config` and traced `HParams`; configs that share a `Config` form one group,
run as one compiled program.
"""

from __future__ import annotations

import dataclasses
import json
from typing import Any, Optional, Sequence, Union

from envs import checks
from jaxrl import algorithms
from jaxrl.runtime import runner
from jaxrl.sweeps import space as space_mod, summary as summ
from jaxrl.sweeps.rundir import jsonable


@dataclasses.dataclass
class Plan:
  """A validated sweep, resolved down to each config's static and traced settings."""
  algo: str
  env_name: str
  env_kwargs: dict
  spec: Any
  env: Any
  env_params: Any
  seeds: list
  space: dict
  num_samples: Optional[int]
  sample_seed: int
  total_steps: Optional[int]
  fixed: dict
  configs: list            # swept values per config
  settings: list           # every setting per config (defaults, fixed, swept)
  statics: list            # Config per config
  hparams: list            # HParams per config
  groups: list             # [(Config, [config indices])]
  env_key: Any = None      # the env's key in jaxrl.runtime.compiled (name + kwargs, or value)

  @property
  def swept(self) -> list:
    return list(self.space)

  @property
  def static_swept(self) -> list:
    names = set(algorithms.field_names(self.spec.config_cls))
    return [k for k in self.space if k in names]

  def labels(self) -> list:
    return [f"c{i}" + ("" if not c else " " + ", ".join(f"{k}={summ._fmt(v)}"
                                                        for k, v in c.items()))
            for i, c in enumerate(self.configs)]

  def resolved(self) -> dict:
    """What defines the computation, as JSON (the run directory's config.json)."""
    return {"algo": self.algo, "env": self.env_name, "env_kwargs": self.env_kwargs,
            "seeds": self.seeds, "space": space_mod.to_json(self.space),
            "num_samples": self.num_samples, "sample_seed": self.sample_seed,
            "total_steps": self.total_steps, "fixed": jsonable(self.fixed),
            "configs": jsonable(self.configs),
            "settings": [jsonable(s) for s in self.settings],
            "groups": [idx for _, idx in self.groups]}


def make_plan(algo: str, env: Union[str, tuple], space: Optional[dict] = None, *,
              seeds: Union[int, Sequence[int]] = 3, total_steps: Optional[int] = None,
              num_samples: Optional[int] = None, sample_seed: int = 0,
              env_kwargs: Optional[dict] = None, **fixed: Any) -> Plan:
  """Validates a sweep eagerly (names, types, ranges of every config) -> Plan."""
  checks.one_of(algo, "algorithm", algorithms.ALGORITHMS)
  spec = algorithms.ALGORITHMS[algo]
  space = dict(space or {})
  seeds = _seed_list(seeds)
  checks.seed(sample_seed, "sample_seed")
  _check_names(spec, algo, space, fixed)
  env_kwargs = algorithms.env_arguments(spec, env, env_kwargs)
  env_name, env_obj, params = algorithms.resolve_env(env, env_kwargs)
  configs = space_mod.expand(space, num_samples, sample_seed)
  base = {**spec.defaults(env_name), **fixed}
  if total_steps is not None:
    base["total_steps"] = total_steps
  settings, statics, hps = _resolve(spec, configs, base, env_obj, params)
  groups: dict = {}
  for i, config in enumerate(statics):
    groups.setdefault(config, []).append(i)
  return Plan(algo=algo, env_name=env_name, env_kwargs=dict(env_kwargs or {}),
              spec=spec, env=env_obj, env_params=params, seeds=seeds, space=space,
              num_samples=num_samples, sample_seed=sample_seed, total_steps=total_steps,
              fixed=dict(fixed), configs=configs, settings=settings, statics=statics,
              hparams=hps, groups=list(groups.items()),
              env_key=runner.env_identity(env, env_kwargs, env_obj))


def _check_names(spec, algo: str, space: dict, fixed: dict) -> None:
  """Every swept or fixed name is a setting of `algo`, given once, not total_steps."""
  known = algorithms.field_names(spec.config_cls) + algorithms.field_names(spec.hparams_cls)
  for name in list(space) + list(fixed):
    if name not in known:
      where = "space" if name in space else "setting"
      raise ValueError(f"unknown {where} {name!r} for {algo}{checks.suggest(name, known)}")
  both = sorted(set(space) & set(fixed))
  if both:
    raise ValueError(f"{both} given both in the space and as fixed settings")
  if "total_steps" in space:
    raise ValueError("total_steps cannot be swept (it fixes the learning-curve x axis)")
  for name in algorithms.CODE_SETTINGS:
    if name in space or fixed.get(name) is not None:
      raise ValueError(f"{name}= (your own flax module) is not for sweeps, which record "
                       "every setting as JSON; use jaxrl.train or jaxrl.make_train")


def _resolve(spec, configs: list, base: dict, env, params) -> tuple[list, list, list]:
  """(settings, Config, HParams) per config, each validated, errors naming it."""
  settings, statics, hps = [], [], []
  for i, c in enumerate(configs):
    try:
      config, hp = algorithms.split_settings(spec, {**base, **c})
      spec.validate(config, hp, env, params)
    except (ValueError, TypeError) as e:
      label = ", ".join(f"{k}={v!r}" for k, v in c.items())
      raise type(e)(f"config {i} ({label}): {e}" if c else str(e)) from None
    settings.append({**{f.name: getattr(config, f.name)
                        for f in dataclasses.fields(config)
                        if f.name not in algorithms.CODE_SETTINGS},
                     **{f.name: getattr(hp, f.name) for f in dataclasses.fields(hp)}})
    statics.append(config)
    hps.append(hp)
  return settings, statics, hps


def _seed_list(seeds) -> list:
  if isinstance(seeds, (list, tuple)):
    out = [checks.seed(s, "seed") for s in seeds]
    if not out or len(set(out)) != len(out):
      raise ValueError(f"seeds must be a non-empty list of distinct integers, got {seeds}")
    return out
  n = checks.int_at_least(seeds, "seeds", 1)
  checks.seed(n - 1, "the largest seed (seeds - 1)")
  return list(range(n))


def from_record(rec: dict, source: str = "config.json") -> Plan:
  """The Plan of a `Plan.resolved()` record (a run directory's config.json), rebuilt
  with today's code; refused when that resolves any config's settings differently
  from the record (changed defaults would evaluate another agent than was run)."""
  try:
    space = {k: space_mod.from_json(v, k) for k, v in rec["space"].items()}
    plan = make_plan(rec["algo"], rec["env"], space, seeds=rec["seeds"],
                     total_steps=rec.get("total_steps"), num_samples=rec["num_samples"],
                     sample_seed=rec["sample_seed"], env_kwargs=rec["env_kwargs"] or None,
                     **rec["fixed"])
  except KeyError as e:
    raise ValueError(f"{source}: the record lacks {e.args[0]!r}") from None
  _same_as_recorded(plan, rec, source)
  return plan


def _same_as_recorded(plan: Plan, rec: dict, source: str) -> None:
  now = json.loads(json.dumps(plan.resolved()))
  for key in ("configs", "groups"):
    if key in rec and rec[key] != now[key]:
      raise ValueError(f"{source}: today's code resolves the sweep's {key} differently "
                       f"from the record ({rec[key]} recorded, {now[key]} now)")
  for c, (old, new) in enumerate(zip(rec.get("settings", []), now["settings"])):
    diff = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
    if diff:
      said = "; ".join(f"{k}: recorded {old.get(k)!r}, now {new.get(k)!r}"
                       for k in diff[:4])
      raise ValueError(
          f"{source}: config {c} was run with settings that today's code resolves "
          f"differently ({said}{'; ...' if len(diff) > 4 else ''}): the learner's "
          "defaults or fields changed since the run, so it cannot be rebuilt as it "
          "was; use the jaxrl version that wrote it")
