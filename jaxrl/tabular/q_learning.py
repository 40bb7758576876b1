"""Q-learning on a set of samples: the lecture notes' Algorithm 4."""

from __future__ import annotations

import functools
from typing import Any, NamedTuple, Optional

import chex
import jax
import jax.numpy as jnp
import numpy as np

from envs import TabularMDP, checks


class Transitions(NamedTuple):
  """A set S of samples (x_t, u_t, r_t, x_t+1); leading axes: batch..., sample.

  `terminated` marks transitions into a terminal state: their target is r_t alone.
  """
  x: chex.Array           # [..., N] int
  u: chex.Array           # [..., N] int
  r: chex.Array           # [..., N] float
  x_next: chex.Array      # [..., N] int
  terminated: chex.Array  # [..., N] bool


def q_learning_update(q: chex.Array, t: Transitions, alpha: chex.Array,
                      gamma: chex.Array) -> chex.Array:
  """Q(x_t,u_t) <- Q(x_t,u_t) + alpha (r_t + gamma max_u Q(x_t+1,u) - Q(x_t,u_t)).

  One sample (scalar fields); `q` is [S, A].
  """
  bootstrap = jnp.where(t.terminated, 0.0, jnp.max(q[t.x_next]))
  td = t.r + gamma * bootstrap - q[t.x, t.u]
  return q.at[t.x, t.u].add(alpha * td)


def q_learning_from_samples(samples: Transitions, num_states: int, num_actions: int, *,
                            alpha: float, gamma: float, num_sweeps: int = 1,
                            q_init: Optional[Any] = None) -> chex.Array:
  """Algorithm 4 of the lecture notes: sweep S in order, updating Q sample by sample.

  Args:
    samples: Transitions with fields [..., N]; leading axes are independent sample
      sets, each learning its own table (vmapped).
    num_states, num_actions: S and A.
    alpha: learning rate > 0 (scalar, or [...] one per sample set).
    gamma: discount in [0, 1).
    num_sweeps: passes over S (Algorithm 4 is one pass).
    q_init: initial table [S, A] or [..., S, A]; default zeros.
  Returns:
    Q tables                            # [..., S, A]
  """
  S = checks.int_at_least(num_states, "num_states", 1)
  A = checks.int_at_least(num_actions, "num_actions", 1)
  checks.float_in_range(alpha, "alpha", 0.0, np.inf, low_open=True, high_open=True)
  checks.float_in_range(gamma, "gamma", 0.0, 1.0, high_open=True)
  num_sweeps = checks.int_at_least(num_sweeps, "num_sweeps", 1)
  samples = Transitions(*(jnp.asarray(f) for f in samples))
  batch = samples.x.shape[:-1]
  for name, f in zip(Transitions._fields, samples):
    if f.shape != samples.x.shape:
      raise ValueError(f"samples.{name} has shape {f.shape}; every field needs "
                       f"{samples.x.shape}")
  if checks.is_concrete(samples):
    for name, f, n in (("x", samples.x, S), ("u", samples.u, A), ("x_next", samples.x_next, S)):
      if f.size and (int(f.min()) < 0 or int(f.max()) >= n):
        raise ValueError(f"samples.{name} must lie in [0, {n}), got values in "
                         f"[{int(f.min())}, {int(f.max())}]")
  q0 = jnp.zeros(batch + (S, A)) if q_init is None else jnp.broadcast_to(
      jnp.asarray(q_init, jnp.float32), batch + (S, A))
  alpha = jnp.broadcast_to(jnp.asarray(alpha, jnp.float32), batch)
  gamma = jnp.broadcast_to(jnp.asarray(gamma, jnp.float32), batch)
  return _sweeps(samples, q0, alpha, gamma, num_sweeps, len(batch))


@functools.partial(jax.jit, static_argnames=("num_sweeps", "num_batch"))
def _sweeps(samples, q0, alpha, gamma, num_sweeps, num_batch):
  def one_set(samples, q, alpha, gamma):
    def sweep(q, _):
      step = lambda q, t: (q_learning_update(q, t, alpha, gamma), None)
      return jax.lax.scan(step, q, samples)[0], None
    return jax.lax.scan(sweep, q, None, length=num_sweeps)[0]
  fn = one_set
  for _ in range(num_batch):
    fn = jax.vmap(fn)
  return fn(samples, q0, alpha, gamma)


def sample_transitions(mdp: TabularMDP, key: chex.PRNGKey, num_samples: int) -> Transitions:
  """N samples from a generative model: (x, u) uniform, x' ~ p(. | x, u).

  The reward is R(x, u, x') where the MDP has per-successor rewards, else R(x, u).
  Sample sets for a batched MDP have the MDP's batch axes in front.
  """
  n = checks.int_at_least(num_samples, "num_samples", 1)
  S, A = mdp.num_states, mdp.num_actions
  dense = mdp.to_dense()

  def one(m, key):
    kx, ku, kn = jax.random.split(key, 3)
    x = jax.random.randint(kx, (n,), 0, S)
    u = jax.random.randint(ku, (n,), 0, A)
    x_next = jax.random.categorical(kn, jnp.log(m.P[x, u])).astype(jnp.int32)
    r = m.R[x, u] if m.R_next is None else m.R_next[x, u, x_next]
    return Transitions(x, u, r, x_next, m.terminal[x_next])

  fn = one
  keys = jax.random.split(key, int(np.prod(mdp.batch_shape))).reshape(
      mdp.batch_shape + key.shape) if mdp.batch_shape else key
  for _ in mdp.batch_shape:
    fn = jax.vmap(fn)
  return jax.jit(fn)(dense, keys)
