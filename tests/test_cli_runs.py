"""`jaxrl train | sweep | eval | envs` and sweep config files, in process."""

import json
import os

import pytest

from jaxrl.cli import main
from jaxrl.sweeps import config as cfg
from jaxrl.sweeps import make_plan

SMALL_TOML = """
algo = "q_learning"
env = "tabular/frozen_lake"
seeds = 2
total_steps = 4000

[space]
alpha = [0.1, 0.5]

[fixed]
num_envs = 4
num_evals = 4
eval_episodes = 8
"""


def _write(tmp_path, name, text):
  p = tmp_path / name
  p.write_text(text)
  return str(p)


def test_sweep_from_a_toml_file_then_eval(tmp_path, capsys):
  path = _write(tmp_path, "s.toml", SMALL_TOML)
  out = str(tmp_path / "run")
  assert main(["sweep", "--config", path, "--out", out, "--no-progress",
               "--no-compile-cache"]) == 0
  text = capsys.readouterr().out
  assert "| rank | config | alpha |" in text and "run directory: " + out in text
  assert "curves.png" in text and "sensitivity.png" in text
  rec = json.load(open(os.path.join(out, "config.json")))
  assert rec["configs"] == [{"alpha": 0.1}, {"alpha": 0.5}] and rec["seeds"] == [0, 1]
  video = str(tmp_path / "best.gif")
  assert main(["eval", out, "--episodes", "10", "--video", video]) == 0
  text = capsys.readouterr().out
  assert "seed 0:" in text and "seed 1:" in text and "mean over seeds" in text
  import imageio.v3 as iio
  frames = iio.imread(video, index=None)
  assert "video: " + video in text and len(frames) >= 2 and frames.std() > 0
  assert main(["eval", out, "--video", str(tmp_path / "x.avi")]) == 2  # before loading
  # --resume of a finished sweep recomputes nothing and reprints the table.
  assert main(["sweep", "--config", path, "--out", out, "--resume", "--no-progress",
               "--no-compile-cache"]) == 0
  text = capsys.readouterr().out
  assert "| rank |" in text and "nothing left to run: every run had finished" in text
  assert "run 0.0 s" not in text                # it timed nothing
  # without --config, a resume takes the run's own config.json (not the bundled
  # default, which holds another sweep)
  assert main(["sweep", "--out", out, "--resume", "--no-progress",
               "--no-compile-cache"]) == 0
  assert "| rank | config | alpha |" in capsys.readouterr().out


def test_a_refused_run_leaves_no_default_run_folder(tmp_path, capsys, monkeypatch):
  monkeypatch.chdir(tmp_path)
  assert main(["train", "--algo", "q_learning", "--env", "tabular/frozen_lake",
               "--set", "alpha=-1", "--no-progress"]) == 2
  assert "alpha must lie in" in capsys.readouterr().err
  assert not os.path.exists("runs") or os.listdir("runs") == []


def test_yaml_files_parse_like_toml(tmp_path):
  yaml_text = ("algo: q_learning\nenv: tabular/frozen_lake\nseeds: [3, 4]\n"
               "space:\n  alpha: {dist: loguniform, low: 0.01, high: 0.5}\n"
               "num_samples: 3\nfixed:\n  num_envs: 4\n")
  kw = cfg.parse(cfg.load(_write(tmp_path, "s.yaml", yaml_text)), "s.yaml")
  plan = make_plan(**kw)
  assert plan.seeds == [3, 4] and len(plan.configs) == 3
  assert all(0.01 <= c["alpha"] <= 0.5 for c in plan.configs)


@pytest.mark.parametrize("patch, match", [
    ("lr_schedule = 1\n", "unknown key 'lr_schedule'"),
    ("seeds = \"three\"\n", "seeds must be a number of seeds or a list"),
    ("[env_kwargs]\nmap_nam = \"8x8\"\n", "map_nam"),
    ("[fixed]\nnum_envs = -4\n", "num_envs must be >= 1"),
    ("[fixed]\nalpah = 0.1\n", "unknown setting 'alpah'.*did you mean 'alpha'"),
    ("[fixed]\nnum_evals = \"4\"\n", "num_evals must be an integer"),
    ("[space]\ngamma = [0.9, 1.5]\n", r"config 1 \(gamma=1.5\): gamma must lie in"),
    ("[space]\nepsilon = {dist = \"normal\", low = 0, high = 1}\n", "'dist' must be one of"),
])
def test_bad_config_files_are_rejected_naming_the_key(tmp_path, capsys, monkeypatch, patch,
                                                      match):
  import jaxrl.sweeps.execute as execute
  import jaxrl
  jaxrl.runtime.compiled.clear()   # a kept program would not go through build
  monkeypatch.setattr(execute, "build", lambda *a, **k: pytest.fail("compiled"))
  base = SMALL_TOML.replace("[space]\nalpha = [0.1, 0.5]\n", "")
  base = base.replace("[fixed]\nnum_envs = 4\nnum_evals = 4\neval_episodes = 8\n", "")
  if patch.startswith("seeds"):
    base = base.replace("seeds = 2\n", "")
  path = _write(tmp_path, "bad.toml", base + patch)
  assert main(["sweep", "--config", path, "--out", str(tmp_path / "r"), "--no-progress"]) == 2
  err = capsys.readouterr().err
  assert err.startswith("jaxrl sweep: error: bad.toml") or "bad.toml" in err
  import re
  assert re.search(match, err), err


def test_the_bundled_default_is_the_pendulum_ppo_sweep():
  kw = cfg.parse(cfg.load(cfg.DEFAULT_FILE), "default.toml")
  plan = make_plan(**kw)
  assert plan.algo == "ppo" and plan.env_name == "brax/inverted_pendulum"
  assert len(plan.configs) == 3 and plan.seeds == [0, 1, 2] and len(plan.groups) == 1
  assert plan.swept == ["lr"]


def test_train_command_with_settings(tmp_path, capsys):
  out = str(tmp_path / "t")
  assert main(["train", "--algo", "q_learning", "--env", "tabular/frozen_lake",
               "--seeds", "2", "--total-steps", "4e3", "--set", "num_envs=4",
               "--set", "num_evals=4", "--set", "alpha=0.3", "--set", "env.map_name=4x4",
               "--out", out, "--no-progress", "--no-compile-cache"]) == 0
  rec = json.load(open(os.path.join(out, "config.json")))
  assert rec["fixed"]["alpha"] == 0.3 and rec["env_kwargs"] == {"map_name": "4x4"}
  assert rec["total_steps"] == 4000
  assert len(open(os.path.join(out, "metrics.jsonl")).readlines()) == 2 * 4
  capsys.readouterr()
  assert main(["train", "--algo", "q_learning", "--env", "tabular/frozen_lake",
               "--set", "alpha=-1", "--out", str(tmp_path / "u")]) == 2
  assert "alpha must lie in" in capsys.readouterr().err
  assert not os.path.exists(tmp_path / "u")  # rejected before anything was written


def test_envs_lists_names_and_backends(capsys):
  assert main(["envs", "--prefix", "brax/"]) == 0
  out = capsys.readouterr().out
  assert "brax/inverted_pendulum" in out and "generalized|positional|spring|mjx" in out
  assert "brax/swimmer" in out and "backend=generalized\n" in out
  assert main(["envs", "--prefix", "nope/"]) == 2


def test_eval_of_a_folder_that_is_no_run(tmp_path, capsys):
  assert main(["eval", str(tmp_path)]) == 2
  assert "not a jaxrl run directory" in capsys.readouterr().err


def test_an_existing_run_names_the_flag_here_and_the_argument_in_the_library(tmp_path,
                                                                            capsys):
  path = _write(tmp_path, "s.toml", SMALL_TOML)
  out = str(tmp_path / "run")
  argv = ["sweep", "--config", path, "--out", out, "--no-progress", "--no-compile-cache"]
  assert main(argv) == 0
  capsys.readouterr()
  assert main(argv) == 2   # the same folder again, without --resume
  err = capsys.readouterr().err
  assert "already holds a run; add --resume to continue it" in err, err
  assert "resume=True" not in err
  import jaxrl
  with pytest.raises(ValueError, match="already holds a run; pass resume=True to "
                     "continue it"):
    jaxrl.sweep(**cfg.parse(cfg.load(path), "s.toml"), out=out, progress=False,
                compile_cache=None)


def test_ctrl_c_mid_sweep_says_where_and_how_to_resume(tmp_path, capsys, monkeypatch):
  import shlex
  import jaxrl
  import jaxrl.sweeps.execute as execute
  jaxrl.runtime.compiled.clear()   # a kept program would not go through build
  build = execute.build
  calls = []

  def build_then_stop(*a, **k):
    exe = build(*a, **k)
    step = exe.step

    def step_or_ctrl_c(*args):
      calls.append(1)
      if len(calls) == 3:   # two of the four points done and checkpointed
        raise KeyboardInterrupt
      return step(*args)
    exe.step = step_or_ctrl_c
    return exe
  monkeypatch.setattr(execute, "build", build_then_stop)
  path = _write(tmp_path, "s.toml", SMALL_TOML)
  out = str(tmp_path / "run")
  assert main(["sweep", "--config", path, "--out", out, "--no-progress",
               "--no-compile-cache"]) == 130
  err = capsys.readouterr().err.strip()
  assert "\n" not in err and "Traceback" not in err, err
  # 2 configs x 2 seeds in one program: 2 points of 4 each, 8 of 16 lines
  assert err.startswith("jaxrl sweep: interrupted; 8 of 16 learning-curve points are in "
                        f"{out}; resume with: jaxrl sweep --config "), err
  command = err.split("resume with: ", 1)[1]
  assert command.endswith(" --resume")
  # the run directory is intact: its record, its lines, its checkpoints, and its
  # lock released (another flock on it succeeds)
  assert os.path.exists(os.path.join(out, "config.json"))
  assert len(open(os.path.join(out, "metrics.jsonl")).readlines()) == 8
  assert os.listdir(os.path.join(out, "checkpoints"))
  import fcntl
  fd = os.open(os.path.join(out, ".jaxrl.lock"), os.O_RDWR)
  try:
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
  finally:
    os.close(fd)
  monkeypatch.undo()
  # The printed command resumes it; where it goes on is said under --no-progress
  # too (it is not progress).
  words = shlex.split(command)
  assert words[0] == "jaxrl" and "--no-progress" in words
  assert main(words[1:]) == 0
  captured = capsys.readouterr()
  assert "resumed at learning-curve point 2/4" in captured.err, captured.err
  assert "| rank | config | alpha |" in captured.out
  assert len(open(os.path.join(out, "metrics.jsonl")).readlines()) == 16


def test_ctrl_c_before_a_run_starts_leaves_no_default_folder(tmp_path, capsys,
                                                             monkeypatch):
  import jaxrl.sweeps
  monkeypatch.chdir(tmp_path)

  def ctrl_c(*a, **k):
    raise KeyboardInterrupt
  monkeypatch.setattr(jaxrl.sweeps, "make_plan", ctrl_c)
  assert main(["train", "--algo", "q_learning", "--env", "tabular/frozen_lake"]) == 130
  err = capsys.readouterr().err.strip()
  assert err.startswith("jaxrl train: interrupted before the run started"), err
  assert os.listdir("runs") == []
