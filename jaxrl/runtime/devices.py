"""Choosing the devices a batched computation is spread over, and the memory they
have free."""

from __future__ import annotations

import os
from typing import Any, Optional, Sequence

import jax


def select_devices(devices: Any, avail: Optional[Sequence] = None) -> list:
  """All devices (None or "all"), the first n (int) or the listed ones (ids or
  devices), out of `avail` (default: ``jax.devices()``)."""
  avail = list(jax.devices() if avail is None else avail)
  if devices is None or (isinstance(devices, str) and devices == "all"):
    return avail
  if isinstance(devices, (bool, str)):
    raise TypeError(f"devices must be None, 'all', a count or a list, got {devices!r}")
  if isinstance(devices, int):
    if not 1 <= devices <= len(avail):
      raise ValueError(f"devices={devices}: there are {len(avail)} device(s) "
                       f"({avail[0].platform}); on CPU, `jaxrl --cpu-devices N` or "
                       "XLA_FLAGS=--xla_force_host_platform_device_count=N makes N")
    return avail[:devices]
  by_id = {d.id: d for d in avail}
  out = []
  try:
    listed = list(devices)
  except TypeError:
    raise TypeError(f"devices must be None, 'all', a count or a list, got "
                    f"{devices!r}") from None
  for d in listed:
    if isinstance(d, int) and not isinstance(d, bool):
      if d not in by_id:
        raise ValueError(f"no device with id {d}; ids are {sorted(by_id)}")
      out.append(by_id[d])
    elif d in avail:
      out.append(d)
    else:
      raise ValueError(f"devices: {d!r} is not one of the available devices {avail}")
  if not out or len(set(out)) != len(out):
    raise ValueError(f"devices must be distinct and non-empty, got {devices!r}")
  return out


def available_memory(devices: Sequence[Any]) -> Optional[int]:
  """Bytes free for new arrays on `devices`, or None where that is not known.

  CPU devices share the host's available memory (counted once, however many
  devices it is split into); an accelerator reports its limit and what is in use.
  """
  if all(d.platform == "cpu" for d in devices):
    return host_available_memory()
  free = 0
  for d in devices:
    try:
      stats = d.memory_stats() or {}
    except Exception:  # pylint: disable=broad-except  # not every backend reports it
      return None
    if "bytes_limit" not in stats:
      return None
    free += stats["bytes_limit"] - stats.get("bytes_in_use", 0)
  return free


def host_available_memory() -> Optional[int]:
  """The host's available memory: free plus reclaimable cache (psutil's
  `available`, or Linux's MemAvailable); the free pages alone where neither is
  there."""
  try:
    import psutil  # pylint: disable=import-outside-toplevel
    return int(psutil.virtual_memory().available)
  except ImportError:
    pass
  try:
    with open("/proc/meminfo", encoding="ascii") as f:
      for line in f:
        if line.startswith("MemAvailable:"):
          return int(line.split()[1]) * 1024   # kB
  except (OSError, ValueError, IndexError):
    pass
  try:
    return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
  except (ValueError, OSError, AttributeError):
    return None
