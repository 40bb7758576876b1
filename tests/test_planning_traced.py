"""Solvers inside a caller's jit and vmap: the same answers as eager calls.

Issue 13, section 2: traced policies (policy_evaluation), traced terminal_values
(finite_horizon), traced gamma through `with_gamma`, and the new solvers, each
under jit and under vmap; `from_dense` on tracers says what to do instead.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
import jaxrl
from jaxrl.planning import (gauss_seidel_value_iteration, modified_policy_iteration,
                            relative_value_iteration)


@pytest.fixture(scope="module")
def mdp():
  return envs.tabular.garnet(jax.random.PRNGKey(3), None, 12, 3, 4, gamma=0.9)


@pytest.fixture(scope="module")
def policies():
  return jax.random.randint(jax.random.PRNGKey(4), (4, 12), 0, 3)


@pytest.mark.parametrize("method", ["exact", "iterative"])
def test_policy_evaluation_vmapped_and_jitted_over_policies(mdp, policies, method):
  eager = [jaxrl.policy_evaluation(mdp, np.asarray(p), method=method) for p in policies]
  vmapped = jax.vmap(lambda p: jaxrl.policy_evaluation(mdp, p, method=method))(policies)
  jitted = jax.jit(lambda p: jaxrl.policy_evaluation(mdp, p, method=method).V)
  for i, e in enumerate(eager):
    np.testing.assert_allclose(vmapped.V[i], e.V, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(vmapped.Q[i], e.Q, rtol=1e-5, atol=1e-5)
    np.testing.assert_array_equal(vmapped.policy[i], e.policy)
    np.testing.assert_allclose(jitted(policies[i]), e.V, rtol=1e-5, atol=1e-5)
  assert bool(vmapped.converged.all())
  # Stochastic policies [S, A] too (a vmap over mixtures of two policies).
  table = jax.nn.one_hot(policies[:2], 3)
  mix = jnp.linspace(0.0, 1.0, 3)[:, None, None] * table[0] + \
      (1 - jnp.linspace(0.0, 1.0, 3))[:, None, None] * table[1]
  V = jax.vmap(lambda pi: jaxrl.policy_evaluation(mdp, pi, method=method).V)(mix)
  np.testing.assert_allclose(V[0], eager[1].V, atol=1e-4)
  np.testing.assert_allclose(V[2], eager[0].V, atol=1e-4)


def test_traced_policy_shape_is_still_checked(mdp):
  with pytest.raises(ValueError, match="policy must have shape"):
    jax.vmap(lambda p: jaxrl.policy_evaluation(mdp, p))(jnp.zeros((2, 11), jnp.int32))
  with pytest.raises(TypeError, match="policy must be int actions"):
    jax.jit(lambda p: jaxrl.policy_evaluation(mdp, p))(jnp.zeros(12, bool))
  # Concrete policies keep every eager check.
  with pytest.raises(ValueError, match=r"policy\[3\] = 3 is not an action"):
    jaxrl.policy_evaluation(mdp, np.array([0, 0, 0, 3] + [0] * 8))


def test_finite_horizon_traced_terminal_values(mdp):
  gs = jnp.stack([jnp.zeros(12), jnp.arange(12.0), -jnp.ones(12)])
  eager = [jaxrl.finite_horizon(mdp, 4, terminal_values=np.asarray(g)) for g in gs]
  vmapped = jax.vmap(lambda g: jaxrl.finite_horizon(mdp, 4, terminal_values=g))(gs)
  jitted = jax.jit(lambda g: jaxrl.finite_horizon(mdp, 4, terminal_values=g).V)
  for i, e in enumerate(eager):
    np.testing.assert_allclose(vmapped.V[i], e.V, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(vmapped.policy[i], e.policy)
    np.testing.assert_allclose(jitted(gs[i]), e.V, rtol=1e-6, atol=1e-6)
  np.testing.assert_array_equal(vmapped.V[1, -1], gs[1])  # V[N] = g_N
  with pytest.raises(ValueError, match="terminal_values must have shape"):
    jax.jit(lambda g: jaxrl.finite_horizon(mdp, 4, terminal_values=g))(jnp.zeros(5))
  with pytest.raises(ValueError, match="terminal_values must be finite"):
    jaxrl.finite_horizon(mdp, 4, terminal_values=np.full(12, np.inf))


def test_with_gamma_under_vmap_and_jit(mdp):
  gammas = jnp.array([0.5, 0.8, 0.95])
  eager = [jaxrl.value_iteration(mdp.with_gamma(float(g))) for g in gammas]
  vmapped = jax.vmap(lambda g: jaxrl.value_iteration(mdp.with_gamma(g)))(gammas)
  jitted = jax.jit(lambda g: jaxrl.value_iteration(mdp.with_gamma(g)).V)
  for i, e in enumerate(eager):
    np.testing.assert_allclose(vmapped.V[i], e.V, rtol=1e-5, atol=1e-5)
    # the stopping test compares a float residual with the tolerance: a vmapped
    # program rounds differently from the eager one (it did at XLA's level 0, 230
    # against 231 sweeps at gamma 0.95), so the counts may differ by one sweep
    assert abs(int(vmapped.iterations[i]) - int(e.iterations)) <= 1
    np.testing.assert_allclose(jitted(gammas[i]), e.V, rtol=1e-5, atol=1e-5)
  # A batch of MDPs takes a traced scalar (broadcast) or a per-MDP gamma.
  batch = envs.tabular.garnet(jax.random.PRNGKey(3), 2, 12, 3, 4)
  out = jax.jit(lambda g: batch.with_gamma(g).gamma)(jnp.float32(0.7))
  np.testing.assert_allclose(out, [0.7, 0.7])
  with pytest.raises(ValueError, match="does not broadcast to the MDP batch shape"):
    jax.jit(lambda g: batch.with_gamma(g))(jnp.zeros(3))
  with pytest.raises(ValueError, match=r"gamma must lie in \[0, 1\]"):
    mdp.with_gamma(1.5)  # concrete: still checked eagerly


def test_new_solvers_under_jit_and_vmap(mdp):
  gammas = jnp.array([0.6, 0.9])
  solvers = {"mpi": lambda m: modified_policy_iteration(m, m=3),
             "gs": gauss_seidel_value_iteration}
  for name, solve in solvers.items():
    eager = [solve(mdp.with_gamma(float(g))) for g in gammas]
    vmapped = jax.vmap(lambda g: solve(mdp.with_gamma(g)))(gammas)
    for i, e in enumerate(eager):
      np.testing.assert_allclose(vmapped.V[i], e.V, rtol=1e-5, atol=1e-5, err_msg=name)
      np.testing.assert_array_equal(vmapped.policy[i], e.policy, err_msg=name)
    np.testing.assert_allclose(jax.jit(lambda m: solve(m).V)(mdp), solve(mdp).V,
                               rtol=1e-6, atol=1e-6, err_msg=name)
  # Relative VI: vmapped over reward scales, the gain scales with them.
  scales = jnp.array([1.0, 2.0])
  rvi = jax.vmap(lambda c: relative_value_iteration(mdp.replace(R=c * mdp.R)))(scales)
  eager = relative_value_iteration(mdp)
  np.testing.assert_allclose(rvi.gain, [eager.gain, 2 * eager.gain], rtol=1e-5)
  np.testing.assert_allclose(jax.jit(lambda m: relative_value_iteration(m).gain)(mdp),
                             eager.gain, rtol=1e-6)


def test_building_an_mdp_under_a_trace_says_what_to_do(mdp):
  P, R = np.asarray(mdp.P), np.asarray(mdp.R)
  for fn in (lambda P: envs.TabularMDP.from_dense(P, R, 0.9),
             lambda g: envs.TabularMDP.from_dense(P, R, g)):
    arg = P if fn.__code__.co_varnames[0] == "P" else jnp.float32(0.9)
    for transform in (jax.jit, jax.vmap):
      x = arg if transform is jax.jit else jnp.stack([arg, arg])
      with pytest.raises(TypeError, match="validates its inputs eagerly.*Build the MDP "
                         "outside the transformation.*with_gamma"):
        transform(fn)(x)
  sp = mdp.to_sparse()
  with pytest.raises(TypeError, match=r"from_sparse validates.*tracer\(s\) for probs"):
    jax.jit(lambda p: envs.TabularMDP.from_sparse(sp.next_states, p, R, 0.9))(sp.probs)
