"""A2C: synchronous advantage actor-critic (Mnih et al., 2016).

The lecture notes' actor-critic (3.3.3): the policy gradient
sum_t grad log pi_theta(u_t | x_t) A_t with a learned critic V_phi, A_t from
n-step returns (gae_lambda = 1, the default: n = num_steps) or GAE, an entropy
bonus, and one gradient step per rollout. It shares PPO's rollout, GAE and
optimiser; only the loss (the plain policy gradient, no ratio clipping), a single
epoch on the whole batch, and the defaults differ.
"""

from __future__ import annotations

import dataclasses

from envs import checks
from jaxrl.deep import ppo
from jaxrl.deep.ppo import HParams as _PPOHParams
from flax import struct
from typing import Any


@dataclasses.dataclass(frozen=True)
class Config(ppo.Config):
  """Static settings; epochs, minibatches and the surrogate are fixed for A2C."""
  num_envs: int = 16
  num_steps: int = 8
  update_epochs: int = 1
  num_minibatches: int = 1
  normalize_advantages: bool = False
  surrogate: str = "pg"
  anneal_lr: bool = False


@struct.dataclass
class HParams(_PPOHParams):
  lr: Any = 1e-3
  gae_lambda: Any = 1.0


def validate(config: Config, hp: HParams, env, params) -> None:
  for name, want in (("update_epochs", 1), ("num_minibatches", 1), ("surrogate", "pg")):
    if getattr(config, name) != want:
      raise ValueError(f"A2C takes one gradient step per rollout: {name} must be "
                       f"{want!r}, got {getattr(config, name)!r} (use 'ppo' for more)")
  checks.float_in_range(hp.gae_lambda, "gae_lambda", 0.0, 1.0)
  ppo.validate(config, hp, env, params)


make_train = ppo.make_train
make_program = ppo.make_program
make_policy = ppo.make_policy
learned = ppo.learned


def defaults(env_name: str) -> dict:
  """Tuned settings per env family (none beyond the Config/HParams defaults)."""
  del env_name
  return {}
