"""jaxrl.sweep: spaces, validation, equality with jaxrl.train, grouping, resume,
checkpoints, summary statistics and the run directory."""

import json
import os
import subprocess
import sys
import textwrap

import jax
import numpy as np
import pytest

import jaxrl
from jaxrl.runtime.checkpoint import Checkpoints
from jaxrl.sweeps import execute, expand, load_best, evaluate_run, make_plan, summary
from jaxrl.sweeps.metrics import read_lines
from _scripts import run_result, script_env

# Small, fast programs: tabular Q-learning compiles in about a second.
QL = dict(total_steps=4_000, num_envs=4, num_evals=5, eval_episodes=8, progress=False,
          compile_cache=None)
PPO = dict(total_steps=4_096, num_envs=4, num_steps=64, num_evals=4, eval_episodes=2,
           hidden=[16, 16], progress=False, compile_cache=None)


# ------------------------------------------------------------------ spaces
def test_grid_is_the_product_of_the_lists():
  got = expand({"alpha": [0.1, 0.5], "gamma": [0.9, 0.95, 0.99]})
  assert len(got) == 6
  assert got[0] == {"alpha": 0.1, "gamma": 0.9} and got[-1] == {"alpha": 0.5, "gamma": 0.99}


def test_random_search_is_reproducible_and_inside_its_bounds():
  space = {"lr": jaxrl.LogUniform(1e-4, 1e-2), "ent": jaxrl.Uniform(0.0, 0.1),
           "act": jaxrl.Choice(["tanh", "relu"]), "g": [0.9, 0.99]}
  a = expand(space, num_samples=5, seed=3)
  assert a == expand(space, num_samples=5, seed=3) != expand(space, num_samples=5, seed=4)
  assert len(a) == 10  # every grid point gets the same 5 draws
  assert [c["lr"] for c in a[:5]] == [c["lr"] for c in a[5:]]
  assert all(1e-4 <= c["lr"] <= 1e-2 and 0 <= c["ent"] <= 0.1 for c in a)
  assert {c["act"] for c in a} <= {"tanh", "relu"}


@pytest.mark.parametrize("space, kw, match", [
    ({"lr": []}, {}, "space.lr is an empty list"),
    ({"lr": 1e-3}, {}, "must be a list"),
    ({"lr": jaxrl.Uniform(0, 1)}, {}, "give num_samples"),
    ({"lr": [1e-3]}, {"num_samples": 3}, "no distribution to sample"),
])
def test_bad_spaces(space, kw, match):
  with pytest.raises((ValueError, TypeError), match=match):
    expand(space, **kw)


def test_bad_distributions():
  with pytest.raises(ValueError, match="low > 0"):
    jaxrl.LogUniform(0.0, 1.0)
  with pytest.raises(ValueError, match="low < high"):
    jaxrl.Uniform(1.0, 1.0)


# --------------------------------------------------------------- validation
@pytest.mark.parametrize("space, fixed, match", [
    ({"alpah": [0.1]}, {}, "unknown space 'alpah'.*did you mean 'alpha'"),
    ({}, {"num_env": 4}, "unknown setting 'num_env'"),
    ({"alpha": [0.1, -0.5]}, {}, r"config 1 \(alpha=-0.5\): alpha must"),
    ({"alpha": [0.1]}, {"alpha": 0.2}, "both in the space and as fixed"),
    ({"total_steps": [100, 200]}, {}, "total_steps cannot be swept"),
    ({}, {"num_envs": "4"}, "num_envs must be an integer"),
    ({}, {"gamma": "high"}, "gamma must be a number"),
])
def test_every_config_is_validated_before_anything_compiles(space, fixed, match):
  with pytest.raises((ValueError, TypeError), match=match):
    make_plan("q_learning", "tabular/frozen_lake", space, seeds=2, total_steps=1000,
              **fixed)


def test_seeds_must_be_distinct():
  with pytest.raises(ValueError, match="distinct"):
    make_plan("q_learning", "tabular/frozen_lake", {}, seeds=[1, 1])


# ----------------------------------------------------- one program, results
def test_sweep_equals_train_run_by_run(tmp_path):
  # Config i, seed s of a sweep is the run jaxrl.train gives for that seed and
  # those settings, bit for bit (same PRNGKey(s), same program).
  res = jaxrl.sweep("ppo", "gymnax/CartPole-v1", {"lr": [1e-3, 3e-3]}, seeds=2, **PPO)
  assert res.metrics["loss"].shape == (2, 2, 4)
  kw = {k: v for k, v in PPO.items() if k not in ("progress", "compile_cache")}
  for i, lr in enumerate([1e-3, 3e-3]):
    t = jaxrl.train("ppo", "gymnax/CartPole-v1", seed=0, num_seeds=2, lr=lr, **kw)
    np.testing.assert_array_equal(t.metrics["loss"], res.metrics["loss"][i])
    np.testing.assert_array_equal(t.metrics["eval_return"], res.metrics["eval_return"][i])
  assert res.best in (0, 1) and res.ranking[0]["config"] == res.best
  # The best config's final states are a TrainResult over its seeds.
  assert res.best_result.num_seeds == 2
  assert res.best_result.evaluate(2).shape == (2,)


def test_a_swept_static_field_splits_the_sweep_into_programs():
  res = jaxrl.sweep("ppo", "gymnax/CartPole-v1",
                    {"hidden": [[8], [16, 16]], "lr": [1e-3, 2e-3]}, seeds=1,
                    **{k: v for k, v in PPO.items() if k != "hidden"})
  assert len(res.plan.groups) == 2 and res.plan.static_swept == ["hidden"]
  assert [idx for _, idx in res.plan.groups] == [[0, 1], [2, 3]]
  assert np.isfinite(res.metrics["loss"]).all()
  assert len(res.batches) == 2


def test_divergent_runs_are_reported_and_the_rest_goes_on(tmp_path):
  with pytest.warns(jaxrl.DivergenceWarning, match="1 of 2 runs diverged"):
    res = jaxrl.sweep("ppo", "gymnax/CartPole-v1", {"lr": [1e-3, 1e30]}, seeds=1,
                      out=str(tmp_path / "run"), **PPO)
  rows = {r["config"]: r for r in res.ranking}
  assert rows[1]["diverged"] == 1 and rows[0]["diverged"] == 0
  assert res.best == 0
  lines = read_lines(str(tmp_path / "run"))
  assert len(lines) == 2 * 4  # every point of both runs was written
  assert any(l["config"] == 1 and l["diverged_at"] > 0 for l in lines)


# ------------------------------------------------------------- run directory
def test_run_directory_summary_plots_and_best_checkpoint(tmp_path):
  out = str(tmp_path / "run")
  res = jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.05, 0.5]}, seeds=3,
                    out=out, tensorboard=True, **QL)
  for f in ("config.json", "metrics.jsonl", "summary.json", "summary.md", "curves.png",
            "sensitivity.png"):
    assert os.path.exists(os.path.join(out, f)), f
  lines = read_lines(out)
  assert len(lines) == 2 * 3 * 5
  assert {(l["config"], l["seed"]) for l in lines} == {(c, s) for c in (0, 1) for s in (0, 1, 2)}
  s = json.load(open(os.path.join(out, "summary.json")))
  assert [r["config"] for r in s["ranking"]] == [r["config"] for r in res.ranking]
  finals = res.final_returns
  for r in s["ranking"]:
    np.testing.assert_allclose(r["mean"], finals[r["config"]].mean(), rtol=1e-6)
    assert r["mean_ci"][0] <= r["mean"] <= r["mean_ci"][1]
  md = open(os.path.join(out, "summary.md")).read()
  assert "| rank | config | alpha |" in md and "IQM" in md
  tb = os.listdir(os.path.join(out, "tensorboard"))
  assert sorted(tb) == sorted(f"config-{c}-seed-{s}" for c in (0, 1) for s in (0, 1, 2))
  # best/: the best config's Q tables, all seeds, as saved.
  loaded, best, _ = load_best(out)
  assert best == res.best
  np.testing.assert_array_equal(loaded.q, res.best_result.q)
  ev = evaluate_run(out, episodes=20)
  np.testing.assert_allclose(ev["returns"], res.best_result.evaluate(20))


def test_refuses_to_overwrite_or_resume_a_different_sweep(tmp_path):
  out = str(tmp_path / "run")
  jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.1]}, seeds=1, out=out, **QL)
  with pytest.raises(ValueError, match="already holds a run"):
    jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.1]}, seeds=1, out=out, **QL)
  with pytest.raises(ValueError, match="differs in .*configs"):
    jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.2]}, seeds=1, out=out,
                resume=True, **QL)
  with pytest.raises(ValueError, match="nothing to resume"):
    jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.2]}, seeds=1,
                out=str(tmp_path / "new"), resume=True, **QL)


# ------------------------------------------------------------------- resume
class _Stop(Exception):
  pass


def _interrupt_after(monkeypatch, n):
  """Checkpoints.save raises after its n-th save: the process 'dies' there."""
  saves = {"n": 0}
  orig = Checkpoints.save

  def save(self, step, state, meta):
    orig(self, step, state, meta)
    saves["n"] += 1
    if saves["n"] == n:
      raise _Stop()
  monkeypatch.setattr(Checkpoints, "save", save)


def _leaves(tree):
  return [np.asarray(x) for x in jax.tree.leaves(tree)]


def _count_calls(monkeypatch) -> list:
  """The learning-curve point each program call starts at, from now on."""
  jaxrl.runtime.compiled.clear()   # the next sweep builds its programs (and is counted)
  seen, build = [], execute.build

  def counting_build(*a, **k):
    exe = build(*a, **k)
    step = exe.step
    exe.step = lambda states, hps, c0, tag: (seen.append(int(c0)),
                                             step(states, hps, c0, tag))[1]
    return exe
  monkeypatch.setattr(execute, "build", counting_build)
  return seen


@pytest.mark.parametrize("algo, env, space, kw, stop, rerun", [
    ("ppo", "gymnax/CartPole-v1", {}, dict(PPO, seeds=1), 2, [2, 3]),   # a single run
    ("dqn", "gymnax/CartPole-v1", {"lr": [1e-3, 3e-3]},                  # a sweep with
     dict(total_steps=2_000, num_envs=4, learning_starts=200, buffer_size=500,  # a replay
          num_evals=4, eval_episodes=2, seeds=2, max_parallel=2, progress=False,  # buffer,
          compile_cache=None), 3, [3, 0, 1, 2, 3]),                      # two batches
])
def test_resume_is_bit_identical_to_an_uninterrupted_run(tmp_path, monkeypatch, algo, env,
                                                         space, kw, stop, rerun):
  full = jaxrl.sweep(algo, env, space, out=str(tmp_path / "full"), **kw)
  out = str(tmp_path / "cut")
  with monkeypatch.context() as m:
    _interrupt_after(m, stop)
    with pytest.raises(_Stop):
      jaxrl.sweep(algo, env, space, out=out, **kw)
  assert len(read_lines(out)) < len(read_lines(str(tmp_path / "full")))
  calls = _count_calls(monkeypatch)
  resumed = jaxrl.sweep(algo, env, space, out=out, resume=True, **kw)
  assert calls == rerun   # only the points past each batch's checkpoint ran again
  assert open(os.path.join(out, "metrics.jsonl")).read() == \
      open(str(tmp_path / "full" / "metrics.jsonl")).read()
  for a, b in zip(_leaves(full.best_result.state), _leaves(resumed.best_result.state)):
    np.testing.assert_array_equal(a, b)
  for k in full.metrics:
    np.testing.assert_array_equal(full.metrics[k], resumed.metrics[k])


KILLED_MID_WRITE = textwrap.dedent("""
    import os, sys
    import orbax.checkpoint._src.path.atomicity as atomicity
    import jaxrl
    from jaxrl.runtime.checkpoint import Checkpoints
    orig, saves = Checkpoints.save, [0]
    def save(self, step, state, meta):
      saves[0] += 1
      if saves[0] == 3:  # the third write dies after its data, before its commit
        async def die(*a, **k):
          os._exit(9)
        atomicity.AtomicRenameTemporaryPath.finalize = die
      orig(self, step, state, meta)
    Checkpoints.save = save
    jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.1, 0.3]}, seeds=2,
                out=sys.argv[1], total_steps=4000, num_envs=4, num_evals=5,
                eval_episodes=8, progress=False, compile_cache=None)
""")


def test_a_process_killed_mid_write_leaves_the_previous_checkpoint(tmp_path):
  out = str(tmp_path / "cut")
  proc = subprocess.run([sys.executable, "-c", KILLED_MID_WRITE, out], timeout=240,
                        capture_output=True, text=True)
  assert proc.returncode == 9, proc.stderr[-2000:]
  ckdir = os.path.join(out, "checkpoints", "group-0-batch-0")
  assert any(".orbax-checkpoint-tmp" in n for n in os.listdir(ckdir))  # the torn write
  assert Checkpoints(ckdir).latest() == 2
  kw = dict(QL, seeds=2)
  with pytest.MonkeyPatch.context() as m:
    calls = _count_calls(m)
    resumed = jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.1, 0.3]},
                          out=out, resume=True, **kw)
  assert calls == [2, 3, 4]
  full = jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.1, 0.3]},
                     out=str(tmp_path / "full"), **kw)
  assert open(os.path.join(out, "metrics.jsonl")).read() == \
      open(str(tmp_path / "full" / "metrics.jsonl")).read()
  np.testing.assert_array_equal(resumed.best_result.q, full.best_result.q)


# ----------------------------------------------------------------- devices
MULTI_DEVICE = textwrap.dedent("""
    import os, json, sys
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                               + " --xla_force_host_platform_device_count=4")
    import jax, numpy as np, jaxrl
    assert len(jax.devices()) == 4
    out = {}
    ql = dict(seeds=3, total_steps=4000, num_envs=4, num_evals=5, eval_episodes=8,
              progress=False, compile_cache=None)
    space = {"alpha": [0.05, 0.2, 0.5]}
    for name, kw in [("one", dict(devices=1)), ("four", dict(devices=4)),
                     ("chunked", dict(devices=4, max_parallel=4)),
                     ("callback", dict(devices=4, metrics_via="callback",
                                       checkpoint_every=5))]:
      r = jaxrl.sweep("q_learning", "tabular/frozen_lake", space, **ql, **kw)
      out[name] = {"td": r.metrics["td_error"].tolist(),
                   "ret": r.metrics["eval_return"].tolist(),
                   "batches": [len(b) for _, b, _ in r.batches],
                   "sizes": [s for _, _, s in r.batches], "devices": r.devices}
    for name, kw in [("halving_one", dict(devices=1)), ("halving_four", dict(devices=4)),
                     ("pbt_one", dict(devices=1)), ("pbt_four", dict(devices=4))]:
      sched = {"name": "halving", "eta": 2} if name.startswith("halving") else \
          {"name": "pbt", "ready_every": 2}
      r = jaxrl.sweep("q_learning", "tabular/frozen_lake", space, scheduler=sched,
                      **ql, **kw)
      out[name] = {"ret": r.metrics["eval_return"].tolist(),
                   "sizes": [s for _, _, s in r.batches], "best": r.best}
    ppo = dict(seeds=2, total_steps=4096, num_envs=4, num_steps=64, num_evals=4,
               eval_episodes=2, hidden=[16, 16], progress=False, compile_cache=None)
    # PPO: the deep learners' programs on the mesh (chunking: q_learning's above)
    for name, kw in [("ppo_one", dict(devices=1)), ("ppo_four", dict(devices=4))]:
      r = jaxrl.sweep("ppo", "gymnax/CartPole-v1", {"lr": [1e-3, 3e-3]}, **ppo, **kw)
      out[name] = {"loss": r.metrics["loss"].tolist()}
    print("RESULT" + json.dumps(out))
""")


def test_same_results_on_one_or_four_devices_chunked_or_not():
  res = run_result(MULTI_DEVICE, timeout=500)
  assert res["one"]["devices"] == 1 and res["four"]["devices"] == 4
  assert res["four"]["sizes"] == [12] and res["chunked"]["batches"] == [4, 4, 1]
  assert res["chunked"]["sizes"] == [4, 4, 4]  # the last batch padded to the mesh
  for name in ("four", "chunked", "callback"):
    np.testing.assert_allclose(res[name]["td"], res["one"]["td"], rtol=1e-5, atol=1e-7)
    np.testing.assert_array_equal(res[name]["ret"], res["one"]["ret"])
  # The schedulers: the same curves and best config on 4 devices (halving's blocks of
  # 3 runs, those left after its last rung, become 4: a multiple of the mesh).
  for sched in ("halving", "pbt"):
    one, four = res[f"{sched}_one"], res[f"{sched}_four"]
    np.testing.assert_array_equal(np.asarray(four["ret"], float),
                                  np.asarray(one["ret"], float))
    assert four["best"] == one["best"]
  assert set(res["halving_one"]["sizes"]) == {3} and set(res["halving_four"]["sizes"]) == {4}
  assert res["pbt_four"]["sizes"] == [12] and res["pbt_one"]["sizes"] == [9]
  # PPO on CartPole amplifies rounding differences between batch layouts within a
  # few hundred gradient steps; the first learning-curve point agrees to float
  # tolerance (1 vs 4 devices is even bit-identical here).
  one = np.asarray(res["ppo_one"]["loss"])
  np.testing.assert_allclose(np.asarray(res["ppo_four"]["loss"])[..., 0], one[..., 0],
                             rtol=1e-4)


# -------------------------------------------------------------- statistics
def test_aggregate_known_answers():
  # x = [0, 1, 2, 10]: mean 13/4, median (1 + 2)/2, IQM = mean of the middle two.
  got = summary.aggregate([0.0, 1.0, 2.0, 10.0])
  assert got["mean"] == pytest.approx(3.25) and got["median"] == pytest.approx(1.5)
  assert got["iqm"] == pytest.approx(1.5)
  for k in ("mean", "median", "iqm"):
    lo, hi = got[k + "_ci"]
    assert 0.0 <= lo <= got[k] <= hi <= 10.0 and lo < hi
  assert summary.aggregate([5.0])["mean_ci"] == [5.0, 5.0]
  assert summary.aggregate([None, float("nan"), 2.0])["n"] == 1


def test_ranking_by_iqm():
  rows = [{"config": 0, "iqm": 1.0}, {"config": 1, "iqm": None}, {"config": 2, "iqm": 3.0}]
  assert [r["config"] for r in summary.rank(rows)] == [2, 0, 1]


def test_a_sweep_that_does_not_fit_in_memory_is_run_in_batches(monkeypatch):
  # XLA's memory estimate of the per-chunk program against the budget: with a
  # budget below the estimate for 6 runs, the batch is halved until it fits.
  import jaxrl.sweeps.execute as execute
  jaxrl.runtime.compiled.clear()   # a kept program would skip the builds counted here
  real = execute.build
  seen = []

  def build(program, example, mesh, size, **kw):
    exe = real(program, example, mesh, size, **kw)
    seen.append((size, exe.memory_bytes))
    return exe
  monkeypatch.setattr(execute, "build", build)
  full = jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.1, 0.3]}, seeds=3,
                     **QL)
  per_run = seen[0][1] / 6
  monkeypatch.setattr(execute, "memory_budget", lambda devices: int(per_run * 2.5))
  seen.clear()
  jaxrl.runtime.compiled.clear()
  res = jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.1, 0.3]}, seeds=3,
                    **QL)
  sizes = [s for s, _ in seen]
  assert sizes[:2] == [6, 3] and len(res.batches) == 6 // sizes[-1]
  np.testing.assert_array_equal(res.metrics["eval_return"], full.metrics["eval_return"])


def test_resume_after_the_batch_was_halved(tmp_path, monkeypatch):
  # The batch size a sweep ran with (after halving) is kept in layout.json, so a
  # resumed run splits its runs the same way, whatever the memory then.
  import jaxrl.sweeps.execute as execute
  monkeypatch.setattr(execute, "memory_budget", lambda devices: 1)  # nothing fits
  # One device, whatever an earlier test in this process made of the CPU (the CLI's
  # --cpu-devices auto splits it in two, and halving stops at one run per device).
  kw = dict(QL, seeds=2, devices=1)
  full = jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.1, 0.3]},
                     out=str(tmp_path / "full"), **kw)
  assert [len(b) for _, b, _ in full.batches] == [1, 1, 1, 1]
  out = str(tmp_path / "cut")
  with monkeypatch.context() as m:
    _interrupt_after(m, 7)  # batch 0 done (5 saves), batch 1 stopped at point 2 of 5
    with pytest.raises(_Stop):
      jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.1, 0.3]}, out=out, **kw)
  monkeypatch.setattr(execute, "memory_budget", lambda devices: None)  # all would fit
  resumed = jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.1, 0.3]},
                        out=out, resume=True, **kw)
  assert [len(b) for _, b, _ in resumed.batches] == [1, 1, 1, 1]
  assert open(os.path.join(out, "metrics.jsonl")).read() == \
      open(str(tmp_path / "full" / "metrics.jsonl")).read()


TWO_PROCESSES = textwrap.dedent("""
    import json, sys
    pid, port, out = int(sys.argv[1]), sys.argv[2], sys.argv[3]
    import jax
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(f"localhost:{port}", num_processes=2, process_id=pid)
    import jaxrl
    try:   # refused on every process, before anything is written or compiled
      jaxrl.sweep("q_learning", "tabular/frozen_lake", {}, metrics_via="callback",
                  out=out + "-callback")
      raise SystemExit("metrics_via='callback' was accepted on two processes")
    except ValueError as e:
      assert "one process only" in str(e), e
    r = jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.05, 0.2, 0.5]},
                    seeds=3, total_steps=4000, num_envs=4, num_evals=5, eval_episodes=8,
                    progress=False, compile_cache=None, out=out)
    print("RESULT" + json.dumps({"td": r.metrics["td_error"].tolist(), "best": r.best,
                                 "devices": r.devices, "procs": jax.process_count()}))
""")


def test_two_processes_under_jax_distributed_share_one_sweep(tmp_path):
  # The multi-host path for real: two processes on this host, one CPU device each,
  # jax.distributed over localhost (gloo collectives); same results as one process.
  import socket
  with socket.socket() as s:
    s.bind(("localhost", 0))
    port = str(s.getsockname()[1])
  out = str(tmp_path / "run")
  env = script_env()
  procs = [subprocess.Popen([sys.executable, "-c", TWO_PROCESSES, str(i), port, out],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env) for i in range(2)]
  results = []
  for p in procs:
    stdout, stderr = p.communicate(timeout=400)
    assert p.returncode == 0, stderr[-3000:]
    results.append(json.loads(stdout.split("RESULT", 1)[1]))
  assert all(r["procs"] == 2 and r["devices"] == 2 for r in results)
  one = jaxrl.sweep("q_learning", "tabular/frozen_lake", {"alpha": [0.05, 0.2, 0.5]},
                    seeds=3, devices=1, **QL)
  for r in results:
    np.testing.assert_allclose(r["td"], one.metrics["td_error"], rtol=1e-5, atol=1e-7)
    assert r["best"] == one.best
  assert len(read_lines(out)) == 9 * 5  # written once, by process 0
  assert not os.path.exists(out + "-callback")
  loaded, best, _ = load_best(out)
  np.testing.assert_array_equal(loaded.q, one.best_result.q)
