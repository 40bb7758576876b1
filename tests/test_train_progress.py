"""`jaxrl.train(progress=, callback=)`: each learning-curve point reaches the host as
the run gets there; the run itself is the same."""

import numpy as np
import pytest

import jaxrl

LAKE = "tabular/frozen_lake"


def test_callback_hears_every_point_in_order_with_every_seed():
  heard = []
  res = jaxrl.train("q_learning", LAKE, num_seeds=2, total_steps=6400, num_evals=8,
                    callback=lambda point, m: heard.append((point, m)))
  assert [p for p, _ in heard] == list(range(8))
  for c, (_, m) in enumerate(heard):
    assert set(m) == set(res.metrics)
    for name, values in m.items():
      assert values.shape == (2,)
      np.testing.assert_array_equal(values, res.metrics[name][:, c])
  quiet = jaxrl.train("q_learning", LAKE, num_seeds=2, total_steps=6400, num_evals=8)
  for name in res.metrics:   # the listener only observes
    np.testing.assert_array_equal(res.metrics[name], quiet.metrics[name])
  np.testing.assert_array_equal(res.q, quiet.q)


def test_a_trained_on_run_reports_its_points_under_their_index_in_the_longer_run():
  first = jaxrl.train("q_learning", LAKE, total_steps=3200, num_evals=4)
  heard = []
  more = jaxrl.train("q_learning", LAKE, init=first, total_steps=1600,
                     callback=lambda point, m: heard.append((point, int(m["step"]))))
  assert heard == [(4, 4000), (5, 4800)]
  assert list(more.metrics["step"][-2:]) == [4000, 4800]


def test_progress_says_what_runs_and_the_rounding_then_reaches_the_end(capsys):
  # 16 envs x 10 points: 1000 asked steps are 7 iterations of 16 per point, 1120 in all
  jaxrl.train("q_learning", LAKE, total_steps=1000, num_evals=10, progress=True)
  err = capsys.readouterr().err
  assert ("q_learning on tabular/frozen_lake: 1 seed(s) x 1,120 env steps (total_steps "
          "1,000 rounded up to whole iterations: 10 points of 112)") in err
  assert "100.0% 1.12k/1.12k steps" in err
  jaxrl.train("q_learning", LAKE, total_steps=1600, num_evals=10, progress=False)
  assert capsys.readouterr().err == ""


def test_an_exception_in_the_callback_is_raised_after_the_run_and_stops_its_calls():
  calls = []

  def stop(point, metrics):
    calls.append(point)
    raise RuntimeError(f"stop at {point}")

  with pytest.raises(RuntimeError, match="stop at 0"):
    jaxrl.train("q_learning", LAKE, total_steps=1600, num_evals=10, callback=stop)
  assert calls == [0]


@pytest.mark.parametrize("kwargs, match", [
    ({"progress": "yes"}, "progress must be True, False or None"),
    ({"callback": 3}, "callback must be a function"),
])
def test_bad_progress_or_callback_is_refused_before_anything_runs(kwargs, match):
  with pytest.raises(TypeError, match=match):
    jaxrl.train("q_learning", LAKE, total_steps=1600, **kwargs)


def test_a_sweep_says_once_that_its_total_steps_rounds_up(capsys):
  res = jaxrl.sweep("q_learning", LAKE, {"alpha": [0.1, 0.5]}, seeds=2, total_steps=1000,
                    num_evals=10, out=None, progress=True)
  err = capsys.readouterr().err
  line = ("total_steps 1,000 runs as 1,120 env steps per run: whole iterations, 10 "
          "points of 112")
  assert err.count(line) == 1
  assert int(res.steps[0, -1]) == 1120


def test_the_summary_says_what_total_steps_ran_as(tmp_path):
  jaxrl.sweep("q_learning", LAKE, {"alpha": [0.1, 0.5]}, seeds=2, total_steps=1000,
              num_evals=10, out=str(tmp_path / "run"), progress=False)
  md = (tmp_path / "run" / "summary.md").read_text()
  assert ("1,120 env steps per run (total_steps 1,000, rounded up to whole iterations)"
          in md)
  import json
  record = json.loads((tmp_path / "run" / "summary.json").read_text())
  assert (record["total_steps"], record["steps_per_run"]) == (1000, 1120)


def test_the_summary_says_how_many_episodes_its_returns_are(tmp_path):
  jaxrl.sweep("q_learning", LAKE, {"alpha": [0.1, 0.5]}, seeds=2, total_steps=1600,
              num_evals=4, eval_episodes=30, out=str(tmp_path / "run"), progress=False)
  md = (tmp_path / "run" / "summary.md").read_text()
  assert "the last learning-curve point (the mean return of 30 deterministic episodes)" in md
