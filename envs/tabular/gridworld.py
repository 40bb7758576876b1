"""Grid worlds: Sutton & Barto's Examples 3.5/3.8 and 4.1, and maps from strings."""

from __future__ import annotations

from typing import Optional, Sequence, Union

import numpy as np

from envs import checks
from envs.mdp import MDPMeta, TabularMDP

ARROWS = ("↑", "→", "↓", "←")  # actions 0..3: up, right, down, left
_MOVES = ((-1, 0), (0, 1), (1, 0), (0, -1))
_SB35 = (".A.B.", ".....", "...b.", ".....", ".a...")  # a/b: where A/B teleport to
_SB41 = ("T...", "....", "....", "...T")
LAYOUTS = {"sutton_barto_3_5": _SB35, "sutton_barto_4_1": _SB41}
_ALIASES = {"3.5": "sutton_barto_3_5", "3.8": "sutton_barto_3_5",
            "4.1": "sutton_barto_4_1"}


def gridworld(layout: Union[str, Sequence[str]] = "sutton_barto_3_5", *,
              gamma: Optional[float] = None, noise: float = 0.0,
              step_reward: Optional[float] = None, bump_reward: Optional[float] = None,
              goal_reward: float = 1.0, trap_reward: float = -1.0) -> TabularMDP:
  """A grid world; state index ``row * width + col``; actions up, right, down, left.

  Named layouts:
  - ``"sutton_barto_3_5"`` (alias "3.5", "3.8"): Sutton & Barto (2018), Example
    3.5/3.8. 5x5; every action in A=(0,1) moves to (4,1) with reward +10, in
    B=(0,3) to (2,3) with +5; bumping the edge gives -1 and stays; else 0.
    Default gamma 0.9, so v*(A) = 24.4194.
  - ``"sutton_barto_4_1"`` (alias "4.1"): Example 4.1. 4x4, the two shaded corners
    terminal, reward -1 on every transition, default gamma 1 (episodic).

  Custom maps are a list of equal-length strings (or one multi-line string) of
  ``.`` free, ``#`` wall (moves into it bounce back), ``S`` start (the initial
  distribution is uniform over S cells, or over all free cells when there is
  none), ``G`` goal (terminal, ``goal_reward`` on entering) and ``X`` trap
  (terminal, ``trap_reward`` on entering). Default gamma 0.95.

  Args:
    layout: a named layout or a custom map.
    gamma: discount (default per layout as above).
    noise: probability that a uniformly random action replaces the chosen one.
    step_reward: reward of every move (default -1 for 4.1, else 0).
    bump_reward: extra reward for bumping an edge or wall (default -1 for 3.5,
      else 0).
    goal_reward, trap_reward: rewards for entering G / X cells of a custom map.
  """
  name = _ALIASES.get(layout, layout) if isinstance(layout, str) else None
  if isinstance(layout, str) and name not in LAYOUTS and "\n" not in layout:
    raise ValueError(f"unknown gridworld layout {layout!r}"
                     f"{checks.suggest(layout, list(LAYOUTS) + list(_ALIASES))}; "
                     "or pass a custom map as a list of strings")
  rows = LAYOUTS[name] if name in LAYOUTS else _parse_map(layout)
  checks.float_in_range(noise, "noise", 0.0, 1.0)
  defaults = {"sutton_barto_3_5": (0.9, 0.0, -1.0), "sutton_barto_4_1": (1.0, -1.0, 0.0)}
  g0, s0, b0 = defaults.get(name, (0.95, 0.0, 0.0))
  gamma = g0 if gamma is None else gamma
  step_reward = s0 if step_reward is None else step_reward
  bump_reward = b0 if bump_reward is None else bump_reward
  nxt, rew, terminal, start = _deterministic(rows, name, step_reward, bump_reward,
                                             goal_reward, trap_reward)
  S, A = nxt.shape
  onehot = np.eye(S)[nxt]                                    # [S, A, S]
  # w[u, b]: probability that action b is executed when u is chosen.
  w = (1 - noise) * np.eye(A) + noise / A
  P = np.einsum("ub,xby->xuy", w, onehot)
  # Reward of each successor: the mean reward of the moves that lead there.
  mass = np.einsum("ub,xby,xb->xuy", w, onehot, rew)
  R = np.where(P > 0, mass / np.where(P > 0, P, 1.0), 0.0)
  meta = MDPMeta(name="gridworld", grid=tuple(r.replace("a", ".").replace("b", ".")
                                              for r in rows), action_names=ARROWS)
  return TabularMDP.from_dense(P, R, gamma, terminal=terminal, initial=start, meta=meta)


def _parse_map(layout) -> tuple[str, ...]:
  rows = layout.strip().splitlines() if isinstance(layout, str) else list(layout)
  rows = tuple(r.strip() for r in rows)
  if not rows or any(len(r) != len(rows[0]) for r in rows) or not rows[0]:
    raise ValueError(f"a grid map must be non-empty rows of equal length, got {rows!r}")
  bad = set("".join(rows)) - set(".#SGX")
  if bad:
    raise ValueError(f"unknown grid map characters {sorted(bad)}; expected "
                     "'.', '#', 'S', 'G' or 'X'")
  return rows


def _deterministic(rows, name, step_reward, bump_reward, goal_reward, trap_reward):
  """Next state and reward of each (state, action) without noise."""
  H, W = len(rows), len(rows[0])
  cell = lambda r, c: rows[r][c]
  S = H * W
  nxt = np.zeros((S, 4), np.int64)
  rew = np.full((S, 4), float(step_reward))
  terminal = np.array([cell(s // W, s % W) in "GXT" for s in range(S)])
  for s in range(S):
    r, c = divmod(s, W)
    for a, (dr, dc) in enumerate(_MOVES):
      rr, cc = r + dr, c + dc
      if not (0 <= rr < H and 0 <= cc < W) or cell(rr, cc) == "#":
        rr, cc = r, c
        rew[s, a] += bump_reward
      if name == "sutton_barto_3_5" and cell(r, c) in "AB":
        target = "a" if cell(r, c) == "A" else "b"
        rr, cc = next((i, j) for i in range(H) for j in range(W) if cell(i, j) == target)
        rew[s, a] = 10.0 if target == "a" else 5.0
      nxt[s, a] = rr * W + cc
      rew[s, a] += {"G": goal_reward, "X": trap_reward}.get(cell(rr, cc), 0.0)
  starts = np.array([cell(s // W, s % W) == "S" for s in range(S)], float)
  if not starts.any():
    starts = np.array([cell(s // W, s % W) not in "#GXT" for s in range(S)], float)
  if not starts.any():
    raise ValueError("a grid map needs at least one free cell to start from")
  return nxt, rew, terminal, starts / starts.sum()
