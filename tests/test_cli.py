"""`jaxrl solve` end to end (in process, through the console-script entry point)."""

import os

import pytest

from jaxrl.cli import main


def test_default_solves_the_lecture_inventory(tmp_path, capsys):
  assert main(["solve", "--out", str(tmp_path)]) == 0
  out = capsys.readouterr().out
  assert "horizon N = 3" in out
  lines = [l for l in out.splitlines() if l.startswith("0  |")]
  assert [float(v) for v in lines[0].split("|")[1].split()] == [3.7, 2.7, 2.818]
  assert out.count("u=1       u=0       u=0") == 3  # mu_k = (1, 0, 0), k = 0, 1, 2
  png = tmp_path / "inventory_fh.png"
  assert png.exists() and png.read_bytes()[:4] == b"\x89PNG"


def test_frozen_lake_grid_of_arrows(tmp_path, capsys):
  assert main(["solve", "--env", "tabular/frozen_lake", "--method", "pi",
               "--gamma", "0.99", "--out", str(tmp_path)]) == 0
  out = capsys.readouterr().out
  assert "0.5420" in out
  assert "← H ← H" in out  # second row of the optimal policy, holes marked
  assert os.path.exists(tmp_path / "frozen_lake_pi.png")


def test_generator_parameters(tmp_path, capsys):
  assert main(["solve", "--env", "gridworld", "--layout", "3.5", "--param",
               "noise=0.0", "--out", str(tmp_path)]) == 0
  assert "24.4194" in capsys.readouterr().out
  assert main(["solve", "--env", "frozen_lake", "--map_name", "8x8", "--slippery",
               "false", "--method", "qvi", "--out", str(tmp_path)]) == 0


@pytest.mark.parametrize("argv, message", [
    (["solve", "--env", "frozen_lakes"], "did you mean 'frozen_lake'"),
    (["solve", "--env", "frozen_lake", "--map_nam", "8x8"], "did you mean 'map_name'"),
    (["solve", "--env", "inventory", "--method", "vi"], "gamma must lie in [0, 1)"),
    (["solve", "--gamma", "1.5"], "gamma must lie in [0, 1]"),
    (["solve", "--env", "chain", "--num_states"], "needs a value"),
])
def test_bad_input_is_one_line_and_nonzero(argv, message, tmp_path, capsys):
  assert main(argv + ["--out", str(tmp_path)]) == 2
  err = capsys.readouterr().err.strip()
  assert message in err and "\n" not in err and "Traceback" not in err
