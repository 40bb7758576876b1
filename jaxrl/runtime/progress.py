"""Progress on stderr: a tqdm bar on a terminal, plain lines elsewhere; shared by
`jaxrl.train` (per learning-curve point) and `jaxrl.sweep` (per chunk)."""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Callable, Optional, Sequence

import numpy as np


class Progress:
  """Steps done, steps/s, ETA and the best config so far; tqdm on a terminal,
  plain lines (at most one per `every_s` seconds, and the last) elsewhere."""

  def __init__(self, total_steps: int, labels: Sequence[str], *, enabled: bool = True,
               stream=None, every_s: float = 10.0):
    self.total = int(total_steps)
    self.labels = list(labels)
    self.stream = stream or sys.stderr
    self.enabled = enabled
    self.every_s = every_s
    self.done = 0
    self.t0 = None
    self.last_print = 0.0
    self.bar = None
    if enabled and getattr(self.stream, "isatty", lambda: False)():
      from tqdm import tqdm
      self.bar = tqdm(total=self.total, unit="step", unit_scale=True, file=self.stream,
                      dynamic_ncols=True, smoothing=0.1)

  def start(self, done: int = 0) -> None:
    """Starts the clock (after compilation, so steps/s is run time only)."""
    if self.t0 is None:
      self.t0 = time.perf_counter()
      self.done0 = done
    self.done = done
    if self.bar is not None:
      self.bar.n = done
      self.bar.refresh()

  def message(self, text: str) -> None:
    """A line about progress (compiling, batches): none when progress is off."""
    if self.enabled:
      self.notice(text)

  def notice(self, text: str) -> None:
    """A line that is no progress (where a resumed run goes on): printed also when
    progress is off, above the bar if there is one."""
    if self.bar is not None:
      self.bar.write(text)
    else:
      print(text, file=self.stream, flush=True)

  def update(self, done: int, best: Optional[tuple[int, float]]) -> None:
    if not self.enabled:
      return
    self.done = done
    best_s = (f"best {self.labels[best[0]]}: {best[1]:.1f}" if best is not None
              and math.isfinite(best[1]) else "")
    if self.bar is not None:
      self.bar.n = done
      self.bar.set_postfix_str(best_s, refresh=True)
      return
    now = time.perf_counter()
    if now - self.last_print < self.every_s and done < self.total:
      return
    self.last_print = now
    elapsed = max(now - (self.t0 or now), 1e-9)
    rate = (done - getattr(self, "done0", 0)) / elapsed
    eta = (self.total - done) / rate if rate > 0 else float("nan")
    print(f"[jaxrl] {100 * done / max(self.total, 1):5.1f}% {_si(done)}/{_si(self.total)} "
          f"steps  {_si(rate)} steps/s  ETA {_duration(eta)}  {best_s}".rstrip(),
          file=self.stream, flush=True)

  def close(self) -> None:
    if self.bar is not None:
      self.bar.close()


def _si(x: float) -> str:
  for unit, div in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
    if abs(x) >= div:
      return f"{x / div:.2f}{unit}"
  return f"{x:.0f}"


def _duration(s: float) -> str:
  if not math.isfinite(s):
    return "?"
  s = int(round(s))
  return f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"


class PointProgress:
  """`jaxrl.train`'s listener (`jaxrl.runtime.runner`): a `Progress` bar over the run's env
  steps (all seeds), moved at each learning-curve point, and the user's
  callback(point, metrics). The bar starts at the first point, after compilation,
  so its rate is the run's."""

  def __init__(self, enabled: bool, total: int, callback=None, stream=None):
    self.enabled, self.total, self.callback = enabled, int(total), callback
    self.stream = stream or sys.stderr
    self.bar: Optional[Progress] = None

  def __call__(self, point: int, metrics: dict) -> None:
    if self.enabled:
      done = int(np.sum(metrics["step"], dtype=np.int64))   # over seeds
      if self.bar is None:
        self.bar = Progress(self.total, [], stream=self.stream)
        self.bar.start(done)
      self.bar.update(done, None)
    if self.callback is not None:
      self.callback(point, metrics)

  def notice(self, text: str) -> None:
    if self.enabled:
      print(text, file=self.stream, flush=True)

  def close(self) -> None:
    if self.bar is not None:
      self.bar.close()


def progress_listener(progress: Any, callback: Any) -> Callable:
  """`jaxrl.train`'s progress= and callback=, checked: listen(what, config, num_seeds,
  start) -> the run's `PointProgress` (its first line said), or None when nothing
  listens. start: the points init= has run."""
  if progress is not None and not isinstance(progress, (bool, np.bool_)):
    raise TypeError(f"progress must be True, False or None (a bar on a terminal "
                    f"only), got {progress!r}")
  if callback is not None and not callable(callback):
    raise TypeError(f"callback must be a function callback(point, metrics), got "
                    f"{type(callback).__name__}")
  on = sys.stderr.isatty() if progress is None else bool(progress)

  def listen(what: str, config: Any, num_seeds: int, start: int):
    if not on and callback is None:
      return None
    from jaxrl.runtime.continuation import steps_per_point, steps_per_run
    spacing = steps_per_point(config)
    runs = (config.num_evals - start) * spacing
    asked = config.total_steps - start * spacing
    listener = PointProgress(on, steps_per_run(config) * num_seeds, callback)
    rounded = (f" (total_steps {asked:,} rounded up to whole iterations: "
               f"{config.num_evals - start} points of {spacing:,})" if runs != asked else "")
    listener.notice(f"[jaxrl] {what}: {num_seeds} seed(s) x {runs:,} env steps"
                    + (f" from step {start * spacing:,}" if start else "") + rounded)
    return listener
  return listen
