"""Gymnasium's FrozenLake-v1 as an exact tabular model."""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from envs import checks
from envs.mdp import MDPMeta, TabularMDP

MAPS = {
    "4x4": ("SFFF", "FHFH", "FFFH", "HFFG"),
    "8x8": ("SFFFFFFF", "FFFFFFFF", "FFFHFFFF", "FFFFFHFF", "FFFHFFFF", "FHHFFFHF",
            "FHFFHFHF", "FFFHFFFG"),
}
ARROWS = ("←", "↓", "→", "↑")  # Gymnasium's order: LEFT, DOWN, RIGHT, UP
_MOVES = ((0, -1), (1, 0), (0, 1), (-1, 0))
# Gymnasium's episode limits per map (max_episode_steps of FrozenLake-v1 and
# FrozenLake8x8-v1); envs.make applies them.
TIME_LIMITS = {"4x4": 100, "8x8": 200}


def frozen_lake(map_name: str = "4x4", slippery: bool = True, *,
                desc: Optional[Sequence[str]] = None, success_rate: float = 1.0 / 3.0,
                reward_schedule: tuple[float, float, float] = (1.0, 0.0, 0.0),
                gamma: float = 0.99) -> TabularMDP:
  """FrozenLake with Gymnasium FrozenLake-v1's maps, dynamics and rewards.

  Actions 0..3 are LEFT, DOWN, RIGHT, UP. Slippery: the intended move happens with
  probability ``success_rate`` and each perpendicular move with half the rest.
  Entering G pays ``reward_schedule[0]``, H ``[1]``, F/S ``[2]``; G and H are
  terminal. The episode starts on S. Gymnasium itself has no discount; ``gamma``
  (default 0.99) is ours.

  Args:
    map_name: "4x4" or "8x8" (ignored when `desc` is given).
    slippery: Gymnasium's ``is_slippery``.
    desc: a custom map of 'S', 'F', 'H', 'G' rows.
  """
  if desc is None:
    checks.one_of(map_name, "map_name", MAPS)
    desc = MAPS[map_name]
  desc = tuple(desc)
  if not desc or any(len(r) != len(desc[0]) for r in desc) or set("".join(desc)) - set("SFHG"):
    raise ValueError(f"desc must be rows of equal length over 'SFHG', got {desc!r}")
  checks.float_in_range(success_rate, "success_rate", 0.0, 1.0)
  H, W = len(desc), len(desc[0])
  S, A = H * W, 4
  fail = (1.0 - success_rate) / 2.0
  P = np.zeros((S, A, S))
  # The reward depends on the cell entered only: R(x, u, y) = reward of y.
  cell_reward = np.array([reward_schedule["GHF".index(desc[y // W][y % W].replace(
      "S", "F"))] for y in range(S)], float)
  terminal = np.array([desc[s // W][s % W] in "GH" for s in range(S)])
  for s in range(S):
    if terminal[s]:
      continue  # absorbing; from_dense installs the self-loop
    r, c = divmod(s, W)
    for a in range(A):
      branches = [((a - 1) % 4, fail), (a, success_rate), ((a + 1) % 4, fail)] \
          if slippery else [(a, 1.0)]
      for b, p in branches:
        rr = min(max(r + _MOVES[b][0], 0), H - 1)
        cc = min(max(c + _MOVES[b][1], 0), W - 1)
        P[s, a, rr * W + cc] += p
  P[terminal] = 1.0 / S  # placeholder rows, replaced by from_dense's self-loop
  start = np.array([desc[s // W][s % W] == "S" for s in range(S)], float)
  if not start.any():
    raise ValueError("desc needs an 'S' start cell")
  meta = MDPMeta(name="frozen_lake", grid=desc, action_names=ARROWS)
  R = np.broadcast_to(cell_reward, (S, A, S))
  return TabularMDP.from_dense(P, R, gamma, terminal=terminal,
                               initial=start / start.sum(), meta=meta)
