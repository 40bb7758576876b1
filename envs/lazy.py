"""Public names imported on first use (PEP 562), for `envs` and `jaxrl`.

`import envs` and `import jaxrl` load no JAX: each package lists where its names
live, and `attach` gives it the module `__getattr__` and `__dir__` that import a
name (or any submodule, e.g. `jaxrl.sweeps`) when it is first read. No JAX here.
"""

from __future__ import annotations

import importlib
import sys
from typing import Callable, Mapping, Optional, Sequence


def attach(package: str, exports: Mapping[str, Sequence[str]],
           public: Sequence[str], modules: Optional[Mapping[str, str]] = None
           ) -> tuple[Callable, Callable]:
  """`(__getattr__, __dir__)` for `package`, whose names live in the modules of
  `exports` ({module: names}); `public` is its `__all__`; `modules` ({name: module})
  names submodules kept public under a short name (`jaxrl.compiled` is
  `jaxrl.runtime.compiled`)."""
  where = {name: module for module, names in exports.items() for name in names}

  def __getattr__(name: str):
    if name in where:
      value = getattr(importlib.import_module(where[name]), name)
    elif name in (modules or {}):
      value = importlib.import_module(modules[name])
    elif not name.startswith("_"):
      try:
        value = importlib.import_module(f"{package}.{name}")
      except ModuleNotFoundError as e:
        if e.name != f"{package}.{name}":
          raise
        raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
    else:
      raise AttributeError(f"module {package!r} has no attribute {name!r}")
    vars(sys.modules[package])[name] = value
    return value

  def __dir__() -> list[str]:
    return sorted(set(vars(sys.modules[package])) | set(public))

  return __getattr__, __dir__
