"""Reading a run directory back: the best config's states as a TrainResult."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl import algorithms
from jaxrl.sweeps import metrics as mlog, plan as plan_mod, rundir
from jaxrl.sweeps.best import train_result
from jaxrl.sweeps.curves import Curves


def load_plan(out: str) -> plan_mod.Plan:
  """The Plan recorded in `<out>/config.json`."""
  import os
  return plan_mod.from_record(rundir.read_config(out),
                              os.path.join(out, rundir.CONFIG_FILE))


def load_best(out: str):
  """(TrainResult of the best config over all seeds, its config index, the Plan)."""
  plan = load_plan(out)
  state, best = rundir.restore_best(out, lambda c: _states_like(plan, c))
  state = jax.tree.map(jnp.asarray, state)  # device arrays, as jaxrl.train returns
  curves = Curves(len(plan.seeds))
  curves.add_lines([l for l in mlog.read_lines(out) if l["config"] == best], plan.seeds)
  metrics = curves.of_config(best, plan.statics[best].num_evals)
  return train_result(plan, best, state, metrics), best, plan


def _states_like(plan: plan_mod.Plan, c: int):
  """ShapeDtypeStructs of config c's final states over the seeds ([S, ...] leaves,
  no seed axis with one seed), as `jaxrl.sweep` saved them in best/."""
  program = plan.spec.make_program(plan.statics[c], plan.env, plan.env_params)
  S = len(plan.seeds)
  keys = jnp.zeros((S, 2), jnp.uint32)
  hps = jax.tree.map(lambda x: jnp.broadcast_to(x, (S,)),
                     algorithms.as_leaves(plan.hparams[c]))
  like = jax.eval_shape(jax.vmap(program.init), keys, hps)
  if S == 1:
    like = jax.tree.map(lambda s: jax.ShapeDtypeStruct(s.shape[1:], s.dtype), like)
  return like


def evaluate_run(out: str, episodes: int = 100, seed: int = 0) -> dict:
  """Mean return of the best config's deterministic policy, per seed."""
  result, best, plan = load_best(out)
  returns = np.atleast_1d(result.evaluate(episodes, seed=seed))
  return {"algo": plan.algo, "env": plan.env_name, "config": best,
          "settings_swept": plan.configs[best], "seeds": plan.seeds,
          "returns": [float(r) for r in returns], "mean": float(np.mean(returns))}
