"""A PPO learning-rate sweep on a Brax robot, every run in one compiled program.

Three learning rates x three seeds of PPO on brax/inverted_pendulum (the Brax-tuned
PPO defaults, as the bundled `jaxrl sweep` default), vmapped and sharded over the
local devices, with a run directory holding metrics.jsonl, the ranked summary and
the summary plots: curves.png (learning curves, 95% bands over seeds) and
sensitivity.png (final return against the learning rate). The best config then
comes back as a TrainResult over all its seeds.

    python examples/brax_ppo_sweep.py [--quick] [--out DIR]

About 2 minutes on 2 CPU cores. `--quick` (CI) runs 2 learning rates x 2 seeds
for 4,096 env steps on Brax's spring backend with 100-step episodes: the same
code path, a budget too small to learn anything (Brax's tracing and XLA
compilation, ~30 s here, are most of it).
"""

import argparse
import os

import numpy as np

import jaxrl


def main():
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--quick", action="store_true", help="a tiny budget (CI)")
  p.add_argument("--out", default=None, help="run directory (default: a new folder "
                 "under jaxrl_out/examples/)")
  args = p.parse_args()
  if args.quick:
    space, seeds = {"lr": [1e-3, 3e-3]}, 2
    budget = dict(total_steps=4096, num_envs=8, num_steps=16, num_evals=2,
                  eval_episodes=2, env_kwargs={"backend": "spring", "episode_length": 100})
  else:
    space, seeds = {"lr": [3e-4, 1e-3, 3e-3]}, 3
    budget = dict(total_steps=300_000, env_kwargs={"backend": "generalized"})
  out = args.out or _new_dir("jaxrl_out/examples/brax_ppo_sweep")
  result = jaxrl.sweep("ppo", "brax/inverted_pendulum", space, seeds=seeds, out=out,
                       **budget)
  print(result.table())
  returns = result.final_returns                     # [configs, seeds]
  print(f"final evaluation returns (configs x seeds):\n{np.round(returns, 1)}")
  best = result.ranking[0]
  print(f"best: {best['settings']} (IQM {best['iqm']:.1f}); compile "
        f"{result.compile_s:.1f} s, run {result.run_s:.1f} s")
  for name in result.plots:                          # curves.png, sensitivity.png
    path = os.path.join(out, name)
    assert os.path.getsize(path) > 0, path
    print("plot:", path)
  print("summary:", os.path.join(out, "summary.md"))
  # result.best_result is the best config as a TrainResult (all seeds):
  # .policy(obs), .evaluate(episodes), .export(path), .render("pendulum.html")


def _new_dir(base: str) -> str:
  import datetime
  stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S-%f")
  return f"{base}-{stamp}"


if __name__ == "__main__":
  main()
