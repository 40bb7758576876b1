"""Reading a run directory back: the best config's states as a TrainResult."""

from __future__ import annotations

import json
import os

import jax
import jax.numpy as jnp
import numpy as np

from jaxrl import algorithms, training
from jaxrl.checkpoint import Checkpoints
from jaxrl.sweeps import metrics as mlog, space as space_mod
from jaxrl.sweeps.sweep import make_plan



def load_plan(out: str):
  """The Plan recorded in `<out>/config.json`."""
  path = os.path.join(out, "config.json")
  if not os.path.exists(path):
    raise ValueError(f"{out} is not a jaxrl run directory (no config.json)")
  with open(path, encoding="utf-8") as f:
    rec = json.load(f)
  space = {k: space_mod.from_json(v, k) for k, v in rec["space"].items()}
  return make_plan(rec["algo"], rec["env"], space, seeds=rec["seeds"],
                   total_steps=rec.get("total_steps"), num_samples=rec["num_samples"],
                   sample_seed=rec["sample_seed"], env_kwargs=rec["env_kwargs"] or None,
                   **rec["fixed"])


def load_best(out: str):
  """(TrainResult of the best config over all seeds, its config index)."""
  plan = load_plan(out)
  ck = Checkpoints(os.path.join(out, "best"), max_to_keep=1)
  step = ck.latest()
  if step is None:
    raise ValueError(f"{out} has no best/ checkpoint yet (is the sweep finished? "
                     "resume it with --resume)")
  best = json.load(open(os.path.join(out, "summary.json")))["best"]["config"]
  config, hp = plan.statics[best], plan.hparams[best]
  program = plan.spec.make_program(config, plan.env, plan.env_params)
  S = len(plan.seeds)
  keys = jnp.zeros((S, 2), jnp.uint32)
  hps = jax.tree.map(lambda x: jnp.broadcast_to(x, (S,)), algorithms.as_leaves(hp))
  like = jax.eval_shape(jax.vmap(program.init), keys, hps)
  if S == 1:
    like = jax.tree.map(lambda s: jax.ShapeDtypeStruct(s.shape[1:], s.dtype), like)
  state, meta = ck.restore(step, like)
  ck.close()
  lines = [l for l in mlog.read_lines(out) if l["config"] == best]
  names = [k for k in lines[0] if k not in ("config", "seed", "eval")] if lines else []
  index = {s: i for i, s in enumerate(plan.seeds)}
  metrics = {k: np.full((S, config.num_evals), np.nan) for k in names}
  for l in lines:
    for k in names:
      metrics[k][index[l["seed"]], l["eval"]] = np.nan if l[k] is None else l[k]
  if S == 1:
    metrics = {k: v[0] for k, v in metrics.items()}
  result = training.TrainResult(plan.algo, plan.env_name, config, hp, state, metrics, S,
                              plan.env, plan.env_params, plan.spec)
  return result, best, plan


def evaluate_run(out: str, episodes: int = 100, seed: int = 0) -> dict:
  """Mean return of the best config's deterministic policy, per seed."""
  result, best, plan = load_best(out)
  returns = np.atleast_1d(result.evaluate(episodes, seed=seed))
  return {"algo": plan.algo, "env": plan.env_name, "config": best,
          "settings_swept": plan.configs[best], "seeds": plan.seeds,
          "returns": [float(r) for r in returns], "mean": float(np.mean(returns))}
