"""PureJaxRL-style: a learner's pure train function, jitted and vmapped by hand.

`make_train` (`jaxrl.make_train`) validates the settings as `jaxrl.train` does and
returns PPO's pure functions, `train(key, hparams)`, `init` and `chunk`, closed
over the env and the static config, the way PureJaxRL's `make_train(config)`
returns `train(rng)`. Here `train` is vmapped over 4 seeds, checked against
`jaxrl.train(..., num_seeds=4)` (the same numbers, bit for bit), then vmapped over
learning rates and seeds: a sweep of 3 x 4 runs in one compiled program.

    python examples/make_train_by_hand.py [--quick]
"""

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxrl

ENV = "gymnax/CartPole-v1"


def main():
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--quick", action="store_true", help="a tiny budget (CI)")
  args = p.parse_args()
  settings = (dict(total_steps=2_048, num_envs=4, num_steps=32, num_evals=2,
                   eval_episodes=2) if args.quick else dict(total_steps=200_000))
  seeds = 4

  fns = jaxrl.make_train("ppo", ENV, **settings)
  keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(seeds))      # jaxrl.train's seeds 0..3
  t = time.time()
  state, metrics = jax.jit(jax.vmap(fns.train, in_axes=(0, None)))(keys, fns.hparams)
  print(f"{seeds} seeds by hand in {time.time() - t:.1f} s (with the compile): final "
        f"eval_return {np.round(np.asarray(metrics['eval_return'][:, -1]), 1)}")

  res = jaxrl.train("ppo", ENV, num_seeds=seeds, **settings)
  same = all(np.array_equal(np.asarray(metrics[k]), res.metrics[k], equal_nan=True)
             for k in res.metrics) and all(
      np.array_equal(np.asarray(a), np.asarray(b))
      for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(res.state)))
  print(f"hand-vmapped train == jaxrl.train(num_seeds={seeds}): {same}")

  # Traced hyperparameters are pytree leaves: vmap over them (outer) and over seeds.
  lrs = jnp.array([1e-4, 2.5e-4, 1e-3])
  hps = jax.tree.map(lambda x: jnp.full(lrs.shape, x), fns.hparams).replace(lr=lrs)
  sweep = jax.jit(jax.vmap(jax.vmap(fns.train, in_axes=(0, None)), in_axes=(None, 0)))
  _, metrics = sweep(keys, hps)                               # leaves [3 lrs, 4 seeds, ...]
  finals = np.asarray(metrics["eval_return"][..., -1]).mean(axis=1)
  print("lr sweep, final eval_return (mean of 4 seeds): " +
        ", ".join(f"lr {lr:.2g}: {r:.1f}" for lr, r in zip(np.asarray(lrs), finals)))


if __name__ == "__main__":
  main()
