"""The lecture's inventory problem, solved exactly by finite-horizon DP and plotted.

Bertsekas' Example 1.3.2 (the lecture's running example): stock x in {0, 1, 2},
order u with x + u <= 2, demand w in {0, 1, 2} with probabilities 0.1, 0.7, 0.2
(E[w] = 1.1, Var(w) = 0.29), stage cost u + (x + u - w)^2, horizon N = 3. Backward
induction gives the lecture's table: J_0 = (3.7, 2.7, 2.818) and the policy "order
one unit when the shelf is empty, else nothing" at every stage.

Then two things, one jitted call each: the cost-to-go over a longer horizon (J_k
grows by the optimal average cost per stage as stages are added), and a batch of
inventory problems with a bigger shelf (capacity 4, demand 0..4), one per unit
order cost, solved together (`envs.stack`): the optimal orders form a base-stock
policy whose level falls as ordering gets dearer.

    python examples/inventory_dp.py [--quick] [--out DIR]
"""

import argparse
import os

import numpy as np

import envs
import jaxrl


def lecture_table(N: int = 3) -> np.ndarray:
  """J_k(x), k = 0..N-1, of the lecture's example; checks it against the notes."""
  mdp = envs.tabular.inventory()                 # a cost problem: reward = -cost
  res = jaxrl.finite_horizon(mdp, N)             # V [N+1, S], policy [N, S]
  J, mu = -np.asarray(res.V), np.asarray(res.policy)
  print("k | J_k(0)  J_k(1)  J_k(2) | mu_k(0) mu_k(1) mu_k(2)")
  for k in range(N):
    print(f"{k} | " + "  ".join(f"{v:6.3f}" for v in J[k]) + " | "
          + "  ".join(f"{u:6d}" for u in mu[k]))
  np.testing.assert_allclose(J[0], [3.7, 2.7, 2.818], atol=1e-5)   # the lecture's J_0
  assert (mu == [1, 0, 0]).all()
  return J


BIG_SHELF = dict(capacity=4, demand_probs=(0.1, 0.2, 0.4, 0.2, 0.1))


def by_order_cost(costs: np.ndarray, N: int) -> np.ndarray:
  """mu_0(x) [costs, S] for each unit order cost: a batch of MDPs in one call."""
  batch = envs.stack([envs.tabular.inventory(order_cost=float(c), **BIG_SHELF)
                      for c in costs])
  res = jaxrl.finite_horizon(batch, N)           # policy [len(costs), N, S]
  return np.asarray(res.policy[:, 0])


def plot(J_long: np.ndarray, costs: np.ndarray, orders: np.ndarray, path: str) -> str:
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
  stages_left = np.arange(J_long.shape[0])[::-1]          # J_k has N - k stages left
  for x in range(J_long.shape[1]):
    a.plot(stages_left, J_long[:, x], marker=".", label=f"stock x = {x}")
  a.set(xlabel="stages to go (N - k)", ylabel="optimal cost-to-go J_k(x)",
        title="Cost-to-go by backward induction")
  a.legend()
  step = costs[1] - costs[0]
  im = b.imshow(orders.T, origin="lower", aspect="auto", cmap="Blues",
                extent=(costs[0] - step / 2, costs[-1] + step / 2,
                        -0.5, orders.shape[1] - 0.5))
  fig.colorbar(im, ax=b, label="optimal first order mu_0(x)", ticks=range(orders.max() + 1))
  b.set(xlabel="cost per unit ordered", ylabel="stock x",
        title="Capacity 4: the order falls as it gets dearer")
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)
  return path


def main():
  p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  p.add_argument("--quick", action="store_true", help="short horizon, few costs (CI)")
  p.add_argument("--out", default="jaxrl_out/examples")
  args = p.parse_args()
  lecture_table()
  N = 5 if args.quick else 30
  costs = np.linspace(0.0, 4.0, 9 if args.quick else 81)
  J_long = -np.asarray(jaxrl.finite_horizon(envs.tabular.inventory(), N).V)
  per_stage = J_long[0] - J_long[1]
  print(f"N = {N}: J_0 - J_1 = {np.round(per_stage, 4)} (the average cost per stage)")
  orders = by_order_cost(costs, N)
  os.makedirs(args.out, exist_ok=True)
  print("wrote", plot(J_long, costs, orders, os.path.join(args.out, "inventory_dp.png")))


if __name__ == "__main__":
  main()
