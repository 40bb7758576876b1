"""Text tables and PNG figures of exact-DP results (used by `jaxrl solve`)."""

from __future__ import annotations

import os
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


def text_table(mdp: TabularMDP, res: DPResult, finite: bool) -> str:
  """A plain-text rendering of values and policy."""
  V = np.asarray(res.V)
  pol = np.asarray(res.policy)
  if finite:
    J, sym = _values(mdp, V)
    head = "k  | " + " ".join(f"{_state(mdp, x):>9}" for x in range(mdp.num_states))
    lines = [f"{sym}_k(x) and mu_k(x), k = 0..{pol.shape[0] - 1}", head,
             "-" * len(head)]
    for k in range(pol.shape[0]):
      lines.append(f"{k:<3}| " + " ".join(f"{J[k, x]:>9.4f}" for x in range(J.shape[1])))
      lines.append(f"{'':<3}| " + " ".join(f"{_action(mdp, int(pol[k, x])):>9}"
                                          for x in range(J.shape[1])))
    return "\n".join(lines)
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


def save_figure(mdp: TabularMDP, res: DPResult, finite: bool, path: str,
                title: Optional[str] = None) -> str:
  """Writes a PNG: value heatmap with policy arrows, or the J_k / mu_k table."""
  import matplotlib  # pylint: disable=import-outside-toplevel
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt  # pylint: disable=import-outside-toplevel

  V, pol = np.asarray(res.V), np.asarray(res.policy)
  if finite:
    J, sym = _values(mdp, V[:-1])
    fig, ax = plt.subplots(figsize=(1.2 + 1.1 * mdp.num_states, 1 + 0.6 * J.shape[0]))
    im = ax.imshow(J, cmap="viridis", aspect="auto")
    for k in range(J.shape[0]):
      for x in range(J.shape[1]):
        ax.text(x, k, f"{J[k, x]:.3f}\n{_action(mdp, int(pol[k, x]))}", ha="center",
                va="center", color="w", fontsize=8)
    ax.set_xticks(range(mdp.num_states), [_state(mdp, x) for x in range(mdp.num_states)])
    ax.set_yticks(range(J.shape[0]), [f"k={k}" for k in range(J.shape[0])])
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
