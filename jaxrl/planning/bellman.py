"""Greedy policies, policy tables, and mapping a solver over a batch of MDPs."""

from __future__ import annotations

import math
from typing import Any, Callable, Optional

import chex
import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from envs import TabularMDP, checks
from jaxrl.runtime.devices import select_devices

# Bytes of model one chunk of vmapped MDPs may hold: well inside one core's L2, so a
# chunk stays in cache while it iterates to convergence (see `map_mdps`). Measured
# best here for S=50, A=4, K=10 garnets (1,000 MDPs, value iteration, 2026-12-16):
# dense, 4-MDP chunks (160 KiB) ran 1.05M-1.14M MDP-sweeps/s against 0.82M-1.0M
# for 19 (768 KiB) and 0.65M for 64; sparse, 48-MDP chunks (768 KiB) 453k against
# 377k for 10 and 341k for 4 (its gathers want wider batches).
DENSE_CHUNK_BYTES = 160 << 10
SPARSE_CHUNK_BYTES = 3 << 18
# Dense models up to this many bytes per MDP are laid out for vector-matrix sweeps
# (see `expectation`): they stay in a core's L2 (2 MiB here) across sweeps, where
# the layout pays. Larger ones stream from memory at the same speed either way
# (S=700, A=4: 0.18 ms/sweep as they are against 0.22 ms; S=2000, A=8 no faster), and
# a second copy of P would cost its memory.
TRANSPOSED_MAX_BYTES = 2 << 20
MDPS = "mdps"  # the mesh axis batched solves are split along


def policy_table(policy: chex.Array, num_actions: int, dtype: Any) -> chex.Array:
  """pi(u | x) for a deterministic int policy [..., S] or a stochastic one [..., S, A]."""
  if jnp.issubdtype(policy.dtype, jnp.integer):
    return jax.nn.one_hot(policy, num_actions, dtype=dtype)
  return policy.astype(dtype)


def expectation(m: TabularMDP) -> Callable[[chex.Array], chex.Array]:
  """V [S] -> E[V(x') | x, u] [S, A] for one unbatched MDP, for a solver's loop.

  Same values as `m.expected` (up to float summation order). A dense P is laid
  out once, before the loop, as [x', (x, u)]: each sweep is then the
  vector-matrix product V @ P', which streams P' row by row into S*A
  accumulators, where `m.expected`'s matrix-vector product over [(x, u), x']
  sums rows of S into one value each. Measured on 1,000 garnets (S=50, A=4,
  4-MDP chunks, 240 fixed sweeps, 2026-12-16): 2.48M MDP-sweeps/s against
  1.51M; value iteration with its stopping rule 1.52M against 1.04M (dp suite).
  Sparse models keep their gather; dense ones above `TRANSPOSED_MAX_BYTES` per MDP
  keep `m.expected`.
  """
  if m.is_sparse or m.P.dtype.itemsize * m.P.size > TRANSPOSED_MAX_BYTES:
    return m.expected
  S, A = m.R.shape[-2:]
  PT = jnp.transpose(m.P, (2, 0, 1)).reshape(S, S * A)
  return lambda V: (V @ PT).reshape(S, A)


def policy_matrix(m: TabularMDP, policy: chex.Array) -> chex.Array:
  """P_pi [x, x'] = sum_u pi(u | x) p(x' | x, u) of one unbatched dense MDP, for a
  deterministic int policy [S] (its rows taken) or a policy table [S, A]."""
  if jnp.issubdtype(policy.dtype, jnp.integer):
    return jnp.take_along_axis(m.P, policy[:, None, None], axis=1)[:, 0]
  return jnp.einsum("xu,xuy->xy", policy, m.P)


def policy_expectation(m: TabularMDP, policy: chex.Array
                       ) -> Callable[[chex.Array], chex.Array]:
  """V [S] -> E[V(x') | x, u ~ policy(x)] [S] for one unbatched MDP and a
  deterministic int policy [S] or a policy table pi(u | x) [S, A], for a loop of
  policy-evaluation sweeps: a dense P_pi [x, x'] is formed once (S^2 per sweep
  instead of S^2 A), laid out as [x', x] (see `expectation`)."""
  if m.is_sparse:
    if jnp.issubdtype(policy.dtype, jnp.integer):
      return lambda V: jnp.take_along_axis(m.expected(V), policy[:, None], -1)[:, 0]
    return lambda V: jnp.sum(policy * m.expected(V), axis=-1)
  P_pi = policy_matrix(m, policy)
  if P_pi.dtype.itemsize * P_pi.size > TRANSPOSED_MAX_BYTES:
    return lambda V: P_pi @ V
  P_piT = P_pi.T
  return lambda V: V @ P_piT


def q_backup(m: TabularMDP) -> Callable[[chex.Array], chex.Array]:
  """V [S] -> Q [S, A] = R + gamma E[V(x') | x, u]: `m.q_values` through
  `expectation(m)` (its P laid out once, for a solver's loop)."""
  ev = expectation(m)
  return lambda V: m.R + m.gamma * ev(V)


def default_chunk(mdp: TabularMDP) -> int:
  """How many MDPs of this size fit in `DENSE_CHUNK_BYTES` (dense P) or
  `SPARSE_CHUNK_BYTES` (sparse), at least 1."""
  shape = mdp.P.shape if not mdp.is_sparse else mdp.probs.shape
  per_mdp = 4 * math.prod(shape[len(mdp.batch_shape):])
  if mdp.is_sparse:
    per_mdp *= 2  # next_states beside probs
  budget = SPARSE_CHUNK_BYTES if mdp.is_sparse else DENSE_CHUNK_BYTES
  return max(1, budget // per_mdp)


def mdp_mesh(devices: Any, mdp: TabularMDP) -> Optional[Mesh]:
  """The 1-D mesh ("mdps") a batched MDP's solves are spread over, or None for one
  device. `devices`: None (the default device), "all" (every local device), a
  count, or a list of local devices or ids."""
  if devices is None:
    return None
  devs = select_devices(devices, jax.local_devices())
  if len(devs) == 1 or not mdp.batch_shape:
    return None
  return Mesh(np.array(devs), (MDPS,))


def _divides(batch: tuple, mesh: Mesh) -> bool:
  """Whether the leading batch axis splits evenly over the mesh's devices: such
  batches are placed before the solve (`spread`) and their results stay split
  (`map_mdps`); others are padded inside it and come back replicated."""
  return batch[0] % mesh.devices.size == 0


def spread(devices: Any, mdp: TabularMDP) -> tuple[TabularMDP, Optional[Mesh]]:
  """`mdp_mesh(devices, mdp)` and the MDP placed on it, for a solver's entry
  (eager, before its jitted solve).

  With a mesh, a concrete batch whose leading axis divides evenly over the
  devices is placed along "mdps" as `map_mdps` splits it, so the jitted solve
  starts on data already in place. On CPU the shards are views of the host
  memory the arrays already occupy (no copy): moving the half of 1,000 garnets'
  P (20 MB) to a second CPU device inside the solve took 9-25 ms of a 62 ms
  two-device solve (2026-12-16). Other batches are split inside the solve.
  """
  mesh = mdp_mesh(devices, mdp)
  if mesh is None or not checks.is_concrete(mdp):
    return mdp, mesh
  batch = mdp.batch_shape
  if not _divides(batch, mesh):
    return mdp, mesh
  along = NamedSharding(mesh, PartitionSpec(MDPS))
  on_cpu = all(dev.platform == "cpu" for dev in mesh.devices.flat)

  def place(x):
    if x.ndim < len(batch) or x.shape[:len(batch)] != batch:
      return x
    if isinstance(x, jax.Array) and x.sharding.is_equivalent_to(along, x.ndim):
      return x
    if not on_cpu:
      return jax.device_put(x, along)
    host = np.asarray(x)  # a view of a CPU array's buffer
    return jax.make_array_from_callback(host.shape, along, lambda idx: host[idx])

  return jax.tree.map(place, mdp), mesh


def map_mdps(fn: Callable, mdp: TabularMDP, *per_mdp: Any, chunk_size: int,
             mesh: Optional[Mesh] = None) -> Any:
  """Applies ``fn(mdp_i, *per_mdp_i)`` to every MDP of a (batched) TabularMDP.

  `fn` is written for one unbatched MDP. Chunks of `chunk_size` MDPs are vmapped
  together and the chunks run one after the other (``lax.map`` with
  ``batch_size``): each chunk iterates to its own convergence while its model is
  still in cache, instead of every sweep streaming all B models from memory.
  `per_mdp` leaves carry the MDP's batch axes in front.

  With a `mesh` (see `mdp_mesh`), the flattened batch is split into equal parts
  along the mesh's "mdps" axis (padded with copies of the last MDP, whose results
  are dropped), and each device solves its part as above: the MDPs are
  independent, so this needs no communication.
  """
  batch = mdp.batch_shape
  if not batch:
    return fn(mdp, *per_mdp)
  n = math.prod(batch)
  nb = len(batch)
  flat = jax.tree.map(lambda x: x.reshape((n,) + x.shape[nb:]), (mdp, per_mdp))

  def solve(part):
    m = jax.tree.leaves(part)[0].shape[0]
    return jax.lax.map(lambda a: fn(a[0], *a[1]), part, batch_size=min(chunk_size, m))

  if mesh is None:
    out = solve(flat)
  else:
    d = mesh.devices.size
    pad = -n % d
    if pad:
      flat = jax.tree.map(
          lambda x: jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)]), flat)
    out = jax.shard_map(solve, mesh=mesh, in_specs=PartitionSpec(MDPS),
                        out_specs=PartitionSpec(MDPS), check_vma=False)(flat)
    out = jax.tree.map(lambda x: x[:n], out)
  out = jax.tree.map(lambda x: x.reshape(batch + x.shape[1:]), out)
  if mesh is not None:
    # Results stay split along the leading batch axis where it divides over the
    # devices (else replicated): a reshape of the split flat batch into (2, 4)
    # over 4 devices would carry a 2 x 2 tiling that no 1-D mesh spec names.
    spec = PartitionSpec(MDPS) if _divides(batch, mesh) else PartitionSpec()
    out = jax.lax.with_sharding_constraint(out, NamedSharding(mesh, spec))
  return out
