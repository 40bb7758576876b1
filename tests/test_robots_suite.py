"""The robots race's rules (benchmarks/race.py) and bookkeeping (benchmarks/robots.py,
robots_report.py), and PPO's per-env Brax defaults. The trainers are replaced by
fakes where a test checks bookkeeping: a real rung takes many minutes."""

import json
import os

import numpy as np
import pytest

import envs

from benchmarks import common, race, race_profile, robots, robots_report, robots_trainers
from jaxrl import algorithms
from jaxrl.deep import ppo, sac

EXAMPLE = os.path.join(os.path.dirname(__file__), "..", "benchmarks", "results",
                       "example", "robots-race")


# ------------------------------------------------------------------ the crossing rule
def _curve(rets, step=10):
  return {"step": [step * (i + 1) for i in range(len(rets))], "eval_return": list(rets),
          "seconds": [1.0 + i for i in range(len(rets))]}


def test_a_one_point_spike_does_not_cross_and_two_in_a_row_do():
  # the spike at point 2 (12 >= 10) falls back to 3: no crossing there; points 4
  # and 5 hold 10 and 11: the crossing is the first of them (step 40, 4 s).
  c = _curve([0.0, 12.0, 3.0, 10.0, 11.0])
  assert race.sustained_crossing(c, 10.0) == (40, 4.0)
  assert race.sustained_crossing(_curve([0.0, 12.0, 3.0]), 10.0) == (None, None)
  # a last point alone has no second evaluation to hold it
  assert race.sustained_crossing(_curve([0.0, 3.0, 12.0]), 10.0) == (None, None)
  assert race.sustained_crossing(_curve([10.0, 10.0]), 10.0) == (10, 1.0)  # at counts
  assert race.sustained_crossing(_curve([]), 10.0) == (None, None)


def test_a_threshold_not_above_doing_nothing_is_an_error():
  race.check_threshold("hopper", 1500.0, 1012.0)
  for base in (1500.0, 1600.0):
    with pytest.raises(ValueError, match="not above its zero-action return"):
      race.check_threshold("hopper", 1500.0, base)


def test_the_thresholds_are_the_issues_and_every_rung_has_one():
  assert race.THRESHOLDS["ppo"] == {
      "inverted_pendulum": 950.0, "inverted_double_pendulum": 9000.0,
      "reacher": -60.0, "hopper": 1500.0, "halfcheetah": 2000.0, "ant": 2000.0}
  assert race.THRESHOLDS["sac"] == {"hopper": 1500.0, "halfcheetah": 2000.0}
  from envs import registry
  for algo, a in robots.ALGOS.items():
    assert set(a.rungs) == set(race.THRESHOLDS[algo]) == set(a.brax_sets)
    for env, rung in a.rungs.items():
      assert rung.backend in registry.brax_backends(env)
      assert rung.cap_s and rung.cap_s > 0


def test_spread_counts_a_seed_that_never_crossed_as_infinite():
  assert race.spread([3.0, 1.0, 2.0]) == {"median": 2.0, "min": 1.0, "max": 3.0}
  assert race.spread([3.0, None, 1.0]) == {"median": 3.0, "min": 1.0, "max": None}
  assert race.spread([None, None, 1.0])["median"] is None
  assert race.spread([]) == {"median": None, "min": None, "max": None}


# ------------------------------------------------------------------ seeds
def test_reporting_seeds_are_disjoint_from_every_tuning_run(tmp_path):
  race.check_seed_split()     # the repository's tuning files against 1000-1002
  used = race.tuning_seeds()
  assert len(used) >= 30 and all(s and max(s) < race.TUNING_SEED_LIMIT
                                 for s in used.values())
  assert race.file_seeds(os.path.join(race.TUNING_DIR, "sac_brax_hopper_9.toml")) == {
      0, 1, 2}
  (tmp_path / "listed.toml").write_text('algo = "ppo"\nseeds = [4, 1000]\n')
  assert race.file_seeds(str(tmp_path / "listed.toml")) == {4, 1000}
  with pytest.raises(ValueError, match="ran reporting seeds \\[1000\\]"):
    race.check_seed_split(tuning=race.tuning_seeds(str(tmp_path)))
  with pytest.raises(ValueError, match="stay below the reporting range"):
    race.check_seed_split(report=(2000,), tuning={"x.toml": {1500}})
  with pytest.raises(ValueError, match="must be >= 1000"):
    race.check_seed_split(report=(0, 1, 2), tuning={})


# ------------------------------------------------------------------ machine record
def test_the_machine_record_says_where_when_and_at_which_commit():
  m = common.machine()
  assert m["cpu"] and m["cores"] >= 1
  assert m["load_avg"] is None or len(m["load_avg"]) == 3
  assert m["versions"]["jax"].startswith("0.") and m["versions"]["brax"]
  assert m["date"][:4].isdigit()
  git = common.git_commit()
  if git["commit"] is not None:    # a checkout (CI clones one)
    assert len(git["commit"]) == 40 and isinstance(git["dirty"], bool)
  assert m["commit"] == git["commit"]


# ------------------------------------------------------------------ same settings
def _ppo_settings(env="hopper", backend="positional"):
  return robots.jaxrl_settings(env, backend, {}, "ppo")


def test_brax_ppo_gets_jaxrls_settings_field_by_field():
  s = _ppo_settings()
  kw, unmapped = race.brax_ppo_kwargs(s)
  assert kw["num_envs"] == s["num_envs"] and kw["unroll_length"] == s["num_steps"]
  assert kw["batch_size"] * kw["num_minibatches"] == s["num_envs"]
  assert kw["num_minibatches"] == s["num_minibatches"]
  assert kw["num_updates_per_batch"] == s["update_epochs"]
  for brax_name, ours in (("learning_rate", "lr"), ("discounting", "gamma"),
                          ("gae_lambda", "gae_lambda"), ("clipping_epsilon", "clip_eps"),
                          ("entropy_cost", "ent_coef"), ("max_grad_norm", "max_grad_norm"),
                          ("vf_loss_coefficient", "vf_coef"),
                          ("normalize_observations", "normalize_obs"),
                          ("normalize_advantage", "normalize_advantages")):
    assert kw[brax_name] == s[ours], brax_name
  # bootstrap_on_timeout reads an info["time_out"] that only inverted_pendulum
  # sets (to its termination): off, Brax's GAE masks time-limit truncation itself
  assert kw["bootstrap_on_timeout"] is False and kw["reward_scaling"] == 1.0
  assert any("truncation" in u for u in unmapped)
  assert kw["num_timesteps"] == s["total_steps"]
  assert kw["num_evals"] == s["num_evals"] + 1        # Brax's step-0 point
  # hopper's defaults anneal the lr and normalise rewards: both listed
  assert any("lr annealing" in u for u in unmapped)
  assert any("reward normalisation" in u for u in unmapped)
  # the networks Brax builds are jaxrl's: widths, activation, a Gaussian with a
  # state-independent std starting at exp(log_std_init)
  nets = kw["network_factory"](11, 3)
  import jax
  p = nets.policy_network.init(jax.random.PRNGKey(0))
  widths = [v["kernel"].shape[1] for _, v in sorted(p["params"]["MLP_0"].items())]
  assert widths == list(s["hidden"]) and p["params"]["Dense_0"]["kernel"].shape == (
      s["hidden"][-1], 3)                        # the mean layer
  assert "std_logparam" in str(jax.tree_util.tree_structure(p))
  v = nets.value_network.init(jax.random.PRNGKey(0))
  assert [x["kernel"].shape[1] for k, x in sorted(v["params"].items())] == list(
      s["value_hidden"] or s["hidden"]) + [1]
  big = race.brax_ppo_kwargs({**s, "value_hidden": (8, 8, 8)})[0]["network_factory"](11, 3)
  assert len(big.value_network.init(jax.random.PRNGKey(0))["params"]) == 4
  assert type(nets.parametric_action_distribution).__name__ == "NormalDistribution"
  # a quarter: the first points at the whole run's spacing
  q, _ = race.brax_ppo_kwargs(s, 0.25)
  steps, k = race.share_of(s["total_steps"], s["num_evals"], 0.25)
  assert (q["num_timesteps"], q["num_evals"]) == (steps, k + 1)
  assert steps / k == s["total_steps"] / s["num_evals"]
  with pytest.raises(ValueError, match="must divide num_envs"):
    race.brax_ppo_kwargs({**s, "num_envs": 6, "num_minibatches": 4})


def test_both_trainers_count_actions_where_brax_repeats_them():
  # Brax counts env steps in physics steps (actions x action_repeat; its
  # env_step_per_training_step): the same settings give it the same actions, a
  # Brax set maps to its actions, and Brax's curve is read in actions.
  s = {**_ppo_settings(), "env_kwargs": {"action_repeat": 4}}
  kw, _ = race.brax_ppo_kwargs(s)
  assert kw["action_repeat"] == 4 and kw["num_timesteps"] == 4 * s["total_steps"]
  hyper = robots.BRAX_PPO["reacher"][1]
  mine, _ = race.jaxrl_ppo_settings(hyper)
  batch = hyper["unroll_length"] * hyper["batch_size"] * hyper["num_minibatches"]
  assert mine["env_kwargs"] == {"action_repeat": 4}
  assert hyper["num_timesteps"] / 4 <= mine["total_steps"] < hyper["num_timesteps"] / 4 + \
      batch * mine["num_evals"]
  sac = {**robots.jaxrl_settings("halfcheetah", "spring", {}, "sac"),
         "env_kwargs": {"action_repeat": 2}}
  assert race.brax_sac_kwargs(sac)[0]["num_timesteps"] == 2 * sac["total_steps"]
  class Clock:          # what _BraxRun reads of its evaluator
    seconds = 0.0
  run = robots_trainers._BraxRun(Clock(), None, repeat=4)
  run.progress(4096, {"eval/episode_reward": 1.0})
  assert run.curve["step"] == [1024]


def test_jaxrl_gets_brax_ppos_published_set_as_a_valid_config():
  hyper = robots.BRAX_PPO["inverted_pendulum"][1]
  s, unmapped = race.jaxrl_ppo_settings(hyper)
  # 1,024 x 32 trajectories of 5 steps per update from 2,048 envs: 80 steps each
  assert (s["num_envs"], s["num_steps"]) == (2048, 80)
  assert s["num_envs"] * s["num_steps"] == 1024 * 32 * 5
  assert (s["num_minibatches"], s["update_epochs"]) == (32, 4)
  assert (s["lr"], s["gamma"], s["ent_coef"], s["clip_eps"]) == (3e-4, 0.97, 1e-2, 0.3)
  assert s["anneal_lr"] is False and s["normalize_reward"] is False
  assert any("reward_scaling 10" in u for u in unmapped)
  # every curve point is whole updates, as Brax's epochs are
  assert s["total_steps"] % (s["num_envs"] * s["num_steps"] * s["num_evals"]) == 0
  used = robots.jaxrl_settings("inverted_pendulum", "generalized", s, own_defaults=False)
  spec = algorithms.ALGORITHMS["ppo"]
  config, hp = algorithms.split_settings(
      spec, {k: v for k, v in used.items() if k != "env_kwargs"})
  _, e, params = algorithms.resolve_env("brax/inverted_pendulum", used["env_kwargs"])
  spec.validate(config, hp, e, params)
  assert hp.log_std_init == ppo.HParams().log_std_init  # class default, not hopper's
  with pytest.raises(ValueError, match="not a multiple of num_envs"):
    race.jaxrl_ppo_settings({**hyper, "num_envs": 3000})


def test_sac_settings_map_both_ways():
  s = robots.jaxrl_settings("hopper", "positional", {}, "sac")
  kw, unmapped = race.brax_sac_kwargs(s)
  assert (kw["num_envs"], kw["batch_size"]) == (s["num_envs"], s["batch_size"])
  assert kw["grad_updates_per_step"] * s["train_every"] == s["updates_per_step"]
  assert (kw["learning_rate"], kw["discounting"], kw["tau"]) == (s["lr"], s["gamma"],
                                                                 s["tau"])
  assert kw["reward_scaling"] == s["reward_scale"]
  assert kw["min_replay_size"] == s["learning_starts"]
  assert kw["normalize_observations"] == s["normalize_obs"]
  assert any("target entropy" in u for u in unmapped)
  assert s["n_step"] == 5 and any(u.startswith("n_step 5") for u in unmapped)
  assert not any("n_step" in u for u in race.brax_sac_kwargs({**s, "n_step": 1})[1])
  with pytest.raises(ValueError, match="fraction of a gradient step"):
    race.brax_sac_kwargs({**s, "updates_per_step": 3, "train_every": 2})
  h = robots.BRAX_SAC["hopper"][1]
  back, _ = race.jaxrl_sac_settings(h)
  assert (back["num_envs"], back["batch_size"], back["updates_per_step"]) == (128, 512, 64)
  assert (back["lr"], back["gamma"], back["reward_scale"]) == (6e-4, 0.997, 30)
  assert back["learning_starts"] == 8192 and back["target_entropy_per_dim"] == -0.5
  sac_fields = set(sac.Config.__dataclass_fields__) | set(sac.HParams.__dataclass_fields__)
  assert set(back) - {"env_kwargs"} <= sac_fields
  ppo_fields = set(ppo.Config.__dataclass_fields__) | set(ppo.HParams.__dataclass_fields__)
  p, _ = race.jaxrl_ppo_settings(robots.BRAX_PPO["hopper"][1])
  assert set(p) - {"env_kwargs"} <= ppo_fields


# ------------------------------------------------------------------ one rung, faked
def _fake(calls, returns):
  def run(who):
    def fn(seed, evaluators):
      calls.append((who, seed))
      rets = returns[who]
      c = _curve(rets)
      return {"trainer": who, "seed": seed, "curve": c, "steps_per_s":
              robots_trainers.steady_rate(c), "train_s": c["seconds"][-1], "eval_s": 0.5,
              "total_s": 9.0, "stopped": None, "settings": {}, "warnings": []}
    return fn
  return run


@pytest.fixture
def fake_rung(monkeypatch):
  calls, baseline = [], {"zero_action_return": 7.0}
  returns = {"jaxrl": [0.0, 12.0, 13.0], "brax": [0.0, 11.0, 3.0, 11.0, 12.0],
             "brax_same": [0.0, 5.0, 6.0], "jaxrl_brax_set": [0.0, 8.0, 12.0]}
  run = _fake(calls, returns)

  def jobs(env, rung, algo, own, hyper, columns, cap_s):
    keys = {"a": ("brax", "jaxrl"), "b": ("brax_same",), "c": ("jaxrl_brax_set",)}
    return ({k: run(k) for c in columns for k in keys[c]},
            {"b": ["lr annealing"], "c": ["networks"]})
  monkeypatch.setattr(robots, "_jobs", jobs)
  monkeypatch.setattr(robots, "zero_action_return", lambda env, backend, **kw: {
      **baseline, "episodes": 16, "seconds": 0.0})
  monkeypatch.setattr(robots_report, "plot_rung", lambda rec, path: path)
  monkeypatch.setitem(race.THRESHOLDS["ppo"], "hopper", 10.0)
  return calls, returns, baseline


def test_a_rung_interleaves_every_column_seed_by_seed_and_records_the_rules(
    tmp_path, fake_rung):
  calls, _, _ = fake_rung
  rec = robots.run_rung("hopper", robots.RUNGS["hopper"], str(tmp_path), "",
                        seeds=(1000, 1001, 1002))
  order = ["brax", "jaxrl", "brax_same", "jaxrl_brax_set"]
  assert calls == ([(w, 1000) for w in order] + [(w, 1001) for w in order[::-1]]
                   + [(w, 1002) for w in order])
  s = rec["summary"]
  # jaxrl crosses at its 2nd point (2 s) on every seed; Brax's 2nd point is a spike
  # (11, then 3), so it crosses at its 4th (4 s)
  assert s["jaxrl"]["seconds"] == [2.0, 2.0, 2.0] and s["jaxrl"]["crossed"] == 3
  assert s["brax"]["seconds"] == [4.0, 4.0, 4.0]
  assert rec["column_a"] == {"ratio": 0.5, "ratio_below": None,
                             "every_jaxrl_seed_crossed": True, "target_met": True}
  b = rec["column_b"]
  assert [p["step"] for p in b["at_equal_steps"]] == [30, 30, 30]
  assert b["at_equal_steps"][0] == {"seed": 1000, "step": 30, "jaxrl": 13.0, "brax": 6.0}
  assert b["returns_overlap_or_better"] is True
  c = rec["column_c"]
  assert c["at_equal_steps"][0] == {"seed": 1000, "step": 30, "jaxrl": 12.0, "brax": 3.0}
  assert rec["rules"]["crossing"] == "two consecutive evaluations"
  assert rec["rules"]["eval_episodes"] == race.EVAL_EPISODES >= 16
  assert rec["seeds"] == [1000, 1001, 1002] and rec["machine"]["cores"] >= 1
  assert rec["unmapped"]["b"] == ["lr annealing"]
  with open(robots.rung_path(str(tmp_path), "hopper", "")) as f:
    on_disk = json.load(f)
  assert on_disk["complete"] is True and on_disk["column_a"]["target_met"] is True
  text = robots.report({"rungs": {"hopper": on_disk}})
  assert "2 (2-2; 3/3 crossed)" in text and "4 (4-4; 3/3 crossed)" in text
  assert "0.50x" in text and "lr annealing" in text and "| met |" in text


def test_a_profile_times_jaxrl_and_the_env_alone_over_equal_steps():
  env = "gymnax/Pendulum-v1"
  used = robots_trainers.jaxrl_settings(env, None, {
      "total_steps": 4096, "num_envs": 8, "num_steps": 16, "num_evals": 4}, "ppo")
  p = race_profile.profile(env, used, "ppo", reps=1)
  assert p["num_envs"] == 8 and p["chunk_steps"] == 4096 // 4
  # the env alone does a chunk's env steps and none of its policy or updates
  assert 0 < p["jaxrl_steps_per_s"] < p["env_only_steps_per_s"]
  assert p["env_share"] == pytest.approx(p["jaxrl_steps_per_s"] / p["env_only_steps_per_s"])
  assert p["machine"]["cores"] >= 1 and set(p["spread_s"]) == {"jaxrl", "env"}
  with pytest.raises(ValueError, match="reps"):
    race_profile.profile(env, used, "ppo", reps=0)


def test_a_profiled_rung_reports_the_env_share_and_the_ceiling_over_brax(
    tmp_path, fake_rung):
  rec = robots.run_rung("hopper", robots.RUNGS["hopper"], str(tmp_path), "",
                        seeds=(1000,), columns=("a", "b"))
  assert robots_report.ceiling(rec) is None         # no profile yet
  rec["column_b"]["speedup"] = 1.2
  rec["profile"] = {"num_envs": 4, "env_share": 0.6, "env_only_steps_per_s": 5000.0,
                    "jaxrl_steps_per_s": 3000.0, "machine": common.machine()}
  # hopper falls under random actions: the env alone resets far more than training
  assert robots_report.ceiling(rec) is None
  assert "no share or ceiling claimed" in race_profile.line(rec)
  assert "no share or ceiling is read from it" in robots_report.readme_block([rec])
  rec["env"] = "halfcheetah"                         # runs every episode to 1000 steps
  assert robots_report.ceiling(rec) == pytest.approx(2.0)
  row = robots_report._equal_row(rec, "b", "jaxrl", "brax_same")
  assert row["env alone steps/s (profiled)"] == "5,000"
  assert row[robots_report.SHARE] == "60%" and row["ceiling over Brax"] == "2.00x"
  assert "target is out of reach" not in race_profile.line(rec)
  rec["profile"]["env_share"] = 0.9                 # 1.2 / 0.9 = 1.33x < 1.5x
  assert "1.5x target is out of reach" in race_profile.line(rec)
  assert "the env alone steps at 5,000/s, 90% of jaxrl's training time" in (
      robots_report.readme_block([rec]))


def test_a_rung_fails_when_one_jaxrl_seed_never_crosses(tmp_path, fake_rung):
  _, returns, _ = fake_rung
  returns["jaxrl"] = [0.0, 12.0, 3.0]          # a spike, then back under
  rec = robots.run_rung("hopper", robots.RUNGS["hopper"], str(tmp_path), "",
                        seeds=(1000,), columns=("a",))
  assert set(rec["runs"]) == {"jaxrl", "brax"}
  assert rec["summary"]["jaxrl"]["crossed"] == 0
  assert rec["column_a"]["every_jaxrl_seed_crossed"] is False
  assert rec["column_a"]["target_met"] is False
  assert "**missed**" in robots.report({"rungs": {"hopper": rec}})


def test_a_threshold_doing_nothing_reaches_stops_the_rung_before_any_trainer(
    tmp_path, fake_rung):
  calls, _, baseline = fake_rung
  baseline["zero_action_return"] = 10.0        # == the threshold
  with pytest.raises(ValueError, match="not above its zero-action return"):
    robots.run_rung("hopper", robots.RUNGS["hopper"], str(tmp_path), "", seeds=(1000,))
  assert calls == [] and not os.listdir(tmp_path)


def test_brax_runs_are_evaluated_by_the_race_evaluator_on_a_training_clock():
  """_BraxEvaluator stands in for Brax's: it skips the untrained step-0 point,
  evaluates with the race's Evaluator, and its seconds leave the training clock."""
  class Ev:
    seconds = 0.0
    def build(self, act):
      return lambda p: act(p, None)
    def brax_act(self, make_policy):
      return lambda p, obs: make_policy(p)
    def __call__(self, fn, p):
      self.seconds += 100.0      # an evaluation that takes 100 s
      return float(fn(p))
  ev = Ev()
  run = robots_trainers._BraxRun(ev, cap_s=50.0)
  with robots_trainers._race_evaluator(run):
    from brax.training import acting
    stand_in = acting.Evaluator(None, eval_policy_fn=lambda p: p * 2.0,
                                num_eval_envs=128, episode_length=1000,
                                action_repeat=1, key=None)
    assert stand_in.run_evaluation(3.0, {})["eval/episode_reward"] != \
        stand_in.run_evaluation(3.0, {})["eval/episode_reward"]   # NaN at step 0
    m = stand_in.run_evaluation(3.0, {"training/sps": 1.0})
  from brax.training import acting
  assert acting.Evaluator is not robots_trainers._BraxEvaluator and "race" not in repr(
      acting.Evaluator)
  assert m["eval/episode_reward"] == 6.0 and m["training/sps"] == 1.0
  run.progress(0, {"eval/episode_reward": 1.0})      # step 0: not a curve point
  run.progress(5, m)
  assert run.curve["step"] == [5] and run.curve["eval_return"] == [6.0]
  assert run.curve["seconds"][0] < 5.0          # the 100 s evaluation is not counted
  run.t0 -= 160.0       # 160 s later, 100 of them evaluating: 60 training s, capped
  with pytest.raises(robots_trainers._Capped):
    run.progress(8, m)


def test_zero_action_return_is_the_return_of_doing_nothing():
  # inverted_pendulum with no torque falls over early: far below its threshold 950,
  # and at least one step's reward (1 per step upright).
  b = robots.zero_action_return("inverted_pendulum", "positional", episodes=2)
  assert b["episodes"] == 2 and np.isfinite(b["zero_action_return"])
  assert 1.0 <= b["zero_action_return"] < 200.0


# ------------------------------------------------------------------ README from files
def test_the_readme_race_block_is_generated_from_the_committed_rung_files():
  recs = robots_report.race_files([EXAMPLE])
  assert recs, "no rung file under the race rules in " + EXAMPLE
  with open(robots_report.README) as f:
    text = f.read()
  start = text.index(robots_report.BEGIN) + len(robots_report.BEGIN)
  block = text[start:text.index(robots_report.END)].strip()
  assert block == robots_report.readme_block(recs).strip()
  for rec in recs:
    assert rec["rules"]["fixed"] == race.RULES_FIXED
    assert rec["seeds"] == list(race.REPORT_SEEDS)
    assert rec["machine"]["cpu"] and rec["machine"]["commit"]
    assert rec["threshold"] == race.THRESHOLDS[rec["algo"]][rec["env"]]
    assert rec["threshold"] > rec["baseline"]["zero_action_return"]


def test_write_readme_replaces_only_its_block(tmp_path):
  path = tmp_path / "README.md"
  path.write_text(f"top\n{robots_report.BEGIN}\nold\n{robots_report.END}\nbottom\n")
  robots_report.write_readme([], str(path))
  assert path.read_text() == (f"top\n{robots_report.BEGIN}\n"
                              f"{robots_report.readme_block([])}\n"
                              f"{robots_report.END}\nbottom\n")
  path.write_text("no block")
  with pytest.raises(ValueError, match="must hold one"):
    robots_report.write_readme([], str(path))


# ------------------------------------------------------------------ eval_episodes 0
def test_eval_episodes_zero_trains_the_same_and_evaluates_nothing():
  import jax
  spec = algorithms.ALGORITHMS["ppo"]
  _, e, params = algorithms.resolve_env("gymnax/CartPole-v1", None)
  out = {}
  for n in (0, 2):
    config, hp = algorithms.split_settings(spec, {"total_steps": 2048, "num_evals": 2,
                                                  "eval_episodes": n})
    spec.validate(config, hp, e, params)
    state, m = spec.make_program(config, e, params).train(
        jax.random.PRNGKey(0), algorithms.as_leaves(hp))
    out[n] = (state, m)
  assert np.isnan(out[0][1]["eval_return"]).all()
  assert np.isfinite(out[2][1]["eval_return"]).all()
  # the evaluation's key is split either way: training is bit for bit the same
  for a, b in zip(jax.tree.leaves(out[0][0].params), jax.tree.leaves(out[2][0].params)):
    np.testing.assert_array_equal(a, b)
  with pytest.raises(ValueError, match="eval_episodes must be >= 0"):
    spec.validate(*algorithms.split_settings(spec, {"eval_episodes": -1}), e, params)


# ------------------------------------------------------------------ PPO defaults
def test_ppo_brax_defaults_are_per_env_over_the_family_set():
  from jaxrl.deep import tuned
  family = tuned._table("ppo")["family"]["brax/"]
  family = {k: v for k, v in family.items() if k not in ("source", "figure")}
  own = tuned._table("ppo")["env"]["brax/inverted_pendulum"]
  base = ppo.defaults("brax/inverted_pendulum")
  assert base["num_steps"] == own["num_steps"] == 8 and base["lr"] == family["lr"]
  assert ppo.defaults("brax/humanoid") == family   # no entry: the family set
  idp = ppo.defaults("brax/inverted_double_pendulum")
  assert (idp["lr"], idp["gamma"], idp["clip_eps"]) == (2e-3, 0.995, 0.05)
  assert idp["normalize_advantages"] is False
  assert idp["gae_lambda"] == family["gae_lambda"]  # inherited from the family set
  cheetah = ppo.defaults("brax/halfcheetah")
  assert cheetah["num_envs"] == 128 and cheetah["hidden"] == (64, 64)  # a tuple
  ant = ppo.defaults("brax/ant")          # the locomotion set
  assert ant["num_envs"] >= 2048 and ant["hidden"] == (256, 256) and ant["gamma"] == 0.97
  hopper = ppo.defaults("brax/hopper")   # the family set, then its own (no base)
  assert hopper["hidden"] == (64, 64) and hopper["num_steps"] == 32
  assert hopper["num_minibatches"] == 32 and hopper["num_envs"] == 128
  assert hopper["gamma"] == 0.99 != ant["gamma"]
  assert hopper["normalize_obs"] is family["normalize_obs"] is True   # inherited
  assert ppo.defaults("gymnax/CartPole-v1") == {}
  masked = ppo.defaults("gymnax/CartPole-v1-masked")   # its own entry over CartPole's
  assert masked["core"] == "gru" and masked["num_envs"] == 8
  assert ppo.defaults("brax/inverted_pendulum-masked") == base   # none: its env's
  assert ppo.env_defaults("brax/reacher") == {"action_repeat": 4}
  assert ppo.env_defaults("brax/hopper") == {}
  fields = set(ppo.Config.__dataclass_fields__) | set(ppo.HParams.__dataclass_fields__)
  for env in tuned._table("ppo")["env"]:
    assert set(ppo.defaults(env)) <= fields, env
    assert not env.startswith("brax/") or env[len("brax/"):] in robots.RUNGS, env
    assert tuned.provenance("ppo", env), env   # every set says where it came from
  ppo.defaults("brax/halfcheetah")["lr"] = 1.0      # a copy: the table is untouched
  assert ppo.defaults("brax/halfcheetah")["lr"] == 1e-3
  assert np.isfinite(cheetah["lr"])


def test_ppo_trains_reacher_with_action_repeat_unless_the_user_says_otherwise():
  from jaxrl.sweeps import plan as plan_mod
  spec = algorithms.ALGORITHMS["ppo"]
  assert algorithms.env_arguments(spec, "brax/reacher", None) == {"action_repeat": 4}
  assert algorithms.env_arguments(spec, "brax/reacher", {"action_repeat": 1}) == {
      "action_repeat": 1}
  assert algorithms.env_arguments(spec, "brax/hopper", {"backend": "positional"}) == {
      "backend": "positional"}
  assert algorithms.env_arguments(spec, "brax/hopper", None) is None
  assert algorithms.env_arguments(algorithms.ALGORITHMS["a2c"], "brax/reacher", None) is None
  pair = envs.make("gymnax/CartPole-v1")
  assert algorithms.env_arguments(spec, pair, None) is None
  with pytest.raises(TypeError, match="env_kwargs must be a dict"):
    algorithms.env_arguments(spec, "brax/reacher", [("action_repeat", 2)])
  from jaxrl.deep import tuned
  assert set(tuned._table("ppo")["env_make"]) <= set(tuned._table("ppo")["env"])
  p = plan_mod.make_plan("ppo", "brax/reacher", seeds=1, env_kwargs={"backend": "spring"})
  assert p.env_kwargs == {"action_repeat": 4, "backend": "spring"}
  assert envs.wrappers.episode_limit(p.env, p.env_params) == 250
  # the race's jaxrl settings for reacher carry the same action repeat
  assert robots.jaxrl_settings("reacher", "spring", {})["env_kwargs"] == {
      "action_repeat": 4, "backend": "spring"}


# ------------------------------------------------------------------ field scale
def test_the_field_goals_stand_unless_the_field_publishes_less(monkeypatch):
  assert race.field_goal("ant") == 6000.0            # Brax publishes 8274 at 500M
  assert race.field_goal("halfcheetah") == 6000.0    # 8710
  assert race.PUBLISHED["hopper"] == [] and race.field_goal("hopper") == 2500.0
  monkeypatch.setitem(race.PUBLISHED, "hopper", [(2100.0, "x", "y")])
  assert race.field_goal("hopper") == 2100.0
  text = robots_report.field_text()
  assert "8274" in text and "874f985" in text and "cleanrl pull request 313" in text
  for x, what, src in race.PUBLISHED["ant"]:
    assert what and src


def test_sac_critic_layer_norm_maps_to_brax():
  s = robots.jaxrl_settings("hopper", "positional", {"critic_layer_norm": True}, "sac")
  kw, _ = race.brax_sac_kwargs(s)
  assert kw["network_factory"].keywords["q_network_layer_norm"] is True
  assert race.brax_sac_kwargs({**s, "critic_layer_norm": False})[0][
      "network_factory"].keywords["q_network_layer_norm"] is False


def test_quick_mode_races_one_rung_one_seed_column_a_under_its_cap(tmp_path, monkeypatch):
  calls = []
  monkeypatch.setattr(robots, "run_rung", lambda env, rung, out, tag, algo, seeds,
                      columns, cap_s, smoke, user: calls.append(
                          (env, tag, seeds, columns, cap_s, smoke)))
  res = robots.run(quick=True, out=str(tmp_path))
  assert calls == [("inverted_pendulum", "_quick", (1000,), ("a",), robots.QUICK_CAP_S,
                    False)]
  assert res["ran"] == ["inverted_pendulum"] and res["rungs"] == {}
  calls.clear()
  robots.run(out=str(tmp_path), rungs=["hopper"], algo="sac")
  assert calls == [("hopper", "_sac", race.REPORT_SEEDS, robots.COLUMNS, None, False)]


def test_field_scale_summary_needs_every_jaxrl_seed_to_hold_the_goal_twice():
  from benchmarks import field
  goal = race.field_goal("hopper")
  assert goal == race.FIELD_GOALS["hopper"]      # nothing published below it
  assert race.field_goal("halfcheetah") == 6000.0 and race.field_goal("ant") == 6000.0
  held = _curve([goal - 1, goal, goal + 5])
  spike = _curve([goal + 9, goal - 300, goal - 100])
  rec = {"goal": goal, "runs": [
      {"trainer": "jaxrl", "seeds": [1000, 1001], "curves": [held, spike]},
      {"trainer": "brax", "seed": 1000, "curve": held}]}
  s = field.summary(rec)
  assert [x["steps_to_goal"] for x in s["jaxrl"]] == [20, None]
  assert s["jaxrl"][1]["short_of_goal"] == 100 and s["jaxrl"][1]["best"] == goal + 9
  assert not s["every_jaxrl_seed_reached"] and s["brax"][0]["steps_to_goal"] == 20
  rec["runs"][0]["curves"] = [held, held]
  assert field.summary(rec)["every_jaxrl_seed_reached"]
  with pytest.raises(SystemExit):
    field.main(["--robot", "hopper", "--minutes", "0"])
  with pytest.raises(SystemExit):
    field.main(["--robot", "walker"])


def test_field_scale_runs_in_two_parts_that_append_to_one_file(tmp_path, monkeypatch):
  # Part 1: Brax's first seed, then jaxrl's seeds; part 2 appends Brax's others to
  # that file, and refuses a missing file, other settings or a second append.
  from benchmarks import field
  order = []
  monkeypatch.setattr(robots_trainers, "Evaluator", lambda *a, **k: None)
  monkeypatch.setattr(robots_trainers, "brax_run", lambda robot, b, seed, *a: order.append(
      ("brax", seed)) or {"trainer": "brax", "seed": seed, "curve": _curve([1.0, 2.0])})
  monkeypatch.setattr(field, "jaxrl_field_run", lambda robot, used, seeds, *a: order.append(
      ("jaxrl", seeds)) or {"trainer": "jaxrl", "seeds": list(seeds),
                            "curves": [_curve([1.0, 2.0])] * len(seeds)})
  out = str(tmp_path)
  with pytest.raises(ValueError, match="does not exist"):
    field.run("hopper", out, 1.0, part="2")
  with pytest.raises(ValueError, match="part must be one of"):
    field.run("hopper", out, 1.0, part="3")
  field.run("hopper", out, 1.0, part="1")
  assert order == [("brax", 1000), ("jaxrl", (1000, 1001, 1002))]
  with pytest.raises(ValueError, match="minutes=1.0, this run 2.0"):
    field.run("hopper", out, 2.0, part="2")
  rec = field.run("hopper", out, 1.0, part="2")
  assert order[2:] == [("brax", 1001), ("brax", 1002)]
  with open(tmp_path / "field_hopper.json") as f:
    saved = json.load(f)
  assert [(r["trainer"], r.get("seed")) for r in saved["runs"]] == [
      ("brax", 1000), ("jaxrl", None), ("brax", 1001), ("brax", 1002)]
  assert [p["part"] for p in saved["parts"]] == ["1", "2"] == [p["part"] for p in rec["parts"]]
  assert all(p["machine"]["cores"] and p["date"] for p in saved["parts"])
  assert len(saved["summary"]["brax"]) == 3 and len(saved["summary"]["jaxrl"]) == 3
  with pytest.raises(ValueError, match="already holds"):
    field.run("hopper", out, 1.0, part="2")


def test_the_readme_field_block_is_generated_from_the_committed_field_files():
  folder = os.path.join(os.path.dirname(EXAMPLE), "field")
  recs = robots_report.field_files(folder)
  assert recs, "no field-scale file in " + folder
  with open(robots_report.README) as f:
    text = f.read()
  start = text.index(robots_report.FIELD_BEGIN) + len(robots_report.FIELD_BEGIN)
  assert text[start:text.index(robots_report.FIELD_END)].strip() == \
      robots_report.field_block(recs).strip()
  for rec in recs:
    assert rec["seeds"] == list(race.REPORT_SEEDS) and rec["goal"] == race.field_goal(rec["robot"])
    assert rec["machine"]["cpu"] and rec["commit"]
  assert robots_report.field_block([]).startswith("No field-scale run")
