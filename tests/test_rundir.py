"""Run directories under damage, kills and races: nothing written is lost, no
resume recomputes what it can keep or keeps what it cannot trust."""

import hashlib
import json
import os
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import jaxrl
from jaxrl.runtime.checkpoint import Checkpoints
from jaxrl.sweeps import execute, load_best, rundir
from jaxrl.sweeps.metrics import DamagedMetrics, METRICS_FILE, read_lines

QL = dict(total_steps=4_000, num_envs=4, num_evals=5, eval_episodes=8, progress=False,
          compile_cache=None)
SPACE = {"alpha": [0.1, 0.3]}
ENV = "tabular/frozen_lake"


def _sweep(out, **kw):
  return jaxrl.sweep("q_learning", ENV, SPACE, seeds=2, out=str(out), **{**QL, **kw})


@pytest.fixture
def calls(monkeypatch):
  """The learning-curve point each program call starts at, in this process."""
  seen = []
  jaxrl.runtime.compiled.clear()   # every sweep below builds its programs (and is counted)
  build = execute.build

  def counting_build(*a, **k):
    exe = build(*a, **k)
    step = exe.step

    def step_counted(states, hps, c0, tag):
      seen.append(int(c0))
      return step(states, hps, c0, tag)
    exe.step = step_counted
    return exe
  monkeypatch.setattr(execute, "build", counting_build)
  return seen


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
  """A finished sweep's directory (copied by each test that damages one)."""
  out = tmp_path_factory.mktemp("finished") / "run"
  result = _sweep(out)
  return out, result


def _copy(finished, tmp_path):
  out = tmp_path / "run"
  shutil.copytree(finished[0], out)
  return out


def _tree_hash(out) -> dict:
  files = {}
  for root, _, names in os.walk(out):
    for n in names:
      p = os.path.join(root, n)
      with open(p, "rb") as f:
        files[os.path.relpath(p, out)] = hashlib.sha256(f.read()).hexdigest()
  return files


def _metrics(out) -> str:
  with open(os.path.join(out, METRICS_FILE)) as f:
    return f.read()


def _rewrite_line(out, number: int, text: str) -> None:
  path = os.path.join(out, METRICS_FILE)
  with open(path) as f:
    rows = f.read().split("\n")
  rows[number - 1] = text
  with open(path, "w") as f:
    f.write("\n".join(rows))


def _ckpt(out, step, batch=0):
  return os.path.join(out, "checkpoints", f"group-0-batch-{batch}", str(step))


# --------------------------------------------------------------- metrics.jsonl
def test_a_resume_of_a_finished_run_changes_nothing(finished, tmp_path, calls):
  out = _copy(finished, tmp_path)
  before = _tree_hash(out)
  again = _sweep(out, resume=True)
  assert calls == [] and again.chunks_run == 0
  assert _tree_hash(out) == before
  np.testing.assert_array_equal(again.best_result.q, finished[1].best_result.q)


def test_a_torn_last_line_is_dropped_and_computed_again(finished, tmp_path, calls):
  out = _copy(finished, tmp_path)
  full = _metrics(out)
  with open(os.path.join(out, METRICS_FILE), "w") as f:   # the last line, cut
    f.write(full[:-1][:-25])
  assert len(read_lines(str(out))) == full.count("\n") - 1
  # the last point's checkpoint is ahead of its line: that batch restarts earlier
  shutil.rmtree(_ckpt(out, 5))
  resumed = _sweep(out, resume=True)
  assert calls == [4] and resumed.chunks_run == 1
  assert _metrics(out) == full


def test_a_partial_resume_times_only_the_steps_it_ran(finished, tmp_path):
  out = _copy(finished, tmp_path)
  full = _metrics(out)
  with open(os.path.join(out, METRICS_FILE), "w") as f:   # the last line, cut
    f.write(full[:-1][:-25])
  shutil.rmtree(_ckpt(out, 5))
  assert _sweep(out, resume=True).chunks_run == 1
  s = json.loads((out / "summary.json").read_text())
  # one learning-curve point of four runs was run again: its rate is over those
  # steps, not over the whole sweep's (which an earlier session ran)
  assert 0 < s["timed_steps"] < s["env_steps"] and s["run_s"] > 0
  assert s["steps_per_s"] == pytest.approx(s["timed_steps"] / s["run_s"])
  assert f"of {s['env_steps']:,} env steps this resume ran" in \
      (out / "summary.md").read_text()


def test_a_resume_that_only_rebuilds_the_summary_keeps_its_timings(finished, tmp_path):
  out = _copy(finished, tmp_path)
  recorded = json.loads((out / "summary.json").read_text())
  assert recorded["run_s"] > 0 and recorded["timed_steps"] == recorded["env_steps"]
  stale = {**recorded, "ranking": recorded["ranking"][::-1]}
  (out / "summary.json").write_text(json.dumps(stale))
  assert _sweep(out, resume=True).chunks_run == 0
  s = json.loads((out / "summary.json").read_text())
  assert s["ranking"] == recorded["ranking"]                      # rebuilt
  for k in ("compile_s", "run_s", "steps_per_s", "timed_steps"):  # as recorded
    assert s[k] == recorded[k], k
  # no summary at all: nothing timed the runs, and the summary says so (it wrote
  # run_s 3e-6 s and 1.3e9 env steps/s)
  (out / "summary.json").unlink()
  _sweep(out, resume=True)
  s = json.loads((out / "summary.json").read_text())
  assert s["run_s"] is None and s["steps_per_s"] is None and s["compile_s"] is None
  assert "Timings: none measured" in (out / "summary.md").read_text()


def test_a_damaged_middle_line_is_refused_and_nothing_is_touched(finished, tmp_path,
                                                                 calls):
  out = _copy(finished, tmp_path)
  _rewrite_line(out, 3, '{"config": 0, "seed": 0, "ev')
  before = _tree_hash(out)
  with pytest.raises(DamagedMetrics, match="line 3 is damaged"):
    _sweep(out, resume=True)
  assert _tree_hash(out) == before and calls == []
  _rewrite_line(out, 3, '[1, 2]')
  with pytest.raises(DamagedMetrics, match="line 3 is not a metric line"):
    read_lines(str(out))


@pytest.mark.optimized
def test_runs_missing_their_points_restart_where_the_lines_end(finished, tmp_path,
                                                               calls):
  # Lines lost before the checkpoint (an old resume rewrote the file): the batch
  # goes back to a checkpoint the lines cover, here none, so it starts again.
  out = _copy(finished, tmp_path)
  full = _metrics(out)
  rows = full.splitlines()
  with open(os.path.join(out, METRICS_FILE), "w") as f:
    f.write("\n".join(rows[:6]) + "\n")
  resumed = _sweep(out, resume=True)
  assert calls == [0, 1, 2, 3, 4]
  assert _metrics(out) == full
  assert resumed.ranking == finished[1].ranking


# ----------------------------------------------------------------- checkpoints
def test_an_unreadable_latest_checkpoint_falls_back_to_the_one_before(finished,
                                                                      tmp_path, calls):
  out = _copy(finished, tmp_path)
  full = _metrics(out)
  for root, _, names in os.walk(os.path.join(_ckpt(out, 5), "state")):
    for n in names:
      if n != "commit_success.txt" and os.sep + "d" in root:
        p = os.path.join(root, n)
        with open(p, "r+b") as f:
          f.truncate(os.path.getsize(p) // 2)
  resumed = _sweep(out, resume=True)
  assert calls == [4]                # from checkpoint 4, not from the start
  assert _metrics(out) == full
  np.testing.assert_array_equal(resumed.best_result.q, finished[1].best_result.q)


def test_a_checkpoint_of_other_runs_is_not_restored(finished, tmp_path, calls):
  out = _copy(finished, tmp_path)
  ck_dir = os.path.dirname(_ckpt(out, 5))
  with Checkpoints(ck_dir) as ck:
    state, meta = ck.restore(5, _like(ck, 5))
    ck.save(5, state, {**meta, "runs": [[1, 0], [1, 1]]})
  _sweep(out, resume=True)
  assert calls == [4]


def _like(ck, step):
  import orbax.checkpoint as ocp
  return ck.manager.restore(step, args=ocp.args.Composite(
      state=ocp.args.StandardRestore())).state


def test_zero_size_arrays_are_checkpointed_and_restored_with_their_shape(tmp_path):
  # orbax refuses zero-size arrays, which MJX states hold (Data.act on a task
  # without activations: every Playground DMC sweep with a run directory failed at
  # its first checkpoint); the one-device mesh's sharding comes back too.
  import jax  # pylint: disable=import-outside-toplevel
  import jax.numpy as jnp  # pylint: disable=import-outside-toplevel
  mesh = execute.make_mesh(jax.devices()[:1])
  runs = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("runs"))
  state = {"act": jax.device_put(jnp.zeros((2, 0), jnp.float32), runs),
           "q": jax.device_put(jnp.arange(6.0).reshape(2, 3), runs),
           "inner": (jnp.zeros((0,), jnp.int32), jnp.int32(7))}
  like = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype,
                                                     sharding=x.sharding), state)
  with Checkpoints(str(tmp_path / "ck")) as ck:
    ck.save(1, state, {"v": 1})
    assert ck.readable(1) is None
    got, meta = ck.restore(1, like)
  assert meta == {"v": 1} and jax.tree.structure(got) == jax.tree.structure(state)
  for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(state)):
    assert a.shape == b.shape and a.dtype == b.dtype and a.sharding == b.sharding
    np.testing.assert_array_equal(a, b)


def test_replacing_a_checkpoint_never_leaves_no_copy(tmp_path, monkeypatch):
  d = str(tmp_path / "ck")
  with Checkpoints(d, max_to_keep=1) as ck:
    ck.save(3, {"x": np.arange(3.0)}, {"v": 1})

  def die(src, dst):   # killed between moving the old copy aside and the new in
    raise KeyboardInterrupt
  real = os.replace
  with Checkpoints(d, max_to_keep=1) as ck:
    monkeypatch.setattr(os, "replace", lambda s, t: die(s, t) if
                        s.endswith("/3") and ".staging" in s else real(s, t))
    with pytest.raises(KeyboardInterrupt):
      ck.save(3, {"x": np.arange(3.0) + 10}, {"v": 2})
  monkeypatch.undo()
  assert not os.path.exists(os.path.join(d, "3"))   # only the old copy, aside
  with Checkpoints(d, max_to_keep=1) as ck:          # put back on opening
    assert ck.steps() == [3] and ck.meta(3) == {"v": 1}
    ck.save(3, {"x": np.arange(3.0) + 10}, {"v": 2})
    assert ck.meta(3) == {"v": 2}
    np.testing.assert_array_equal(ck.restore(3, {"x": np.zeros(3)})[0]["x"],
                                  np.arange(3.0) + 10)
  assert sorted(os.listdir(d)) == ["3"]


def test_a_kill_between_the_summary_and_best_is_repaired_by_resume(finished, tmp_path,
                                                                   calls):
  # summary.json is written before best/: a kill between them leaves this state
  out = _copy(finished, tmp_path)
  shutil.rmtree(out / "best")
  with pytest.raises(ValueError, match="no best/ checkpoint"):
    load_best(str(out))
  resumed = _sweep(out, resume=True)
  assert calls == [] and resumed.chunks_run == 0
  loaded, best, _ = load_best(str(out))
  assert best == resumed.best == finished[1].best
  np.testing.assert_array_equal(loaded.q, finished[1].best_result.q)


# ------------------------------------------------------------------ the folder
HOLD_LOCK = textwrap.dedent("""
    import sys, time
    from jaxrl.sweeps import rundir
    lock = rundir.RunLock(sys.argv[1])
    print("locked", flush=True)
    time.sleep(120)
""")


def test_a_second_process_in_the_same_directory_is_refused(finished, tmp_path, calls):
  out = _copy(finished, tmp_path)
  holder = subprocess.Popen([sys.executable, "-c", HOLD_LOCK, str(out)],
                            stdout=subprocess.PIPE, text=True)
  try:
    assert holder.stdout.readline().strip() == "locked"
    before = _tree_hash(out)
    with pytest.raises(rundir.RunBusy, match="in use"):
      _sweep(out, resume=True)
    with pytest.raises(rundir.RunBusy, match="in use"):
      _sweep(tmp_path / "run")
    assert _tree_hash(out) == before and calls == []
  finally:
    holder.kill()
    holder.wait()
  assert _sweep(out, resume=True).chunks_run == 0   # the lock died with its process


def test_a_folder_that_is_not_a_run_is_never_written_into(tmp_path):
  out = tmp_path / "mine"
  out.mkdir()
  (out / "notes.txt").write_text("my notes")
  with pytest.raises(ValueError, match="not empty and holds no jaxrl run"):
    _sweep(out)
  assert sorted(os.listdir(out)) == ["notes.txt"]   # not even a lock is left
  empty = tmp_path / "empty"
  empty.mkdir()
  rundir.open_run(str(empty), {"a": 1}, resume=False, writer=True).release()
  assert sorted(os.listdir(empty)) == [".jaxrl.lock", "config.json"]  # empty is fine


@pytest.mark.parametrize("out, match", [
    ("", "out must be a directory path"),
    ("/proc/no-such-dir/run", "cannot create the run directory"),
])
def test_bad_run_directories_are_one_clear_error(out, match):
  with pytest.raises(ValueError, match=match):
    _sweep(out)


# -------------------------------------------------------------------- eval
def test_eval_refuses_a_run_that_todays_code_would_rebuild_differently(finished,
                                                                        tmp_path):
  out = _copy(finished, tmp_path)
  path = out / "config.json"
  rec = json.loads(path.read_text())
  rec["settings"][0]["gamma"] = 0.5      # as if the default had been 0.5 then
  path.write_text(json.dumps(rec))
  with pytest.raises(ValueError, match="config 0 was run with settings .*gamma: "
                     "recorded 0.5"):
    load_best(str(out))
  path.write_text("{not json")
  with pytest.raises(ValueError, match="config.json is damaged"):
    load_best(str(out))


def test_eval_takes_the_best_config_from_best_own_record(finished, tmp_path):
  out = _copy(finished, tmp_path)
  summary = json.loads((out / "summary.json").read_text())
  summary["best"]["config"] = 1 - summary["best"]["config"]   # a stale summary
  (out / "summary.json").write_text(json.dumps(summary))
  loaded, best, _ = load_best(str(out))
  assert best == finished[1].best
  np.testing.assert_array_equal(loaded.q, finished[1].best_result.q)
