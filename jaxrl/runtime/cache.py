"""JAX's persistent compilation cache, on by default for sweeps and the CLI.

The cache folder is `$JAXRL_CACHE_DIR`, else `~/.cache/jaxrl/xla`; `enable(None)`
(or `--no-compile-cache`, or JAXRL_CACHE_DIR=off) leaves it off. A folder the user
already gave JAX (`jax_compilation_cache_dir`) is kept.

The cache holds native code that this process loads and runs: it must be private
to the user. jaxrl creates it with mode 0700 and refuses a folder that another
user owns or that the group or others may write.
"""

from __future__ import annotations

import os
from typing import Optional

import jax

DEFAULT = "default"
# JAXRL_CACHE_DIR spellings that turn the cache off (not folder names).
OFF = ("", "0", "off", "none", "false", "no")


def default_dir() -> Optional[str]:
  env = os.environ.get("JAXRL_CACHE_DIR")
  if env is not None:
    return None if env.strip().lower() in OFF else env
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
  _private_folder(path)
  if path == current:
    return path
  jax.config.update("jax_compilation_cache_dir", path)
  _reinitialise()
  # Cache every program that took a second or more to compile (JAX's default).
  jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
  return path


def _private_folder(path: str) -> None:
  """Creates `path` (mode 0700) or checks an existing one is the user's alone."""
  try:
    os.makedirs(path, mode=0o700, exist_ok=True)
  except OSError as e:
    raise ValueError(f"compile cache folder {path!r} cannot be created "
                     f"({e.strerror or e}); set JAXRL_CACHE_DIR to a folder of yours, "
                     "or pass --no-compile-cache") from None
  if not os.path.isdir(path):
    raise ValueError(f"compile cache folder {path!r} is not a folder")
  st = os.stat(path)
  if hasattr(os, "getuid") and st.st_uid != os.getuid():
    raise ValueError(f"compile cache folder {path!r} belongs to another user (uid "
                     f"{st.st_uid}): it holds native code that jaxrl runs; use a "
                     "folder of your own")
  if st.st_mode & 0o022:
    raise ValueError(f"compile cache folder {path!r} is writable by others (mode "
                     f"{st.st_mode & 0o777:o}): it holds native code that jaxrl "
                     f"runs, so it must be private (chmod go-w {path})")


def _reinitialise() -> None:
  # JAX decides once per process whether the cache is in use (at the first
  # compile); a folder set after that is only seen once the decision is reset.
  try:
    from jax._src import compilation_cache
    compilation_cache.reset_cache()
  except (ImportError, AttributeError):  # a JAX without it: the folder applies to
    pass                                  # the next process
