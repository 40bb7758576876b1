"""Across-seed statistics of a sweep, its summary table and plots.

Per config, the final evaluation return of each seed (the last learning-curve
point: `eval_episodes` episodes of the deterministic policy) is summarised by its
mean, median and interquartile mean (IQM: the mean of the middle 50%, Agarwal et
al., 2021, "Deep RL at the edge of the statistical precipice"), each with a
percentile-bootstrap 95% confidence interval over seeds (`scipy.stats.bootstrap`).
Configs are ranked by IQM (equal to the mean below 4 seeds).
"""

from __future__ import annotations

import json
import math
import os
import warnings
from typing import Any, Sequence

import numpy as np
from scipy import stats as sps

N_BOOT = 2000
STATS = ("mean", "median", "iqm")


def iqm(x: np.ndarray, axis: int = -1) -> np.ndarray:
  """Interquartile mean: mean after cutting 25% from each end."""
  return sps.trim_mean(x, 0.25, axis=axis)


_FUNCS = {"mean": np.mean, "median": np.median, "iqm": iqm}


def aggregate(x: Sequence[float], seed: int = 0) -> dict:
  """{"mean": v, "mean_ci": [lo, hi], ...} over the seeds' values (NaNs dropped)."""
  x = np.asarray([v for v in x if v is not None and np.isfinite(v)], np.float64)
  out: dict[str, Any] = {"n": int(x.size)}
  for name, fn in _FUNCS.items():
    if x.size == 0:
      out[name], out[name + "_ci"] = None, [None, None]
      continue
    out[name] = float(fn(x))
    if x.size < 2 or np.ptp(x) == 0:
      out[name + "_ci"] = [float(fn(x)), float(fn(x))]
      continue
    res = sps.bootstrap((x,), lambda s, axis: fn(s, axis=axis), n_resamples=N_BOOT,
                        confidence_level=0.95, method="percentile",
                        rng=np.random.default_rng(seed), vectorized=True)
    out[name + "_ci"] = [float(res.confidence_interval.low),
                         float(res.confidence_interval.high)]
  return out


def curve_band(y: np.ndarray, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
  """Mean over seeds and a percentile-bootstrap 95% band, y: [S, E] -> 3 x [E]."""
  y = np.asarray(y, np.float64)
  mean = np.nanmean(y, axis=0)
  if y.shape[0] < 2:
    return mean, mean, mean
  rng = np.random.default_rng(seed)
  idx = rng.integers(0, y.shape[0], size=(N_BOOT, y.shape[0]))
  boot = np.nanmean(y[idx], axis=1)                       # [N_BOOT, E]
  return mean, np.nanpercentile(boot, 2.5, axis=0), np.nanpercentile(boot, 97.5, axis=0)


def rank(rows: list[dict]) -> list[dict]:
  """Rows sorted best first by IQM (None last); each gets its "rank" (1 = best)."""
  key = lambda r: -r["iqm"] if r["iqm"] is not None else math.inf
  ordered = sorted(rows, key=key)
  for i, r in enumerate(ordered):
    r["rank"] = i + 1
  return ordered


def _fmt(v: Any) -> str:
  if v is None:
    return "-"
  if isinstance(v, float):
    return f"{v:.4g}"
  if isinstance(v, (list, tuple)):
    return "[" + ", ".join(_fmt(x) for x in v) + "]"
  return str(v)


def table(rows: list[dict], swept: Sequence[str]) -> str:
  """A markdown table of ranked rows."""
  head = ["rank", "config", *swept, "IQM [95% CI]", "mean [95% CI]", "median",
          "seeds", "diverged"]
  lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
  for r in rows:
    ci = lambda k: f"{_fmt(r[k])} [{_fmt(r[k + '_ci'][0])}, {_fmt(r[k + '_ci'][1])}]"
    cells = [str(r["rank"]), str(r["config"]), *(_fmt(r["settings"].get(k)) for k in swept),
             ci("iqm"), ci("mean"), _fmt(r["median"]), str(r["n"]), str(r["diverged"])]
    lines.append("| " + " | ".join(cells) + " |")
  return "\n".join(lines)


def read(out: str):
  """summary.json of `out` (None when absent or unreadable: it is written again)."""
  try:
    with open(os.path.join(out, "summary.json"), encoding="utf-8") as f:
      return json.load(f)
  except (OSError, ValueError):
    return None


def write(out: str, summary: dict) -> None:
  """summary.md, then summary.json in `out`, each replaced whole (a temporary
  file, fsynced, renamed): a kill leaves the old file or the new, never half."""
  from jaxrl.sweeps.rundir import write_json, write_text
  md = [f"# Sweep: {summary['algo']} on {summary['env']}", "",
        f"{len(summary['configs'])} configs x {len(summary['seeds'])} seeds "
        f"(seeds {summary['seeds']}), {_steps_line(summary)}, "
        f"{summary['programs']} program(s). Final evaluation return per seed = the last "
        f"learning-curve point{_episodes(summary)}; IQM/mean with percentile-bootstrap 95% CIs over seeds; "
        "ranked by IQM.", "",
        table(summary["ranking"], summary["swept"]), "",
        f"Best: config {summary['best']['config']} "
        f"({_settings_str(summary['best']['settings'], summary['swept'])}).", "",
        _timing_line(summary), ""]
  if summary.get("plots"):
    md += ["Plots: " + ", ".join(summary["plots"]), ""]
  write_text(os.path.join(out, "summary.md"), "\n".join(md))
  write_json(os.path.join(out, "summary.json"), summary, indent=2)


def _timing_line(summary: dict) -> str:
  """summary.md's timings: none where none were measured (a resume that only
  rebuilt the summary), and which env steps a resume's rate is over."""
  devices = f"{summary['devices']} device(s)"
  if summary.get("run_s") is None:
    return (f"Timings: none measured (the runs had finished before the resume that "
            f"wrote this summary); {devices}.")
  line = (f"Compile {summary['compile_s']:.1f} s, run {summary['run_s']:.1f} s, "
          f"{_fmt(summary['steps_per_s'])} env steps/s over all runs")
  timed, total = summary.get("timed_steps"), summary.get("env_steps")
  if timed is not None and total is not None and timed < total:
    line += f" (timed over the {timed:,} of {total:,} env steps this resume ran)"
  return f"{line}, {devices}."


def _settings_str(settings: dict, swept: Sequence[str]) -> str:
  return ", ".join(f"{k}={_fmt(settings.get(k))}" for k in swept) or "fixed settings"


def _episodes(summary: dict) -> str:
  n = summary.get("eval_episodes")
  return f" (the mean return of {n} deterministic episodes)" if n else ""


def _steps_line(summary: dict) -> str:
  """'N env steps per run', and what total_steps asked where runs rounded it up."""
  asked, ran = summary["total_steps"], summary.get("steps_per_run", summary["total_steps"])
  if ran == asked:
    return f"{asked:,} env steps per run"
  ran_s = f"{ran:,}" if isinstance(ran, int) else "/".join(f"{r:,}" for r in ran)
  return (f"{ran_s} env steps per run (total_steps {asked:,}, rounded up to whole "
          "iterations)")


def plot(out: str, steps: np.ndarray, curves: np.ndarray, rows: list[dict],
         configs: list[dict], swept: Sequence[str], labels: Sequence[str]) -> list[str]:
  """curves.png (eval return against env steps per config, 95% bands) and
  sensitivity.png (final return against each swept numeric setting). Returns the
  file names written. curves: [K, S, E]."""
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  import matplotlib.ticker  # noqa: F401  (matplotlib.ticker.NullLocator below)
  written = []
  fig, ax = plt.subplots(figsize=(7, 4.5))
  for k in range(curves.shape[0]):
    with warnings.catch_warnings():  # NaN where halving stopped a config
      warnings.simplefilter("ignore", RuntimeWarning)
      mean, lo, hi = curve_band(curves[k], seed=k)
    ax.plot(steps[k], mean, label=labels[k])
    ax.fill_between(steps[k], lo, hi, alpha=0.2)
  ax.set_xlabel("env steps per run")
  ax.set_ylabel("evaluation return")
  ax.set_title("learning curves (mean over seeds, 95% bootstrap band)")
  if curves.shape[0] <= 12:
    ax.legend(fontsize=7)
  fig.tight_layout()
  _save(fig, os.path.join(out, "curves.png"))
  plt.close(fig)
  written.append("curves.png")
  numeric = [k for k in swept if all(isinstance(c.get(k), (int, float)) and
                                     not isinstance(c.get(k), bool) for c in configs)]
  if numeric:
    fig, axes = plt.subplots(1, len(numeric), figsize=(4.5 * len(numeric), 3.8),
                             squeeze=False)
    by_config = {r["config"]: r for r in rows}
    for ax, name in zip(axes[0], numeric):
      xs = np.array([c[name] for c in configs], np.float64)
      finals = curves[:, :, -1]
      log = xs.min() > 0 and xs.max() / xs.min() > 5
      spread = _seed_offsets(xs, finals.shape[1], log)
      for k, x in enumerate(xs):
        # each seed beside the config's value, drawn over the mean's hollow marker
        ax.scatter(spread(x), finals[k], s=12, color="0.45", zorder=3)
        r = by_config[k]
        if r["mean"] is not None:
          ax.errorbar([x], [r["mean"]], yerr=[[r["mean"] - r["mean_ci"][0]],
                                              [r["mean_ci"][1] - r["mean"]]],
                      fmt="o", color="C0", mfc="none", ms=9, capsize=4, zorder=2)
      if log:
        ax.set_xscale("log")
      # ticks at the swept values only (a log axis would label its minor ticks too)
      ticks = np.unique(xs)
      ax.xaxis.set_minor_locator(matplotlib.ticker.NullLocator())
      ax.set_xticks(ticks, [_fmt(float(t)) for t in ticks],
                    rotation=30 if len(ticks) > 4 else 0)
      ax.set_xlabel(name)
      ax.set_ylabel("final evaluation return")
    fig.suptitle("final return per seed (grey) and mean with 95% CI")
    fig.tight_layout()
    _save(fig, os.path.join(out, "sensitivity.png"))
    plt.close(fig)
    written.append("sensitivity.png")
  return written


def _seed_offsets(xs: np.ndarray, seeds: int, log: bool):
  """x -> the x of each seed's point: spread over 4% of the axis around x (in
  decades on a log axis), so that the seeds do not hide one another."""
  lo, hi = (np.log10(xs.min()), np.log10(xs.max())) if log else (xs.min(), xs.max())
  width = 0.04 * ((hi - lo) or 1.0)
  d = np.linspace(-width / 2, width / 2, seeds) if seeds > 1 else np.zeros(1)
  return (lambda x: x * 10.0 ** d) if log else (lambda x: x + d)


def lineage_plot(out: str, lines: list, swept: Sequence[str]) -> str:
  """lineage.png: each PBT member's hyperparameters against env steps (one panel
  per swept name), a dot where it copied another member. Returns the file name."""
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  names = list(swept)
  fig, axes = plt.subplots(1, len(names), figsize=(4.8 * len(names), 3.8),
                           squeeze=False)
  members = sorted({(l["config"], l["seed"]) for l in lines})
  for ax, name in zip(axes[0], names):
    for k, m in enumerate(members):
      mine = sorted((l for l in lines if (l["config"], l["seed"]) == m),
                    key=lambda l: l["eval"])
      xs = [l["step"] for l in mine]
      ys = [l["hparams"].get(name) for l in mine]
      ax.step(xs, ys, where="post", color=f"C{k % 10}", lw=1)
      cp = [(l["step"], l["next_hparams"][name]) for l in mine if l.get("next_hparams")]
      if cp:
        ax.scatter(*zip(*cp), color=f"C{k % 10}", s=12)
    values = [l["hparams"].get(name) for l in lines if l["hparams"].get(name)]
    if values and min(values) > 0 and max(values) / min(values) > 5:
      ax.set_yscale("log")
    ax.set_xlabel("env steps per run")
    ax.set_ylabel(name)
  fig.suptitle("PBT lineage: each member's hyperparameters (dots: exploit + explore)")
  fig.tight_layout()
  _save(fig, os.path.join(out, "lineage.png"))
  plt.close(fig)
  return "lineage.png"


def _save(fig, path: str) -> None:
  """A figure as PNG, replacing `path` whole (a temporary file, then a rename)."""
  tmp = f"{path}.tmp-{os.getpid()}"
  fig.savefig(tmp, dpi=120, format="png")
  os.replace(tmp, path)
