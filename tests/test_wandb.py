"""W&B logging of sweeps (`wandb=`, `--wandb`), in wandb's offline mode.

The offline run folders are read back record by record: a `.wandb` file is a
LevelDB-style log (a 7-byte header ":W&B" + magic 0xBEE1 + version, then 32 KiB
blocks of records, each a 7-byte header crc32/length/type and a chunk of a
serialised `wandb_internal_pb2.Record`).
"""

import glob
import json
import os
import struct
import sys

import pytest

pytest.importorskip("wandb", reason="W&B logging is the wandb extra")

import jaxrl
from jaxrl.cli import main
from jaxrl.sweeps import metrics as mlog, wandb_log

TINY = dict(total_steps=4000, num_envs=4, num_evals=4, eval_episodes=8,
            compile_cache=None, progress=False)

SWEEP_TOML = """
algo = "q_learning"
env = "tabular/frozen_lake"
seeds = [0, 7]
total_steps = 4000
wandb = {tags = ["from-file"], mode = "offline"}

[space]
alpha = [0.1, 0.5]

[fixed]
num_envs = 4
num_evals = 4
eval_episodes = 8
"""


@pytest.fixture
def offline(tmp_path, monkeypatch):
  wdir = tmp_path / "wandb-files"
  monkeypatch.setenv("WANDB_MODE", "offline")
  monkeypatch.setenv("WANDB_DIR", str(wdir))
  monkeypatch.setenv("WANDB_SILENT", "true")
  yield wdir
  import wandb
  wandb.teardown()   # wandb's process-wide settings keep the mode of their first setup


def _records(path):
  from wandb.proto import wandb_internal_pb2 as pb
  data = open(path, "rb").read()
  assert data[:4] == b":W&B", data[:7]
  pos, block, chunk = 7, 32768, b""
  while pos + 7 <= len(data):
    left = block - pos % block
    if left < 7:          # a block's tail too short for a header is padding
      pos += left
      continue
    _, n, kind = struct.unpack("<IHB", data[pos:pos + 7])
    if kind == 0 and n == 0:
      break
    chunk += data[pos + 7:pos + 7 + n]
    pos += 7 + n
    if kind in (1, 4):    # FULL or LAST: a whole record
      rec = pb.Record()
      rec.ParseFromString(chunk)
      chunk = b""
      yield rec


def _read_run(folder):
  """(run_id, project, tags, config, history rows, exit code or None) of one
  offline run folder."""
  (path,) = glob.glob(os.path.join(folder, "run-*.wandb"))
  config, rows, exit_code, run = {}, [], None, None
  for rec in _records(path):
    kind = rec.WhichOneof("record_type")
    if kind == "run":
      run = rec.run
      config.update({u.key: json.loads(u.value_json) for u in rec.run.config.update})
    elif kind == "config":
      config.update({u.key: json.loads(u.value_json) for u in rec.config.update})
    elif kind == "history":
      rows.append({"/".join(i.nested_key) or i.key: json.loads(i.value_json)
                   for i in rec.history.item})
    elif kind == "exit":
      exit_code = rec.exit.exit_code
  assert run is not None, f"{path} holds no run record"
  return run.run_id, run.project, list(run.tags), config, rows, exit_code


def _runs(wdir):
  import wandb
  # run.finish() returns before wandb's service has flushed every record of the
  # runs it just closed to disk; shutting the service down waits for that.
  wandb.teardown()
  folders = sorted(glob.glob(os.path.join(wdir, "wandb", "offline-run-*")))
  return [_read_run(f) for f in folders]


def test_sweep_command_logs_one_offline_run_per_config_and_seed(offline, tmp_path):
  cfg = tmp_path / "s.toml"
  cfg.write_text(SWEEP_TOML)
  out = str(tmp_path / "run")
  assert main(["sweep", "--config", str(cfg), "--out", out, "--no-progress",
               "--no-compile-cache", "--wandb-project", "jaxrl-test"]) == 0
  runs = _runs(offline)
  assert len(runs) == 4   # 2 configs x 2 seeds
  lines = mlog.read_lines(out)
  ids = json.load(open(os.path.join(out, wandb_log.IDS_FILE)))
  assert ids["group"] == "run" and len(ids["runs"]) == 4
  seen = set()
  for run_id, project, tags, config, rows, exit_code in runs:
    # --wandb-project replaced the file's project only; its tags were kept
    assert project == "jaxrl-test" and tags == ["from-file"]
    c, seed = config["config_index"], config["seed"]
    seen.add((c, seed))
    assert ids["runs"][f"c{c}-seed{seed}"] == run_id
    assert config["alpha"] == [0.1, 0.5][c] and config["swept"] == {"alpha": [0.1, 0.5][c]}
    assert config["algo"] == "q_learning" and config["env"] == "tabular/frozen_lake"
    assert config["num_envs"] == 4 and config["total_steps"] == 4000
    assert config["run_dir"] == os.path.abspath(out)
    mine = sorted((l for l in lines if l["config"] == c and l["seed"] == seed),
                  key=lambda l: l["eval"])
    assert len(rows) == len(mine) == 4
    for row, line in zip(rows, mine):   # every point, against env steps, as logged
      assert row["env_step"] == line["step"] > 0
      assert row["eval_return"] == pytest.approx(line["eval_return"], rel=1e-6)
      assert "episodes" in row and "step" not in row
    assert [r["env_step"] for r in rows] == sorted({r["env_step"] for r in rows})
    assert exit_code == 0   # finished at its last point
  assert seen == {(0, 0), (0, 7), (1, 0), (1, 7)}


def _interrupted_after_two_points():
  """MetricsLog.flush that raises KeyboardInterrupt after the second point's flush."""
  calls = {"n": 0}
  flush = mlog.MetricsLog.flush

  def failing_flush(self):
    flush(self)
    calls["n"] += 1
    if calls["n"] == 2:
      raise KeyboardInterrupt
  return failing_flush


def test_runs_still_open_when_a_sweep_fails_are_finished_as_failed(offline, tmp_path,
                                                                   monkeypatch):
  monkeypatch.setattr(mlog.MetricsLog, "flush", _interrupted_after_two_points())
  with pytest.raises(KeyboardInterrupt):
    # the shape of the sweep above: its compiled programs are reused
    jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.1, 0.5]},
                seeds=[0, 7], wandb={"project": "p", "group": "g"},
                **TINY)   # out=None: no ids file, nothing else written
  runs = _runs(offline)
  assert len(runs) == 4
  for _, project, tags, config, rows, exit_code in runs:
    assert project == "p" and tags == ["q_learning", "tabular/frozen_lake"]
    assert config["run_dir"] is None and config["alpha"] in (0.1, 0.5)
    assert len(rows) == 2 and exit_code == 1


def test_a_resumed_sweep_logs_to_the_same_wandb_runs(offline, tmp_path, monkeypatch):
  out = str(tmp_path / "run")
  kw = dict(seeds=[0, 7], out=out, wandb="p", **TINY)
  with monkeypatch.context() as m:
    m.setattr(mlog.MetricsLog, "flush", _interrupted_after_two_points())
    with pytest.raises(KeyboardInterrupt):
      jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.1, 0.5]}, **kw)
  first = {r[0]: r for r in _runs(offline)}
  jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.1, 0.5]}, resume=True,
              **kw)
  runs = _runs(offline)
  later = [r for r in runs if r[5] == 0]
  assert len(first) == 4 and len(runs) == 8 and len(later) == 4
  for run_id, _, _, config, rows, _ in later:   # the same W&B run, continued
    assert run_id in first and first[run_id][3]["seed"] == config["seed"]
    assert [r["env_step"] for r in rows][-1] == 4000
    assert [r["env_step"] for r in first[run_id][4]] == [1000, 2000]


def test_missing_wandb_names_the_extra_before_anything_is_written(tmp_path,
                                                                  monkeypatch, capsys):
  monkeypatch.setitem(sys.modules, "wandb", None)   # import wandb -> ImportError
  out = tmp_path / "run"
  with pytest.raises(ImportError, match=r"jaxrl\[wandb\]"):
    jaxrl.sweep("q_learning", "tabular/frozen_lake", {}, seeds=1, out=str(out),
                wandb=True, **TINY)
  assert not out.exists()
  monkeypatch.chdir(tmp_path)   # the CLI's default run folder would go in ./runs
  rc = main(["train", "--algo", "q_learning", "--env", "tabular/frozen_lake",
             "--wandb", "--no-progress"])
  assert rc != 0 and "jaxrl[wandb]" in capsys.readouterr().err
  assert not (tmp_path / "runs").exists() or not os.listdir(tmp_path / "runs")


def test_online_mode_without_credentials_is_refused_before_anything_is_written(
    tmp_path, monkeypatch):
  for name in ("WANDB_API_KEY", "WANDB_MODE", "WANDB_DISABLED", "WANDB_IDENTITY_TOKEN_FILE"):
    monkeypatch.delenv(name, raising=False)
  monkeypatch.setenv("HOME", str(tmp_path))              # no ~/.netrc
  monkeypatch.setenv("WANDB_CONFIG_DIR", str(tmp_path / "wandb-config"))
  monkeypatch.setenv("NETRC", str(tmp_path / "no-netrc"))
  import wandb
  wandb.teardown()
  out = tmp_path / "run"
  with pytest.raises(ValueError, match="wandb login.*WANDB_MODE=offline"):
    jaxrl.sweep("q_learning", "tabular/frozen_lake", {}, seeds=1, out=str(out),
                wandb="p", **TINY)
  assert not out.exists()


@pytest.mark.parametrize("value, error, match", [
    ({"projekt": "x"}, ValueError, "unknown wandb option 'projekt'.*project"),
    ({"tags": "a"}, TypeError, "tags must be a list of strings"),
    ({"mode": "offlien"}, ValueError, "offline"),
    ("  ", ValueError, "empty project name"),
    (3, TypeError, "wandb must be"),
])
def test_bad_wandb_options_are_refused_eagerly(tmp_path, value, error, match):
  out = tmp_path / "run"
  with pytest.raises(error, match=match):
    jaxrl.sweep("q_learning", "tabular/frozen_lake", {}, seeds=1, out=str(out),
                wandb=value, **TINY)
  assert not out.exists()


def test_point_rows():
  row = wandb_log.point({"step": 512, "eval_return": 1.5, "loss": float("nan"),
                         "episodes": 8.0, "diverged_at": -1},
                        {"hparams": {"lr": 0.01}, "copied_from": [1, 0]})
  assert row == {"env_step": 512, "eval_return": 1.5, "episodes": 8,
                 "hparams/lr": 0.01}
  assert wandb_log.point({"step": 3, "diverged_at": 2})["diverged_at"] == 2
