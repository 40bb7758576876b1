"""What the `jaxrl` help lists, as plain data: no JAX is imported to print it.

tests/test_cli_help.py checks these against the live registries
(`jaxrl.ALGORITHMS`, `envs.names()`, through `envs.catalog`).
"""

from __future__ import annotations

from envs import catalog

# list(jaxrl.ALGORITHMS), in its order
ALGORITHMS = ("q_learning", "sarsa", "ppo", "a2c", "dqn", "reinforce", "sac", "td3")


def algorithms_help() -> str:
  return "one of " + ", ".join(ALGORITHMS)


def envs_help() -> str:
  """Every registry name, by family, as tabular/{chain, frozen_lake, ...}."""
  return "a registry name: " + "; ".join(
      f"{family}/{{{', '.join(names)}}}" for family, names in catalog.FAMILIES.items())
