"""RiverSwim, the chain MDP whose optimum needs deep exploration."""

from __future__ import annotations

import numpy as np

from envs import checks
from envs.mdp import MDPMeta, TabularMDP


def chain(num_states: int = 6, *, gamma: float = 0.95, left_reward: float = 0.005,
          right_reward: float = 1.0) -> TabularMDP:
  """RiverSwim (Strehl & Littman, 2008; numbers of Osband, Russo & Van Roy, 2013).

  States 0..N-1 along a river; action 0 swims LEFT (with the current: always
  moves left, and pays ``left_reward`` at state 0), action 1 swims RIGHT (against
  it): in the middle it moves right w.p. 0.35, stays w.p. 0.6, drifts left w.p.
  0.05; at state 0 it moves right w.p. 0.6 (stays 0.4); at state N-1 it stays
  w.p. 0.6 or drifts left w.p. 0.4, and pays ``right_reward``. Start at 0.
  Dithering exploration keeps collecting the small left reward; the optimum is to
  swim right all the way.
  """
  N = checks.int_at_least(num_states, "num_states", 2)
  P = np.zeros((N, 2, N))
  R = np.zeros((N, 2))
  for x in range(N):
    P[x, 0, max(x - 1, 0)] = 1.0
    if x == 0:
      P[x, 1, 0], P[x, 1, 1] = 0.4, 0.6
    elif x == N - 1:
      P[x, 1, x - 1], P[x, 1, x] = 0.4, 0.6
      R[x, 1] = right_reward
    else:
      P[x, 1, x - 1], P[x, 1, x], P[x, 1, x + 1] = 0.05, 0.6, 0.35
  R[0, 0] = left_reward
  meta = MDPMeta(name="chain", action_names=("L", "R"),
                 state_names=tuple(str(x) for x in range(N)))
  return TabularMDP.from_dense(P, R, gamma, initial=np.eye(N)[0], meta=meta)
