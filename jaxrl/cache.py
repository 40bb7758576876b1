"""JAX's persistent compilation cache, on by default for sweeps and the CLI.

The cache folder is `$JAXRL_CACHE_DIR`, else `~/.cache/jaxrl/xla`; `enable(None)`
(or `--no-compile-cache`, or JAXRL_CACHE_DIR=off) leaves it off. A folder the user
already gave JAX (`jax_compilation_cache_dir`) is kept.
"""

from __future__ import annotations

import os
from typing import Optional

import jax

DEFAULT = "default"


def default_dir() -> Optional[str]:
  env = os.environ.get("JAXRL_CACHE_DIR")
  if env is not None:
    return None if env.lower() in ("", "0", "off", "none") else env
  return os.path.join(os.path.expanduser("~"), ".cache", "jaxrl", "xla")


def enable(path: Optional[str] = DEFAULT) -> Optional[str]:
  """Turns the persistent cache on at `path` (DEFAULT: `default_dir()`); returns
  the folder in use, or None when off."""
  current = jax.config.jax_compilation_cache_dir
  if path == DEFAULT:
    if current:
      return current
    path = default_dir()
  if path is None:
    return current or None
  os.makedirs(path, exist_ok=True)
  if path == current:
    return path
  jax.config.update("jax_compilation_cache_dir", path)
  _reinitialise()
  # Cache every program that took a second or more to compile (JAX's default).
  jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
  return path


def _reinitialise() -> None:
  # JAX decides once per process whether the cache is in use (at the first
  # compile); a folder set after that is only seen once the decision is reset.
  try:
    from jax._src import compilation_cache
    compilation_cache.reset_cache()
  except (ImportError, AttributeError):  # a JAX without it: the folder applies to
    pass                                  # the next process
