"""sensitivity.png: every seed visible beside its config's mean, one tick per value."""

import numpy as np

from jaxrl.sweeps import summary


def test_seeds_spread_around_their_value_without_overlap():
  xs = np.array([1e-4, 1e-3, 1e-2])
  spread = summary._seed_offsets(xs, 5, log=True)(1e-3)
  assert len(np.unique(spread)) == 5
  assert np.isclose(np.exp(np.mean(np.log(spread))), 1e-3)   # centred (in decades)
  assert spread.max() / spread.min() < 10 ** 0.1              # a small band of 2 decades
  lin = summary._seed_offsets(np.array([0.9, 0.99]), 3, log=False)(0.9)
  np.testing.assert_allclose(lin, [0.9 - 0.0018, 0.9, 0.9 + 0.0018])


def test_sensitivity_ticks_are_the_swept_values(tmp_path, monkeypatch):
  import matplotlib
  matplotlib.use("Agg")
  import matplotlib.pyplot as plt
  kept = []
  monkeypatch.setattr(plt, "close", lambda fig: kept.append(fig))
  configs = [{"lr": v} for v in (3e-4, 1e-3, 3e-3)]
  curves = np.random.default_rng(0).normal(size=(3, 4, 5))
  rows = [{"config": k, "mean": float(curves[k, :, -1].mean()),
           "mean_ci": [float(curves[k, :, -1].min()), float(curves[k, :, -1].max())]}
          for k in range(3)]
  steps = np.tile(np.arange(1, 6) * 100, (3, 1))
  written = summary.plot(str(tmp_path), steps, curves, rows, configs, ["lr"],
                         ["a", "b", "c"])
  assert written == ["curves.png", "sensitivity.png"]
  ax = kept[-1].axes[0]
  assert ax.get_xscale() == "log"
  assert [t.get_text() for t in ax.get_xticklabels()] == ["0.0003", "0.001", "0.003"]
  assert ax.xaxis.get_minorticklocs().size == 0
  points = [c for c in ax.collections if c.get_offsets().shape[0] == 4]
  assert len(points) == 3 and all(len(np.unique(p.get_offsets()[:, 0])) == 4 for p in points)
