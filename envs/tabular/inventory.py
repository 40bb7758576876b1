"""Bertsekas' inventory control problem (the lecture's running example)."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from envs import checks
from envs.mdp import MDPMeta, TabularMDP


def inventory(capacity: int = 2, demand_probs: Sequence[float] = (0.1, 0.7, 0.2),
              order_cost: float = 1.0, penalty: float = 1.0,
              gamma: float = 1.0) -> TabularMDP:
  """Inventory control, Bertsekas, *Dynamic Programming and Optimal Control*, Ex. 1.3.2.

  Stock x in {0..capacity}, order u in {0..capacity} with x + u <= capacity, demand
  w = i with probability ``demand_probs[i]``. Stage cost
  ``order_cost * u + penalty * (x + u - w)^2`` and next stock ``max(0, x + u - w)``.
  The defaults are the lecture's example: E[w] = 1.1, Var(w) = 0.29, stock 0..2.

  A cost problem: the MDP's reward is ``-cost`` (``meta.cost`` is True, so printers
  show ``J = -V``). An order that exceeds the capacity is cut to ``capacity - x``
  (and charged as such), so it is never better than the feasible order it equals;
  with the lowest-index tie-break the greedy policy always picks a feasible u.

  Args:
    capacity: largest stock (and order), >= 1.
    demand_probs: distribution of the demand w over 0, 1, ..., len - 1.
    order_cost: cost per unit ordered, >= 0.
    penalty: weight of the quadratic holding/shortage cost, >= 0.
    gamma: discount; 1 (the default) for the finite-horizon example.
  Returns:
    A dense TabularMDP with S = A = capacity + 1.
  """
  capacity = checks.int_at_least(capacity, "capacity", 1)
  demand = np.asarray(demand_probs, dtype=np.float64)
  if demand.ndim != 1 or demand.size == 0:
    raise ValueError(f"demand_probs must be a non-empty list of probabilities, got "
                     f"{demand_probs!r}")
  if (demand < 0).any() or abs(demand.sum() - 1.0) > 1e-9:
    raise ValueError(f"demand_probs must be >= 0 and sum to 1, got {demand_probs!r} "
                     f"(sum {demand.sum():.6g})")
  checks.float_in_range(order_cost, "order_cost", 0.0, np.inf, high_open=True)
  checks.float_in_range(penalty, "penalty", 0.0, np.inf, high_open=True)
  n = capacity + 1
  P = np.zeros((n, n, n))
  cost = np.zeros((n, n))
  for x in range(n):
    for u in range(n):
      u_eff = min(u, capacity - x)
      for w, pw in enumerate(demand):
        P[x, u, max(0, x + u_eff - w)] += pw
        cost[x, u] += pw * (order_cost * u_eff + penalty * (x + u_eff - w) ** 2)
  meta = MDPMeta(name="inventory", action_names=tuple(f"u={u}" for u in range(n)),
                 state_names=tuple(f"x={x}" for x in range(n)), cost=True)
  return TabularMDP.from_dense(P, -cost, gamma, initial=np.eye(n)[0], meta=meta)
