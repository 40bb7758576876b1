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

CHECK_EVERY = (1, 8, 32)  # stopping-test periods timed beside the default
MDPAX_PIP = (".venv/bin/pip install --no-deps mdpax==0.2.2 jaxtyping loguru numpyro "
             "hydra-core==1.3.8 omegaconf==2.3.0 antlr4-python3-runtime==4.9.3 (--no-deps: mdpax requires "
             "jax[cuda12] on Linux)")
AGREE = 1e-3  # max |V_peer - V_jaxrl| every peer must meet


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


def _diff(V: np.ndarray, V_ref: np.ndarray) -> float:
  return float(np.max(np.abs(np.asarray(V, np.float64) - V_ref)))


def _agree(name: str, V: np.ndarray, V_ref: np.ndarray) -> float:
  """max |V - V_ref|, asserted <= AGREE: a peer that solved something else fails."""
  d = _diff(V, V_ref)
  if not d <= AGREE:
    raise AssertionError(f"{name}: values differ from jaxrl's by {d:.3g} > {AGREE}")
  return d


def _chunk_wait(iters: np.ndarray, chunk: int) -> float:
  """Sweeps spent waiting for the slowest MDP of each vmapped chunk, as a fraction
  of the sweeps needed (from the iteration counts alone, no timing)."""
  n = len(iters)
  done = sum(len(iters[i:i + chunk]) * int(iters[i:i + chunk].max())
             for i in range(0, n, chunk))
  return done / int(iters.sum()) - 1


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
  sweeps, Vs = 0, []
  t0, cpu0 = time.perf_counter(), time.process_time()
  for i in range(n):
    vi = mdptoolbox.mdp.ValueIteration(P[i].transpose(1, 0, 2), R[i], GAMMA,
                                       epsilon=TOL * GAMMA / (1 - GAMMA))
    vi.max_iter, vi.thresh = int(iters_jax[i]), 0.0
    vi.run()
    sweeps += vi.iter
    Vs.append(vi.V)
  dt = time.perf_counter() - t0
  return {"mdps": n, "seconds": dt, "sweeps": sweeps, "sweeps_per_s": sweeps / dt,
          "mdps_per_s": n / dt, "cores": (time.process_time() - cpu0) / dt,
          "max_abs_diff_V": _agree("pymdptoolbox", np.array(Vs), V_jax[:n])}


def _jaxdp(dense, V_ref: np.ndarray, iters_ref: np.ndarray, reps: int) -> dict:
  """jaxdp: `ValueIteration.update` (one sweep) in a while loop with jaxrl's stopping
  rule (sup-norm change <= max(tol, 4 eps max|V|)), under jit(vmap) over the batch.

  jaxdp has no loop or batch API of its own. Its MDP is P[a, x', x] (columns sum
  to 1) and R[a, x, x']; R(x, u) is broadcast over x'. Its operators validate
  gamma with chex value assertions, which cannot run under jit (chex would need
  `chexify`): they are disabled while this program is traced.
  """
  try:
    import chex  # pylint: disable=import-outside-toplevel
    import jaxdp  # pylint: disable=import-outside-toplevel
  except ImportError:
    return {"skipped": "jaxdp not installed (pip install -e '.[bench]')"}
  S, A = dense.num_states, dense.num_actions
  mdps = jaxdp.MDP(transition=jnp.transpose(dense.P, (0, 2, 3, 1)),
                   reward=jnp.broadcast_to(jnp.swapaxes(dense.R, 1, 2)[..., None],
                                           dense.P.shape[:1] + (A, S, S)),
                   initial=dense.initial, terminal=jnp.zeros_like(dense.initial))
  vi = jaxdp.ValueIteration(gamma=GAMMA)
  tol = jnp.float32(TOL)

  def solve(m):
    def cond(carry):
      i, state, res = carry
      floor = 4 * jnp.finfo(jnp.float32).eps * jnp.max(jnp.abs(state.v_val))
      return (i < 10_000) & (res > jnp.maximum(tol, floor))

    def body(carry):
      i, state, _ = carry
      new = vi.update(m, state)
      return i + 1, new, jnp.max(jnp.abs(new.v_val - state.v_val))

    init = (jnp.int32(0), vi.init(m), jnp.float32(jnp.inf))
    i, state, _ = jax.lax.while_loop(cond, body, init)
    return state.v_val, i

  chex.disable_asserts()
  try:
    compiled, compile_s = common.compile_timed(jax.jit(jax.vmap(solve)), mdps)
  finally:
    chex.enable_asserts()
  t = common.timeit(lambda: compiled(mdps), reps=reps)
  V, iters = (np.asarray(x) for x in compiled(mdps))
  sweeps = int(iters.sum())
  n = len(iters)
  return {**t, "compile_s": compile_s, "sweeps": sweeps,
          "sweeps_per_s": sweeps / t["median_s"], "mdps_per_s": n / t["median_s"],
          "sweeps_minus_jaxrl": sweeps - int(iters_ref.sum()),
          "max_abs_diff_V": _agree("jaxdp", V, V_ref)}


def _mdpax_problem(dense):
  """The batch as one mdpax Problem: B*S states (global index b*S + x), A actions,
  K random events (the k-th successor of (x, u)), block-diagonal transitions."""
  from mdpax.core.problem import Problem  # pylint: disable=import-outside-toplevel
  sp = dense.to_sparse()
  B, S = sp.R.shape[0], sp.num_states
  offset = (jnp.arange(B, dtype=jnp.int32) * S)[:, None, None, None]
  succ = (sp.next_states + offset).reshape(B * S, sp.num_actions, -1)
  probs = sp.probs.reshape(B * S, sp.num_actions, -1)
  R = sp.R.reshape(B * S, sp.num_actions)

  class GarnetBlock(Problem):
    name = "garnet_block"

    def _construct_state_space(self):
      return jnp.arange(B * S, dtype=jnp.int32)[:, None]

    def state_to_index(self, state):
      return state[0]

    def _construct_action_space(self):
      return jnp.arange(sp.num_actions, dtype=jnp.int32)[:, None]

    def _construct_random_event_space(self):
      return jnp.arange(succ.shape[-1], dtype=jnp.int32)[:, None]

    def random_event_probability(self, state, action, event):
      return probs[state[0], action[0], event[0]]

    def transition(self, state, action, event):
      # R(x, u) paid whatever the successor: its expectation over events is R.
      return succ[state[0], action[0], event[0]][None], R[state[0], action[0]]

  return GarnetBlock()


def _mdpax_solver(dense, devices: int):
  """mdpax's ValueIteration on `dense` as one problem, in float32 (mdpax enables
  x64 unless told not to), on `devices` pmap devices, its convergence test off
  (epsilon ~ 0: the caller gives the sweep count), all states in one batch."""
  from mdpax.solvers.value_iteration import ValueIteration  # pylint: disable=import-outside-toplevel
  from mdpax.utils.batch_processing import BatchProcessor  # pylint: disable=import-outside-toplevel

  class OnDevices(ValueIteration):
    def _setup_batch_processing(self):
      self.batch_processor = BatchProcessor(
          n_states=self.problem.n_states, state_dim=self.problem.state_space.shape[1],
          max_batch_size=self.max_batch_size, pmap_device_count=devices)
      self.batched_states = self.batch_processor.prepare_batches(
          self.problem.state_space)

  problem = _mdpax_problem(dense)
  return OnDevices(problem, gamma=GAMMA, epsilon=1e-30, jax_double_precision=False,
                   verbose=0, max_batch_size=problem.n_states,
                   convergence_test="max_diff")


def _mdpax_run(solver, sweeps: int):
  solver.values = solver._initialize_values(solver.batched_states)  # pylint: disable=protected-access
  solver.iteration = 0
  return solver.solve(max_iterations=sweeps)


def _mdpax_block(dense, V_ref: np.ndarray, iters_ref: np.ndarray, reps: int) -> dict:
  """mdpax on the whole batch as one block-diagonal problem, one device.

  One problem has one stopping test, so every MDP is swept as often as the
  slowest needs (max of jaxrl's counts); mdpax's own test is off and
  `max_iterations` set to that count. Its sweeps count B x that."""
  try:
    import mdpax  # noqa: F401  pylint: disable=import-outside-toplevel,unused-import
  except ImportError:
    return {"skipped": f"mdpax not installed: {MDPAX_PIP}"}
  n, B = int(iters_ref.max()), len(iters_ref)
  solver = _mdpax_solver(dense, devices=1)
  t = common.timeit(lambda: _mdpax_run(solver, n).values, reps=reps)
  state = _mdpax_run(solver, n)
  assert int(state.info.iteration) == n, (state.info.iteration, n)
  V = np.asarray(state.values).reshape(B, -1)
  return {**t, "sweeps": B * n, "sweeps_per_mdp": n,
          "sweeps_per_s": B * n / t["median_s"], "mdps_per_s": B / t["median_s"],
          "max_abs_diff_V": _agree("mdpax (block)", V, V_ref)}


def _mdpax_per_mdp(dense, num: int, V_ref: np.ndarray, iters_ref: np.ndarray) -> dict:
  """mdpax with one solver per MDP, on the first `num` MDPs, each run to jaxrl's
  count for it. Every solver builds (and compiles) its own pmapped functions,
  so the wall time includes that, as it does for a user of that API."""
  try:
    import mdpax  # noqa: F401  pylint: disable=import-outside-toplevel,unused-import
  except ImportError:
    return {"skipped": f"mdpax not installed: {MDPAX_PIP}"}
  t0, Vs = time.perf_counter(), []
  for i in range(num):
    state = _mdpax_run(_mdpax_solver(dense[i:i + 1], devices=1), int(iters_ref[i]))
    Vs.append(np.asarray(state.values))
  dt = time.perf_counter() - t0
  sweeps = int(iters_ref[:num].sum())
  return {"mdps": num, "seconds": dt, "sweeps": sweeps, "sweeps_per_s": sweeps / dt,
          "mdps_per_s": num / dt, "compile_included": True,
          "max_abs_diff_V": _agree("mdpax (per MDP)", np.array(Vs), V_ref[:num])}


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
  for i, (key, label) in enumerate(PEER_LABELS.items()):
    peer = g.get("peers", {}).get(key, {})
    if "sweeps_per_s" in peer:
      bars.append((label.replace(", ", "\n"), peer["sweeps_per_s"], f"C{3 + i}"))
  fig, ax = plt.subplots(figsize=(8, 3.8))
  ax.bar([b[0] for b in bars], [b[1] for b in bars], color=[b[2] for b in bars])
  ax.set_yscale("log")
  ax.set_ylabel("MDP-sweeps / s")
  ax.set_title(f"Value iteration, {g['num_mdps']} Garnet MDPs (S=50, A=4)", fontsize=9)
  for i, (_, v, _) in enumerate(bars):
    ax.text(i, v, f"{v:,.0f}", ha="center", va="bottom", fontsize=8)
  return common.save_plot(fig, path)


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


PEER_LABELS = {"jaxdp": "jaxdp 0.4, jit(vmap(while_loop))",
               "mdpax_block": "mdpax 0.2, one block-diagonal problem",
               "mdpax_per_mdp": "mdpax 0.2, one solver per MDP"}


def report(res: dict) -> str:
  g, d, s = res["garnet_batch"], res["large_dense"], res["large_sparse"]
  lines = [f"### Batched value iteration: {g['num_mdps']} Garnet MDPs (S=50, A=4, "
           f"K=10, gamma={g['gamma']}, tol={g['tol']}), median of "
           f"{g['jaxrl_dense']['reps']} after warm-up",
           "\nEvery solver runs the sweeps jaxrl's stopping rule needs on each MDP "
           "(sup-norm change <= tol, floored at 4 float32-eps |V|); MDP-sweeps/s counts "
           "the sweeps each did (a block-diagonal problem sweeps every MDP as often as "
           f"the slowest); values agree with jaxrl's to {AGREE:g} (asserted).", ""]
  lines.append(common.table(_garnet_rows(g), ["solver", "MDP-sweeps/s", "MDPs/s",
                                              "median s", "spread s", "compile+run s",
                                              "cores busy", "jaxrl x (MDPs/s)",
                                              "max |dV|"]))
  lines += _garnet_notes(g)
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


def _garnet_rows(g: dict) -> list:
  rows = []
  for name, r in g.items():
    if not (name.startswith("jaxrl_") and isinstance(r, dict)):
      continue
    label = {"jaxrl_dense": f"jaxrl dense (test every {g.get('check_every', 1)} sweeps)",
             "jaxrl_sparse": "jaxrl sparse",
             "jaxrl_dense_all_devices": f"jaxrl dense, devices='all' ({g['devices']} "
                                        "CPU devices)"}.get(name)
    if label is None:
      label = f"jaxrl dense, test every {r.get('check_every')} sweeps"
    rows.append(_row(label, r))
  base = g["baseline"]
  if "sweeps_per_s" in base:
    rows.append({**_row(f"pymdptoolbox (one by one, {base['mdps']} MDPs)", base),
                 "median s": base["seconds"] * g["num_mdps"] / base["mdps"],
                 "jaxrl x (MDPs/s)": g.get("ratio_mdps")})
  for key, label in PEER_LABELS.items():
    peer = g.get("peers", {}).get(key, {})
    if "sweeps_per_s" in peer:
      if "mdps" in peer:  # run on a few MDPs: scaled to the batch
        label = f"{label} ({peer['mdps']} MDPs, compile included)"
      rows.append({**_row(label, peer), "jaxrl x (MDPs/s)": peer.get("ratio_mdps")})
  f = g.get("fixed_sweeps")
  if f:
    rows.append(_row(f"jaxrl dense sweeps, {f['sweeps_per_mdp']} on every MDP, no "
                     "stopping test (ceiling)", f))
  return rows


def _row(label: str, r: dict) -> dict:
  row = {"solver": label, "MDP-sweeps/s": r["sweeps_per_s"],
         "MDPs/s": r.get("mdps_per_s", ""), "max |dV|": r.get("max_abs_diff_V", "")}
  if "median_s" in r:
    row.update({"median s": r["median_s"], "spread s": f"{r['min_s']:.3f}-{r['max_s']:.3f}",
                "compile+run s": r["first_s"] + r.get("compile_s", 0.0)})
  elif "seconds" in r:
    row["median s"] = r["seconds"]
  if "cores" in r:  # CPU seconds per wall second while it ran
    row["cores busy"] = f"{r['cores']:.2f}"
  return row


def _garnet_notes(g: dict) -> list:
  b, lines = g["baseline"], []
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
  lines.append("cores busy: the process's CPU seconds per wall second over the timed "
               "calls (one device may still run XLA's kernels on both cores; "
               "pymdptoolbox's is its whole loop).")
  if "all_devices_over_one" in g:
    lines.append(f"devices='all' ({g['devices']} CPU devices) against one device: "
                 f"**{g['all_devices_over_one']:.2f}x** (target >= 1.8x).")
  if "fastest_peer" in g:
    lines.append(f"Fastest JAX peer (MDPs solved/s): {PEER_LABELS[g['fastest_peer']]}; "
                 f"jaxrl dense is **{g['ratio_mdps_fastest_peer']:.1f}x** it "
                 "(target >= 10x).")
  for key, peer in g.get("peers", {}).items():
    if "skipped" in peer:
      lines.append(f"{PEER_LABELS[key]}: skipped, {peer['skipped']}.")
  fl = g.get("flops")
  if fl:
    lines.append(f"\nArithmetic rate of the sweep's einsum ({fl['dense_flop_per_sweep']:,} "
                 f"FLOP per dense MDP-sweep, {fl['sparse_flop_per_sweep']:,} sparse): "
                 f"dense {fl['jaxrl_dense_flops_per_s'] / 1e9:.2f} GFLOP/s, sparse "
                 f"{fl['jaxrl_sparse_flops_per_s'] / 1e9:.2f} GFLOP/s, fixed-count "
                 f"{fl['fixed_sweeps_flops_per_s'] / 1e9:.2f} GFLOP/s, against a "
                 f"float32 2048^2 matmul measured here at "
                 f"{fl['matmul_flops_per_s'] / 1e9:.1f} GFLOP/s (dense: "
                 f"{100 * fl['jaxrl_dense_fraction_of_matmul']:.1f}% of it).")
  rl = g.get("roofline")
  if rl and "skipped" in rl:
    lines.append(f"Roofline of one core: skipped, {rl['skipped']}.")
  elif rl:
    l1 = (f", more than the core's {rl['l1d_bytes'] // 1024} KiB L1d"
          if rl.get("l1d_bytes") and rl["l1d_bytes"] < rl["p_bytes"] else "")
    line = (f"Roofline of one device (one core): a dense sweep reads each float of P "
            f"once for one multiply-add ({rl['p_bytes']:,} B per MDP{l1}); "
            "benchmarks/l2stream.c, the same loads and FMAs pinned to one core, reads "
            + ", ".join(f"{v:.1f} GB/s over {int(k) // 1024} KiB"
                        for k, v in sorted(rl["read_GBps_by_working_set"].items(),
                                           key=lambda kv: int(kv[0])))
            + (" (one MDP, a chunk)" if len(rl["read_GBps_by_working_set"]) > 1
               else " (one MDP)") + ", so one core sweeps at most "
            f"**{rl['sweeps_per_s'] / 1e6:.2f}M MDP-sweeps/s**")
    if b.get("sweeps_per_s"):
      line += (f" = {rl['sweeps_per_s'] / b['sweeps_per_s']:.1f}x pymdptoolbox (50x "
               f"needs {50 * b['sweeps_per_s'] / 1e6:.2f}M)")
    dense, fixed = g["jaxrl_dense"], g.get("fixed_sweeps")
    line += (f"; jaxrl dense runs at {100 * dense['sweeps_per_s'] / rl['sweeps_per_s']:.0f}"
             "% of it")
    if fixed:
      line += (f", the fixed-count loop at "
               f"{100 * fixed['sweeps_per_s'] / rl['sweeps_per_s']:.0f}%")
    lines.append(line + ".")
  if "chunk_wait_fraction" in g:
    lines.append(f"Chunks of {g['chunk_size']} MDPs wait for their slowest: "
                 f"{100 * g['chunk_wait_fraction']:.1f}% sweeps beyond those needed "
                 "(from the counts).")
  return lines


def main() -> None:
  common.main("dp", __doc__, run, report)


if __name__ == "__main__":
  main()
