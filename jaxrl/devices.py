"""Choosing the devices a batched computation is spread over."""

from __future__ import annotations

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
