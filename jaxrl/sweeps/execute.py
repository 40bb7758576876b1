"""Runs a group of (config, seed) runs as one vmapped program sharded over devices.

One group shares a static `Config`; its runs (config x seed, flat, config-major)
are split into batches of equal size, each a multiple of the device count, padded
with copies of the last run (dropped from every output). Each batch is

    states = init(keys, hparams)                     # vmapped, sharded on "runs"
    for c in range(num_evals):                       # one call per chunk
      states, metrics = chunk(states, hparams, c)    # metrics replicated [B]

with the same two compiled executables for every batch of the group. The sharding
is a 1-D `Mesh` over the devices with `NamedSharding(mesh, P("runs"))` on the
leading axis of every leaf; under `jax.distributed.initialize` `jax.devices()` holds
every host's devices, host inputs are built with `jax.make_array_from_callback`
(each process supplies its own shards) and the replicated metrics are readable on
every process.

With `metrics_via="callback"` the chunk loop runs inside the program instead
(`lax.scan` over `evals_per_call` chunks) and metrics leave through an ordered
`io_callback` after every chunk. JAX never writes executables with host callbacks
to the persistent compilation cache, so the default returns metrics per call.
"""

from __future__ import annotations

import dataclasses
import os
import time
from typing import Any, Callable, Optional, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import io_callback
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxrl.deep._xla import one_trip

RUNS = "runs"


def make_mesh(devices: Sequence[Any]) -> Mesh:
  return Mesh(np.asarray(devices), (RUNS,))


@dataclasses.dataclass
class Executables:
  """The compiled programs of one group at one batch size."""
  init: Callable                  # (keys [B, 2], hparams [B]) -> states [B]
  step: Callable                  # (states, hparams, c0, tag) -> (states, metrics|())
  batch_size: int
  evals_per_call: int
  compile_s: float
  memory_bytes: Optional[int]     # XLA's estimate for one step call (args + temps)
  state_shapes: Any               # ShapeDtypeStructs (with sharding) of the states
  lower_s: float = 0.0            # tracing + lowering (not cached across processes)
  xla_s: float = 0.0              # XLA compilation (or loading from the disk cache)


def build(program, hparams_example, mesh: Mesh, batch_size: int, *,
          evals_per_call: int = 1, sink: Optional[Callable] = None) -> Executables:
  """Lowers and compiles init and step for `batch_size` runs (timed: compile_s)."""
  runs = NamedSharding(mesh, PartitionSpec(RUNS))
  repl = NamedSharding(mesh, PartitionSpec())

  def init(keys, hps):
    return jax.vmap(program.init)(keys, hps)

  def chunk(states, hps, c):
    return jax.vmap(program.chunk, in_axes=(0, 0, None))(states, hps, c)

  if sink is None:
    def step(states, hps, c0, tag):
      del tag
      # Inside a loop XLA keeps (see `jaxrl.deep._xla.one_trip`).
      states, metrics = one_trip(lambda s: chunk(s, hps, c0), states)
      return states, jax.lax.with_sharding_constraint(metrics, repl)
  else:
    def step(states, hps, c0, tag):
      def body(s, c):
        s, m = chunk(s, hps, c)
        io_callback(sink, None, tag, c, jax.lax.with_sharding_constraint(m, repl),
                    ordered=True)
        return s, None
      states, _ = jax.lax.scan(body, states, c0 + jnp.arange(evals_per_call,
                                                              dtype=jnp.int32))
      return states, ()

  def spec(x):
    x = jnp.asarray(x)
    return jax.ShapeDtypeStruct((batch_size,) + x.shape, x.dtype, sharding=runs)

  keys = jax.ShapeDtypeStruct((batch_size, 2), jnp.uint32, sharding=runs)
  hps = jax.tree.map(spec, hparams_example)
  t0 = time.perf_counter()
  init_l = jax.jit(init, out_shardings=runs).lower(keys, hps)
  # init's output as lowered (not jax.eval_shape, which would trace init again)
  states = jax.tree.map(lambda s: jax.ShapeDtypeStruct(s.shape, s.dtype, sharding=runs),
                        init_l.out_info)
  scalar = jax.ShapeDtypeStruct((), jnp.int32)
  step_l = jax.jit(step, donate_argnums=0, out_shardings=(runs, repl)).lower(
      states, hps, scalar, scalar)
  t1 = time.perf_counter()
  init_c, step_c = init_l.compile(), step_l.compile()
  t2 = time.perf_counter()
  return Executables(init_c, step_c, batch_size, evals_per_call, t2 - t0,
                     _memory_bytes(step_c), states, lower_s=t1 - t0, xla_s=t2 - t1)


def _memory_bytes(compiled) -> Optional[int]:
  try:
    m = compiled.memory_analysis()
    return int(m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes
               - m.alias_size_in_bytes)
  except Exception:  # not every backend reports it
    return None


def memory_budget(devices: Sequence[Any]) -> Optional[int]:
  """Bytes one batch may use: 60% of a device's memory (accelerators) or of the
  host's available memory (CPU), whichever the devices are."""
  dev = devices[0]
  if dev.platform == "cpu":
    try:
      avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError):
      return None
    return int(0.6 * avail)
  try:
    stats = dev.memory_stats() or {}
  except Exception:
    return None
  limit = stats.get("bytes_limit")
  return int(0.6 * limit * len(devices)) if limit else None


def global_array(x: np.ndarray, sharding) -> jax.Array:
  """A global array from a host value every process holds in full."""
  x = np.asarray(x)
  return jax.make_array_from_callback(x.shape, sharding, lambda idx: x[idx])


def host_copy(tree: Any) -> Any:
  """numpy copy of a (possibly sharded) pytree, on every process."""
  from jax.experimental import multihost_utils
  if jax.process_count() > 1:
    return multihost_utils.process_allgather(tree, tiled=True)
  return jax.tree.map(np.asarray, tree)
