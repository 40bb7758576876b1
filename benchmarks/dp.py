"""Exact-DP suite: batched value iteration, one large dense MDP, one large sparse MDP.

    python -m benchmarks.dp [--quick] [--out DIR]

1. Value iteration on a batch of Garnet MDPs (S=50, A=4, K=10, gamma=0.95) in one
   jitted call, against pymdptoolbox solving them one by one with the same
   threshold (its ``thresh = epsilon (1 - gamma) / gamma`` set to our ``tol``).
   Target: >= 50x pymdptoolbox's MDP-sweeps per second.
2. One dense MDP (S=2000, A=8): time per Bellman sweep against the memory-bandwidth
   bound, bytes(P) / (measured STREAM-copy bandwidth). Target: <= 1.25x the bound.
3. One sparse MDP (S=10^6, A=4, K=8): time per sweep and memory.
"""

from __future__ import annotations

import functools
import os
import time

# One XLA CPU device per core (at most 8), set before JAX starts, so batched VI can
# also be timed spread over the cores (`devices="all"`); single-device rows run on
# device 0 as before. Left alone when the caller set XLA_FLAGS.
os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count="
                      f"{min(8, os.cpu_count() or 1)}")

import jax  # pylint: disable=wrong-import-position
import jax.numpy as jnp
import numpy as np

import envs
import jaxrl
from benchmarks import common

GAMMA, TOL = 0.95, 1e-6


def garnet_batch(num_mdps: int, num_baseline: int, reps: int) -> dict:
  key = jax.random.PRNGKey(0)
  dense = envs.tabular.garnet(key, num_mdps, 50, 4, 10, gamma=GAMMA)
  sparse = dense.to_sparse()
  out = {"num_mdps": num_mdps, "S": 50, "A": 4, "K": 10, "gamma": GAMMA, "tol": TOL}
  solvers = [("dense", dense, None), ("sparse", sparse, None)]
  if len(jax.local_devices()) > 1:
    solvers.append(("dense_all_devices", dense, "all"))
  for name, mdp, devices in solvers:
    t = common.timeit(lambda: jaxrl.value_iteration(mdp, tol=TOL, devices=devices).V,
                      reps=reps)
    res = jaxrl.value_iteration(mdp, tol=TOL, devices=devices)
    sweeps = int(np.asarray(res.iterations).sum())
    out[f"jaxrl_{name}"] = {**t, "sweeps": sweeps,
                            "sweeps_per_s": sweeps / t["median_s"],
                            "mdps_per_s": num_mdps / t["median_s"]}
    out[f"jaxrl_{name}_V"] = (np.asarray(res.V), np.asarray(res.iterations))
  out["baseline"] = _pymdptoolbox(dense, num_baseline, *out.pop("jaxrl_dense_V"))
  for name, _, _ in solvers[1:]:
    out.pop(f"jaxrl_{name}_V")
  out["devices"] = len(jax.local_devices())
  base = out["baseline"]
  if base.get("sweeps_per_s"):
    out["ratio_sweeps"] = out["jaxrl_dense"]["sweeps_per_s"] / base["sweeps_per_s"]
    out["ratio_mdps"] = out["jaxrl_dense"]["mdps_per_s"] / base["mdps_per_s"]
    if "jaxrl_dense_all_devices" in out:
      out["ratio_sweeps_all_devices"] = (out["jaxrl_dense_all_devices"]["sweeps_per_s"]
                                         / base["sweeps_per_s"])
  return out


def _pymdptoolbox(dense, n: int, V_jax: np.ndarray, iters_jax: np.ndarray) -> dict:
  """pymdptoolbox's ValueIteration on the first `n` MDPs, one by one.

  Its own rule stops on the span of V_{k+1} - V_k, which on these well-mixing
  Garnets fires after ~15 sweeps with V still ~8 away from V*. For the same
  tolerance and agreeing values it runs exactly the sweeps our sup-norm rule took
  on each MDP (``max_iter`` = our count, ``thresh`` = 0), so both do the same work.
  """
  try:
    import mdptoolbox.mdp  # pylint: disable=import-outside-toplevel
  except ImportError:
    return {"skipped": "pymdptoolbox not installed (pip install -e '.[bench]')"}
  P = np.asarray(dense.P, np.float64)
  P /= P.sum(-1, keepdims=True)  # pymdptoolbox checks rows to 10 float64 eps
  R = np.asarray(dense.R, np.float64)
  sweeps, errs = 0, []
  t0 = time.perf_counter()
  for i in range(n):
    vi = mdptoolbox.mdp.ValueIteration(P[i].transpose(1, 0, 2), R[i], GAMMA,
                                       epsilon=TOL * GAMMA / (1 - GAMMA))
    vi.max_iter, vi.thresh = int(iters_jax[i]), 0.0
    vi.run()
    sweeps += vi.iter
    errs.append(np.max(np.abs(np.asarray(vi.V) - V_jax[i])))
  dt = time.perf_counter() - t0
  return {"mdps": n, "seconds": dt, "sweeps": sweeps, "sweeps_per_s": sweeps / dt,
          "mdps_per_s": n / dt, "max_abs_diff_V": float(max(errs))}


def copy_bandwidth(nbytes: int, reps: int = 5) -> float:
  """STREAM-copy bandwidth in bytes/s (2 * bytes moved per copy), all cores.

  One numpy copy per core on its own slice, in threads (copyto releases the GIL),
  since the Bellman sweep it bounds runs on every core too.
  """
  import concurrent.futures  # pylint: disable=import-outside-toplevel
  src = np.ones(nbytes // 4, np.float32)
  dst = np.empty_like(src)
  n = os.cpu_count() or 1
  cuts = np.linspace(0, src.size, n + 1).astype(int)
  parts = [(dst[a:b], src[a:b]) for a, b in zip(cuts[:-1], cuts[1:])]
  with concurrent.futures.ThreadPoolExecutor(n) as pool:
    copy = lambda: list(pool.map(lambda p: np.copyto(*p), parts))
    median_s = common.timeit(copy, reps=reps)["median_s"]
  return 2 * src.nbytes / median_s


@functools.partial(jax.jit, static_argnames=("n",))
def _sweeps(mdp, V, n):
  return jax.lax.fori_loop(0, n, lambda _, V: jnp.max(mdp.q_values(V), axis=-1), V)


def large_dense(S: int, A: int, n_sweeps: int, reps: int) -> dict:
  rng = np.random.default_rng(0)
  P = rng.random((S, A, S), dtype=np.float32)
  P /= P.sum(-1, keepdims=True)
  mdp = envs.TabularMDP.from_dense(P, rng.random((S, A), dtype=np.float32), GAMMA)
  del P
  V0 = jnp.zeros(S)
  t = common.timeit(lambda: _sweeps(mdp, V0, n_sweeps), reps=reps)
  per_sweep = t["median_s"] / n_sweeps
  nbytes = mdp.P.nbytes
  bw = copy_bandwidth(nbytes)
  bound = nbytes / bw
  return {"S": S, "A": A, "P_bytes": nbytes, "sweep_s": per_sweep,
          "spread_s": [t["min_s"] / n_sweeps, t["max_s"] / n_sweeps], "reps": reps,
          "copy_bandwidth_GBps": bw / 1e9, "bound_s": bound,
          "sweep_read_GBps": nbytes / per_sweep / 1e9,
          "ratio_to_bound": per_sweep / bound}


def large_sparse(S: int, A: int, K: int, n_sweeps: int, reps: int) -> dict:
  rss0 = common.peak_rss_gib()
  mdp = envs.tabular.garnet(jax.random.PRNGKey(1), None, S, A, K, sparse=True,
                            gamma=GAMMA)
  V0 = jnp.zeros(S)
  t = common.timeit(lambda: _sweeps(mdp, V0, n_sweeps), reps=reps)
  model = mdp.next_states.nbytes + mdp.probs.nbytes + mdp.R.nbytes
  dense_equiv = S * A * S * 4
  return {"S": S, "A": A, "K": K, "sweep_s": t["median_s"] / n_sweeps,
          "spread_s": [t["min_s"] / n_sweeps, t["max_s"] / n_sweeps], "reps": reps,
          "model_bytes": model, "dense_equivalent_bytes": dense_equiv,
          "peak_rss_gib_before": rss0, "peak_rss_gib": common.peak_rss_gib()}


def plot(res: dict, path: str) -> str:
  """Bar chart of value-iteration throughput (MDP-sweeps/s, log scale)."""
  plt = common.pyplot()
  g = res["garnet_batch"]
  bars = [("jaxrl dense", g["jaxrl_dense"]["sweeps_per_s"], "C0"),
          ("jaxrl sparse", g["jaxrl_sparse"]["sweeps_per_s"], "C1")]
  if "jaxrl_dense_all_devices" in g:
    bars.append((f"jaxrl dense\n{g['devices']} devices",
                 g["jaxrl_dense_all_devices"]["sweeps_per_s"], "C2"))
  if "sweeps_per_s" in g["baseline"]:
    bars.append(("pymdptoolbox", g["baseline"]["sweeps_per_s"], "C7"))
  fig, ax = plt.subplots(figsize=(5.5, 3.6))
  ax.bar([b[0] for b in bars], [b[1] for b in bars], color=[b[2] for b in bars])
  ax.set_yscale("log")
  ax.set_ylabel("MDP-sweeps / s")
  ax.set_title(f"Value iteration, {g['num_mdps']} Garnet MDPs (S=50, A=4)", fontsize=9)
  for i, (_, v, _) in enumerate(bars):
    ax.text(i, v, f"{v:,.0f}", ha="center", va="bottom", fontsize=8)
  return common.save_plot(fig, path)


def run(quick: bool = False, out: str = ".") -> dict:
  reps = 3 if quick else 5
  res = _run(quick, reps)
  res["plot"] = plot(res, os.path.join(out, "dp_vi_throughput.png"))
  return res


def _run(quick: bool, reps: int) -> dict:
  return {
      "garnet_batch": garnet_batch(200 if quick else 1000, 30 if quick else 200, reps),
      "large_dense": large_dense(2000, 8, 5 if quick else 20, reps),
      "large_sparse": large_sparse(10**5 if quick else 10**6, 4, 8,
                                   3 if quick else 10, reps),
  }


def report(res: dict) -> str:
  g, d, s = res["garnet_batch"], res["large_dense"], res["large_sparse"]
  b = g["baseline"]
  lines = [f"### Batched value iteration: {g['num_mdps']} Garnet MDPs (S=50, A=4, "
           f"K=10, gamma={g['gamma']}, tol={g['tol']}), median of "
           f"{g['jaxrl_dense']['reps']} after warm-up"]
  rows = []
  for name in ("jaxrl_dense", "jaxrl_sparse", "jaxrl_dense_all_devices"):
    if name not in g:
      continue
    r = g[name]
    label = name.replace("_", " ") if name != "jaxrl_dense_all_devices" else \
        f"jaxrl dense, devices='all' ({g['devices']} CPU devices)"
    rows.append({"solver": label, "MDP-sweeps/s": r["sweeps_per_s"],
                 "MDPs/s": r["mdps_per_s"], "median s": r["median_s"],
                 "spread s": f"{r['min_s']:.3f}-{r['max_s']:.3f}",
                 "compile+run s": r["first_s"]})
  if "sweeps_per_s" in b:
    rows.append({"solver": f"pymdptoolbox (one by one, {b['mdps']} MDPs)",
                 "MDP-sweeps/s": b["sweeps_per_s"], "MDPs/s": b["mdps_per_s"],
                 "median s": b["seconds"] * g["num_mdps"] / b["mdps"]})
  lines.append(common.table(rows, ["solver", "MDP-sweeps/s", "MDPs/s", "median s",
                                   "spread s", "compile+run s"]))
  if "ratio_sweeps" in g:
    lines.append(f"\nRatio (dense, sweeps/s): **{g['ratio_sweeps']:.1f}x** pymdptoolbox "
                 f"(target >= 50x); MDPs solved/s: {g['ratio_mdps']:.1f}x; "
                 f"max |V_jaxrl - V_pymdptoolbox| = {b['max_abs_diff_V']:.2e}.")
    if "ratio_sweeps_all_devices" in g:
      lines.append(f"Spread over {g['devices']} CPU devices (one per core): "
                   f"**{g['ratio_sweeps_all_devices']:.1f}x** pymdptoolbox (which runs "
                   "on one core).")
  else:
    lines.append(f"\nBaseline skipped: {b.get('skipped')}")
  lines += [
      f"\n### One dense MDP, S={d['S']}, A={d['A']} (P = {d['P_bytes'] / 2**20:.0f} MiB)",
      common.table([{"time/sweep ms": d["sweep_s"] * 1e3,
                     "bound ms": d["bound_s"] * 1e3,
                     "copy GB/s": d["copy_bandwidth_GBps"],
                     "sweep reads GB/s": d["sweep_read_GBps"],
                     "ratio to bound": d["ratio_to_bound"], "target": "<= 1.25"}],
                   ["time/sweep ms", "bound ms", "copy GB/s", "sweep reads GB/s",
                    "ratio to bound", "target"]),
      f"\n### One sparse MDP, S={s['S']:,}, A={s['A']}, K={s['K']}",
      common.table([{"time/sweep ms": s["sweep_s"] * 1e3,
                     "model MiB": s["model_bytes"] / 2**20,
                     "dense would be GiB": s["dense_equivalent_bytes"] / 2**30,
                     "peak RSS GiB": s["peak_rss_gib"]}],
                   ["time/sweep ms", "model MiB", "dense would be GiB",
                    "peak RSS GiB"]),
  ]
  if res.get("plot"):
    lines.append(f"\nPlot: {res['plot']}")
  return "\n".join(lines)


def main() -> None:
  common.main("dp", __doc__, run, report)


if __name__ == "__main__":
  main()
