"""Exact-DP suite: batched value iteration against pymdptoolbox and the JAX peers,
one large dense MDP, one large sparse MDP.

    python -m benchmarks.dp [--quick] [--out DIR]

1. Value iteration on a batch of Garnet MDPs (S=50, A=4, K=10, gamma=0.95), in one
   invocation: jaxrl (dense, sparse, spread over the devices, and the stopping
   test every 1 / 8 / 32 sweeps), against pymdptoolbox solving them one by one,
   jaxdp 0.4 (its one-sweep `ValueIteration.update` in a `lax.while_loop` with
   jaxrl's stopping rule, under `jit(vmap)`) and mdpax 0.2 (the batch as one
   block-diagonal problem, and one solver per MDP on a few). Every peer runs
   the sweeps jaxrl's sup-norm rule needs on each MDP (``tol``, floored at 4
   float32-eps |V|) and its values are asserted to agree with jaxrl's to 1e-3.
   Targets: >= 50x pymdptoolbox's MDP-sweeps per second, >= 10x the fastest JAX
   peer. Beside them: the sweep's arithmetic rate (2 S A S FLOP per dense
   MDP-sweep) against a float32 matmul measured here, and the same sweeps at a
   fixed count with no stopping test (the loop's ceiling), and the roofline of one
   core: a dense sweep reads each float of P once for one multiply-add, so one
   device (one core) can sweep at most (that core's read bandwidth over one MDP's
   and one chunk's P, measured by benchmarks/l2stream.c) / bytes(P) MDPs a
   second.
2. One dense MDP (S=2000, A=8): time per Bellman sweep against the memory-bandwidth
   bound, bytes(P) / (measured STREAM-copy bandwidth). Target: <= 1.25x the bound.
3. One sparse MDP (S=10^6, A=4, K=8): time per sweep and memory.

A missing peer is skipped, with a line in the report saying how to install it.
"""

from __future__ import annotations

import functools
import importlib
import os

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
from benchmarks.dp_peers import (GAMMA, TOL, _diff, _jaxdp, _mdpax_block, _mdpax_per_mdp,
                                _pymdptoolbox)
from benchmarks.dp_report import plot, report

CHECK_EVERY = (1, 8, 32)  # stopping-test periods timed beside the default
def garnet_batch(num_mdps: int, num_baseline: int, reps: int, num_mdpax_single: int
                 ) -> dict:
  key = jax.random.PRNGKey(0)
  dense = envs.tabular.garnet(key, num_mdps, 50, 4, 10, gamma=GAMMA)
  sparse = dense.to_sparse()
  S, A, K = 50, 4, 10
  default_k = importlib.import_module("jaxrl.planning.value_iteration").CHECK_EVERY
  out = {"num_mdps": num_mdps, "S": S, "A": A, "K": K, "gamma": GAMMA, "tol": TOL,
         "check_every": default_k}
  solvers = [("dense", dense, None, {}), ("sparse", sparse, None, {})]
  if len(jax.local_devices()) > 1:
    solvers.append(("dense_all_devices", dense, "all", {}))
  solvers += [(f"dense_check_every_{k}", dense, None, {"check_every": k})
              for k in CHECK_EVERY if k != default_k]
  calls = {name: functools.partial(jaxrl.value_iteration, mdp, tol=TOL, devices=devices,
                                   **kw) for name, mdp, devices, kw in solvers}
  # Measured in turns (A B C A B C ...): the variants are compared with each other.
  times = common.timeit_interleaved({k: (lambda f=f: f().V) for k, f in calls.items()},
                                    reps=reps)
  values = {}
  for name, _, _, kw in solvers:
    t, res = times[name], calls[name]()
    sweeps = int(np.asarray(res.iterations).sum())
    out[f"jaxrl_{name}"] = {**t, "sweeps": sweeps, "sweeps_per_s": sweeps / t["median_s"],
                            "mdps_per_s": num_mdps / t["median_s"], **kw}
    values[name] = (np.asarray(res.V), np.asarray(res.iterations))
    if name != "dense":
      out[f"jaxrl_{name}"]["max_abs_diff_V"] = _diff(values[name][0], values["dense"][0])
  V, iters = values["dense"]
  out["chunk_size"] = jaxrl.planning.bellman.default_chunk(dense)
  out["chunk_wait_fraction"] = _chunk_wait(iters, out["chunk_size"])
  out["baseline"] = _pymdptoolbox(dense, num_baseline, V, iters)
  out["peers"] = {"jaxdp": _jaxdp(dense, V, iters, reps),
                  "mdpax_block": _mdpax_block(dense, V, iters, reps),
                  "mdpax_per_mdp": _mdpax_per_mdp(dense, num_mdpax_single, V, iters)}
  out["fixed_sweeps"] = _fixed_sweeps(dense, int(iters.max()), reps)
  out["flops"] = _flops(out, S, A, K, reps)
  out["roofline"] = roofline(S * A * S * 4, out["chunk_size"])
  out["devices"] = len(jax.local_devices())
  _ratios(out)
  return out


def _ratios(out: dict) -> None:
  """jaxrl dense (and spread over the devices) against each baseline and peer."""
  base, ours = out["baseline"], out["jaxrl_dense"]
  if "jaxrl_dense_all_devices" in out:
    out["all_devices_over_one"] = (out["jaxrl_dense_all_devices"]["sweeps_per_s"]
                                   / ours["sweeps_per_s"])
  if base.get("sweeps_per_s"):
    out["ratio_sweeps"] = ours["sweeps_per_s"] / base["sweeps_per_s"]
    out["ratio_mdps"] = ours["mdps_per_s"] / base["mdps_per_s"]
    if "jaxrl_dense_all_devices" in out:
      out["ratio_sweeps_all_devices"] = (out["jaxrl_dense_all_devices"]["sweeps_per_s"]
                                         / base["sweeps_per_s"])
  ran = {k: p for k, p in out["peers"].items() if p.get("sweeps_per_s")}
  for k, p in ran.items():
    p["ratio_sweeps"] = ours["sweeps_per_s"] / p["sweeps_per_s"]
    p["ratio_mdps"] = ours["mdps_per_s"] / p["mdps_per_s"]
  if ran:
    best = max(ran, key=lambda k: ran[k]["mdps_per_s"])
    out["fastest_peer"] = best
    out["ratio_mdps_fastest_peer"] = ran[best]["ratio_mdps"]


def _chunk_wait(iters: np.ndarray, chunk: int) -> float:
  """Sweeps spent waiting for the slowest MDP of each vmapped chunk, as a fraction
  of the sweeps needed (from the iteration counts alone, no timing)."""
  n = len(iters)
  done = sum(len(iters[i:i + chunk]) * int(iters[i:i + chunk].max())
             for i in range(0, n, chunk))
  return done / int(iters.sum()) - 1


def _fixed_sweeps(dense, n: int, reps: int) -> dict:
  """The same chunked sweeps as jaxrl dense, n on every MDP, with no stopping test:
  what the loop's test and the wait for a chunk's slowest MDP cost, at most."""
  chunk = jaxrl.planning.bellman.default_chunk(dense)

  @jax.jit
  def run(mdp):
    def one(m):
      q = jaxrl.planning.bellman.q_backup(m)   # value iteration's own sweep
      return jax.lax.fori_loop(0, n, lambda _, V: jnp.max(q(V), axis=-1),
                               jnp.zeros(m.num_states, m.R.dtype))
    return jaxrl.planning.bellman.map_mdps(one, mdp, chunk_size=chunk)

  t = common.timeit(lambda: run(dense), reps=reps)
  B = dense.batch_shape[0]
  return {**t, "sweeps_per_mdp": n, "sweeps": B * n,
          "sweeps_per_s": B * n / t["median_s"]}


def _flops(out: dict, S: int, A: int, K: int, reps: int) -> dict:
  """The Bellman sweep's arithmetic rate: the einsum sum_x' P[x,u,x'] V[x'] is
  2 S A S FLOP per dense MDP-sweep (2 S A K sparse; the max and the reward add
  are another ~3 S A), against a float32 matmul measured here on one device."""
  n = 2048
  a = jnp.ones((n, n), jnp.float32)
  mm = jax.jit(lambda a: a @ a)
  matmul = 2 * n ** 3 / common.timeit(lambda: mm(a), reps=reps)["median_s"]
  res = {"matmul_flops_per_s": matmul, "dense_flop_per_sweep": 2 * S * A * S,
         "sparse_flop_per_sweep": 2 * S * A * K}
  for name, flop in (("jaxrl_dense", 2 * S * A * S), ("jaxrl_sparse", 2 * S * A * K),
                     ("fixed_sweeps", 2 * S * A * S)):
    rate = out[name]["sweeps_per_s"] * flop
    res[f"{name}_flops_per_s"] = rate
    res[f"{name}_fraction_of_matmul"] = rate / matmul
  return res


def roofline(p_bytes: int, chunk: int) -> dict:
  """One core's ceiling for dense sweeps: `benchmarks/l2stream.c` (one FMA per float
  loaded, like the sweep), compiled here with the system's C compiler and run pinned
  to one core over the working set of one MDP (bytes(P)) and of a chunk (chunk x
  bytes(P)), gives GB/s; the ceiling is the faster of the two / bytes(P) MDP-sweeps
  per second (no chunking of the batch reads P from a smaller set). Skipped (with
  the reason) where no C compiler is found or the program fails."""
  import subprocess  # pylint: disable=import-outside-toplevel
  import tempfile  # pylint: disable=import-outside-toplevel
  cc = c_compiler()
  src = os.path.join(os.path.dirname(os.path.abspath(__file__)), "l2stream.c")
  if cc is None:
    return {"skipped": "no C compiler (cc, gcc or clang) on PATH"}
  core = min(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
  pin = (lambda: os.sched_setaffinity(0, {core})) if core is not None else None
  with tempfile.TemporaryDirectory() as tmp:
    exe = os.path.join(tmp, "l2stream")
    try:
      for flags in (["-O3", "-march=native"], ["-O3"]):   # -march=native: gcc, clang
        built = subprocess.run([cc, *flags, "-o", exe, src], capture_output=True,
                               timeout=120)
        if built.returncode == 0:
          break
      built.check_returncode()
      rates = {}
      for ws in sorted({p_bytes, chunk * p_bytes}):
        out = subprocess.run([exe, str(ws)], check=True, capture_output=True, text=True,
                             timeout=120, preexec_fn=pin).stdout.split()
        rates[int(out[0])] = float(out[1])
    except (OSError, subprocess.SubprocessError, IndexError, ValueError) as e:
      return {"skipped": f"l2stream.c failed: {e}"}
  best = max(rates, key=rates.get)
  return {"read_GBps_by_working_set": rates, "working_set_bytes": best,
          "read_GBps": rates[best], "p_bytes": p_bytes, "chunk": chunk,
          "pinned_core": core, "l1d_bytes": _l1d_bytes(),
          "sweeps_per_s": rates[best] * 1e9 / p_bytes}


def c_compiler():
  """The system's C compiler (cc, gcc or clang on PATH), None where there is none."""
  import shutil  # pylint: disable=import-outside-toplevel
  return shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")


def _l1d_bytes() -> int | None:
  """The first core's L1 data cache in bytes (Linux sysfs), None where unknown."""
  base = "/sys/devices/system/cpu/cpu0/cache"
  try:
    for idx in sorted(os.listdir(base)):
      d = os.path.join(base, idx)
      with open(os.path.join(d, "level")) as f, open(os.path.join(d, "type")) as t:
        if f.read().strip() == "1" and t.read().strip() == "Data":
          with open(os.path.join(d, "size")) as z:
            size = z.read().strip()
          return int(size[:-1]) * 1024 if size.endswith("K") else int(size)
  except (OSError, ValueError):
    pass
  return None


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


def run(quick: bool = False, out: str = ".") -> dict:
  # 9 in full mode: on this shared 2-core machine single medians of 5 moved by up to
  # 30% between invocations (2026-12-16); the ratios are of interleaved medians.
  reps = 3 if quick else 9
  res = _run(quick, reps)
  res["plot"] = plot(res, os.path.join(out, "dp_vi_throughput.png"))
  return res


def _run(quick: bool, reps: int) -> dict:
  return {
      "garnet_batch": garnet_batch(200 if quick else 1000, 30 if quick else 200, reps,
                                   1 if quick else 3),
      "large_dense": large_dense(2000, 8, 5 if quick else 20, reps),
      "large_sparse": large_sparse(10**5 if quick else 10**6, 4, 8,
                                   3 if quick else 10, reps),
  }


def main() -> None:
  common.main("dp", __doc__, run, report)


if __name__ == "__main__":
  main()
