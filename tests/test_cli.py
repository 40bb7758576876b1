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


def _table(out: str) -> list:
  """The lines of the table `jaxrl solve` printed (its headline and the PNG's path
  before and after it)."""
  lines = out.splitlines()
  assert lines[-1].startswith("wrote ")
  return lines[1:-1]


def test_finite_horizon_on_a_grid_prints_maps_within_100_columns(tmp_path, capsys,
                                                                 monkeypatch):
  # it printed one 250-character row per stage; a wide terminal still gets <= 100
  monkeypatch.setenv("COLUMNS", "250")
  assert main(["solve", "--env", "gridworld", "--method", "fh", "--out",
               str(tmp_path)]) == 0
  lines = _table(capsys.readouterr().out)
  assert max(len(l) for l in lines) <= 100
  # Sutton & Barto's 3.5 grid (5x5), N = 3: per stage, the map of V_k beside mu_k's
  starts = [next(i for i, l in enumerate(lines) if l.startswith(f"V_{k}(x)"))
            for k in range(3)]
  assert [lines[i].split() for i in starts] == [[f"V_{k}(x)", f"mu_{k}(x)"]
                                                for k in range(3)]
  last = [l.split() for l in lines[starts[2] + 1:starts[2] + 6]]
  assert all(len(row) == 10 for row in last)           # 5 values, 5 arrows a row
  # one step left (k = 2, no terminal value): V_2(x) = max_u R(x, u): A (0,1) pays
  # +10 and B (0,3) +5 for every action (the lowest index, up, is shown), a move
  # that bumps the edge -1 (so (0,0) goes right, (0,4) down), any other 0
  assert [float(v) for v in last[0][:5]] == [0.0, 10.0, 0.0, 5.0, 0.0]
  assert last[0][5:] == ["→", "↑", "→", "↑", "↓"]
  assert os.path.exists(tmp_path / "gridworld_fh.png")


def test_a_long_horizon_table_wraps_states_and_shows_first_and_last_stages(
    tmp_path, capsys, monkeypatch):
  monkeypatch.setenv("COLUMNS", "60")
  assert main(["solve", "--env", "chain", "--method", "fh", "--horizon", "50",
               "--out", str(tmp_path)]) == 0
  lines = _table(capsys.readouterr().out)
  assert max(len(l) for l in lines) <= 60
  assert "V_k(x) and mu_k(x), k = 0..49 (k = 7..48 not shown)" in lines
  heads = [l for l in lines if l.startswith("k  |")]
  assert [h.split()[2:] for h in heads] == [["0", "1", "2", "3", "4"], ["5"]]
  stages = [l.split("|")[0].strip() for l in lines if l[:1].isdigit()]
  assert stages == 2 * ["0", "1", "2", "3", "4", "5", "6", "49"]
  assert os.path.exists(tmp_path / "chain_fh.png")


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
    # counts past int32 (a traceback ending in JAX's OverflowError), named as flags
    (["solve", "--env", "chain", "--method", "vi", "--max-iters", "3000000000"],
     "--max-iters=3000000000 does not fit the int32 loop counter"),
    (["solve", "--horizon", "2147483648"], "--horizon=2147483648 does not fit the int32"),
    (["solve", "--horizon", "0"], "--horizon must be >= 1, got 0"),
    (["solve", "--tol", "0"], "--tol must be a finite number > 0"),
])
def test_bad_input_is_one_line_and_nonzero(argv, message, tmp_path, capsys):
  assert main(argv + ["--out", str(tmp_path)]) == 2
  err = capsys.readouterr().err.strip()
  assert message in err and "\n" not in err and "Traceback" not in err
