"""Your own learner on jaxrl's environment API: tabular Q-learning from scratch.

The learner (about 30 lines, between the markers) uses only `envs`: `envs.make`
for the frozen lake, `envs.VecEnv` for N copies under `jax.vmap` and
`envs.AutoReset` so that finished episodes restart from fresh initial states
(the finished episode's last observation kept in ``info["final_obs"]``). The whole
training loop is one `lax.scan` under one `jit`. Afterwards jaxrl's exact DP
grades it: the learned greedy policy's value against the optimal value.

    python examples/own_learner.py [--quick]
"""

import argparse

import jax
import jax.numpy as jnp

import envs
import jaxrl


# ----------------------------------------------------------- the learner
def train(key, num_envs=16, num_steps=20_000, alpha=0.1, gamma=0.99, epsilon=0.2):
  """Q-learning (lecture notes, Algorithm 4 online) with epsilon-greedy actions."""
  env, params = envs.make("tabular/frozen_lake")          # TimeLimit(100) included
  venv = envs.AutoReset(envs.VecEnv(env, num_envs))
  S, A = env.observation_space(params).n, env.action_space(params).n
  k_reset, key = jax.random.split(key)
  x, state = venv.reset(k_reset, params)                    # x: [N] state indices

  def step(carry, key):
    q, x, state = carry
    k_explore, k_random, k_env = jax.random.split(key, 3)
    explore = jax.random.uniform(k_explore, x.shape) < epsilon
    u = jnp.where(explore, jax.random.randint(k_random, x.shape, 0, A),
                  jnp.argmax(q[x], axis=-1))
    x_next, state, r, terminated, truncated, info = venv.step(k_env, state, u, params)
    x_tp1 = info["final_obs"]                              # the true next state
    target = r + gamma * jnp.where(terminated, 0.0, q[x_tp1].max(axis=-1))
    q = q.at[x, u].add(alpha * (target - q[x, u]))        # bootstrap on truncation
    return (q, x_next, state), r.mean()

  keys = jax.random.split(key, num_steps // num_envs)
  (q, _, _), rewards = jax.lax.scan(step, (jnp.zeros((S, A)), x, state), keys)
  return q, rewards
# ------------------------------------------------------------------------


def main():
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--quick", action="store_true",
                 help="a smoke run: 4,000 env steps, which checks that the code runs "
                 "(too few to learn; the full run takes 2,000,000)")
  args = p.parse_args()
  steps = 4_000 if args.quick else 2_000_000
  if args.quick:
    print("quick mode: a smoke run (4,000 env steps, not 2,000,000): it checks that the "
          "code runs,\nnot that it learns; expect a poor policy")
  q, rewards = jax.jit(train, static_argnames=("num_envs", "num_steps"))(
      jax.random.PRNGKey(0), num_steps=steps)
  print(f"trained on {steps} env steps, mean reward per step {float(rewards.mean()):.4f}")

  # Grade it with exact DP on the same MDP (envs.make's frozen lake, gamma 0.99).
  mdp = envs.tabular.frozen_lake()
  best = jaxrl.value_iteration(mdp, tol=1e-8)
  mine = jaxrl.policy_evaluation(mdp, jnp.argmax(q, axis=-1))
  start = int(jnp.argmax(mdp.initial))
  print(f"value of the start state: learned greedy policy {float(mine.V[start]):.4f}, "
        f"optimal {float(best.V[start]):.4f}")
  print("states where the learned policy is greedy-optimal: "
        f"{int((best.Q[jnp.arange(mdp.num_states), jnp.argmax(q, -1)] >= best.V - 1e-6).sum())}"
        f" of {mdp.num_states}")
  if args.quick:
    print("(smoke run: the grade above is not a result; run without --quick to learn)")


if __name__ == "__main__":
  main()
