"""Weights & Biases logging of a sweep: one W&B run per (config, seed).

    jaxrl.sweep("ppo", "gymnax/CartPole-v1", {"lr": [3e-4, 1e-3]}, seeds=3,
                wandb="my-project")                  # or wandb=True, or a dict
    jaxrl train --algo ppo --env gymnax/CartPole-v1 --wandb --wandb-project my-project

Each run's W&B config holds every setting of its config (defaults, fixed and
swept), its seed, the algorithm and the env; its metrics are logged against
`env_step` (the run's env steps at that learning-curve point), the x axis of
every chart. A run is finished when its last point arrives (or a halving rung
stops it); a sweep that ends early (an error, an interrupt) finishes the runs
still open with exit code 1. Only process 0 logs. Runs are grouped by the run
directory's name, and their ids are kept in `<out>/wandb_runs.json`, so a resumed
sweep appends to the same W&B runs. W&B's own files go under `$WANDB_DIR`, else
under the run directory (`<out>/wandb/`), else the working directory.

wandb is imported only when asked for (the `wandb` extra:
`pip install 'jaxrl[wandb]'`). Online mode needs credentials (`wandb login` or
`WANDB_API_KEY`), looked up before anything is written. Offline logging, for
machines without network or for tests: `WANDB_MODE=offline` (later
`wandb sync <out>/wandb/offline-run-*`).
"""

from __future__ import annotations

import json
import math
import os
import secrets
from typing import Any, Optional

from envs import checks

IDS_FILE = "wandb_runs.json"
MIN_VERSION = (0, 19, 10)   # wandb.init(reinit="create_new"): runs open side by side
INSTALL = "pip install 'jaxrl[wandb]' (or pip install 'wandb>=0.19.10')"
# dict keys a user may give (passed on to wandb.init); the rest are jaxrl's.
INIT_KEYS = {"project": str, "entity": str, "group": str, "tags": list, "notes": str,
             "mode": str, "dir": str}
MODES = ("online", "offline", "disabled")
DEFAULT_PROJECT = "jaxrl"


def options(value: Any) -> Optional[dict]:
  """The `wandb` run option checked eagerly -> wandb.init arguments (None: off).

  Args:
    value: False/None (no W&B), True (project `$WANDB_PROJECT`, else "jaxrl"), a
      project name, or a dict with any of project, entity, group, tags, notes,
      mode ('online', 'offline', 'disabled') and dir.
  Raises ImportError naming the extra when wandb is not installed.
  """
  if value is None or value is False:
    return None
  if value is True:
    opts = {}
  elif isinstance(value, str):
    if not value.strip():
      raise ValueError("wandb must be True, a project name or a dict; got an empty "
                       "project name")
    opts = {"project": value}
  elif isinstance(value, dict):
    opts = _checked_dict(value)
  else:
    raise TypeError(f"wandb must be True/False, a project name or a dict of "
                    f"{sorted(INIT_KEYS)}, got {value!r}")
  wandb = require()
  _check_credentials(wandb, opts)
  return opts


def _mode(opts: dict) -> str:
  """The W&B mode a run will get: the option, else $WANDB_MODE, else online."""
  mode = opts.get("mode") or os.environ.get("WANDB_MODE") or "online"
  if os.environ.get("WANDB_DISABLED", "").lower() in ("true", "1"):
    mode = "disabled"
  return "offline" if mode == "dryrun" else mode


def _check_credentials(wandb, opts: dict) -> None:
  """Online mode needs W&B credentials: looked up now (on process 0, the one that
  logs), not after the sweep has compiled. `wandb.login` fails at once when there
  are none (on a terminal it asks for a key)."""
  import jax
  if _mode(opts) != "online" or jax.process_index() != 0:
    return
  try:
    wandb.login(verify=False)
  except wandb.errors.UsageError as e:
    raise ValueError(f"W&B logging in online mode needs credentials ({e}): run "
                     "`wandb login` or set WANDB_API_KEY, or log offline with "
                     "WANDB_MODE=offline (or wandb={'mode': 'offline'}) and "
                     "`wandb sync` later") from None


def _checked_dict(value: dict) -> dict:
  for k, v in value.items():
    if k not in INIT_KEYS:
      raise ValueError(f"unknown wandb option {k!r}{checks.suggest(str(k), INIT_KEYS)}"
                       f" (expected some of {sorted(INIT_KEYS)})")
    want = INIT_KEYS[k]
    if not isinstance(v, want) or (want is list and not all(isinstance(t, str)
                                                            for t in v)):
      what = "a list of strings" if want is list else "a string"
      raise TypeError(f"wandb option {k} must be {what}, got {v!r}")
  if "mode" in value:
    checks.one_of(value["mode"], "wandb mode", MODES)
  return dict(value)


def require():
  """The wandb module, or an ImportError that says how to install it."""
  try:
    import wandb
  except ImportError:
    raise ImportError(f"W&B logging (wandb=..., --wandb) needs the wandb package: "
                      f"{INSTALL}") from None
  if _version(getattr(wandb, "__version__", "0")) < MIN_VERSION:
    raise ImportError(f"W&B logging needs wandb >= "
                      f"{'.'.join(map(str, MIN_VERSION))} (runs logged side by side), "
                      f"found {wandb.__version__}: {INSTALL}")
  return wandb


def _version(text: str) -> tuple:
  parts = []
  for p in text.split(".")[:3]:
    digits = "".join(ch for ch in p if ch.isdigit()) if p[:1].isdigit() else ""
    parts.append(int(digits) if digits else 0)
  return tuple(parts)


class WandbRuns:
  """The W&B runs of one sweep, opened at each run's first point, finished at its
  last (or at `close`)."""

  def __init__(self, plan, opts: dict, out: Optional[str]):
    """plan: the sweep's `Plan`; opts: from `options`; out: the run directory
    (None: ids are not kept, runs are grouped by algo and env)."""
    self.wandb = require()
    self.plan, self.out, self.opts = plan, out, dict(opts)
    self.runs: dict = {}       # (config, seed) -> open wandb Run
    self.done: set = set()     # (config, seed) finished
    self.ids = _read_ids(out)
    self.group = self.opts.pop("group", None) or self.ids.get("group") or (
        os.path.basename(os.path.normpath(out)) if out else
        f"{plan.algo}-{plan.env_name.replace('/', '_')}-{secrets.token_hex(3)}")
    self.ids["group"] = self.group
    self.ids.setdefault("runs", {})
    self.labels = plan.labels()

  def describe(self) -> str:
    """One line for the progress output."""
    project = self.opts.get("project") or os.environ.get("WANDB_PROJECT", DEFAULT_PROJECT)
    mode = _mode(self.opts)
    return (f"[jaxrl] W&B: one run per (config, seed) in project {project!r}, "
            f"group {self.group!r} ({mode})")

  def log(self, config: int, seed: int, c: int, values: dict,
          extra: Optional[dict] = None) -> None:
    """Point c of run (config, seed value); `values` as MetricsLog.write takes."""
    key = (config, seed)
    if key in self.done:
      return
    run = self.runs.get(key) or self._open(config, seed)
    run.log(point(values, extra))
    if (extra or {}).get("stopped") or c + 1 >= self.plan.statics[config].num_evals:
      self._finish(key, 0)

  def _open(self, config: int, seed: int):
    name = f"c{config}-seed{seed}"
    run_id = self.ids["runs"].get(name) or _safe_id(
        f"{self.group[:40]}-{name}-{secrets.token_hex(3)}")
    self.ids["runs"][name] = run_id
    opts = {**self.opts}
    project = opts.pop("project", None) or os.environ.get("WANDB_PROJECT",
                                                          DEFAULT_PROJECT)
    wdir = opts.pop("dir", None) or os.environ.get("WANDB_DIR") or self.out
    if wdir is not None:
      os.makedirs(wdir, exist_ok=True)
    settings = self.wandb.Settings(console="off", quiet=True,
                                   x_disable_stats=bool(self.runs or self.done))
    run = self.wandb.init(
        project=project, group=self.group, name=f"{self.labels[config]} seed {seed}",
        id=run_id, resume="allow", dir=wdir, reinit="create_new",
        config=run_config(self.plan, config, seed, self.out),
        tags=opts.pop("tags", None) or [self.plan.algo, self.plan.env_name],
        settings=settings, **opts)
    run.define_metric("env_step")
    run.define_metric("*", step_metric="env_step")
    self.runs[(config, seed)] = run
    self._save_ids()
    return run

  def _save_ids(self) -> None:
    if self.out is not None:
      from jaxrl.sweeps.rundir import write_json
      write_json(os.path.join(self.out, IDS_FILE), self.ids, indent=1)

  def _finish(self, key: tuple, exit_code: int) -> None:
    run = self.runs.pop(key, None)
    self.done.add(key)
    if run is not None:
      run.finish(exit_code=exit_code)

  def close(self) -> None:
    """Finishes every run still open: the sweep stopped before their last point
    (exit code 1). Every run is finished even if one of them fails to."""
    error = None
    for key in list(self.runs):
      try:
        self._finish(key, 1)
      except Exception as e:  # finish the others, then report the first failure
        error = error or e
    if error is not None:
      raise error


def point(values: dict, extra: Optional[dict] = None) -> dict:
  """One W&B history row: env_step, every finite metric, the scheduler's
  hyperparameters of the point as hparams/<name>."""
  row = {"env_step": int(values["step"])}
  for k, v in values.items():
    if k == "step" or (k == "diverged_at" and int(v) < 0):
      continue
    v = float(v)
    if math.isfinite(v):
      row[k] = int(v) if k in ("episodes", "diverged_at") else v
  for name, v in ((extra or {}).get("hparams") or {}).items():
    row[f"hparams/{name}"] = float(v)
  return row


def run_config(plan, config: int, seed: int, out: Optional[str]) -> dict:
  """A W&B run's config: every setting, the seed, algorithm, env and where the
  sweep's run directory is."""
  from jaxrl.sweeps.rundir import jsonable
  return {**jsonable(plan.settings[config]), "seed": int(seed), "algo": plan.algo,
          "env": plan.env_name, "env_kwargs": jsonable(plan.env_kwargs),
          "config_index": int(config), "swept": jsonable(plan.configs[config]),
          "run_dir": os.path.abspath(out) if out else None}


def _read_ids(out: Optional[str]) -> dict:
  if out is None or not os.path.exists(os.path.join(out, IDS_FILE)):
    return {}
  try:
    with open(os.path.join(out, IDS_FILE), encoding="utf-8") as f:
      ids = json.load(f)
  except (OSError, ValueError):   # unreadable: new runs (the old ones stay in W&B)
    return {}
  return ids if isinstance(ids, dict) and isinstance(ids.get("runs", {}), dict) else {}


def _safe_id(text: str) -> str:
  """W&B run ids: letters, digits, '-' and '_' (at most 64 characters)."""
  return "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in text)[:64]
