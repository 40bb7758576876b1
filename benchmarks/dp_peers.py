"""The exact-DP suite's peers: pymdptoolbox one MDP at a time, jaxdp under
`jit(vmap)` and mdpax (one block-diagonal problem, and one solver per MDP), each run
to the sweeps jaxrl's stopping rule needs and checked to agree with jaxrl's values
to AGREE (`benchmarks.dp` times them beside jaxrl)."""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

from benchmarks import common

GAMMA, TOL = 0.95, 1e-6
MDPAX_PIP = (".venv/bin/pip install --no-deps mdpax==0.2.2 jaxtyping loguru numpyro "
             "hydra-core==1.3.8 omegaconf==2.3.0 antlr4-python3-runtime==4.9.3 (--no-deps: mdpax requires "
             "jax[cuda12] on Linux)")


AGREE = 1e-3  # max |V_peer - V_jaxrl| every peer must meet


def _diff(V: np.ndarray, V_ref: np.ndarray) -> float:
  return float(np.max(np.abs(np.asarray(V, np.float64) - V_ref)))


def _agree(name: str, V: np.ndarray, V_ref: np.ndarray) -> float:
  """max |V - V_ref|, asserted <= AGREE: a peer that solved something else fails."""
  d = _diff(V, V_ref)
  if not d <= AGREE:
    raise AssertionError(f"{name}: values differ from jaxrl's by {d:.3g} > {AGREE}")
  return d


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
