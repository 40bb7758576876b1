"""Text tables and PNG figures of exact-DP results (used by `jaxrl solve`)."""

from __future__ import annotations

import os
import shutil
from typing import Optional

import numpy as np

from envs import TabularMDP
from jaxrl.planning import DPResult


def _values(mdp: TabularMDP, V: np.ndarray) -> tuple[np.ndarray, str]:
  """Values as the problem states them: costs J = -V for cost problems."""
  return (-V, "J") if mdp.meta.cost else (V, "V")


def _action(mdp: TabularMDP, u: int) -> str:
  names = mdp.meta.action_names
  return names[u] if names else str(u)


def _state(mdp: TabularMDP, x: int) -> str:
  names = mdp.meta.state_names
  return names[x] if names else str(x)


def _grid_cell(mdp: TabularMDP, x: int, u: int) -> str:
  r, c = divmod(x, len(mdp.meta.grid[0]))
  ch = mdp.meta.grid[r][c]
  if ch == "#":
    return "#"
  if bool(mdp.terminal[x]):
    return ch if ch not in ".FS" else "■"
  return _action(mdp, u)


# The widest line of a text table (a narrower terminal: its width).
MAX_WIDTH = 100
# Stages of a finite horizon shown: all up to this many, else the first and last.
MAX_STAGES = 8


def _width() -> int:
  return max(40, min(MAX_WIDTH, shutil.get_terminal_size((MAX_WIDTH, 24)).columns))


def stages_shown(n: int) -> list[int]:
  """Stages k of a horizon n that tables and figures show: all of them up to
  MAX_STAGES, else k = 0..MAX_STAGES-2 and the last (the rest are in the result)."""
  return list(range(n)) if n <= MAX_STAGES else [*range(MAX_STAGES - 1), n - 1]


def _num(v: float, width: int) -> str:
  text = f"{v:>{width}.4f}"
  return text if len(text) <= width else f"{v:>{width}.3g}"


def text_table(mdp: TabularMDP, res: DPResult, finite: bool) -> str:
  """A plain-text rendering of values and policy, lines at most `MAX_WIDTH` wide.

  Finite horizon: per stage k, J_k and mu_k as the map for grid worlds, else as
  rows over the states, wrapped into blocks of states that fit the width."""
  V = np.asarray(res.V)
  pol = np.asarray(res.policy)
  if finite:
    J, sym = _values(mdp, V)
    N, ks = pol.shape[0], stages_shown(pol.shape[0])
    head = f"{sym}_k(x) and mu_k(x), k = 0..{N - 1}"
    if len(ks) < N:
      head += f" (k = {ks[-2] + 1}..{N - 2} not shown)"
    grid = mdp.meta.grid
    if grid is not None and 9 * len(grid[0]) - 1 <= _width():
      return head + "\n\n" + _finite_grid(mdp, J, pol, sym, ks)
    return "\n".join([head, *_finite_rows(mdp, J, pol, ks)])
  vals, sym = _values(mdp, V)
  if mdp.meta.grid is not None:
    H, W = len(mdp.meta.grid), len(mdp.meta.grid[0])
    vgrid = "\n".join(" ".join(f"{vals[r * W + c]:8.4f}" for c in range(W))
                      for r in range(H))
    agrid = "\n".join(" ".join(_grid_cell(mdp, r * W + c, int(pol[r * W + c]))
                               for c in range(W)) for r in range(H))
    return f"{sym}(x):\n{vgrid}\n\npolicy:\n{agrid}"
  lines = [f"{'x':>8} {sym + '(x)':>12}  policy"]
  for x in range(mdp.num_states):
    lines.append(f"{_state(mdp, x):>8} {vals[x]:>12.4f}  {_action(mdp, int(pol[x]))}")
  return "\n".join(lines)


def _finite_grid(mdp: TabularMDP, J: np.ndarray, pol: np.ndarray, sym: str,
                 ks: list) -> str:
  """Per stage k: J_k(x) as the map, mu_k(x) beside it (below where too wide)."""
  H, W = len(mdp.meta.grid), len(mdp.meta.grid[0])
  blocks = []
  for k in ks:
    vals = [" ".join(_num(J[k, r * W + c], 8) for c in range(W)) for r in range(H)]
    acts = [" ".join(_grid_cell(mdp, r * W + c, int(pol[k, r * W + c]))
                     for c in range(W)) for r in range(H)]
    left = max(len(v) for v in vals)
    if left + 4 + 2 * W - 1 <= _width():
      lines = [f"{f'{sym}_{k}(x)':<{left}}    mu_{k}(x)"]
      lines += [f"{v:<{left}}    {a}" for v, a in zip(vals, acts)]
    else:
      lines = [f"{sym}_{k}(x)", *vals, f"mu_{k}(x)", *acts]
    blocks.append("\n".join(lines))
  return "\n\n".join(blocks)


def _finite_rows(mdp: TabularMDP, J: np.ndarray, pol: np.ndarray, ks: list) -> list:
  """Rows J_k(x) and mu_k(x) over the states, in blocks of states that fit."""
  kw = max(3, len(str(ks[-1])) + 1)
  per = max(1, (_width() - kw - 2 + 1) // 10)
  lines = []
  for lo in range(0, mdp.num_states, per):
    xs = range(lo, min(mdp.num_states, lo + per))
    head = f"{'k':<{kw}}| " + " ".join(f"{_state(mdp, x):>9}" for x in xs)
    lines += ([""] if lines else []) + [head, "-" * len(head)]
    for k in ks:
      lines.append(f"{k:<{kw}}| " + " ".join(_num(J[k, x], 9) for x in xs))
      lines.append(f"{'':<{kw}}| " + " ".join(f"{_action(mdp, int(pol[k, x])):>9}"
                                             for x in xs))
  return lines


def save_figure(mdp: TabularMDP, res: DPResult, finite: bool, path: str,
                title: Optional[str] = None) -> str:
  """Writes a PNG: value heatmap with policy arrows, or the J_k / mu_k table."""
  import matplotlib  # pylint: disable=import-outside-toplevel
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt  # pylint: disable=import-outside-toplevel

  V, pol = np.asarray(res.V), np.asarray(res.policy)
  if finite:
    ks = stages_shown(pol.shape[0])   # a long horizon: its first and last stages
    J, sym = _values(mdp, V[ks])
    fig, ax = plt.subplots(figsize=(1.2 + 1.1 * mdp.num_states, 1 + 0.6 * len(ks)))
    im = ax.imshow(J, cmap="viridis", aspect="auto")
    for i, k in enumerate(ks):
      for x in range(J.shape[1]):
        ax.text(x, i, f"{J[i, x]:.3f}\n{_action(mdp, int(pol[k, x]))}", ha="center",
                va="center", color="w", fontsize=8)
    ax.set_xticks(range(mdp.num_states), [_state(mdp, x) for x in range(mdp.num_states)])
    ax.set_yticks(range(len(ks)), [f"k={k}" for k in ks])
    ax.set_xlabel("state x")
    fig.colorbar(im, ax=ax, label=f"{sym}_k(x)")
  elif mdp.meta.grid is not None:
    vals, sym = _values(mdp, V)
    H, W = len(mdp.meta.grid), len(mdp.meta.grid[0])
    fig, ax = plt.subplots(figsize=(1 + 0.8 * W, 0.8 + 0.8 * H))
    im = ax.imshow(vals.reshape(H, W), cmap="viridis")
    for x in range(H * W):
      r, c = divmod(x, W)
      ax.text(c, r, f"{_grid_cell(mdp, x, int(pol[x]))}\n{vals[x]:.2f}", ha="center",
              va="center", color="w", fontsize=8)
    ax.set_xticks([]), ax.set_yticks([])
    fig.colorbar(im, ax=ax, label=f"{sym}(x)")
  else:
    vals, sym = _values(mdp, V)
    fig, ax = plt.subplots(figsize=(max(4, 0.5 * mdp.num_states), 3))
    ax.bar(range(mdp.num_states), vals)
    for x in range(mdp.num_states):
      ax.text(x, vals[x], _action(mdp, int(pol[x])), ha="center", va="bottom", fontsize=8)
    ax.set_xlabel("state x")
    ax.set_ylabel(f"{sym}(x)")
  ax.set_title(title or mdp.meta.name, fontsize=9)
  fig.tight_layout()
  os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
  fig.savefig(path, dpi=120)
  plt.close(fig)
  return path
