"""Train, export, and play the policy in Gymnasium without jaxrl in the loop.

1. `jaxrl.train` PPO on gymnax's CartPole-v1 (PureJaxRL's settings).
2. `result.export(path)`: the deterministic policy (observation normaliser
   included) as one StableHLO file (`jax.export`).
3. `jaxrl.load_policy(path)`: a callable that needs only jax, numpy and
   flatbuffers (the loader module `jaxrl/policy_io/export.py` can be copied elsewhere).
4. `envs.to_gymnasium("gymnax/CartPole-v1")`: the same env as a `gymnasium.Env`,
   played with the loaded policy by a plain Gymnasium loop, one observation at a
   time; the returns are set beside jaxrl's own `result.evaluate`.

    python examples/export_to_gymnasium.py [--quick] [--out DIR]

Needs the gymnasium extra: pip install 'jaxrl[gymnasium]'.
"""

import argparse
import os
import time

import numpy as np

import envs
import jaxrl

ENV = "gymnax/CartPole-v1"


def play(policy, episodes: int, seed: int = 0) -> list:
  """Undiscounted returns of `episodes` Gymnasium episodes under `policy`."""
  env = envs.to_gymnasium(ENV)
  returns = []
  obs, _ = env.reset(seed=seed)
  for _ in range(episodes):
    total, done = 0.0, False
    while not done:
      obs, reward, terminated, truncated, _ = env.step(policy(obs))
      total += float(reward)
      done = terminated or truncated
    returns.append(total)
    obs, _ = env.reset()
  env.close()
  return returns


def main():
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--quick", action="store_true", help="a tiny training budget (CI)")
  p.add_argument("--out", default="jaxrl_out/examples")
  args = p.parse_args()
  steps = 8_192 if args.quick else 500_000
  extra = dict(num_envs=4, num_steps=128, num_evals=1, eval_episodes=2) if args.quick else {}
  result = jaxrl.train("ppo", ENV, total_steps=steps, **extra)
  print(f"trained PPO for {steps} env steps: jaxrl's evaluate(10) = "
        f"{float(np.ravel(result.evaluate(10))[0]):.1f}")

  os.makedirs(args.out, exist_ok=True)
  path = result.export(os.path.join(args.out, "cartpole.jaxpolicy"))
  policy = jaxrl.load_policy(path)
  print(f"exported to {path} ({os.path.getsize(path)} bytes): observations "
        f"{policy.observation_space}, actions {policy.action_space}")

  obs = np.zeros((32, 4), np.float32) + np.linspace(-0.1, 0.1, 32)[:, None]
  same = np.array_equal(policy(obs), result.policy(obs))
  print(f"loaded policy == result.policy on a batch of 32 observations: {same}")
  assert same

  t0 = time.perf_counter()
  returns = play(policy, episodes=2 if args.quick else 10)
  print(f"Gymnasium returns over {len(returns)} episodes: {returns} "
        f"(mean {np.mean(returns):.1f}; {time.perf_counter() - t0:.1f} s)")


if __name__ == "__main__":
  main()
