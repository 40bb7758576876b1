"""Sweep config files (TOML or YAML), validated before anything compiles.

    algo = "ppo"
    env = "brax/inverted_pendulum"
    seeds = 3                         # or a list: [0, 1, 2]
    total_steps = 200000

    [env_kwargs]
    backend = "spring"

    [space]                           # a list is a grid axis,
    lr = [3e-4, 1e-3, 3e-3]           # {dist = "loguniform", low = 1e-4, high = 1e-2}
                                      # a random-search axis (with num_samples)
    [fixed]                           # settings shared by every config
    num_envs = 64

The bundled default (`jaxrl sweep` with no arguments) is `default.toml` beside
this module.
"""

from __future__ import annotations

import os

from envs import checks
from jaxrl.sweeps import space as space_mod

DEFAULT_FILE = os.path.join(os.path.dirname(__file__), "default.toml")

# key -> (accepted types, description)
SCHEMA = {
    "algo": ((str,), "an algorithm name"),
    "env": ((str,), "an env registry name"),
    "env_kwargs": ((dict,), "a table of envs.make arguments"),
    "seeds": ((int, list), "a number of seeds or a list of seeds"),
    "total_steps": ((int, float), "env steps per run"),
    "space": ((dict,), "a table of name = list | {dist = ...}"),
    "num_samples": ((int,), "random-search draws"),
    "sample_seed": ((int,), "seed of the random-search draws"),
    "fixed": ((dict,), "a table of settings shared by every config"),
    "max_parallel": ((int,), "most runs in one program"),
    "checkpoint_every": ((int,), "learning-curve points between checkpoints"),
    "tensorboard": ((bool,), "true or false"),
    "metrics_via": ((str,), "'return' or 'callback'"),
    "scheduler": ((str, dict), "'pbt', 'halving' or a table {name = \"pbt\", ...}"),
    "wandb": ((bool, str, dict), "true, a W&B project name or a table "
              "{project = \"...\", entity = \"...\", mode = \"offline\", ...}"),
}
REQUIRED = ("algo", "env")


def load(path: str) -> dict:
  """The raw document of a .toml, .yaml or .yml file."""
  ext = os.path.splitext(path)[1].lower()
  if not os.path.exists(path):
    raise ValueError(f"config file {path!r} does not exist")
  if ext == ".toml":
    import tomllib
    with open(path, "rb") as f:
      try:
        return tomllib.load(f)
      except tomllib.TOMLDecodeError as e:
        raise ValueError(f"{path}: not valid TOML: {e}") from None
  if ext in (".yaml", ".yml"):
    import yaml
    with open(path, encoding="utf-8") as f:
      try:
        doc = yaml.load(f, Loader=_yaml_loader())
      except yaml.YAMLError as e:
        raise ValueError(f"{path}: not valid YAML: {e}") from None
    if not isinstance(doc, dict):
      raise ValueError(f"{path}: expected a mapping of keys at the top level")
    return doc
  raise ValueError(f"config file {path!r}: expected a .toml, .yaml or .yml file")


def _yaml_loader():
  """PyYAML's safe loader, with YAML 1.2's numbers (PyYAML follows YAML 1.1, where
  `1e-3` and `3E5` are strings: a learning rate would arrive as text) and
  duplicate keys refused (PyYAML keeps the last one silently)."""
  import re
  import yaml

  class Loader(yaml.SafeLoader):
    pass

  Loader.yaml_implicit_resolvers = {k: list(v) for k, v in
                                    yaml.SafeLoader.yaml_implicit_resolvers.items()}
  Loader.add_implicit_resolver(
      "tag:yaml.org,2002:float",
      re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9][0-9_]*)[eE][-+]?[0-9]+$"),
      list("-+0123456789."))

  def mapping(loader, node, deep=False):
    seen = {}
    for key_node, _ in node.value:
      key = loader.construct_object(key_node, deep=deep)
      if key in seen:
        raise yaml.constructor.ConstructorError(
            None, None, f"duplicate key {key!r} (first at line {seen[key] + 1})",
            key_node.start_mark)
      seen[key] = key_node.start_mark.line
    return yaml.SafeLoader.construct_mapping(loader, node, deep=deep)

  Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, mapping)
  return Loader


def parse(doc: dict, source: str = "config") -> dict:
  """Checks keys and types; returns `jaxrl.sweep` keyword arguments (the fixed
  settings merged in). Ranges and setting names are checked by `make_plan`."""
  for key, value in doc.items():
    if key not in SCHEMA:
      raise ValueError(f"{source}: unknown key {key!r}{checks.suggest(key, SCHEMA)}")
    types, what = SCHEMA[key]
    if isinstance(value, bool) and bool not in types or not isinstance(value, types):
      raise TypeError(f"{source}: {key} must be {what}, got {value!r}")
  for key in REQUIRED:
    if key not in doc:
      raise ValueError(f"{source}: missing key {key!r} ({SCHEMA[key][1]})")
  kwargs = {k: v for k, v in doc.items() if k not in ("fixed", "space")}
  if isinstance(kwargs.get("total_steps"), float):
    if not kwargs["total_steps"].is_integer():
      raise ValueError(f"{source}: total_steps must be a whole number, got "
                       f"{kwargs['total_steps']!r}")
    kwargs["total_steps"] = int(kwargs["total_steps"])
  space = {}
  for name, v in doc.get("space", {}).items():
    try:
      space[name] = space_mod.from_json(v, name)
    except (TypeError, ValueError) as e:
      raise type(e)(f"{source}: {e}") from None
  kwargs["space"] = space
  fixed = doc.get("fixed", {})
  clash = sorted(set(fixed) & set(SCHEMA))
  if clash:
    raise ValueError(f"{source}: {clash} belong at the top level, not in [fixed]")
  return {**kwargs, **fixed}
