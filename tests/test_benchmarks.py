"""The benchmark runner (`python -m benchmarks`): failures reported, not raised."""

import json
import os

import pytest

import benchmarks.__main__ as runner


def test_a_suite_that_fails_is_reported_with_its_stderr(tmp_path):
  res = runner.run_suite("no_such_suite", quick=True, out=str(tmp_path))
  assert res["failed"] and res["returncode"] != 0
  assert "No module named benchmarks.no_such_suite" in res["stderr_tail"]


def test_a_suite_that_writes_no_json_counts_as_failed(tmp_path):
  # benchmarks.common runs and exits 0 but writes no common.json.
  res = runner.run_suite("common", quick=True, out=str(tmp_path))
  assert res["failed"] and res["returncode"] == 0


def test_unknown_suite_names_are_rejected(capsys):
  with pytest.raises(SystemExit):
    runner.parse(["--only", "dp,nope"])
  assert "unknown suite(s) ['nope']" in capsys.readouterr().err


def test_report_only_rebuilds_the_report_with_failed_suites(tmp_path):
  with open(tmp_path / "dp.json", "w") as f:
    json.dump({"suite": "dp", "failed": True, "returncode": 3, "wall_s": 1.0,
               "stderr_tail": "Traceback: something broke"}, f)
  assert runner.main(["--report-only", "--only", "dp,envs", "--out", str(tmp_path)]) == 0
  text = open(tmp_path / "report.md").read()
  assert "**FAILED** (exit 3)" in text and "something broke" in text
  assert "Rebuilt with `--report-only`" in text and "## envs" not in text
  assert os.path.exists(tmp_path / "results.json")
  assert runner.main(["--report-only", "--out", str(tmp_path / "empty")]) == 2
