"""benchmarks.memory_race: PureJaxRL ppo_rnn.py's settings mapped one to one, and
the verdicts read off both sides' rows."""

import importlib.util
import os

import pytest

from benchmarks import memory_race
from jaxrl import algorithms

_spec = importlib.util.spec_from_file_location(
    "run_purejaxrl", os.path.join(os.path.dirname(memory_race.__file__), "reference",
                                  "run_purejaxrl.py"))
run_purejaxrl = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(run_purejaxrl)


def test_ppo_rnn_settings_map_one_to_one():
  c, s = run_purejaxrl.RNN_CONFIG, memory_race.SETTINGS
  pairs = {"LR": "lr", "NUM_ENVS": "num_envs", "NUM_STEPS": "num_steps",
           "TOTAL_TIMESTEPS": "total_steps", "UPDATE_EPOCHS": "update_epochs",
           "NUM_MINIBATCHES": "num_minibatches", "GAMMA": "gamma",
           "GAE_LAMBDA": "gae_lambda", "CLIP_EPS": "clip_eps", "ENT_COEF": "ent_coef",
           "VF_COEF": "vf_coef", "MAX_GRAD_NORM": "max_grad_norm",
           "ANNEAL_LR": "anneal_lr"}
  assert set(c) - set(pairs) == {"ENV_NAME", "DEBUG"}
  for theirs, ours in pairs.items():
    assert s[ours] == c[theirs], theirs
  # ppo_rnn.py's network: Dense(128) relu -> GRU 128 -> Dense(128) relu heads, its
  # value loss clipped and advantages normalised per minibatch
  assert (s["hidden"], s["activation"], s["core"], s["core_size"], s["head_hidden"]) == \
      ((128,), "relu", "gru", 128, (128,))
  assert s["value_clipping"] and s["normalize_advantages"] and not s["normalize_obs"]
  spec = algorithms.ALGORITHMS["ppo"]
  _, env, params = algorithms.resolve_env("gymnax/CartPole-v1", None)
  config, hp = algorithms.split_settings(spec, {**spec.defaults("gymnax/CartPole-v1"), **s})
  spec.validate(config, hp, env, params)
  assert config.num_envs * config.num_steps == 512 and hp.lr == 2.5e-4


def _row(side, seed, sps, ret):
  return {"side": side, "seed": seed, "env_steps_per_s": sps, "evaluate": ret}


def test_summary_reads_both_targets_off_the_rows():
  rows = [_row("purejaxrl", 0, 100.0, 480.0), _row("jaxrl", 0, 130.0, 500.0),
          _row("purejaxrl", 1, 110.0, 500.0), _row("jaxrl", 1, 125.0, 500.0),
          _row("purejaxrl", 2, 90.0, 300.0), _row("jaxrl", 2, 120.0, 310.0)]
  s = memory_race.summary(rows)
  assert s["throughput_ratio"] == pytest.approx(125.0 / 100.0)
  assert s["throughput_met"] and s["returns_met"]
  rows[5] = _row("jaxrl", 2, 120.0, 290.0)        # one seed under PureJaxRL's
  assert not memory_race.summary(rows)["returns_met"]
  rows[1], rows[3] = _row("jaxrl", 0, 115.0, 500.0), _row("jaxrl", 1, 100.0, 500.0)
  # medians 115 / 100: under 1.2x
  assert not memory_race.summary(rows)["throughput_met"]


def test_fewer_than_three_seeds_is_refused(capsys):
  with pytest.raises(SystemExit):
    memory_race.main(["snapshot", "--site", "x", "--seeds", "2"])
  assert "--seeds must be at least 3" in capsys.readouterr().err


def test_the_memory_report_shows_the_race_file_when_its_folder_has_one(tmp_path):
  from benchmarks import memory
  row = {"task": "cartpole_masked", "recurrent": True, "total_steps": 1000,
         "finals": [480.0, 490.0], "steps_per_s": 100.0, "train_s": 1.0}
  res = {"rows": [row], "seeds": 2, "eval_episodes": 16, "race": memory._race(str(tmp_path))}
  assert res["race"] is None and "race: not run" in memory.report(res)
  rows = [_row("purejaxrl", s, 100.0, 500.0) for s in range(3)] + [
      _row("jaxrl", s, 150.0, 500.0) for s in range(3)]
  for r in rows:
    r.update(median_s=1.0, compile_s=1.0, final_train_return=1.0)
  race = {"rows": rows, "summary": memory_race.summary(rows), "seeds": 3, "reps": 2,
          "purejaxrl_commit": "31756b197773", "machine": {"date": "2026-12-24"}}
  import json
  (tmp_path / "memory_race.json").write_text(json.dumps(race))
  text = memory.report({**res, "race": memory._race(str(tmp_path))})
  assert "1.50x (target >= 1.2x: met)" in text and "2026-12-24" in text
