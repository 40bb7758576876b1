"""Search spaces: grids (lists) and distributions (random search).

    space = {"lr": [3e-4, 1e-3, 3e-3]}                      # grid: 3 configs
    space = {"lr": LogUniform(1e-4, 1e-2), "gamma": Uniform(0.95, 0.999)}
    space = {"ent_coef": [0.0, 0.01], "lr": LogUniform(1e-4, 1e-2)}   # grid x samples

A list is a grid axis; the configs are the product of all grid axes. A
distribution is sampled `num_samples` times (with a seed, so a sweep is
reproducible); with both, every grid point gets the same `num_samples` draws.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import numbers
from typing import Any, Sequence

import numpy as np


@dataclasses.dataclass(frozen=True)
class Uniform:
  """Uniform on [low, high]."""
  low: float
  high: float

  def __post_init__(self):
    _check_bounds(self, self.low, self.high)

  def sample(self, rng: np.random.Generator) -> float:
    return float(rng.uniform(self.low, self.high))

  def to_json(self) -> dict:
    return {"dist": "uniform", "low": self.low, "high": self.high}


@dataclasses.dataclass(frozen=True)
class LogUniform:
  """log-uniform on [low, high], low > 0 (learning rates, coefficients)."""
  low: float
  high: float

  def __post_init__(self):
    _check_bounds(self, self.low, self.high)
    if self.low <= 0:
      raise ValueError(f"LogUniform needs low > 0, got low={self.low!r}")

  def sample(self, rng: np.random.Generator) -> float:
    return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))

  def to_json(self) -> dict:
    return {"dist": "loguniform", "low": self.low, "high": self.high}


@dataclasses.dataclass(frozen=True)
class Choice:
  """One of `values`, uniformly."""
  values: tuple

  def __post_init__(self):
    if not isinstance(self.values, (list, tuple)) or not self.values:
      raise ValueError(f"Choice needs a non-empty list of values, got {self.values!r}")
    object.__setattr__(self, "values", tuple(self.values))

  def sample(self, rng: np.random.Generator) -> Any:
    return self.values[int(rng.integers(len(self.values)))]

  def to_json(self) -> dict:
    return {"dist": "choice", "values": list(self.values)}


DISTRIBUTIONS = {"uniform": Uniform, "loguniform": LogUniform, "choice": Choice}
Distribution = (Uniform, LogUniform, Choice)


def _check_bounds(dist, low, high) -> None:
  for name, v in (("low", low), ("high", high)):
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
      raise TypeError(f"{type(dist).__name__} {name} must be a finite number, got {v!r}")
  if not low < high:
    raise ValueError(f"{type(dist).__name__} needs low < high, got low={low!r}, "
                     f"high={high!r}")


def from_json(value: Any, name: str) -> Any:
  """A space entry from a config file: a list, or {dist = ..., low, high | values}."""
  if isinstance(value, dict):
    kind = value.get("dist")
    if kind not in DISTRIBUTIONS:
      raise ValueError(f"space.{name}: 'dist' must be one of {sorted(DISTRIBUTIONS)}, "
                       f"got {kind!r}")
    args = {k: v for k, v in value.items() if k != "dist"}
    fields = [f.name for f in dataclasses.fields(DISTRIBUTIONS[kind])]
    unknown = sorted(set(args) - set(fields))
    missing = sorted(set(fields) - set(args))
    if unknown or missing:
      raise ValueError(f"space.{name}: a {kind} distribution takes {fields}; "
                       f"unknown {unknown}, missing {missing}")
    try:
      return DISTRIBUTIONS[kind](**args)
    except (TypeError, ValueError) as e:
      raise type(e)(f"space.{name}: {e}") from None
  return value


MAX_CONFIGS = 100_000  # configs one sweep may hold (each is a row of the summary)


def expand(space: dict, num_samples: int | None = None, seed: int = 0) -> list[dict]:
  """The list of configs (dicts name -> value) a space stands for.

  Args:
    space: name -> list (grid axis) or distribution.
    num_samples: draws of the distributions (required when there are any).
    seed: seed of the random-search draws.
  """
  if not isinstance(space, dict):
    raise TypeError(f"space must be a dict of name -> list or distribution, got "
                    f"{type(space).__name__}")
  grid, dists = {}, {}
  for name, v in space.items():
    if isinstance(v, Distribution):
      dists[name] = v
    elif isinstance(v, (list, tuple)):
      if not v:
        raise ValueError(f"space.{name} is an empty list")
      grid[name] = list(v)
    else:
      raise TypeError(f"space.{name} must be a list (grid) or a distribution "
                      f"(Uniform, LogUniform, Choice), got {v!r}; a single value "
                      "belongs with the fixed settings")
  if dists and num_samples is None:
    raise ValueError(f"space has distributions ({', '.join(dists)}): give num_samples, "
                     "the number of random draws")
  if num_samples is not None:
    if isinstance(num_samples, bool) or not isinstance(num_samples, numbers.Integral) \
        or num_samples < 1:
      raise ValueError(f"num_samples must be an integer >= 1, got {num_samples!r}")
    if not dists:
      raise ValueError("num_samples is given but space has no distribution to sample")
  count = math.prod(len(v) for v in grid.values()) * (num_samples or 1)
  if count > MAX_CONFIGS:
    sizes = " x ".join(f"{len(v)} ({k})" for k, v in grid.items())
    raise ValueError(f"the space stands for {count:,} configs ({sizes}"
                     f"{f' x {num_samples} draws' if num_samples else ''}), more than "
                     f"the {MAX_CONFIGS:,} a sweep takes: use random search "
                     "(distributions with num_samples) or a coarser grid")
  points = [dict(zip(grid, combo)) for combo in itertools.product(*grid.values())]
  if not dists:
    return points
  rng = np.random.default_rng(seed)
  draws = [{n: d.sample(rng) for n, d in dists.items()} for _ in range(num_samples)]
  return [{**p, **d} for p in points for d in draws]


def swept_names(space: dict) -> list[str]:
  """The names a space varies, in order."""
  return list(space)


def to_json(space: dict) -> dict:
  return {k: (v.to_json() if isinstance(v, Distribution) else list(v))
          for k, v in space.items()}


def is_number_axis(values: Sequence[Any]) -> bool:
  return all(isinstance(v, numbers.Real) and not isinstance(v, bool) for v in values)
