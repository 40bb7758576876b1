"""envs: the environment layer of jaxrl.

Tabular MDPs and their generators, one functional environment API
(``reset(key, params)``, ``step(key, state, action, params)``) over tabular MDPs,
Brax (all backends, MJX included) and gymnax, its wrappers and a registry.

This top-level package is named ``envs`` as the project's layout asks; it is not the
unrelated PyPI distribution of the same name, which must not be installed beside it.
"""

import typing as _typing

from envs import lazy as _lazy

# Where each public name lives. They are imported on first use (PEP 562), so that
# what needs no JAX (envs.catalog, the `jaxrl` command's --help) loads none.
_EXPORTS = {
    "envs.core": ("Environment", "Step", "check_action"),
    "envs.gymnasium_registration": ("register_gymnasium",),
    "envs.mdp": ("MDPMeta", "TabularMDP", "stack"),
    "envs.registry": ("from_brax", "from_gymnax", "from_mdp", "make", "names"),
    "envs.spaces": ("Box", "Discrete"),
    "envs.normalization": ("NormalizeObservation", "NormalizeReward", "RunningStats",
                           "init_stats", "normalize", "update_stats"),
    "envs.wrappers": ("ActionRepeat", "AutoReset", "ClipAction", "EpisodeStats",
                      "MaskObservation", "RescaleAction", "TimeLimit", "VecEnv",
                      "Wrapper", "cheap_reset", "episode_limit", "learner_env",
                      "reset_mode"),
}
_WHERE = {name: module for module, names_ in _EXPORTS.items() for name in names_}

if _typing.TYPE_CHECKING:  # the same names, for type checkers and the API docs (griffe)
  from envs import tabular
  from envs.core import Environment, Step, check_action
  from envs.gymnasium_registration import register_gymnasium
  from envs.mdp import MDPMeta, TabularMDP, stack
  from envs.registry import from_brax, from_gymnax, from_mdp, make, names
  from envs.spaces import Box, Discrete
  from envs.normalization import (NormalizeObservation, NormalizeReward, RunningStats,
                                  init_stats, normalize, update_stats)
  from envs.wrappers import (ActionRepeat, AutoReset, ClipAction, EpisodeStats,
                             MaskObservation, RescaleAction, TimeLimit, VecEnv, Wrapper,
                             cheap_reset, episode_limit, learner_env, reset_mode)




def to_gymnasium(name: str, **kwargs):
  """`envs.make(name, **kwargs)` as a `gymnasium.Env` (needs the `gymnasium` extra);
  see `envs.gymnasium_env` (also `to_gymnasium_vector` for N envs in one call)."""
  from envs.gymnasium_env import to_gymnasium as _to_gymnasium  # gymnasium: optional
  return _to_gymnasium(name, **kwargs)


__all__ = [
    "ActionRepeat", "AutoReset", "Box", "ClipAction", "Discrete", "Environment",
    "EpisodeStats", "MDPMeta", "MaskObservation", "NormalizeObservation",
    "NormalizeReward", "RescaleAction", "RunningStats", "Step",
    "TabularMDP", "TimeLimit", "VecEnv", "Wrapper", "check_action", "cheap_reset",
    "episode_limit",
    "from_brax",
    "from_gymnax", "from_mdp", "init_stats", "learner_env", "make", "names", "normalize",
    "register_gymnasium", "reset_mode",
    "stack", "tabular",
    "to_gymnasium", "update_stats",
]

__getattr__, __dir__ = _lazy.attach(__name__, _EXPORTS, __all__)
