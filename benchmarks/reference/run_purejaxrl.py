"""PureJaxRL's PPO, recurrent PPO or DQN on CartPole-v1, timed as `benchmarks.learners`
(and `benchmarks.memory`) time jaxrl.

  python benchmarks/reference/run_purejaxrl.py SNAPSHOT [--algo ppo|ppo_rnn|dqn]
    [--site DIR] [--seeds 1,16] [--total-steps 5e5] [--reps 3] [--out FILE]
    [--seed N] [--views compiled_program,repeated_call] [--evaluate EPISODES]

SNAPSHOT is PureJaxRL (github:luchris429/purejaxrl): a checkout holding
purejaxrl/ppo.py, or a bare git directory (the files are read from --rev, HEAD by
default). Its `make_train(config)` runs unchanged, jitted, vmapped over seeds as
in its README, with the settings of its own entry point:
- ppo.py (`--algo ppo`, the default): its ``__main__`` (4 envs x 128 steps, 500k
  steps, 4 epochs x 4 minibatches, lr 2.5e-4 annealed), DEBUG off;
- ppo_rnn.py (`--algo ppo_rnn`): its ``__main__`` (the same, a 128-relu embedding,
  GRU 128 and 128-relu heads), DEBUG off; `--evaluate N` also scores the final
  policy deterministically over N fresh episodes (`rnn_evaluate`);
- dqn.py (`--algo dqn`): its ``main()`` (10 envs, 500k steps, buffer 10,000,
  batch 128, one gradient step per vectorised step after 10,000 steps, hard
  target copies every 500 steps, epsilon 1 -> 0.05 over 250k steps), wandb off.
Two views, as for jaxrl:

- compiled program only: `jit(...).lower(rng).compile()` timed apart, then the
 median of --reps runs of the compiled program (after one warm-up run);
- repeated user call: the first call of the jitted function (trace, compile, run),
 then the median of --reps more calls with new seeds (the same jitted function,
 as a PureJaxRL user calls it).

PureJaxRL is not installable. Its ppo.py needs distrax, which needs TensorFlow
Probability (on jax 0.9 only tfp-nightly imports: tfp 0.25 reads the removed
`jax.interpreters.xla.pytype_aval_mappings`), and gymnax before 1.0 (it unpacks
the 5-tuple `step` of gymnax 0.0.x; jaxrl uses gymnax 1.0); its dqn.py needs
flashbax (its vault's tensorstore is not imported by the flat buffer). Install
them apart, without touching jaxrl's environment (the --site folder comes first
on sys.path):

  pip install --target /tmp/pjr_site --no-deps distrax tfp-nightly dm-tree gast \\
    cloudpickle decorator "gymnax<1.0" flashbax
  python benchmarks/reference/run_purejaxrl.py /path/to/purejaxrl --site /tmp/pjr_site

Its wrappers.py imports navix at the top (only its navix wrapper uses it), and
dqn.py imports wandb (used only when WANDB_MODE is "online"): stand-in modules
are used when they are not installed. dqn.py calls `jax.tree_map`, an alias of
`jax.tree.map` that jax 0.6 removed: it is put back for the run. The figures are printed and, with --out,
written as JSON in the layout of benchmarks/reference/purejaxrl_same_day.json
(PPO) and purejaxrl_dqn_same_day.json (DQN).
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import types
from typing import Callable, NamedTuple

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(os.path.dirname(HERE)))   # the repository root

import jax  # noqa: E402

from benchmarks import common  # noqa: E402

# PureJaxRL's ppo.py __main__ config, DEBUG off.
CONFIG = {
  "LR": 2.5e-4, "NUM_ENVS": 4, "NUM_STEPS": 128, "TOTAL_TIMESTEPS": 5e5,
  "UPDATE_EPOCHS": 4, "NUM_MINIBATCHES": 4, "GAMMA": 0.99, "GAE_LAMBDA": 0.95,
  "CLIP_EPS": 0.2, "ENT_COEF": 0.01, "VF_COEF": 0.5, "MAX_GRAD_NORM": 0.5,
  "ACTIVATION": "tanh", "ENV_NAME": "CartPole-v1", "ANNEAL_LR": True, "DEBUG": False,
}
# PureJaxRL's dqn.py main() config, wandb disabled (SEED and NUM_SEEDS are main()'s
# own; seeds are set here as for ppo.py).
DQN_CONFIG = {
  "NUM_ENVS": 10, "BUFFER_SIZE": 10000, "BUFFER_BATCH_SIZE": 128, "TOTAL_TIMESTEPS": 5e5,
  "EPSILON_START": 1.0, "EPSILON_FINISH": 0.05, "EPSILON_ANNEAL_TIME": 25e4,
  "TARGET_UPDATE_INTERVAL": 500, "LR": 2.5e-4, "LEARNING_STARTS": 10000,
  "TRAINING_INTERVAL": 10, "LR_LINEAR_DECAY": False, "GAMMA": 0.99, "TAU": 1.0,
  "ENV_NAME": "CartPole-v1", "WANDB_MODE": "disabled",
}
# PureJaxRL's ppo_rnn.py __main__ config (a GRU of 128 after a 128-relu embedding),
# DEBUG off.
RNN_CONFIG = {
  "LR": 2.5e-4, "NUM_ENVS": 4, "NUM_STEPS": 128, "TOTAL_TIMESTEPS": 5e5,
  "UPDATE_EPOCHS": 4, "NUM_MINIBATCHES": 4, "GAMMA": 0.99, "GAE_LAMBDA": 0.95,
  "CLIP_EPS": 0.2, "ENT_COEF": 0.01, "VF_COEF": 0.5, "MAX_GRAD_NORM": 0.5,
  "ENV_NAME": "CartPole-v1", "ANNEAL_LR": True, "DEBUG": False,
}
FILES = ("purejaxrl/ppo.py", "purejaxrl/dqn.py", "purejaxrl/ppo_rnn.py",
         "purejaxrl/wrappers.py")


def ppo_env_steps(config: dict, seeds: int) -> int:
  updates = int(config["TOTAL_TIMESTEPS"]) // config["NUM_STEPS"] // config["NUM_ENVS"]
  return updates * config["NUM_STEPS"] * config["NUM_ENVS"] * seeds


def ppo_final_return(out) -> float:
  """Mean return of the episodes that ended in the last update (all seeds)."""
  info = out["metrics"] if "metrics" in out else out["metric"]   # ppo_rnn.py: "metric"
  done = jax.device_get(info["returned_episode"])[..., -1, :, :]
  ret = jax.device_get(info["returned_episode_returns"])[..., -1, :, :]
  return float(ret[done].mean()) if done.any() else float("nan")


def dqn_env_steps(config: dict, seeds: int) -> int:
  return int(config["TOTAL_TIMESTEPS"] // config["NUM_ENVS"]) * config["NUM_ENVS"] * seeds


def dqn_final_return(out) -> float:
  """Mean over seeds and the last 1,000 vectorised steps of dqn.py's "returns"
  metric (each env's last finished episode's return, averaged over envs)."""
  ret = jax.device_get(out["metrics"]["returns"])
  return float(ret[..., -1000:].mean())


class Algo(NamedTuple):
  module: str          # the PureJaxRL file, without .py
  config: dict
  env_steps: Callable  # (config, seeds) -> env steps one call trains
  final_return: Callable
  what: str


ALGOS = {
    "ppo": Algo("ppo", CONFIG, ppo_env_steps, ppo_final_return,
                "PureJaxRL ppo.py make_train, CartPole-v1, its __main__ settings, "
                "DEBUG off"),
    "dqn": Algo("dqn", DQN_CONFIG, dqn_env_steps, dqn_final_return,
                "PureJaxRL dqn.py make_train, CartPole-v1, its main() settings, "
                "wandb disabled"),
    "ppo_rnn": Algo("ppo_rnn", RNN_CONFIG, ppo_env_steps, ppo_final_return,
                    "PureJaxRL ppo_rnn.py make_train, CartPole-v1, its __main__ "
                    "settings, DEBUG off"),
}


def rnn_evaluate(module, config: dict, out, episodes: int, seed: int) -> float:
  """Mean return of ppo_rnn.py's final policy, deterministic (the logits' argmax),
  over `episodes` fresh episodes of its env, the GRU carried from zeros: the
  protocol of jaxrl's `evaluate` (each episode to its first end)."""
  import jax.numpy as jnp  # pylint: disable=import-outside-toplevel
  env, env_params = module.gymnax.make(config["ENV_NAME"])
  env = module.FlattenObservationWrapper(env)
  net = module.ActorCriticRNN(env.action_space(env_params).n, config=config)
  params = out["runner_state"][0].params
  key = jax.random.PRNGKey(seed)
  obs, state = jax.vmap(env.reset, (0, None))(jax.random.split(key, episodes), env_params)
  h = module.ScannedRNN.initialize_carry(episodes, 128)

  def step(c, k):
    obs, state, h, ended, ret = c
    h, pi, _ = net.apply(params, h, (obs[None], jnp.zeros((1, episodes), bool)))
    a = jnp.argmax(pi.logits[0], -1)
    obs, state, r, done, _ = jax.vmap(env.step, (0, 0, 0, None))(
        jax.random.split(k, episodes), state, a, env_params)
    return (obs, state, h, ended | done, ret + r * (1.0 - ended)), None
  init = (obs, state, h, jnp.zeros(episodes, bool), jnp.zeros(episodes))
  steps = int(env_params.max_steps_in_episode)
  (_, _, _, _, ret), _ = jax.jit(lambda c: jax.lax.scan(
      step, c, jax.random.split(jax.random.fold_in(key, 1), steps)))(init)
  return float(ret.mean())


def source_dir(snapshot: str, rev: str) -> tuple[str, str]:
  """(folder holding ppo.py, dqn.py and wrappers.py, the commit they come from)."""
  if os.path.exists(os.path.join(snapshot, FILES[0])):
    folder = os.path.join(snapshot, "purejaxrl")
    return folder, _git(["-C", snapshot, "rev-parse", "HEAD"], default="unknown")
  if not os.path.exists(os.path.join(snapshot, "HEAD")):
    raise SystemExit(f"{snapshot} is neither a PureJaxRL checkout (no {FILES[0]}) "
                         "nor a git directory")
  folder = tempfile.mkdtemp(prefix="purejaxrl_")
  for path in FILES:
    text = _git(["--git-dir", snapshot, "show", f"{rev}:{path}"])
    with open(os.path.join(folder, os.path.basename(path)), "w") as f:
      f.write(text)
  return folder, _git(["--git-dir", snapshot, "rev-parse", rev])


def _git(args: list, default=None) -> str:
  out = subprocess.run(["git", *args], capture_output=True, text=True)
  if out.returncode and default is None:
    raise SystemExit(f"git {' '.join(args)} failed: {out.stderr.strip()}")
  return out.stdout.strip() or default


def _stand_in(name: str) -> None:
  try:
    importlib.import_module(name)
  except ImportError:
    sys.modules[name] = types.ModuleType(name)


def import_module(folder: str, algo: Algo):
  """PureJaxRL's `algo.module` (navix and wandb stood in for when not installed)."""
  for needed in {"ppo": ("distrax",), "ppo_rnn": ("distrax",),
                 "dqn": ("flashbax", "gymnax")}[algo.module]:
    try:
      importlib.import_module(needed)
    except ImportError as e:
      raise SystemExit(f"PureJaxRL's {algo.module}.py needs {needed} ({e}); see this "
                       "script's docstring for the install line and pass --site") from None
  _stand_in("navix")
  _stand_in("wandb")
  if not hasattr(jax, "tree_map"):   # dqn.py calls it; jax 0.6 removed the alias
    jax.tree_map = jax.tree.map
  sys.path.insert(0, folder)
  module = importlib.import_module(algo.module)
  if algo.module == "ppo_rnn":
    _flax_cell_api(module)
  return module


def _flax_cell_api(module) -> None:
  """ppo_rnn.py is written for flax before 0.7: `nn.GRUCell()` without its width and
  `nn.GRUCell.initialize_carry(rng, (batch,), size)` as a static method. Flax 0.12's
  cell takes `features` and makes its carry from an instance. Its module-level `nn`
  is given a GRUCell of width 128 (the size the file hard-codes) and ScannedRNN an
  initialize_carry of zeros [batch, size], what the old method returned; nothing
  else of the file changes."""
  import functools  # pylint: disable=import-outside-toplevel
  import flax.linen as linen  # pylint: disable=import-outside-toplevel
  import jax.numpy as jnp  # pylint: disable=import-outside-toplevel
  shim = types.SimpleNamespace(**{k: getattr(linen, k) for k in dir(linen)
                                  if not k.startswith("__")})
  shim.GRUCell = functools.partial(linen.GRUCell, features=128)
  module.nn = shim
  module.ScannedRNN.initialize_carry = staticmethod(
      lambda batch_size, hidden_size: jnp.zeros((batch_size, hidden_size)))


def train_fn(module, algo: Algo, seeds: int, total_steps: float):
  config = {**algo.config, "TOTAL_TIMESTEPS": total_steps}
  train = module.make_train(dict(config))
  fn = jax.vmap(train) if seeds > 1 else train
  return jax.jit(fn), config


SEED = 0   # --seed: added to every PRNG seed below (0: the figures on file)


def rngs(seeds: int, i: int):
  keys = jax.random.split(jax.random.PRNGKey(30 + SEED + i), seeds)
  return keys if seeds > 1 else keys[0]


def compiled_view(module, algo: Algo, seeds: int, total_steps: float, reps: int,
                  evaluate: int = 0) -> dict:
  jitted, config = train_fn(module, algo, seeds, total_steps)
  compiled, compile_s = common.compile_timed(jitted, rngs(seeds, 0))
  t = common.timeit(lambda: compiled(rngs(seeds, 0)), reps=reps)
  steps = algo.env_steps(config, seeds)
  out = compiled(rngs(seeds, 0))
  res = {"seeds": seeds, "compile_s": compile_s, **t, "env_steps": steps,
         "env_steps_per_s": steps / t["median_s"],
         "final_train_return": algo.final_return(out)}
  if evaluate and seeds == 1:
    res["evaluate"] = rnn_evaluate(module, config, out, evaluate, 10_000 + SEED)
    res["evaluate_episodes"] = evaluate
  return res


def repeated_call_view(module, algo: Algo, seeds: int, total_steps: float,
                       reps: int, evaluate: int = 0) -> dict:
  del evaluate
  t0 = time.perf_counter()
  jitted, config = train_fn(module, algo, seeds, total_steps)
  out = jax.block_until_ready(jitted(rngs(seeds, 0)))
  first_s = time.perf_counter() - t0
  times = []
  for i in range(1, reps + 1):
    times.append(common.seconds(lambda: jitted(rngs(seeds, i))))
  steps = algo.env_steps(config, seeds)
  median = statistics.median(times)
  return {"seeds": seeds, "first_call_s": first_s, "median_s": median,
      "min_s": min(times), "max_s": max(times), "reps": reps, "env_steps": steps,
      "env_steps_per_s": steps / median, "final_train_return": algo.final_return(out)}


def main(argv=None) -> dict:
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("snapshot", help="PureJaxRL checkout or bare git directory")
  p.add_argument("--algo", default="ppo", choices=sorted(ALGOS))
  p.add_argument("--rev", default="HEAD", help="commit to read from a git directory")
  p.add_argument("--site", help="folder with distrax and tfp-nightly (pip --target)")
  p.add_argument("--seeds", default="1,16")
  p.add_argument("--total-steps", type=float, default=5e5)
  p.add_argument("--reps", type=int, default=3)
  p.add_argument("--out", help="write the figures to this JSON file")
  p.add_argument("--seed", type=int, default=0,
                 help="added to the PRNG seeds of every call (default 0)")
  p.add_argument("--views", default="compiled_program,repeated_call",
                 help="comma-separated: compiled_program, repeated_call")
  p.add_argument("--evaluate", type=int, default=0,
                 help="ppo_rnn: also score the compiled program's final policy over "
                 "this many deterministic episodes")
  args = p.parse_args(argv)
  global SEED  # pylint: disable=global-statement
  SEED = args.seed
  if args.site:
    sys.path.insert(0, os.path.abspath(args.site))
  algo = ALGOS[args.algo]
  folder, commit = source_dir(args.snapshot, args.rev)
  module = import_module(folder, algo)
  used = {name: getattr(sys.modules.get(name), "__version__", None)
          for name in ("gymnax", "distrax", "tensorflow_probability", "flashbax",
                       "flax", "optax")}
  res = {"what": algo.what, "purejaxrl_commit": commit,
           "command": " ".join(["python", "benchmarks/reference/run_purejaxrl.py",
                *(argv if argv is not None else sys.argv[1:])]),
           "config": {**algo.config, "TOTAL_TIMESTEPS": args.total_steps},
           "imported_versions": used, "machine": common.machine(),
           "compiled_program": {}, "repeated_call": {}}
  for seeds in (int(s) for s in args.seeds.split(",")):
    for view, fn in (("compiled_program", compiled_view),
                         ("repeated_call", repeated_call_view)):
      if view not in args.views.split(","):
        continue
      r = fn(module, algo, seeds, args.total_steps, args.reps,
             evaluate=args.evaluate if args.algo == "ppo_rnn" else 0)
      res[view][f"seeds_{seeds}"] = r
      print(f"  PureJaxRL {view} {seeds} seed(s): {r['env_steps_per_s']:,.0f} "
         f"steps/s, final train return {r['final_train_return']:.1f}",
         flush=True)
  print(json.dumps({k: res[k] for k in ("compiled_program", "repeated_call")},
                     indent=2, default=float))
  if args.out:
    print("wrote", common.write_json(args.out, res))
  return res


if __name__ == "__main__":
  main()
