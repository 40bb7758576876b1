"""Adaptive sweeps: PBT's exploit/explore and successive halving inside the sweep's
one program; lineage, resume through an exploit step, bad input."""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxrl
from jaxrl.runtime.checkpoint import Checkpoints
from jaxrl.sweeps import LogUniform, schedulers
from jaxrl.sweeps.metrics import read_lines

QL = dict(total_steps=6_000, num_envs=4, num_evals=6, eval_episodes=8, progress=False,
          compile_cache=None)
SPACE = {"alpha": [0.02, 0.05, 0.2, 0.5]}
PBT = schedulers.PBT(ready_every=2, fraction=0.25)


def _pbt(out, **kw):
  return jaxrl.sweep("q_learning", "tabular/frozen_lake", SPACE, seeds=2, out=str(out),
                     scheduler=PBT, **{**QL, **kw})


@pytest.fixture(scope="module")
def pbt_run(tmp_path_factory):
  """A PBT sweep's directory and result; checkpoint 4 (written just after the
  exploit at point 3) is kept aside in SAVED_AT_4 (only the last two stay on disk)."""
  out = tmp_path_factory.mktemp("pbt") / "run"
  orig = Checkpoints.save

  def save(self, step, state, meta):
    if step == 4:
      SAVED_AT_4.update(state=jax.tree.map(np.asarray, state), meta=meta)
    orig(self, step, state, meta)
  with pytest.MonkeyPatch.context() as m:
    m.setattr(Checkpoints, "save", save)
    result = _pbt(out)
  return out, result


SAVED_AT_4: dict = {}


def test_exploit_copies_the_chosen_state_bit_for_bit_and_folds_the_key():
  from typing import NamedTuple

  class State(NamedTuple):
    q: jax.Array
    buf: jax.Array
    key: jax.Array
  rng = np.random.default_rng(0)
  st = State(jnp.asarray(rng.normal(size=(4, 3, 2)), jnp.float32),
             jnp.asarray(rng.integers(0, 9, size=(4, 5)), jnp.int32),
             jax.vmap(jax.random.PRNGKey)(jnp.arange(4)))
  src = jnp.asarray([0, 3, 2, 3])
  new = schedulers.exploit(st, src, jnp.arange(4, dtype=jnp.uint32) + 40)
  for a, b in [(new.q, st.q), (new.buf, st.buf)]:
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b)[[0, 3, 2, 3]])
  keys = np.asarray(new.key)
  np.testing.assert_array_equal(keys[[0, 2, 3]], np.asarray(st.key)[[0, 2, 3]])
  assert not np.array_equal(keys[1], np.asarray(st.key)[3])   # the copier explores apart


def test_pbt_lines_carry_a_consistent_lineage_inside_the_bounds(pbt_run):
  out, result = pbt_run
  lines = read_lines(str(out))
  assert len(lines) == 4 * 2 * 6
  by = {(l["config"], l["seed"], l["eval"]): l for l in lines}
  copies = [l for l in lines if l.get("copied_from")]
  # bottom quarter of 8 members = 2 copies at each of the points 1 and 3 (not at 5,
  # the end)
  assert sorted({l["eval"] for l in copies}) == [1, 3]
  assert len(copies) == 4
  lo, hi = np.float32(min(SPACE["alpha"])), np.float32(max(SPACE["alpha"]))
  for l in lines:
    a = np.float32(l["hparams"]["alpha"])
    assert lo <= a <= hi
    prev = by.get((l["config"], l["seed"], l["eval"] - 1))
    if prev is None:
      assert l["hparams"]["alpha"] == pytest.approx(SPACE["alpha"][l["config"]])
    elif prev.get("copied_from"):
      assert l["hparams"] == prev["next_hparams"]
    else:
      assert l["hparams"] == prev["hparams"]
  for l in copies:   # a copier was among the 2 worst at that point, its source the 2 best
    at = {(m["config"], m["seed"]): m["eval_return"] for m in lines
          if m["eval"] == l["eval"]}
    r = sorted(at.values())
    assert at[(l["config"], l["seed"])] <= r[1]
    assert at[tuple(l["copied_from"])] >= r[-2]
  sched = result.scheduler
  assert sched["exploits"] == 4 and os.path.exists(out / "lineage.png")
  best = sched["best_member"]
  assert best["final_return"] == max(l["eval_return"] for l in lines if l["eval"] == 5)
  assert [s["eval"] for s in sched["schedule"]] == list(range(6))


def test_the_checkpoint_after_an_exploit_holds_the_copied_state(pbt_run):
  out, _ = pbt_run
  lines = read_lines(str(out))
  state, meta = SAVED_AT_4["state"], SAVED_AT_4["meta"]
  runs = [tuple(r) for r in meta["runs"]]
  copied = [l for l in lines if l["eval"] == 3 and l.get("copied_from")]
  assert len(copied) == 2
  for l in copied:
    i, j = runs.index((l["config"], l["seed"])), runs.index(tuple(l["copied_from"]))
    # after the exploit at point 3, before any further step: every leaf but the key
    # is the source's, bit for bit
    for name, leaf in state._asdict().items():
      if name != "key":
        for a in jax.tree.leaves(leaf):
          np.testing.assert_array_equal(np.asarray(a)[i], np.asarray(a)[j])
    assert not np.array_equal(state.key[i], state.key[j])
    assert meta["hparams"]["alpha"][i] == l["next_hparams"]["alpha"]


class _Stop(Exception):
  pass


def _stopped_after_checkpoint(monkeypatch, at: int, run) -> None:
  """Runs `run()` until checkpoint `at` is on disk, then stops it (as a kill would)."""
  orig = Checkpoints.save

  def save(self, step, state, meta):
    orig(self, step, state, meta)
    if step == at:
      raise _Stop()
  with monkeypatch.context() as m:
    m.setattr(Checkpoints, "save", save)
    with pytest.raises(_Stop):
      run()


def test_resume_through_an_exploit_step_equals_an_uninterrupted_run(pbt_run, tmp_path,
                                                                    monkeypatch):
  full_out, full = pbt_run
  out = tmp_path / "cut"
  _stopped_after_checkpoint(monkeypatch, 4, lambda: _pbt(out))  # after the 2nd exploit
  resumed = _pbt(out, resume=True)
  assert resumed.chunks_run == 2
  assert open(out / "metrics.jsonl").read() == open(full_out / "metrics.jsonl").read()
  np.testing.assert_array_equal(resumed.best_result.q, full.best_result.q)
  assert resumed.scheduler == full.scheduler


def _check_rungs(lines, rungs, live, windows):
  """Each rung kept the top half of the live configs by the mean over seeds of
  their mean return over the rung's window of points, and the rest stopped there."""
  for rung, window in zip(rungs, windows):
    mean = {c: np.mean([l["eval_return"] for l in lines
                        if l["config"] == c and l["eval"] in window]) for c in live}
    kept = live - set(rung["stopped"])
    assert len(kept) == max(1, len(live) // 2)
    assert min(mean[c] for c in kept) >= max(mean[c] for c in rung["stopped"])
    for c in rung["stopped"]:   # no point after its rung
      assert max(l["eval"] for l in lines if l["config"] == c) == rung["eval"]
    live = kept
  return live


def test_halving_stops_the_worst_configs_at_each_rung(tmp_path):
  r = jaxrl.sweep("q_learning", "tabular/frozen_lake", SPACE, seeds=2,
                  out=str(tmp_path / "h"), scheduler={"name": "halving", "eta": 2}, **QL)
  lines = read_lines(str(tmp_path / "h"))
  rungs = r.scheduler["rungs"]
  assert [g["eval"] for g in rungs] == [0, 1]       # rungs at points 1, 2 (and 4: one left)
  live = _check_rungs(lines, rungs, set(range(4)), [[0], [1]])
  assert r.best in live and r.ranking[0]["config"] == r.best
  # every rung runs in blocks of the 2 runs left at the end: 4 blocks, then 2, then 1
  assert [(len(b.runs), b.size) for b in r.batches] == [(2, 2)] * 7
  assert r.chunks_run == 4 * 1 + 2 * 1 + 1 * 4
  assert r.scheduler["env_steps"] == (8 * 1 + 4 * 1 + 2 * 4) * 1000
  assert r.scheduler["saved_fraction"] == pytest.approx(1 - 20 / 48)


def test_halving_ranks_on_the_mean_since_the_previous_rung(tmp_path):
  # ready_every 2, eta 2, 8 points: rungs after points 1 and 3, on points [0, 1]
  # and [2, 3]; "latest" ranks on points 1 and 3 alone.
  mean = schedulers.Halving(ready_every=2, eta=2)
  latest = schedulers.Halving(ready_every=2, eta=2, rank_by="latest")
  assert [schedulers.rung_window(mean, c, 8) for c in (1, 3)] == [[0, 1], [2, 3]]
  assert [schedulers.rung_window(latest, c, 8) for c in (1, 3)] == [[1], [3]]
  # Config 0 has the best latest point, config 1 the best mean over the window.
  runs = [(0, 0), (0, 1), (1, 0), (1, 1)]
  points = {(0, 0, 2): {"eval_return": 0.0}, (0, 1, 2): {"eval_return": 0.1},
            (1, 0, 2): {"eval_return": 0.8}, (1, 1, 2): {"eval_return": 0.7}}
  at_3 = np.array([0.6, 0.5, 0.4, 0.45])
  scores = schedulers.window_scores(mean, runs, 3, 8, points, at_3)
  np.testing.assert_allclose(scores, [0.3, 0.3, 0.6, 0.575])
  assert schedulers.survivors(mean, runs, scores) == [1]
  assert schedulers.survivors(latest, runs, schedulers.window_scores(
      latest, runs, 3, 8, points, at_3)) == [0]
  points[(1, 1, 2)] = {"eval_return": float("nan")}     # a non-finite point sinks a run
  assert schedulers.window_scores(mean, runs, 3, 8, points, at_3)[3] == -np.inf
  # A whole sweep: both rungs' windows hold two points.
  r = jaxrl.sweep("q_learning", "tabular/frozen_lake", SPACE, seeds=2,
                  out=str(tmp_path / "h"), scheduler=mean, **{**QL, "num_evals": 8,
                                                              "total_steps": 8_000})
  rungs = r.scheduler["rungs"]
  assert [g["eval"] for g in rungs] == [1, 3]
  live = _check_rungs(read_lines(str(tmp_path / "h")), rungs, set(range(4)),
                      [[0, 1], [2, 3]])
  assert r.best in live


def _halving(out, **kw):
  sched = kw.pop("scheduler", {"name": "halving", "eta": 2})
  return jaxrl.sweep("q_learning", "tabular/frozen_lake", SPACE, seeds=2, out=str(out),
                     scheduler=sched, **{**QL, **kw})


def test_halving_compiles_one_program_for_every_rung(tmp_path, monkeypatch):
  from jaxrl.sweeps import execute
  built, orig = [], execute.build

  def build(program, example, mesh, batch_size, **kw):
    built.append(batch_size)
    return orig(program, example, mesh, batch_size, **kw)
  monkeypatch.setattr(execute, "build", build)
  jaxrl.runtime.compiled.clear()
  small = _halving(tmp_path / "small")
  assert built == [2]          # 8 live runs, then 4, then 2: one program of 2 runs
  # A block of 4 (padded once 2 runs are left) computes the same curves.
  big = _halving(tmp_path / "big", scheduler={"name": "halving", "eta": 2, "block": 4})
  assert built == [2, 4]
  assert [(len(b.runs), b.size) for b in big.batches] == [(4, 4)] * 2 + [(4, 4), (2, 4)]
  np.testing.assert_array_equal(big.metrics["eval_return"], small.metrics["eval_return"])
  np.testing.assert_array_equal(big.best_result.q, small.best_result.q)


def test_resume_after_a_halving_rung_equals_an_uninterrupted_run(tmp_path, monkeypatch):
  full = _halving(tmp_path / "full")
  out = tmp_path / "cut"
  # stopped just after the first rung: 2 configs x 2 seeds in 2 blocks
  _stopped_after_checkpoint(monkeypatch, 1, lambda: _halving(out))
  resumed = _halving(out, resume=True)
  assert resumed.chunks_run == 2 * 1 + 1 * 4   # point 1 in 2 blocks, the rest in 1
  assert open(out / "metrics.jsonl").read() == \
      open(tmp_path / "full" / "metrics.jsonl").read()
  np.testing.assert_array_equal(resumed.best_result.q, full.best_result.q)
  assert resumed.scheduler == full.scheduler


@pytest.mark.parametrize("space, sched, match", [
    ({"hidden": [[8], [16]]}, "pbt", "static settings"),
    ({}, "pbt", "sweeps none"),
    (SPACE, {"name": "pbt", "fraction": 0.7}, "fraction must lie in"),
    (SPACE, {"name": "pbt", "ready_every": 6}, "not before the run's end"),
    (SPACE, {"name": "pbt", "ready": 2}, "unknown pbt setting 'ready'"),
    (SPACE, {"name": "halving", "eta": 5}, "has 4 config"),
    (SPACE, {"name": "halving", "rank_by": "best"}, "unknown rank_by 'best'"),
    (SPACE, "asha", "unknown scheduler 'asha'"),
    ({"gamma": LogUniform(0.5, 1.0)}, "pbt", "gamma=1.0 is not valid"),
])
def test_bad_scheduler_settings_are_refused_before_anything_runs(tmp_path, space, sched,
                                                                 match):
  kw = dict(QL, num_samples=4) if any(isinstance(v, LogUniform)
                                      for v in space.values()) else QL
  with pytest.raises((ValueError, TypeError), match=match):
    jaxrl.sweep("dqn" if "hidden" in space else "q_learning",
                "gymnax/CartPole-v1" if "hidden" in space else "tabular/frozen_lake",
                space, seeds=2, out=str(tmp_path / "r"), scheduler=sched, **kw)
  assert not (tmp_path / "r").exists()
