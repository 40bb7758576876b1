"""Sweep suite: K configs in one vmapped sweep against K sequential runs.

    python -m benchmarks.sweeps [--quick] [--out DIR]

PPO on gymnax/CartPole-v1 (PureJaxRL's settings, fewer steps), K learning rates
log-spaced in [1e-4, 1e-2], one seed each. Baseline: K sequential `jaxrl.train`
calls, as a user's Python loop would make them (each compiles its own program).
Both: total wall time, compile included, persistent compilation cache off.
Target: the sweep of 16 at least 3x faster than 16 sequential runs. Also a plot
of sweep wall time against K.
"""

from __future__ import annotations

import os
import time

import numpy as np

from benchmarks import common

ENV = "gymnax/CartPole-v1"


def _lrs(k: int) -> list:
  return [float(x) for x in np.geomspace(1e-4, 1e-2, k)] if k > 1 else [2.5e-4]


def sweep_vs_sequential(ks, total_steps: int, sequential_max: int) -> list[dict]:
  import jax
  import jaxrl
  jax.config.update("jax_compilation_cache_dir", None)
  settings = {"total_steps": total_steps, "num_evals": 2, "eval_episodes": 2}
  rows = []
  for k in ks:
    t0 = time.perf_counter()
    res = jaxrl.sweep("ppo", ENV, {"lr": _lrs(k)}, seeds=1, progress=False,
                      compile_cache=None, **settings)
    sweep_s = time.perf_counter() - t0
    row = {"K": k, "sweep_s": sweep_s, "sweep_compile_s": res.compile_s,
           "sweep_run_s": res.run_s, "runs": k,
           "steps_per_s": k * float(np.nanmax(res.steps)) / res.run_s}
    if k <= sequential_max:
      t0 = time.perf_counter()
      for lr in _lrs(k):
        jaxrl.train("ppo", ENV, seed=0, lr=lr, **settings)
      row["sequential_s"] = time.perf_counter() - t0
      row["speedup"] = row["sequential_s"] / sweep_s
    rows.append(row)
  return rows


def plot(rows: list[dict], path: str) -> str:
  fig, ax = common.pyplot().subplots(figsize=(6, 4))
  ks = [r["K"] for r in rows]
  ax.plot(ks, [r["sweep_s"] for r in rows], "o-", label="one vmapped sweep (total)")
  ax.plot(ks, [r["sweep_compile_s"] for r in rows], "o:", label="  of which compile")
  seq = [r for r in rows if "sequential_s" in r]
  meas = [r for r in seq if not r.get("sequential_estimated")]
  ax.plot([r["K"] for r in meas], [r["sequential_s"] for r in meas], "s-",
          label="K sequential jaxrl.train")
  est = [r for r in seq if r.get("sequential_estimated")]
  if est:
    ax.plot([r["K"] for r in meas[-1:] + est], [r["sequential_s"] for r in meas[-1:] + est],
            "s:", color="C2", label="  estimated (--quick)")
  ax.set_xscale("log", base=2)
  ax.set_yscale("log")
  ax.set_xlabel("K configs")
  ax.set_ylabel("wall time, s (compile included)")
  ax.set_title(f"PPO {ENV}: sweep vs sequential")
  ax.legend(fontsize=8)
  return common.save_plot(fig, path)


def run(quick: bool = False, out: str = ".") -> dict:
  ks = (4, 16) if quick else (1, 4, 16, 64)
  steps = 32_768 if quick else 131_072
  rows = sweep_vs_sequential(ks, steps, sequential_max=4 if quick else 64)
  if quick:  # 16 sequential compiles alone take ~100 s here: scale the measured K=4
    seq4 = next(r["sequential_s"] for r in rows if r["K"] == 4)
    for r in rows:
      if "sequential_s" not in r:
        r["sequential_s"] = seq4 * r["K"] / 4
        r["speedup"] = r["sequential_s"] / r["sweep_s"]
        r["sequential_estimated"] = True
  return {"rows": rows, "total_steps": steps,
          "plot": plot(rows, os.path.join(out, "sweep_time.png")),
          "target": "sweep of 16 >= 3x faster than 16 sequential runs",
          "repetitions": 1}


def report(res: dict) -> str:
  rows = [{**r, "sequential_s": r.get("sequential_s", "-"), "speedup": r.get("speedup", "-")}
          for r in res["rows"]]
  lines = [f"### Sweeps: PPO on {ENV}, K configs x 1 seed, {res['total_steps']} steps "
           "per run (one repetition each: wall times of whole programs, compile included)",
           "", common.table(rows, ["K", "sweep_s", "sweep_compile_s", "sweep_run_s",
                                   "steps_per_s", "sequential_s", "speedup"]), ""]
  r16 = next((r for r in res["rows"] if r["K"] == 16 and "speedup" in r), None)
  if r16:
    ok = "met" if r16["speedup"] >= 3 else "NOT met"
    est = (" (sequential time *estimated* as 4 x the measured K=4 loop: --quick skips "
           "16 sequential compiles)" if r16.get("sequential_estimated") else "")
    lines.append(f"Target (sweep of 16 >= 3x faster than 16 sequential runs): "
                 f"{r16['speedup']:.2f}x, {ok}{est}.")
  lines.append(f"Plot: {res['plot']}")
  return "\n".join(lines)


def main() -> None:
  common.main("sweeps", __doc__, run, report)


if __name__ == "__main__":
  main()
