"""Generators of tabular MDPs; each returns an `envs.TabularMDP`."""

from envs.tabular.chain import chain
from envs.tabular.frozen_lake import frozen_lake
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

__all__ = ["GENERATORS", "chain", "frozen_lake", "garnet", "gridworld", "inventory"]
