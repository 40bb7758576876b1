"""Timing, plots, machine description and result files shared by the suites."""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import os
import platform
import re
import socket
import statistics
import subprocess
import time
from typing import Any, Callable, Optional

import jax


def timeit(fn: Callable[[], Any], *, reps: int = 5, warmup: int = 1) -> dict:
  """Median wall time of `fn()` (blocked until ready) after `warmup` calls.

  Returns {"median_s", "min_s", "max_s", "reps", "first_s", "cores"}; first_s is
  the first warm-up call, which includes compilation; cores is the median of the
  process's CPU seconds over wall seconds per call (1.0: one core busy).
  """
  return timeit_interleaved({"fn": fn}, reps=reps, warmup=warmup)["fn"]


def timeit_interleaved(fns: dict, *, reps: int = 5, warmup: int = 1) -> dict:
  """`timeit` for several functions measured in turns (A B A B ...), so drift in
  a shared machine's speed hits each alike; name -> the same fields as timeit."""
  first, times, cores = {}, {k: [] for k in fns}, {k: [] for k in fns}
  for k, fn in fns.items():
    for i in range(warmup):
      t = seconds(fn)
      if i == 0:
        first[k] = t
  for _ in range(reps):
    for k, fn in fns.items():
      cpu = time.process_time()
      times[k].append(seconds(fn))
      cores[k].append((time.process_time() - cpu) / max(times[k][-1], 1e-9))
  return {k: {"median_s": statistics.median(v), "min_s": min(v), "max_s": max(v),
              "reps": reps, "first_s": first.get(k),
              "cores": statistics.median(cores[k])} for k, v in times.items()}


def seconds(fn: Callable[[], Any]) -> float:
  """Wall time of one `fn()` call, blocked until its result is ready."""
  t = time.perf_counter()
  jax.block_until_ready(fn())
  return time.perf_counter() - t


def compile_timed(jitted, *args) -> tuple[Any, float]:
  """(`jitted` lowered and compiled for `args`, the seconds that took)."""
  t = time.perf_counter()
  compiled = jitted.lower(*args).compile()
  return compiled, time.perf_counter() - t


def pyplot():
  """matplotlib.pyplot on the Agg backend (files only, no display)."""
  import matplotlib  # pylint: disable=import-outside-toplevel
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt  # pylint: disable=import-outside-toplevel
  return plt


def save_plot(fig, path: str) -> str:
  """Lays out `fig`, writes it to `path` (120 dpi, folders made) and closes it."""
  fig.tight_layout()
  _make_parent(path)
  fig.savefig(path, dpi=120)
  pyplot().close(fig)
  return path


def _make_parent(path: str) -> None:
  os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)


def machine() -> dict:
  """What the figures were measured on."""
  cpu = platform.processor()
  try:
    with open("/proc/cpuinfo") as f:
      cpu = next(l.split(":", 1)[1].strip() for l in f if l.startswith("model name"))
  except (OSError, StopIteration):
    pass
  mem = None
  try:
    with open("/proc/meminfo") as f:
      mem = int(next(l.split()[1] for l in f if l.startswith("MemTotal"))) / 2**20
  except (OSError, StopIteration):
    pass
  versions = {"python": platform.python_version()}
  for dist in ("jax", "jaxlib", "numpy", "brax", "flax", "optax", "gymnax", "mujoco",
               "mujoco-mjx", "playground", "pymdptoolbox"):
    try:
      versions[dist] = importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
      versions[dist] = None
  return {"host": socket.gethostname(), "cpu": cpu, "cores": os.cpu_count(),
          "memory_gib": round(mem, 1) if mem else None, "versions": versions,
          "devices": [str(d) for d in jax.devices()],
          "load_avg": _load_avg(), **git_commit(),
          "date": datetime.datetime.now().isoformat(timespec="seconds")}


def _load_avg() -> Optional[list]:
  """The 1, 5 and 15 minute load averages (a busy host slows every figure)."""
  try:
    return [round(x, 2) for x in os.getloadavg()]
  except OSError:
    return None


def git_commit() -> dict:
  """{"commit": HEAD's hash or None, "dirty": whether tracked files differ from it}
  of the checkout this module is in."""
  root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
  def git(*args):
    try:
      return subprocess.run(["git", "-C", root, *args], capture_output=True, text=True,
                            timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
      return None
  commit = git("rev-parse", "HEAD")
  status = git("status", "--porcelain", "--untracked-files=no") if commit else None
  return {"commit": commit or None, "dirty": bool(status) if commit else None}


def peak_rss_gib() -> float:
  """Peak resident memory of this process so far."""
  import resource  # pylint: disable=import-outside-toplevel
  return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20


def write_json(path: str, data: dict) -> str:
  _make_parent(path)
  with open(path, "w") as f:
    json.dump(data, f, indent=2, default=float)
  return path


def replace_block(path: str, begin: str, end: str, body: str) -> str:
  """Rewrites the one block of file `path` between the lines `begin` and `end`
  (kept) with `body`: how the README's figures are regenerated from result files."""
  with open(path) as f:
    text = f.read()
  new, n = re.subn(re.escape(begin) + ".*?" + re.escape(end),
                   lambda m: f"{begin}\n{body}\n{end}", text, flags=re.S)
  if n != 1:
    raise ValueError(f"{path} must hold one {begin} ... {end} block, found {n}")
  with open(path, "w") as f:
    f.write(new)
  return path


def table(rows: list[dict], columns: list[str]) -> str:
  """A Markdown table of `rows` restricted to `columns`."""
  fmt = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)
  out = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
  out += ["| " + " | ".join(fmt(r.get(c, "")) for c in columns) + " |" for r in rows]
  return "\n".join(out)


def main(suite: str, doc: str, run, report, commands: Optional[dict] = None) -> None:
  """The command line every suite shares: --quick, --out; prints and writes JSON.
  `commands` are a suite's own actions instead of a run, {flag: (metavars, help,
  fn)}: `--flag A B` calls fn("A", "B") (e.g. rows added to a finished file)."""
  import argparse  # pylint: disable=import-outside-toplevel
  p = argparse.ArgumentParser(description=doc.splitlines()[0])
  p.add_argument("--quick", action="store_true")
  p.add_argument("--out", default=os.path.join("benchmarks", "results", "latest"))
  own = p.add_mutually_exclusive_group()
  for flag, (metavars, help_, _) in (commands or {}).items():
    own.add_argument(flag, nargs=len(metavars), metavar=metavars, help=help_)
  args = p.parse_args()
  for flag, (_, _, fn) in (commands or {}).items():
    given = getattr(args, flag.lstrip("-").replace("-", "_"))
    if given is not None:
      fn(*given)
      return
  res = {"suite": suite, "quick": args.quick, "machine": machine(),
         **run(args.quick, args.out)}
  print(report(res))
  print("wrote", write_json(os.path.join(args.out, f"{suite}.json"), res))
