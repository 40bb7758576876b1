"""Host side of a sweep's metrics: JSONL lines, TensorBoard and W&B runs (progress:
`jaxrl.runtime.progress`).

Every evaluation point of every (config, seed) becomes one JSON line,

    {"config": 2, "seed": 1, "eval": 4, "step": 51200, "eval_return": 812.5, ...}

appended (and flushed) as it arrives, so a killed run keeps what it logged and
memory does not grow with the number of steps. Only the latest point of each run
and the final returns stay in memory for the progress line and the summary.
"""

from __future__ import annotations

import json
import math
import os
from typing import Optional, Sequence

import numpy as np

METRICS_FILE = "metrics.jsonl"


def _clean(v: float) -> Optional[float]:
  v = float(v)
  return v if math.isfinite(v) else None


class MetricsLog:
  """Appends metric lines to `<out>/metrics.jsonl`, and to optional TensorBoard
  runs and W&B runs (`wandb`: a `wandb_log.WandbRuns`, which needs no `out`)."""

  def __init__(self, out: Optional[str], *, tensorboard: bool = False,
               labels: Sequence[str] = (), wandb=None):
    self.out = out
    self.file = None
    self.labels = list(labels)
    self.tensorboard = tensorboard and out is not None
    self.writers: dict = {}
    self.wandb = wandb
    if out is not None:
      self.file = open(os.path.join(out, METRICS_FILE), "a", encoding="utf-8")

  def write(self, config: int, seed: int, c: int, values: dict,
            extra: Optional[dict] = None) -> None:
    """One point's line; `extra` (JSON values, e.g. a scheduler's hparams and
    copied_from) goes in as it is."""
    line = {"config": config, "seed": seed, "eval": c,
            **{k: (int(v) if k in ("step", "episodes", "diverged_at") else _clean(v))
               for k, v in values.items()}, **(extra or {})}
    if self.file is not None:
      self.file.write(json.dumps(line) + "\n")
    if self.tensorboard:
      w = self._writer(config, seed)
      for k, v in values.items():
        if k not in ("step", "diverged_at") and math.isfinite(float(v)):
          w.add_scalar(k, float(v), int(values["step"]))
    if self.wandb is not None:
      self.wandb.log(config, seed, c, values, extra)

  def flush(self) -> None:
    if self.file is not None:
      self.file.flush()
      os.fsync(self.file.fileno())
    for w in self.writers.values():
      w.flush()

  def _writer(self, config: int, seed: int):
    key = (config, seed)
    if key not in self.writers:
      from tensorboardX import SummaryWriter  # comes with brax
      name = f"config-{config}-seed-{seed}"
      self.writers[key] = SummaryWriter(os.path.join(self.out, "tensorboard", name))
    return self.writers[key]

  def close(self) -> None:
    """Flushes and closes every sink; W&B runs still open are finished (as failed:
    the sweep stopped before their last point) even when a file fails to close."""
    try:
      self.flush()
      if self.file is not None:
        self.file.close()
        self.file = None
      for w in self.writers.values():
        w.close()
      self.writers.clear()
    finally:
      if self.wandb is not None:
        wandb, self.wandb = self.wandb, None
        wandb.close()


class DamagedMetrics(ValueError):
  """metrics.jsonl holds a line that cannot be read and is not a torn last line."""


def read_lines(out: str) -> list[dict]:
  """Every metric line of `<out>/metrics.jsonl`.

  Only a torn last line (a process killed mid-write: no newline at its end) is
  dropped. Any other line that is not a JSON object with config, seed and eval is
  refused with its line number (`DamagedMetrics`): dropping it, or everything
  after it, would lose runs' points that their checkpoints have already passed.
  """
  path = os.path.join(out, METRICS_FILE)
  if not os.path.exists(path):
    return []
  with open(path, "rb") as f:
    raw = f.read()
  rows = raw.split(b"\n")
  torn = rows.pop()  # b"" when the file ends with a newline
  lines = []
  for i, row in enumerate(rows, start=1):
    lines.append(_parse(row, path, i))
  if torn.strip():
    try:  # a last line cut exactly before its newline is whole
      lines.append(_parse(torn, path, len(rows) + 1))
    except DamagedMetrics:
      pass  # torn mid-line by a kill: dropped (its point is computed again)
  return lines


_ADDRESS = ("config", "seed", "eval")


def _parse(row: bytes, path: str, number: int) -> dict:
  try:
    line = json.loads(row.decode("utf-8"))
  except (UnicodeDecodeError, json.JSONDecodeError) as e:
    raise DamagedMetrics(
        f"{path}: line {number} is damaged ({e}); only a torn last line can be "
        "dropped. Repair or remove that line (every later point is kept), then "
        "resume again") from None
  if not isinstance(line, dict) or any(
      not isinstance(line.get(k), int) or isinstance(line.get(k), bool) for k in _ADDRESS):
    raise DamagedMetrics(
        f"{path}: line {number} is not a metric line (a JSON object with integer "
        f"config, seed and eval): {row[:80]!r}")
  return line


def truncate(out: str, keep) -> list[dict]:
  """Rewrites metrics.jsonl with only the lines `keep(line)` accepts (atomically:
  a temporary file, fsynced, renamed over the old one). Nothing is written when
  every line is kept and the file ends cleanly (a finished run stays untouched)."""
  path = os.path.join(out, METRICS_FILE)
  every = read_lines(out)
  lines = [l for l in every if keep(l)]
  if len(lines) == len(every) and _ends_cleanly(path):
    return lines
  tmp = path + ".tmp"
  with open(tmp, "w", encoding="utf-8") as f:
    for l in lines:
      f.write(json.dumps(l) + "\n")
    f.flush()
    os.fsync(f.fileno())
  os.replace(tmp, path)
  return lines


def _ends_cleanly(path: str) -> bool:
  """The file is empty, absent or ends with a newline (no torn last line)."""
  if not os.path.exists(path) or os.path.getsize(path) == 0:
    return True
  with open(path, "rb") as f:
    f.seek(-1, os.SEEK_END)
    return f.read(1) == b"\n"


def best_so_far(latest: dict) -> Optional[tuple[int, float]]:
  """(config, mean over seeds of the latest eval_return), the best config so far.
  `latest` maps (config, seed) -> last eval_return."""
  per: dict[int, list] = {}
  for (c, _), v in latest.items():
    if v is not None and np.isfinite(v):
      per.setdefault(c, []).append(v)
  if not per:
    return None
  c = max(per, key=lambda k: np.mean(per[k]))
  return c, float(np.mean(per[c]))
