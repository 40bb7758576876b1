"""The learners' tuned settings, as data: one TOML file per learner beside this
module (`ppo.toml`, `sac.toml`, ...), shipped with the package.

A file holds up to four kinds of table:

    [family."brax/"]          # every env whose name starts with "brax/"
    [sets.locomotion]         # a named set, for env tables to start from
    [env."brax/hopper"]       # one env: base = "locomotion", then its own settings
    [env_make."brax/reacher"] # envs.make arguments (AlgoSpec.env_defaults)

An env's settings are its family's, updated by its `base` set, updated by its own;
a masked variant (`envs.catalog.MASKED`) trains with its env's, updated by an
entry of its own (`[env."gymnax/CartPole-v1-masked"]`: a recurrent core).
`source` (the sweep file or recipe that found a set) and `figure` (what it
measured) are provenance, not settings: `provenance(algo, env)` returns them.
TOML arrays become tuples (network widths).
"""

from __future__ import annotations

import functools
import os
import tomllib

from envs import catalog

_META = ("source", "figure", "base")
_DIR = os.path.dirname(__file__)


@functools.lru_cache(maxsize=None)
def _table(algo: str) -> dict:
  path = os.path.join(_DIR, f"{algo}.toml")
  if not os.path.exists(path):
    return {}
  with open(path, "rb") as f:
    return tomllib.load(f)


def _settings(entry: dict) -> dict:
  return {k: tuple(v) if isinstance(v, list) else v for k, v in entry.items()
          if k not in _META}


def _entries(algo: str, env_name: str) -> list:
  """The tables that make env_name's settings, lowest precedence first (a masked
  variant, "gymnax/CartPole-v1-masked", takes its env's, then its own entry's)."""
  base = catalog.masked_base(env_name)
  t = _table(algo)
  name = base or env_name
  out = [v for prefix, v in t.get("family", {}).items() if name.startswith(prefix)]
  for own in (t.get("env", {}).get(name), t.get("env", {}).get(env_name) if base else None):
    if own is not None:
      if "base" in own:
        out.append(t["sets"][own["base"]])
      out.append(own)
  return out


def defaults(algo: str, env_name: str) -> dict:
  """The tuned settings `algo` trains `env_name` with ({}: the Config/HParams
  defaults), a fresh dict."""
  merged: dict = {}
  for entry in _entries(algo, env_name):
    merged.update(_settings(entry))
  return merged


def env_defaults(algo: str, env_name: str) -> dict:
  """The `envs.make` arguments the tuned settings train `env_name` with (a user's
  env_kwargs override them)."""
  env_name = catalog.masked_base(env_name) or env_name
  return _settings(_table(algo).get("env_make", {}).get(env_name, {}))


def provenance(algo: str, env_name: str) -> list:
  """[{"source", "figure"}] of the tables that make env_name's settings."""
  return [{k: e[k] for k in ("source", "figure") if k in e}
          for e in _entries(algo, env_name) if "source" in e or "figure" in e]
