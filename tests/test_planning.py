"""Exact dynamic programming: known answers, agreement, batching, jit, bad input."""

import importlib
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
import jaxrl
from _scripts import run_result

# The package re-exports functions named like their modules; fetch the modules.
vi_mod = importlib.import_module("jaxrl.planning.value_iteration")
fh_mod = importlib.import_module("jaxrl.planning.finite_horizon")


# ------------------------------------------------------------- known answers
def test_inventory_finite_horizon_lecture_answer():
  # Lecture (Bertsekas Ex. 1.3.2), N = 3, zero terminal cost, backward induction:
  # J_2(x) = min_u E[u + (x+u-w)^2]: J_2 = (1.3, 0.3, 1.1) with mu_2 = (1, 0, 0)
  # (x=0,u=1: 1 + 0.1*1 + 0.2*1); J_1 = (2.5, 1.5, 1.68), J_0 = (3.7, 2.7, 2.818).
  res = jaxrl.finite_horizon(envs.tabular.inventory(), 3)
  J = -np.asarray(res.V)
  np.testing.assert_allclose(J[0], [3.7, 2.7, 2.818], atol=1e-5)
  np.testing.assert_allclose(J[1], [2.5, 1.5, 1.68], atol=1e-5)
  np.testing.assert_allclose(J[2], [1.3, 0.3, 1.1], atol=1e-5)
  np.testing.assert_allclose(J[3], [0, 0, 0])
  np.testing.assert_array_equal(res.policy, [[1, 0, 0]] * 3)
  assert res.Q.shape == (3, 3, 3) and int(res.iterations) == 3


def test_inventory_discounted_gamma_09():
  # Stationary Bellman equation at gamma = 0.9 with mu = (1, 0, 0): solving the
  # 3x3 linear system gives J* = (12.1, 11.1, 11.2868).
  m = envs.tabular.inventory(gamma=0.9)
  for solve in (jaxrl.value_iteration, jaxrl.q_value_iteration):
    res = solve(m, tol=1e-7)
    np.testing.assert_allclose(-res.V, [12.1, 11.1, 11.2868], atol=2e-4)
    np.testing.assert_array_equal(res.policy, [1, 0, 0])
    assert bool(res.converged)
  res = jaxrl.policy_iteration(m)
  np.testing.assert_allclose(-res.V, [12.1, 11.1, 11.2868], atol=1e-4)
  np.testing.assert_array_equal(res.policy, [1, 0, 0])


def test_sutton_barto_example_4_1_random_policy():
  # Sutton & Barto Figure 4.1, k = inf: the equiprobable random policy's values.
  expected = np.array([0, -14, -20, -22, -14, -18, -20, -20, -20, -20, -18, -14, -22,
                       -20, -14, 0], float)
  m = envs.tabular.gridworld("4.1")
  pi = np.full((16, 4), 0.25)
  exact = jaxrl.policy_evaluation(m, pi, method="exact")
  np.testing.assert_allclose(exact.V, expected, atol=1e-4)
  it = jaxrl.policy_evaluation(m, pi, method="iterative", tol=1e-7, max_iters=20_000)
  np.testing.assert_allclose(it.V, expected, atol=1e-3)
  assert bool(it.converged)


def test_sutton_barto_example_3_8_optimal_values():
  # Sutton & Barto Figure 3.5: v*(A) = 24.4 (24.4194 to four decimals) and the
  # optimal policy in A is any action (all teleport): lowest index = up.
  m = envs.tabular.gridworld("3.8")
  for res in (jaxrl.value_iteration(m, tol=1e-7), jaxrl.policy_iteration(m)):
    assert float(res.V[1]) == pytest.approx(24.4194, abs=1e-3)
    assert float(res.V[3]) == pytest.approx(19.4194, abs=1e-3)
    assert int(res.policy[1]) == 0


def test_frozen_lake_optimal_start_value():
  # FrozenLake-v1 4x4 slippery, gamma = 0.99: V*(start) = 0.5420.
  m = envs.tabular.frozen_lake("4x4", slippery=True, gamma=0.99)
  res = jaxrl.value_iteration(m, tol=1e-7)
  assert float(res.V[0]) == pytest.approx(0.5420, abs=1e-4)
  assert float(jaxrl.policy_iteration(m).V[0]) == pytest.approx(0.5420, abs=1e-4)


def test_greedy_breaks_ties_to_lowest_index():
  q = jnp.array([[1.0, 3.0, 3.0], [2.0, 2.0, 1.0], [0.0, 0.0, 0.0]])
  np.testing.assert_array_equal(jaxrl.greedy(q), [1, 0, 0])
  # Rounding noise does not count as a strict improvement.
  q = jnp.array([[1.0, 1.0 + 1e-7]])
  assert int(jaxrl.greedy(q)[0]) == 0


def test_deterministic_and_stochastic_policy_evaluation_agree():
  m = envs.tabular.garnet(jax.random.PRNGKey(1), None, 15, 3, 4)
  pol = np.arange(15) % 3
  det = jaxrl.policy_evaluation(m, pol)
  sto = jaxrl.policy_evaluation(m, np.eye(3)[pol])
  np.testing.assert_allclose(det.V, sto.V, atol=1e-5)
  # Bellman equation (3.7) holds: V = R_pi + gamma P_pi V.
  P_pi = np.asarray(m.P)[np.arange(15), pol]
  R_pi = np.asarray(m.R)[np.arange(15), pol]
  np.testing.assert_allclose(det.V, R_pi + 0.95 * P_pi @ np.asarray(det.V), atol=1e-4)


# ------------------------------------------------------------- agreement on garnets
@pytest.fixture(scope="module")
def garnets():
  key = jax.random.PRNGKey(0)
  return (envs.tabular.garnet(key, 8, 30, 4, 5),
          envs.tabular.garnet(key, 8, 30, 4, 5, sparse=True))


def test_vi_pi_and_exact_evaluation_agree(garnets):
  dense, _ = garnets
  vi = jaxrl.value_iteration(dense, tol=1e-6)
  pi = jaxrl.policy_iteration(dense)
  qvi = jaxrl.q_value_iteration(dense, tol=1e-6)
  assert bool(vi.converged.all()) and bool(pi.converged.all())
  np.testing.assert_allclose(vi.V, pi.V, atol=1e-3)
  np.testing.assert_allclose(qvi.V, pi.V, atol=1e-3)
  np.testing.assert_array_equal(vi.policy, pi.policy)
  ev = jaxrl.policy_evaluation(dense, vi.policy, method="exact")
  np.testing.assert_allclose(ev.V, pi.V, atol=1e-3)


def test_dense_and_sparse_agree(garnets):
  dense, sparse = garnets
  for solve in (jaxrl.value_iteration, jaxrl.q_value_iteration, jaxrl.policy_iteration):
    a, b = solve(dense), solve(sparse)
    np.testing.assert_allclose(a.V, b.V, atol=1e-4)
    np.testing.assert_array_equal(a.policy, b.policy)
  np.testing.assert_allclose(jaxrl.finite_horizon(dense, 5).V,
                             jaxrl.finite_horizon(sparse, 5).V, atol=1e-4)
  pol = np.zeros((8, 30), np.int32)
  for method in ("exact", "iterative"):
    np.testing.assert_allclose(jaxrl.policy_evaluation(dense, pol, method=method).V,
                               jaxrl.policy_evaluation(sparse, pol, method=method).V,
                               atol=1e-4)


@pytest.mark.parametrize("chunk_size", [None, 1, 3])
def test_batched_equals_one_by_one(garnets, chunk_size):
  dense, _ = garnets
  batched = jaxrl.value_iteration(dense, tol=1e-4, chunk_size=chunk_size)
  for i in range(3):
    single = jaxrl.value_iteration(dense[i], tol=1e-4)
    # vmapped contractions may sum in another order, so a threshold crossing can
    # move by one sweep: equal within one sweep's change (<= tol) at most.
    np.testing.assert_allclose(batched.V[i], single.V, atol=1e-4)
    np.testing.assert_array_equal(batched.policy[i], single.policy)
    assert abs(int(batched.iterations[i]) - int(single.iterations)) <= 1
  # Each MDP of the batch stops on its own.
  assert len(set(np.asarray(batched.iterations).tolist())) > 1
  pi = jaxrl.policy_iteration(dense, chunk_size=chunk_size)
  np.testing.assert_allclose(pi.V[2], jaxrl.policy_iteration(dense[2]).V, atol=1e-6)


def test_check_every_does_not_change_the_answer(garnets):
  # The fast phase tests one sweep per block of check_every, the exact phase
  # each sweep of the last blocks, so V, the sweep count and the residual are
  # bit for bit those of testing after every sweep: dense and sparse, in value
  # and Q-value iteration, episodic (gamma = 1) too, also when max_iters ends
  # mid-block or the first block converges.
  dense, sparse = garnets
  episodic = envs.tabular.gridworld("4.1")
  cases = [(jaxrl.value_iteration, m, kw) for m in (dense, sparse)
           for kw in ({}, {"max_iters": 13}, {"tol": 1e-2})]
  cases += [(jaxrl.q_value_iteration, dense, {}), (jaxrl.value_iteration, episodic, {})]
  for solve, mdp, kw in cases:
    ref = solve(mdp, check_every=1, **kw)
    for k in (5, 8):
      res = solve(mdp, check_every=k, **kw)
      for a, b in zip(res, ref):
        if a is not None:
          np.testing.assert_array_equal(a, b)
  assert (np.asarray(jaxrl.value_iteration(dense, max_iters=13).iterations) == 13).all()
  with pytest.raises(ValueError, match="check_every must be >= 1"):
    jaxrl.value_iteration(dense, check_every=0)


def test_iterative_policy_evaluation_blocks_do_not_change_the_answer(garnets,
                                                                    monkeypatch):
  # Iterative policy evaluation tests once per CHECK_EVERY sweeps until the
  # change nears tol (see value_iteration._iterate): bit for bit the answer of
  # testing after every sweep, for int policies and policy tables, dense and sparse.
  import importlib
  pi_mod = importlib.import_module("jaxrl.planning.policy_iteration")
  dense, sparse = garnets
  pol = np.asarray(jaxrl.value_iteration(dense).policy)
  table = jax.nn.softmax(jax.random.normal(jax.random.PRNGKey(7), dense.R.shape), -1)
  cases = [(m, p) for m in (dense, sparse) for p in (pol, table)]
  got = [jaxrl.policy_evaluation(m, p, method="iterative") for m, p in cases]
  monkeypatch.setattr(pi_mod, "CHECK_EVERY", 1)
  pi_mod._policy_evaluation.clear_cache()
  try:
    for (m, p), res in zip(cases, got):
      ref = jaxrl.policy_evaluation(m, p, method="iterative")
      for a, b in zip(res, ref):
        if a is not None:
          np.testing.assert_array_equal(a, b)
  finally:
    pi_mod._policy_evaluation.clear_cache()


def test_default_chunks_fit_their_byte_budgets():
  # Dense S=50, A=4 garnets solve 4 at a time (160 KiB), their sparse form (K=10)
  # 49 at a time (768 KiB): about the sizes measured fastest here (bellman.py).
  from jaxrl.planning import bellman
  dense = envs.tabular.garnet(jax.random.PRNGKey(0), 2, 50, 4, 10, gamma=0.9)
  assert bellman.default_chunk(dense) == 4
  assert bellman.default_chunk(dense.to_sparse()) == 49
  big = envs.tabular.garnet(jax.random.PRNGKey(0), 2, 300, 4, 10, gamma=0.9)
  assert bellman.default_chunk(big) == 1     # one MDP over the budget: alone


def test_two_batch_axes(garnets):
  dense, _ = garnets
  grid = jax.tree.map(lambda x: x.reshape((2, 4) + x.shape[1:]), dense)
  res = jaxrl.value_iteration(grid)
  assert res.V.shape == (2, 4, 30) and res.policy.shape == (2, 4, 30)
  np.testing.assert_allclose(res.V.reshape(8, 30), jaxrl.value_iteration(dense).V,
                             rtol=1e-6)
  fh = jaxrl.finite_horizon(grid, 4)
  assert fh.V.shape == (2, 4, 5, 30) and fh.policy.shape == (2, 4, 4, 30)


def test_vmapped_gamma_sweep():
  # gamma is a leaf: a user can vmap a solver over it (no eager check on tracers).
  m = envs.tabular.inventory()
  gammas = jnp.array([0.5, 0.9])
  V = jax.vmap(lambda g: jaxrl.value_iteration(m.replace(gamma=g), tol=1e-7).V)(gammas)
  np.testing.assert_allclose(-V[1], [12.1, 11.1, 11.2868], atol=2e-4)
  np.testing.assert_allclose(V[0], jaxrl.value_iteration(m.with_gamma(0.5)).V, atol=1e-5)


def test_same_results_with_and_without_jit():
  m = envs.tabular.garnet(jax.random.PRNGKey(5), 2, 8, 2, 3)
  jitted = jaxrl.value_iteration(m, tol=1e-5)
  fh_jit = jaxrl.finite_horizon(m, 3)
  with jax.disable_jit():
    plain = jaxrl.value_iteration(m, tol=1e-5)
    fh_plain = jaxrl.finite_horizon(m, 3)
  np.testing.assert_allclose(jitted.V, plain.V, rtol=1e-6, atol=1e-6)
  np.testing.assert_array_equal(jitted.policy, plain.policy)
  np.testing.assert_array_equal(jitted.iterations, plain.iterations)
  np.testing.assert_allclose(fh_jit.V, fh_plain.V, rtol=1e-6, atol=1e-6)


def test_no_retracing_for_same_shapes():
  key = jax.random.PRNGKey(11)
  first = envs.tabular.garnet(key, 3, 9, 2, 3)
  jaxrl.value_iteration(first, tol=1e-4)
  jaxrl.finite_horizon(first, 2)
  n_vi = vi_mod._value_iteration._cache_size()
  n_fh = fh_mod._finite_horizon._cache_size()
  for seed in range(3):
    m = envs.tabular.garnet(jax.random.PRNGKey(seed), 3, 9, 2, 3, gamma=0.5 + 0.1 * seed)
    jaxrl.value_iteration(m, tol=1e-3 * (seed + 1), max_iters=100 + seed)
    jaxrl.finite_horizon(m, 2)
  assert vi_mod._value_iteration._cache_size() == n_vi
  assert fh_mod._finite_horizon._cache_size() == n_fh


def test_max_iters_reports_not_converged():
  m = envs.tabular.frozen_lake(gamma=0.99)
  res = jaxrl.value_iteration(m, tol=1e-7, max_iters=5)
  assert int(res.iterations) == 5 and not bool(res.converged)
  assert float(res.residual) > 1e-7


def test_finite_horizon_terminal_values_and_gamma_one():
  m = envs.tabular.chain(4, gamma=1.0)
  g = np.array([0.0, 0.0, 0.0, 10.0])
  res = jaxrl.finite_horizon(m, 1, terminal_values=g)
  # One step left: at x=3, RIGHT pays 1 and stays w.p. 0.6 -> 1 + 0.6 * 10 = 7.
  assert float(res.V[0, 3]) == pytest.approx(7.0, abs=1e-5)
  np.testing.assert_array_equal(res.V[1], g)


# ------------------------------------------------------------- bad input
def test_gamma_one_rejected_without_terminal_states():
  with pytest.raises(ValueError, match=r"gamma must lie in \[0, 1\)"):
    jaxrl.value_iteration(envs.tabular.inventory())
  with pytest.raises(ValueError, match="gamma"):
    jaxrl.policy_iteration(envs.tabular.inventory())
  jaxrl.finite_horizon(envs.tabular.inventory(), 2)  # fine: finite horizon


def test_bad_solver_arguments():
  m = envs.tabular.chain()
  with pytest.raises(ValueError, match="tol must be a finite number > 0"):
    jaxrl.value_iteration(m, tol=0.0)
  with pytest.raises(ValueError, match="max_iters must be >= 1"):
    jaxrl.q_value_iteration(m, max_iters=0)
  with pytest.raises(TypeError, match="max_iters must be an integer"):
    jaxrl.value_iteration(m, max_iters=10.5)
  with pytest.raises(ValueError, match="unknown method 'exakt'; did you mean 'exact'"):
    jaxrl.policy_evaluation(m, np.zeros(6, int), method="exakt")
  with pytest.raises(ValueError, match="horizon must be >= 1"):
    jaxrl.finite_horizon(m, 0)
  with pytest.raises(TypeError, match="expected an envs.TabularMDP"):
    jaxrl.value_iteration({"P": 1})
  with pytest.raises(ValueError, match="terminal_values must have shape"):
    jaxrl.finite_horizon(m, 2, terminal_values=np.zeros(5))


def test_bad_policies():
  m = envs.tabular.chain(4)
  with pytest.raises(ValueError, match=r"policy\[2\] = 2 is not an action in \[0, 2\)"):
    jaxrl.policy_evaluation(m, np.array([0, 1, 2, 0]))
  with pytest.raises(ValueError, match="policy must have shape"):
    jaxrl.policy_evaluation(m, np.zeros(3, int))
  with pytest.raises(ValueError, match=r"policy\[x=1\] sums to 1.5"):
    jaxrl.policy_evaluation(m, np.array([[1, 0], [0.75, 0.75], [1, 0], [1, 0]]))


# ------------------------------------------------------------------ devices
MULTI_DEVICE = textwrap.dedent("""
    import os, json
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                               + " --xla_force_host_platform_device_count=4")
    import jax, numpy as np, envs, jaxrl
    dense = envs.tabular.garnet(jax.random.PRNGKey(0), 7, 20, 3, 5, gamma=0.9)
    pol = np.asarray(jax.random.randint(jax.random.PRNGKey(1), (7, 20), 0, 3))
    out = {}
    for mdp_name, mdp in (("dense", dense), ("sparse", dense.to_sparse())):
      solvers = {
          "vi": lambda **k: jaxrl.value_iteration(mdp, **k),
          "qvi": lambda **k: jaxrl.q_value_iteration(mdp, **k),
          "pe": lambda **k: jaxrl.policy_evaluation(mdp, pol, method="iterative", **k),
          "pi": lambda **k: jaxrl.policy_iteration(mdp, **k),
          "fh": lambda **k: jaxrl.finite_horizon(mdp, 6, **k)}
      # Every solver on one and all four devices (padded); three devices (another
      # padding) and an explicit list ([2, 0]: its order) are code paths all of them
      # share, `bellman.spread`: run for value and policy iteration, dense and sparse.
      for name, f in solvers.items():
        # three devices (the padded split, `bellman.spread`): VI and PI below too
        for devices in ((None, "all", 3) if name in ("vi", "pi") else (None, "all")):
          r = f(devices=devices)
          out[f"{mdp_name}/{name}/{devices}"] = {
              "V": np.asarray(r.V).tolist(), "policy": np.asarray(r.policy).tolist(),
              "iterations": np.asarray(r.iterations).tolist(),
              "devices": len(r.V.sharding.device_set)}
    # Batches whose leading axis divides over the devices are placed on the mesh
    # before the solve, sharing the arrays' memory on CPU (no copy).
    from jaxrl.planning import bellman
    eight = envs.tabular.garnet(jax.random.PRNGKey(2), 8, 20, 3, 5, gamma=0.9)
    for mdp_name, mdp in (("eight", eight), ("eight2x4", jax.tree.map(
        lambda x: x.reshape((2, 4) + x.shape[1:]), eight)), ("eight_sparse",
                                                             eight.to_sparse())):
      # placed before the solve: VI over all four devices (and, for `eight`, the
      # list [2, 0]; 3 devices pad as above), PI on `eight`
      cases = [("vi", jaxrl.value_iteration, d) for d in (None, "all") + (
          ([2, 0],) if mdp_name == "eight" else ())] + (
          [("pi", jaxrl.policy_iteration, d) for d in (None, "all")]
          if mdp_name == "eight" else [])
      for name, f, devices in cases:
        r = f(mdp, devices=devices)
        out[f"{mdp_name}/{name}/{devices}"] = {
            "V": np.asarray(r.V).tolist(), "policy": np.asarray(r.policy).tolist(),
            "iterations": np.asarray(r.iterations).tolist(),
            "devices": len(r.V.sharding.device_set)}
    placed = {}
    for devices in ("all", 3, [2, 0]):
      for mdp_name, mdp in (("eight", eight), ("seven", dense)):
        m, mesh = bellman.spread(devices, mdp)
        base = mdp.P.unsafe_buffer_pointer()
        row = mdp.P[0].size * mdp.P.dtype.itemsize
        placed[f"{mdp_name}/{devices}"] = [
            [s.device.id, s.index[0].start or 0, s.data.unsafe_buffer_pointer() - base,
             row * (s.index[0].start or 0)]
            for s in m.P.addressable_shards] if m.P is not mdp.P else None
    out["placed"] = placed
    # A new call with the same devices builds an equal mesh (and placement): no retrace.
    import importlib
    vi_mod = importlib.import_module("jaxrl.planning.value_iteration")
    n0 = vi_mod._value_iteration._cache_size()
    jaxrl.value_iteration(dense, devices="all")
    jaxrl.value_iteration(eight, devices="all")   # placed again: the same signature
    out["retraced"] = vi_mod._value_iteration._cache_size() - n0
    print("RESULT" + json.dumps(out))
""")


def test_batched_solvers_spread_over_devices_give_the_same_answers():
  # 7 MDPs over 4 devices (padded to 8): every solver, dense and sparse, agrees
  # with the one-device solve (over 3, padded to 9: VI and PI); 8 over 4 and the
  # list [2, 0] (placed on the mesh before the solve where they divide evenly, also
  # as a 2 x 4 batch and sparse), value and policy iteration; the work was placed
  # on the mesh.
  res = run_result(MULTI_DEVICE, timeout=500)
  assert res.pop("retraced") == 0
  placed = res.pop("placed")
  # 8 MDPs over 4 or 2 devices are placed as views of their memory; over 3
  # devices, or 7 MDPs (padded), the solve splits them itself.
  assert placed["eight/3"] is None and placed["seven/all"] is None
  for key, count in (("eight/all", 4), ("eight/[2, 0]", 2)):
    shards = placed[key]
    assert sorted(s[1] for s in shards) == [8 // count * i for i in range(count)]
    assert len({s[0] for s in shards}) == count
    for _, _, offset, expected in shards:
      assert offset == expected, key
  for key, r in res.items():
    base = res[key.rsplit("/", 1)[0] + "/None"]
    assert r["devices"] == {"None": 1, "all": 4, "3": 3, "[2, 0]": 2}[key.rsplit("/", 1)[1]]
    np.testing.assert_allclose(r["V"], base["V"], rtol=1e-6, atol=1e-6, err_msg=key)
    np.testing.assert_array_equal(r["policy"], base["policy"], err_msg=key)
    np.testing.assert_array_equal(r["iterations"], base["iterations"], err_msg=key)


def test_bad_devices_rejected_before_tracing():
  mdp = envs.tabular.garnet(jax.random.PRNGKey(0), 3, 10, 2, 3, gamma=0.9)
  n = len(jax.local_devices())
  for bad, err, match in [(0, ValueError, "devices=0"), (n + 1, ValueError, "device"),
                          ("gpu", TypeError, "devices must be"),
                          ([n + 7], ValueError, "no device with id"),
                          ([0, 0], ValueError, "distinct"), (True, TypeError, "devices")]:
    with pytest.raises(err, match=match):
      jaxrl.value_iteration(mdp, devices=bad)
  # One device, or an unbatched MDP, is the plain solve.
  one = jaxrl.value_iteration(mdp, devices=1)
  np.testing.assert_array_equal(one.V, jaxrl.value_iteration(mdp).V)
  single = envs.tabular.garnet(jax.random.PRNGKey(0), None, 10, 2, 3, gamma=0.9)
  np.testing.assert_array_equal(jaxrl.value_iteration(single, devices="all").V,
                                jaxrl.value_iteration(single).V)
