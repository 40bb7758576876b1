"""envs: the environment layer of jaxrl (tabular MDPs, and later Brax/gymnax).

This top-level package is named ``envs`` as the project's layout asks; it is not the
unrelated PyPI distribution of the same name, which must not be installed beside it.
"""

from envs import tabular
from envs.mdp import MDPMeta, TabularMDP, stack

__all__ = ["MDPMeta", "TabularMDP", "stack", "tabular"]
