"""The best config's final states, kept while a sweep runs, and its TrainResult."""

from __future__ import annotations

import math
from typing import Any, Callable, Optional

import jax
import jax.numpy as jnp

from jaxrl import training


class BestStates:
  """Final states of the best complete config so far (memory: one config's seeds,
  plus configs still waiting for seeds in a later batch)."""

  def __init__(self, num_seeds: int):
    self.num_seeds = num_seeds
    self.states: dict = {}          # config -> {seed_index: state}
    self.best = (-math.inf, None)   # (score, config) of the best complete config

  def add(self, runs: list, states: Any, score: Callable[[int], float]) -> None:
    """A batch's final host states ([B, ...] leaves, runs first); `score(config)`
    ranks complete configs."""
    for i, (c, s) in enumerate(runs):
      self.states.setdefault(c, {})[s] = jax.tree.map(lambda x: x[i], states)
    for c in list(self.states):
      if len(self.states[c]) < self.num_seeds or c == self.best[1]:
        continue
      value = score(c)
      if value > self.best[0] or self.best[1] is None:
        if self.best[1] is not None:
          del self.states[self.best[1]]
        self.best = (value, c)
      else:
        del self.states[c]

  def stacked(self, config: int) -> Optional[Any]:
    """The config's states over seeds ([S, ...] leaves; no seed axis with one seed),
    or None when they were not kept."""
    per_seed = self.states.get(config, {})
    if len(per_seed) < self.num_seeds:
      return None
    per_seed = [per_seed[s] for s in range(self.num_seeds)]
    # TrainResult keeps a seed axis only with several seeds.
    state = per_seed[0] if self.num_seeds == 1 else jax.tree.map(
        lambda *xs: jnp.stack(xs), *per_seed)
    return jax.tree.map(jnp.asarray, state)


def train_result(plan, config: int, state: Any, metrics: dict) -> training.TrainResult:
  """Config `config` of `plan` over all seeds as `jaxrl.train` would return it;
  metrics: name -> [S, E] (the seed axis is dropped with one seed)."""
  S = len(plan.seeds)
  if S == 1:
    metrics = {k: v[0] for k, v in metrics.items()}
  return training.TrainResult(
      algo=plan.algo, env_name=plan.env_name, config=plan.statics[config],
      hparams=plan.hparams[config], state=state, metrics=metrics, num_seeds=S,
      env=plan.env, env_params=plan.env_params, spec=plan.spec, env_key=plan.env_key,
      env_kwargs=plan.env_kwargs or None)
