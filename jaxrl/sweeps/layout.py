"""How a sweep's runs are laid out in programs: pure functions of counts.

A run is `(config index, seed index)`. The runs of one group (one static `Config`)
are listed config-major and split into batches of one size, a multiple of the
device count; the last batch is padded with copies of its last run.
"""

from __future__ import annotations

from typing import NamedTuple, Optional, Sequence

from jaxrl.program import ceil_div

Run = tuple[int, int]        # (config index, seed index)


class Group(NamedTuple):
  """A group's runs and the batch size planned for them."""
  index: int
  runs: list               # [Run], config-major
  size: int                # runs per program


class Batch(NamedTuple):
  """One program call's runs, as run (`SweepResult.batches`)."""
  group: int
  runs: list               # [Run], at most `size`
  size: int                # runs per program, padding included


def group_runs(configs: Sequence[int], num_seeds: int) -> list:
  """Every (config, seed index) of a group, config-major."""
  return [(c, s) for c in configs for s in range(num_seeds)]


def batch_size(num_runs: int, num_devices: int, max_parallel: Optional[int]) -> int:
  """Runs per program: as few batches as `max_parallel` allows, split evenly, each
  rounded up to a multiple of the device count."""
  cap = min(max_parallel or num_runs, num_runs)
  num_batches = ceil_div(num_runs, cap)
  return ceil_div(ceil_div(num_runs, num_batches), num_devices) * num_devices


def groups(group_configs: Sequence[Sequence[int]], num_seeds: int, num_devices: int,
           max_parallel: Optional[int], sizes: dict) -> list:
  """[Group] of a plan's groups; `sizes` (group -> batch size, as a resumed sweep
  ran them) takes precedence over the planned size."""
  out = []
  for g, configs in enumerate(group_configs):
    runs = group_runs(configs, num_seeds)
    out.append(Group(g, runs, sizes.get(g, batch_size(len(runs), num_devices,
                                                        max_parallel))))
  return out


def split(runs: list, size: int) -> list:
  """Consecutive batches of at most `size` runs."""
  return [runs[i:i + size] for i in range(0, len(runs), size)]


def pad(runs: list, size: int) -> list:
  """`runs` filled up to `size` with copies of its last run."""
  return runs + [runs[-1]] * (size - len(runs))


def halve(size: int, num_devices: int) -> int:
  """Half a batch size, kept a multiple of the device count (at least one each)."""
  return max(num_devices, (size // 2 // num_devices) * num_devices)


def batch_of_run(layout: Sequence[Group]) -> dict:
  """Run -> (group, batch index) in which it runs."""
  where = {}
  for group in layout:
    for b, batch in enumerate(split(group.runs, group.size)):
      for run in batch:
        where[run] = (group.index, b)
  return where


def divisor_at_most(n: int, k: int) -> int:
  """The largest divisor of n that is <= k (chunks per program call)."""
  return max(d for d in range(1, min(n, k) + 1) if n % d == 0)
