"""Generators of tabular MDPs; each returns an `envs.TabularMDP`."""

from envs.tabular.chain import chain
from envs.tabular.frozen_lake import TIME_LIMITS as FROZEN_LAKE_TIME_LIMITS
from envs.tabular.frozen_lake import frozen_lake
from envs.tabular.garnet import DEFAULTS as _GARNET_DEFAULTS
from envs.tabular.garnet import SEED as GARNET_SEED
from envs.tabular.garnet import garnet
from envs.tabular.gridworld import gridworld
from envs.tabular.inventory import inventory

GENERATORS = {
    "chain": chain,
    "frozen_lake": frozen_lake,
    "garnet": garnet,
    "gridworld": gridworld,
    "inventory": inventory,
}
# Arguments that envs.make and `jaxrl solve` fill in where a generator's own
# signature has no default.
DEFAULTS = {"garnet": _GARNET_DEFAULTS}

__all__ = ["DEFAULTS", "FROZEN_LAKE_TIME_LIMITS", "GARNET_SEED", "GENERATORS", "chain",
           "frozen_lake", "garnet", "gridworld", "inventory"]
