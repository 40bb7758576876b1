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


def test_learners_throughput_rows_count_every_seeds_steps(monkeypatch):
  from benchmarks import learners
  monkeypatch.setattr(learners, "THROUGHPUT", (
      ("q_learning", "tabular/chain", (1, 128), {"total_steps": 80_000},
       {"total_steps": 16_000}),))
  rows = learners.throughput(1, quick=True)
  assert [(r["algo"], r["seeds"]) for r in rows] == [("q_learning", 1),
                                                      ("q_learning", 128)]
  one, many = rows
  assert one["steps per seed"] >= 16_000
  assert 10_000 <= many["steps per seed"] <= 16_000 // 8 + 10_000   # cut 8x, floor 10k
  for r in rows:
    assert r["env steps/s"] == pytest.approx(
        r["steps per seed"] * r["seeds"] / r["run s (median)"], rel=1e-6)


def test_recurrent_cost_rows_put_the_core_beside_the_same_settings_without(monkeypatch):
  from benchmarks import learners, learners_report, memory
  # the suite's pair: the same settings but the core's (the feed-forward torso has
  # the GRU's width twice: torso + core)
  rnn, ff = memory.RNN, memory.FEED_FORWARD
  assert rnn["core"] == "gru" and ff.get("core", "none") == "none"
  assert {k: v for k, v in rnn.items() if k not in ("core", "core_size", "head_hidden",
                                                   "hidden")} == \
      {k: v for k, v in ff.items() if k != "hidden"}
  # the rows, on small programs (8 envs x 8 steps, 16-wide layers)
  small = dict(num_envs=8, num_steps=8, update_epochs=1, num_minibatches=1)
  monkeypatch.setattr(memory, "RNN", {**rnn, **small, "hidden": (16,), "core_size": 16,
                                      "head_hidden": (16,)})
  monkeypatch.setattr(memory, "FEED_FORWARD", {**ff, **small, "hidden": (16, 16)})
  monkeypatch.setattr(learners, "RECURRENT_COST", ("gymnax/CartPole-v1", 0, 256))
  seen = []
  real = learners._compiled
  monkeypatch.setattr(learners, "_compiled", lambda algo, env, seeds, st: (
      seen.append(st) or real(algo, env, seeds, st)))
  rows = learners.recurrent_cost(1, quick=True, seeds_list=(2,))
  assert [r["policy"] for r in rows] == ["feed-forward", "GRU"]
  assert seen[1]["core"] == "gru" and seen[0]["num_evals"] == 1 and \
      seen[0]["total_steps"] == seen[1]["total_steps"] == 256
  for r in rows:
    assert r["seeds"] == 2 and r["steps per seed"] >= 256
    assert r["env steps/s"] == pytest.approx(
        r["steps per seed"] * 2 / r["run s (median)"], rel=1e-6)
  assert rows[1]["x feed-forward"] == pytest.approx(
      rows[1]["env steps/s"] / rows[0]["env steps/s"])
  text = learners_report.recurrent_cost_report(rows, {"date": "2026-12-25T03:00:00",
                                                     "commit": "abcdef0123456"})
  assert "GRU" in text and "x feed-forward" in text and "abcdef0123" in text


def test_offpolicy_pendulum_rows_report_every_seed(monkeypatch):
  import jaxrl
  from benchmarks import learners, learners_report
  real = jaxrl.train
  tiny = dict(total_steps=1_200, learning_starts=200, hidden=[8], num_evals=3,
              eval_episodes=1, batch_size=16)
  monkeypatch.setattr(learners.jaxrl, "train", lambda algo, env, **kw: real(
      algo, env, **tiny, **kw))
  rows = learners.offpolicy_pendulum(2)
  assert [r["algo"] for r in rows] == ["sac", "td3"]
  for r in rows:
    assert r["seeds"] == 2 and r["total_steps"] == 1_200
    assert len(r["final evaluate(10) per seed"]) == 2
    assert len(r["first point >= -200 (steps)"]) == 2
    ok = sum(f >= -200 for f in r["final evaluate(10) per seed"])
    assert r["seeds >= -200 at the end"] == f"{ok}/2"
  table = learners_report.offpolicy_table(rows)
  assert "SAC and TD3 on gymnax/Pendulum-v1" in table and "| td3 | 2 |" in table


def test_learners_throughput_rows_race_the_same_day_purejaxrl_figures(monkeypatch,
                                                                       tmp_path):
  from benchmarks import learners, purejaxrl_figures
  ref = tmp_path / "dqn.json"
  ref.write_text(json.dumps({"compiled_program": {"seeds_1": {"env_steps_per_s": 1e3}}}))
  monkeypatch.setattr(purejaxrl_figures, "SAME_DAY_DQN", str(ref))
  monkeypatch.setattr(learners, "THROUGHPUT", (
      ("dqn", "gymnax/CartPole-v1", (1, 2), {},
       {"total_steps": 2_000, "learning_starts": 500, "buffer_size": 1_000,
        "hidden": [8]}),
      ("q_learning", "tabular/chain", (1,), {}, {"total_steps": 16_000})))
  one, two, tab = learners.throughput(1, quick=True)
  # The 1-seed DQN row is held against PureJaxRL's 1-seed figure; 2 seeds and
  # Q-learning have none.
  assert one["PureJaxRL same day steps/s"] == 1e3
  assert one["ratio"] == f"{one['env steps/s'] / 1e3:.2f}x"
  assert "ratio" not in two and "ratio" not in tab
  assert learners.same_day("compiled_program", 1, "q_learning") is None


def test_the_schedulers_race_report_checks_its_goals_on_both_clocks(tmp_path):
  from benchmarks import sweeps
  rows = []
  for rep, (g, p, h) in enumerate([(1000, 1000, 1000), (900, 1000, 950), (800, 700, 1000)]):
    rows += [{"method": "grid", "rep": rep, "best_return": g, "wall_s": 60.0,
              "run_s": 30.0, "env_steps": 1000},
             {"method": "pbt_half", "rep": rep, "best_return": p, "wall_s": 45.0,
              "run_s": 14.0, "env_steps": 500},
             {"method": "halving", "rep": rep, "best_return": h, "wall_s": 40.0,
              "run_s": 9.0, "env_steps": 300}]
  summary = sweeps.summarise_race(rows)
  assert [s["method"] for s in summary] == ["grid", "pbt_half", "halving"]
  assert summary[0]["median"] == 900 and summary[1]["run_s"] == 14.0
  part = {"suite": "sweeps-race", "race": "pendulum", "total_steps": 65536,
          "repetitions": 3, "rows": rows, "summary": summary, "wall_s": 600.0}
  text = "\n".join(sweeps.race_lines(part))
  assert "brax/inverted_pendulum" in text and "[0.0001, 0.001]" in text
  # median 1000 >= 900 at 14 <= 30/2 s of running, but 45 > 60/2 s of wall time
  assert "half the grid's run_s): PBT at half budget 1000 in 14.0 s" in text
  assert text.count("NOT met") == 1 and "grid's wall_s" in text
  assert "Halving used 70% fewer env steps" in text
  # no compile times recorded: no compile-floor line
  assert "Compile floor" not in text
  for r in rows:
    r["compile_s"] = {"grid": 29.0, "pbt_half": 31.0, "halving": 30.0}[r["method"]]
  floor = [s for s in sweeps.race_lines(part) if s.startswith("Compile floor")]
  # 31 s of compile >= 60/2 s; the grid's median best (900) is below pendulum's 1000
  assert floor == ["Compile floor: PBT's sweep compiles for 31.0 s (median) before its "
                   "first step; half the grid's wall time is 30.0 s: PBT at any budget "
                   "takes more than half of this grid's wall time."]
  at_max = [{**r, "best_return": 1000.0} if r["method"] == "grid" else r for r in rows]
  floor = [s for s in sweeps.race_lines({**part, "rows": at_max,
                                         "summary": sweeps.summarise_race(at_max)})
           if s.startswith("Compile floor")]
  assert "reaches the maximum return 1000" in floor[0] and "out of reach" in floor[0]
  fast = [{**r, "compile_s": 20.0} for r in at_max]
  floor = [s for s in sweeps.race_lines({**part, "rows": fast}) if s.startswith("Compile floor")]
  assert floor[0].endswith("compile alone does not rule the wall-time goal out here.")
  common_json = tmp_path / "race_pendulum_65536.json"
  common_json.write_text(__import__("json").dumps(part))
  (tmp_path / "race_other.json").write_text("{}")
  assert [p["race"] for p in sweeps.race_parts(str(tmp_path))] == ["pendulum"]
  with pytest.raises(SystemExit):
    sweeps.race_main(["--race", "pendulum", "--steps", "8", "--methods", "grid,asha"])


def test_the_ppo_gradient_floor_bounds_the_ratio_by_purejaxrls_update_time():
  from benchmarks import learners, learners_report
  f = learners.ppo_gradient_floor(1, (1,), updates=2)
  row = f["seeds_1"]
  assert f["minibatch_steps_per_update"] == 16 and f["minibatch_size"] == 128
  assert row["ms_per_update"] > 0 and row["rollout_ms_per_update"] > 0
  assert row["bare_rollout_ms_per_update"] > 0
  pjr = learners.same_day("repeated_call", 1)
  assert pjr is not None     # benchmarks/reference/purejaxrl_same_day.json is committed
  assert row["purejaxrl_ms_per_update"] == pytest.approx(1e3 * 512 / pjr["env_steps_per_s"])
  assert row["ratio_bound"] == pytest.approx(row["purejaxrl_ms_per_update"]
                                             / row["ms_per_update"])
  assert row["ratio_bound_with_rollout"] == pytest.approx(
      row["purejaxrl_ms_per_update"]
      / (row["ms_per_update"] + row["bare_rollout_ms_per_update"]))
  assert row["ratio_bound_with_rollout"] < row["ratio_bound"]
  assert "| 1 |" in learners_report.floor_report(f)


def test_the_dqn_gradient_floor_bounds_the_ratio_by_purejaxrls_rate():
  from benchmarks import learners, learners_report
  f = learners.dqn_gradient_floor(1, (1,), steps=2)
  row = f["seeds_1"]
  assert f["batch_size"] == 128 and f["num_envs"] == 10
  # one gradient step per vectorised step of 10 envs
  assert row["env_steps_per_s_if_nothing_else"] == pytest.approx(
      10 / (1e-6 * row["us_per_step"]))
  pjr = learners.same_day("repeated_call", 1, "dqn")
  assert pjr is not None     # benchmarks/reference/purejaxrl_dqn_same_day.json
  assert row["ratio_bound"] == pytest.approx(row["env_steps_per_s_if_nothing_else"]
                                             / pjr["env_steps_per_s"])
  assert "| 1 |" in learners_report.dqn_floor_report(f)


def test_the_dp_roofline_measures_one_core_and_says_why_when_it_cannot(monkeypatch):
  import shutil

  from benchmarks import dp, dp_report
  if dp.c_compiler():
    r = dp.roofline(40_000, 4)
    assert "skipped" not in r, r
    # one MDP's P and a chunk of 4, each rounded up to whole 64-float rows
    assert sorted(r["read_GBps_by_working_set"]) == [40_192, 160_000]
    assert r["read_GBps"] == max(r["read_GBps_by_working_set"].values()) > 0
    assert r["sweeps_per_s"] == pytest.approx(r["read_GBps"] * 1e9 / 40_000)
    g = {"baseline": {"sweeps_per_s": r["sweeps_per_s"] / 40},
         "jaxrl_dense": {"sweeps_per_s": r["sweeps_per_s"] / 2},
         "fixed_sweeps": {"sweeps_per_s": r["sweeps_per_s"] * 0.9},
         "roofline": json.loads(json.dumps(r))}   # as read back from dp.json
    line = [x for x in dp_report._garnet_notes(g) if x.startswith("Roofline")][0]
    assert "= 40.0x pymdptoolbox" in line and "runs at 50% of it" in line
    assert "loop at 90%" in line
  monkeypatch.setattr(shutil, "which", lambda name: None)
  r = dp.roofline(40_000, 4)
  assert r == {"skipped": "no C compiler (cc, gcc or clang) on PATH"}
  notes = dp_report._garnet_notes({"baseline": {"skipped": "x"}, "roofline": r})
  assert "Roofline of one core: skipped, no C compiler (cc, gcc or clang) on PATH." in notes


def test_the_interleaved_race_checks_its_arguments_and_reports_each_round(tmp_path):
  from benchmarks import interleaved
  for bad in (["--seeds", "0"], ["--rounds", "0"], ["--reps", "-1"]):
    with pytest.raises(SystemExit):
      interleaved.main(["snapshot", "--out", str(tmp_path / "x.json"), *bad])
  assert not (tmp_path / "x.json").exists()
  rounds = [{"purejaxrl": {"env_steps_per_s": 100.0},
             "jaxrl": {"train_env_steps_per_s": 150.0, "traces_repeated_calls": 0},
             "ratio": 1.5},
            {"purejaxrl": {"env_steps_per_s": 200.0},
             "jaxrl": {"train_env_steps_per_s": 100.0, "traces_repeated_calls": 0},
             "ratio": 0.5}]
  text = interleaved.report({"seeds": 16, "reps": 3, "rounds": rounds,
                             "command": "c", "machine": {}})
  assert "| 1 | 16 | 100 | 150 | 0 | 1.50x |" in text
  assert "| 2 | 16 | 200 | 100 | 0 | 0.50x |" in text
