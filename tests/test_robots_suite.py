"""The robots suite's bookkeeping (benchmarks/robots.py) and PPO's per-env Brax
defaults. The trainers themselves are replaced by fakes: a real rung takes minutes."""

import json

import numpy as np
import pytest

import envs

from benchmarks import robots
from jaxrl.deep import ppo


def _fake(who, calls, returns, grad_steps_per_s=None):
  def run(env, backend, seed, settings_or_hyper, cap_s=None, algo="ppo"):
    calls.append((who, seed, cap_s, dict(settings_or_hyper)))
    rets = returns[who]
    return {"trainer": who, "seed": seed, "stopped": None, "total_s": 1.0,
            "steps_per_s": 10.0, "settings": dict(settings_or_hyper), "warnings": [],
            "algo": algo, "grad_steps_per_s": grad_steps_per_s,
            "curve": {"step": [10 * (i + 1) for i in range(len(rets))],
                      "eval_return": list(rets),
                      "seconds": [1.0 + i for i in range(len(rets))]}}
  return run


@pytest.fixture(autouse=True)
def _fake_baseline(monkeypatch, request):
  """The zero-action baseline compiles a Brax env: faked, except where a test asks
  for the real one."""
  if "real_baseline" not in request.keywords:
    monkeypatch.setattr(robots, "zero_action_return",
                        lambda env, backend, episodes=8, seed=0: {
                            "zero_action_return": 7.0, "episodes": episodes,
                            "seconds": 0.0})


def test_rung_runs_brax_on_fewer_seeds_with_its_cap_and_evals(tmp_path, monkeypatch):
  calls = []
  returns = {"jaxrl": [0.0, 5.0, 12.0], "brax": [0.0, 3.0, 4.0, 11.0]}
  monkeypatch.setattr(robots, "jaxrl_run", _fake("jaxrl", calls, returns))
  monkeypatch.setattr(robots, "brax_run", _fake("brax", calls, returns))
  monkeypatch.setattr(robots, "plot_rung", lambda rec, path: path)
  monkeypatch.setitem(robots.BRAX_PPO, "hopper",
                      ("src", dict(num_timesteps=100, num_evals=20)))
  rung = robots.Rung("spring", 10.0, seeds=3, cap_s=42.0, brax_seeds=1, brax_evals=50)
  rec = robots.run_rung("hopper", rung, str(tmp_path), "")
  assert [(w, s) for w, s, _, _ in calls] == [("jaxrl", 0), ("brax", 0), ("jaxrl", 1),
                                             ("jaxrl", 2)]
  assert {c for _, _, c, _ in calls} == {42.0}
  brax_hyper = [h for w, _, _, h in calls if w == "brax"][0]
  assert brax_hyper == {"num_timesteps": 100, "num_evals": 50}
  assert "num_evals=50" in rec["brax_source"]
  s = rec["summary"]
  assert (s["jaxrl"]["runs"], s["jaxrl"]["reached"]) == (3, 3)
  assert s["jaxrl"]["seconds_to_threshold"] == 3.0
  assert s["brax"]["seconds_to_threshold"] == 4.0
  assert rec["ratio_jaxrl_over_brax"] == pytest.approx(0.75)
  with open(robots.rung_path(str(tmp_path), "hopper", "")) as f:
    assert json.load(f)["complete"] is True


def test_quick_cap_replaces_the_rungs_cap(tmp_path, monkeypatch):
  calls = []
  returns = {"jaxrl": [1.0], "brax": [1.0]}
  monkeypatch.setattr(robots, "jaxrl_run", _fake("jaxrl", calls, returns))
  monkeypatch.setattr(robots, "brax_run", _fake("brax", calls, returns))
  monkeypatch.setattr(robots, "plot_rung", lambda rec, path: path)
  rung = robots.Rung("spring", 10.0, seeds=1, cap_s=900.0)
  rec = robots.run_rung("inverted_pendulum", rung, str(tmp_path), "_quick", cap_s=5.0)
  assert {c for _, _, c, _ in calls} == {5.0}
  assert rec["summary"]["jaxrl"]["reached"] == 0
  assert rec["ratio_jaxrl_over_brax"] is None


def test_a_brax_run_that_never_reaches_the_threshold_bounds_the_ratio(tmp_path,
                                                                     monkeypatch):
  calls = []
  # jaxrl reaches 10 at its 3rd point (3 s); Brax ends at 4 s without reaching it.
  returns = {"jaxrl": [0.0, 5.0, 12.0], "brax": [0.0, 3.0, 4.0, 9.0]}
  monkeypatch.setattr(robots, "jaxrl_run", _fake("jaxrl", calls, returns))
  monkeypatch.setattr(robots, "brax_run", _fake("brax", calls, returns))
  monkeypatch.setattr(robots, "plot_rung", lambda rec, path: path)
  rung = robots.Rung("spring", 10.0, seeds=1, cap_s=42.0, brax_seeds=1)
  rec = robots.run_rung("hopper", rung, str(tmp_path), "")
  assert rec["ratio_jaxrl_over_brax"] is None
  assert rec["summary"]["brax"]["seconds_lower_bound"] == 4.0
  assert rec["ratio_jaxrl_over_brax_below"] == pytest.approx(0.75)
  row = robots._rung_row(rec)
  assert row["jaxrl / Brax"] == "< 0.75x (Brax not reached by 4 s)"
  # Neither reaches it: no bound.
  returns["jaxrl"] = [0.0, 1.0, 2.0]
  rec = robots.run_rung("hopper", rung, str(tmp_path), "")
  assert rec["ratio_jaxrl_over_brax_below"] is None
  assert robots._rung_row(rec)["jaxrl / Brax"] == "-"


def test_time_to_is_the_first_point_at_or_past_the_threshold():
  curve = {"step": [1, 2, 3, 4], "eval_return": [0.0, 9.0, 8.0, 10.0],
           "seconds": [0.5, 1.5, 2.5, 3.5]}
  assert robots.time_to(curve, 9.0) == (2, 1.5)
  assert robots.time_to(curve, 10.0) == (4, 3.5)
  assert robots.time_to(curve, 11.0) == (None, None)


def test_every_rung_is_a_known_env_with_a_brax_set_and_a_valid_backend():
  from envs import registry
  assert set(robots.RUNGS) == set(robots.BRAX_PPO)
  for env, rung in robots.RUNGS.items():
    assert rung.backend in registry.brax_backends(env)
    assert rung.brax_seeds is None or 1 <= rung.brax_seeds <= rung.seeds


def test_ppo_brax_defaults_are_per_env_over_the_family_set():
  base = ppo.defaults("brax/inverted_pendulum")
  assert base == {**ppo._BRAX, **ppo._BRAX_ENV["inverted_pendulum"]}
  assert base["num_steps"] == 8 and base["lr"] == ppo._BRAX["lr"]
  assert ppo.defaults("brax/humanoid") == ppo._BRAX   # no entry: the family set
  idp = ppo.defaults("brax/inverted_double_pendulum")
  assert idp["lr"] == 3e-3 and idp["normalize_advantages"] is False
  assert idp["gae_lambda"] == ppo._BRAX["gae_lambda"]  # inherited from the family set
  cheetah = ppo.defaults("brax/halfcheetah")
  assert cheetah["num_envs"] >= 2048
  assert ppo.defaults("gymnax/CartPole-v1") == {}
  # the per-env entries name only real Config / HParams fields
  fields = set(ppo.Config.__dataclass_fields__) | set(ppo.HParams.__dataclass_fields__)
  for env, over in ppo._BRAX_ENV.items():
    assert set(over) <= fields, env
    assert env in robots.RUNGS, env
  # a defaults dict is a copy: changing it does not change the next call's
  ppo.defaults("brax/halfcheetah")["lr"] = 1.0
  assert ppo.defaults("brax/halfcheetah")["lr"] == 3e-4
  assert np.isfinite(cheetah["lr"])


def test_ppo_trains_reacher_with_action_repeat_unless_the_user_says_otherwise():
  from jaxrl import algorithms
  from jaxrl.sweeps import plan as plan_mod
  spec = algorithms.ALGORITHMS["ppo"]
  assert algorithms.env_arguments(spec, "brax/reacher", None) == {"action_repeat": 4}
  assert algorithms.env_arguments(spec, "brax/reacher", {"action_repeat": 1}) == {
      "action_repeat": 1}
  assert algorithms.env_arguments(spec, "brax/hopper", {"backend": "positional"}) == {
      "backend": "positional"}
  assert algorithms.env_arguments(spec, "brax/hopper", None) is None
  # other algorithms have no such defaults; an (env, params) pair is taken as given
  assert algorithms.env_arguments(algorithms.ALGORITHMS["a2c"], "brax/reacher", None) is None
  pair = envs.make("gymnax/CartPole-v1")
  assert algorithms.env_arguments(spec, pair, None) is None
  with pytest.raises(TypeError, match="env_kwargs must be a dict"):
    algorithms.env_arguments(spec, "brax/reacher", [("action_repeat", 2)])
  assert set(ppo._BRAX_ENV_MAKE) <= set(ppo._BRAX_ENV)
  # what a sweep (and jaxrl.train, through the same helper) builds: 250 decisions
  # per 1,000-step episode, and the plan records the arguments it used
  p = plan_mod.make_plan("ppo", "brax/reacher", seeds=1, env_kwargs={"backend": "spring"})
  assert p.env_kwargs == {"action_repeat": 4, "backend": "spring"}
  assert envs.wrappers.episode_limit(p.env, p.env_params) == 250
  p1 = plan_mod.make_plan("ppo", "brax/reacher", seeds=1,
                          env_kwargs={"backend": "spring", "action_repeat": 1})
  assert envs.wrappers.episode_limit(p1.env, p1.env_params) == 1000


def test_alternative_brax_set_runs_per_brax_seed_and_the_faster_counts(tmp_path,
                                                                       monkeypatch):
  calls = []
  returns = {"jaxrl": [0.0, 12.0], "brax": [0.0, 3.0, 4.0, 11.0]}

  def brax(env, backend, seed, hyper, cap_s=None, algo="ppo"):
    # the alternative set (num_envs=256) reaches the threshold at its second point
    who = "brax_alt" if hyper.get("num_envs") == 256 else "brax"
    rets = [0.0, 11.0] if who == "brax_alt" else returns["brax"]
    return _fake(who, calls, {who: rets})(env, backend, seed, hyper, cap_s)
  monkeypatch.setattr(robots, "jaxrl_run", _fake("jaxrl", calls, returns))
  monkeypatch.setattr(robots, "brax_run", brax)
  monkeypatch.setattr(robots, "plot_rung", lambda rec, path: path)
  monkeypatch.setitem(robots.BRAX_PPO, "inverted_pendulum",
                      ("src", dict(num_timesteps=100, num_envs=2048)))
  rung = robots.Rung("spring", 10.0, seeds=2, brax_alt=("256 envs", {"num_envs": 256}))
  rec = robots.run_rung("inverted_pendulum", rung, str(tmp_path), "")
  assert [(w, s) for w, s, _, _ in calls] == [
      ("jaxrl", 0), ("brax", 0), ("brax_alt", 0),
      ("brax_alt", 1), ("brax", 1), ("jaxrl", 1)]
  s = rec["summary"]
  assert s["brax"]["seconds_to_threshold"] == 4.0
  assert s["brax_alt"]["seconds_to_threshold"] == 2.0
  assert rec["ratio_jaxrl_over_brax"] == pytest.approx(0.5)
  assert rec["ratio_jaxrl_over_fastest_brax"] == pytest.approx(1.0)
  row = robots._rung_row(rec)
  assert row["jaxrl / fastest Brax"] == "1.00x" and "256 envs" in row[
      "Brax alt set: s to thr (reached)"]
  assert "256 envs" in robots.report({"rungs": {"inverted_pendulum": rec}})


def test_sac_rungs_race_brax_sac_with_its_sets_and_report_gradient_rates(tmp_path,
                                                                          monkeypatch):
  from jaxrl.deep import sac
  from envs import registry
  assert set(robots.SAC_RUNGS) == set(robots.BRAX_SAC)
  assert {"hopper", "halfcheetah"} <= set(robots.SAC_RUNGS)   # the two
  for env, rung in robots.SAC_RUNGS.items():
    assert rung.backend in registry.brax_backends(env)
  # Brax's hopper set: 64 gradient steps per 128-env step
  assert robots.brax_update_to_data(robots.BRAX_SAC["hopper"][1]) == 0.5
  assert robots.brax_update_to_data(robots.BRAX_PPO["hopper"][1]) is None
  jaxrl_set = {**sac.Config().__dict__, **sac.defaults("brax/hopper")}
  assert robots.jaxrl_update_to_data(jaxrl_set) == pytest.approx(
      jaxrl_set["updates_per_step"] / (jaxrl_set["num_envs"] * jaxrl_set["train_every"]))
  assert robots.chosen_rungs(None, False, "sac") == list(robots.SAC_RUNGS)
  assert robots.chosen_rungs(None, True, "sac") == ["hopper"]
  with pytest.raises(ValueError, match="robots rung of sac"):
    robots.chosen_rungs(["reacher"], False, "sac")
  with pytest.raises(ValueError, match="robots algo"):
    robots.chosen_rungs(None, False, "a2c")

  calls = []
  returns = {"jaxrl": [0.0, 12.0], "brax": [0.0, 3.0, 11.0]}
  algos = []

  def trainer(who, rate):
    def run(env, backend, seed, settings_or_hyper, cap_s=None, algo="ppo"):
      algos.append(algo)
      return _fake(who, calls, returns, rate)(env, backend, seed, settings_or_hyper,
                                              cap_s, algo)
    return run
  monkeypatch.setattr(robots, "jaxrl_run", trainer("jaxrl", 400.0))
  monkeypatch.setattr(robots, "brax_run", trainer("brax", 100.0))
  monkeypatch.setattr(robots, "plot_rung", lambda rec, path: path)
  rung = robots.Rung("spring", 10.0, seeds=1)
  tag = robots._tag(False, False, "sac")
  rec = robots.run_rung("hopper", rung, str(tmp_path), tag, algo="sac")
  assert set(algos) == {"sac"}
  brax_hyper = [h for w, _, _, h in calls if w == "brax"][0]
  assert brax_hyper == robots.BRAX_SAC["hopper"][1]   # Brax SAC's set, not PPO's
  assert rec["algo"] == "sac" and "jaxrl.deep.sac" in rec["jaxrl_source"]
  assert rec["summary"]["jaxrl"]["grad_steps_per_s"] == 400.0
  assert rec["ratio_jaxrl_over_brax"] == pytest.approx(2.0 / 3.0)
  assert robots.rung_path(str(tmp_path), "hopper", tag).endswith("robots_sac_hopper.json")
  found = robots.gather(str(tmp_path), tag, "sac")
  assert list(found) == ["hopper"] and robots.gather(str(tmp_path), "", "ppo") == {}
  row = robots._rung_row(rec)
  assert row["Brax grad steps/s"] == 100.0 and row["Brax grad steps per env step"] == 0.5
  text = robots.report({"rungs": found})
  assert text.count("### SAC on Brax robots") == 1 and "Grad steps/s" in text


def test_the_report_flags_a_threshold_that_doing_nothing_reaches(tmp_path, monkeypatch):
  calls = []
  returns = {"jaxrl": [0.0, 12.0], "brax": [0.0, 11.0]}
  monkeypatch.setattr(robots, "jaxrl_run", _fake("jaxrl", calls, returns))
  monkeypatch.setattr(robots, "brax_run", _fake("brax", calls, returns))
  monkeypatch.setattr(robots, "plot_rung", lambda rec, path: path)
  rec = robots.run_rung("hopper", robots.Rung("spring", 10.0, seeds=1), str(tmp_path), "")
  assert rec["baseline"]["zero_action_return"] == 7.0   # the fixture's
  assert robots.threshold_warning(rec) is None           # 10 > 7
  assert robots._rung_row(rec)["zero-action return"] == "7"
  low = dict(rec, threshold=7.0)                          # at the baseline: flagged
  assert "zero-action policy (7)" in robots.threshold_warning(low)
  assert "**hopper: the threshold 7" in robots.report({"rungs": {"hopper": low}})
  assert "**hopper: the threshold" not in robots.report({"rungs": {"hopper": rec}})
  old = dict(rec, baseline=None)                          # written before baselines
  assert robots.threshold_warning(old) is None
  assert robots._rung_row(old)["zero-action return"] == "not measured"


def test_baselines_fill_only_the_rung_files_without_one(tmp_path, monkeypatch):
  measured = []
  monkeypatch.setattr(robots, "zero_action_return", lambda env, backend, **kw: (
      measured.append((env, backend)) or {"zero_action_return": 3.0, "episodes": 8,
                                          "seconds": 0.0}))
  base = {"backend": "positional", "threshold": 1.0, "runs": {}}
  robots.common.write_json(robots.rung_path(str(tmp_path), "hopper", ""),
                           {**base, "env": "hopper", "baseline": None})
  robots.common.write_json(robots.rung_path(str(tmp_path), "ant", ""),
                           {**base, "env": "ant", "baseline": {"zero_action_return": 5.0}})
  assert robots.add_baselines(str(tmp_path), "", "ppo") == ["hopper"]
  assert measured == [("hopper", "positional")]
  found = robots.gather(str(tmp_path), "", "ppo")
  assert found["hopper"]["baseline"]["zero_action_return"] == 3.0
  assert found["ant"]["baseline"]["zero_action_return"] == 5.0   # kept
  assert robots.add_baselines(str(tmp_path), "", "ppo") == []     # nothing left


@pytest.mark.real_baseline
def test_zero_action_return_is_the_return_of_doing_nothing():
  # inverted_pendulum with no torque falls over early: far below its threshold 950,
  # and at least one step's reward (1 per step upright).
  b = robots.zero_action_return("inverted_pendulum", "positional", episodes=2)
  assert b["episodes"] == 2 and np.isfinite(b["zero_action_return"])
  assert 1.0 <= b["zero_action_return"] < 200.0
