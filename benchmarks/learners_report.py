"""The learners suite's report: its tables (markdown) and learning-curve plot, from
the results `benchmarks.learners.run` returns."""

from __future__ import annotations

import numpy as np

from benchmarks import common
from benchmarks.purejaxrl_figures import same_day


def report(res: dict) -> str:
  c = res["ppo_cartpole"]
  ref = c["reference"]
  rows = []
  for key in ("one_seed", "sixteen_seeds"):
    r = c[key]
    rows.append({"seeds": r["seeds"], "jaxrl steps/s": r["env_steps_per_s"],
                 "PureJaxRL steps/s (ref)": ref[key]["env_steps_per_s"],
                 "ratio": f"{r['ratio_throughput']:.2f}x (target >= 1.5x)",
                 "jaxrl compile s": r["compile_s"],
                 "PureJaxRL compile s (ref)": ref[key]["compile_s"],
                 "final train return": r["final_train_return"],
                 "spread s": f"{r['min_s']:.2f}-{r['max_s']:.2f} ({r['reps']} reps)"})
  for row, key in zip(rows, ("one_seed", "sixteen_seeds")):
    pjr = same_day("compiled_program", c[key]["seeds"])
    row["PureJaxRL same day steps/s"] = pjr["env_steps_per_s"] if pjr else "not run"
    row["ratio same day"] = (f"{c[key]['env_steps_per_s'] / pjr['env_steps_per_s']:.2f}x"
                             if pjr else "")
  lines = ["### PPO on gymnax/CartPole-v1, PureJaxRL settings: compiled program only "
           f"(baseline: reference figures, {ref['date']}, {ref['machine']}; same day: "
           "benchmarks/reference/purejaxrl_same_day.json)",
           common.table(rows, list(rows[0]))]
  if "ppo_cartpole_repeated" in res:
    lines += ["\n### PPO on gymnax/CartPole-v1, PureJaxRL settings: repeated user call "
              "(`jaxrl.train` as a user calls it; median of repeated calls after a "
              "first one; train steps/s counts training env steps only)",
              repeated_report(res["ppo_cartpole_repeated"])]
  if "ppo_gradient_floor" in res:
    lines += ["\n### PPO's minibatch gradient steps alone: a bound on the ratio "
              "(plain SGD on jaxrl's PPO loss and network, PureJaxRL's minibatch "
              "shapes; no rollout, GAE, shuffle, Adam or guard. PureJaxRL's whole "
              "update over this is the most any PPO with these networks gains on it "
              "here; over this plus a bare rollout of raw gymnax envs, the most any "
              "PPO that also steps the envs gains)", floor_report(res["ppo_gradient_floor"])]
  b = [{"num_envs": r["num_envs"], "compile s": r["compile_s"],
        "env steps/s": r["env_steps_per_s"], "steps to 950": r["steps_to_950"],
        "seconds to 950": r["seconds_to_950"],
        "Brax PPO s to 1000 (ref)": ref["brax_ppo_inverted_pendulum_seconds_to_1000"],
        "target": "<= 40 s"} for r in res["brax_ppo"]]
  brax = [common.table(b, list(b[0]))] if b else [
      "Skipped in --quick mode (one Brax PPO compile alone takes ~50 s here); run the "
      "full mode for this figure."]
  if res.get("throughput"):
    cols = list(dict.fromkeys(k for r in res["throughput"] for k in r))
    lines += ["\n### DQN and tabular Q-learning throughput: compiled program only "
              "(env steps/s summed over seeds; DQN against PureJaxRL's dqn.py, same "
              "day: benchmarks/reference/purejaxrl_dqn_same_day.json)",
              common.table(res["throughput"], cols)]
  if res.get("recurrent_cost"):
    lines += ["", recurrent_cost_report(res["recurrent_cost"], res.get("recurrent_cost_run"))]
  if "dqn_cartpole_repeated" in res:
    lines += ["\n### DQN on gymnax/CartPole-v1, PureJaxRL's dqn.py settings (jaxrl's "
              "defaults): repeated user call", repeated_report(res["dqn_cartpole_repeated"])]
  if "dqn_gradient_floor" in res:
    lines += ["\n### DQN's gradient steps alone: a bound on the ratio (plain SGD on "
              "jaxrl's DQN loss and network, PureJaxRL's batch; no acting, env step, "
              "replay, Adam or guard; one step per vectorised step of the envs)",
              dqn_floor_report(res["dqn_gradient_floor"])]
  if res.get("offpolicy_pendulum"):
    lines += ["", offpolicy_table(res["offpolicy_pendulum"])]
  lines += ["\n### PPO on brax/inverted_pendulum (generalized): wall time to eval return "
            "950, compile included (interpolated along the one-program run)", *brax,
            "\n### Learning curves", common.table(
                [{"run": k, "final eval return": v["eval_return"][-1],
                  "steps": v["step"][-1], "seconds": v["seconds"]}
                 for k, v in res["curves"].items()],
                ["run", "final eval return", "steps", "seconds"]),
            f"\nPlot: {res['plot']}"]
  return "\n".join(lines)


def repeated_report(r: dict) -> str:
  """The repeated-user-call table: per seed count, the call with training's
  evaluation minimal, the call as made, and the evaluation's own line."""
  rows = []
  for key in sorted(k for k in r if k.startswith("seeds_")):
    v = r[key]
    seeds = next(x["seeds"] for x in v.values() if "seeds" in x)
    pjr = same_day("repeated_call", seeds, r.get("algo", "ppo"))
    for variant in ("evaluation_minimal", "as_called"):
      if variant not in v:
        continue
      x = v[variant]
      rows.append({
          "seeds": x["seeds"], "call": (f"train, evaluation {x['eval_points']} x "
                                        f"{x['eval_episodes']} episode(s)"),
          "first call s": x["first_call_s"],
          "median call s": f"{x['median_s']:.3g} ({x['min_s']:.3g}-{x['max_s']:.3g}, "
                           f"{x['reps']} reps)",
          "train env steps": x["train_env_steps"],
          "train steps/s": x["train_env_steps_per_s"],
          "eval env steps (at most)": x["eval_env_steps_at_most"],
          "traces after first": x["traces_repeated_calls"],
          "final train return": x["final_train_return"],
          "PureJaxRL same day steps/s": (pjr["env_steps_per_s"] if pjr else "not run")
          if variant == "evaluation_minimal" else "",
          "ratio": f"{x['train_env_steps_per_s'] / pjr['env_steps_per_s']:.2f}x"
                   + (" (target >= 1.5x)" if r.get("algo", "ppo") == "ppo" else "")
                   if pjr and variant == "evaluation_minimal" else ""})
    if "evaluation" in v:
      e = v["evaluation"]
      rows.append({"seeds": seeds, "call": "evaluation alone (as called - minimal)",
                   "median call s": f"{e['seconds']:.3g}",
                   "eval env steps (at most)": e["env_steps_at_most"]})
  return common.table(rows, list(rows[0]))


def floor_report(f: dict) -> str:
  rows = [{"seeds": v["seeds"],
           f"{f['minibatch_steps_per_update']} SGD steps alone, ms/update": v["ms_per_update"],
           "as env steps/s": v["env_steps_per_s_if_nothing_else"],
           "jaxrl rollout + GAE alone, ms/update": v["rollout_ms_per_update"],
           "bare rollout alone, ms/update": v.get("bare_rollout_ms_per_update", ""),
           "PureJaxRL same day, ms/update": v.get("purejaxrl_ms_per_update", "not run"),
           "ratio bound": (f"{v['ratio_bound']:.2f}x" if "ratio_bound" in v else ""),
           "bound with the bare rollout": (f"{v['ratio_bound_with_rollout']:.2f}x"
                                           if "ratio_bound_with_rollout" in v else "")}
          for k, v in sorted(f.items()) if k.startswith("seeds_")]
  return common.table(rows, list(rows[0]))


def dqn_floor_report(f: dict) -> str:
  rows = [{"seeds": v["seeds"], f"SGD step alone (batch {f['batch_size']}), us":
           v["us_per_step"], "as env steps/s": v["env_steps_per_s_if_nothing_else"],
           "PureJaxRL same day, env steps/s": v.get("purejaxrl_env_steps_per_s",
                                                   "not run"),
           "ratio bound": (f"{v['ratio_bound']:.2f}x" if "ratio_bound" in v else "")}
          for k, v in sorted(f.items()) if k.startswith("seeds_")]
  return common.table(rows, list(rows[0]))


def offpolicy_table(rows: list[dict]) -> str:
  return "\n".join(["### SAC and TD3 on gymnax/Pendulum-v1, documented defaults, seeds "
                    "vmapped in one program (final: `evaluate(10)`, deterministic policy)",
                    common.table(rows, list(rows[0]))])


def plot_curves(data: dict, path: str) -> str:
  env_names = sorted({k.split(":")[0] for k in data})
  fig, axes = common.pyplot().subplots(1, len(env_names), figsize=(5 * len(env_names), 3.6))
  for ax, env_name in zip(np.atleast_1d(axes), env_names):
    for key, c in data.items():
      if key.startswith(env_name + ":"):
        ax.plot(c["step"], c["eval_return"], "o-", ms=3, label=key.split(":")[1])
    ax.set_title(env_name, fontsize=9)
    ax.set_xlabel("env steps")
    ax.set_ylabel("evaluation return")
    ax.legend(fontsize=7)
  return common.save_plot(fig, path)


def recurrent_cost_report(rows: list, run: dict | None = None) -> str:
  """The recurrent-cost rows (benchmarks.learners.recurrent_cost) as a titled table;
  `run`: the machine, date and commit of a run added to a finished suite file."""
  title = ("### The cost of a recurrent core: PPO on gymnax/CartPole-v1 at PureJaxRL's "
           "ppo_rnn settings (16 envs x 128 steps, a GRU 128 between a 128 torso and "
           "128 heads) against the same settings feed-forward (two 128 layers), "
           "compiled program only, env steps/s summed over seeds")
  if run:
    title += (f" (measured {run['date']}, commit {str(run.get('commit', '?'))[:10]}, "
              "`python -m benchmarks.learners --add recurrent_cost learners.json`)")
  return "\n".join([title, common.table(rows, list(dict.fromkeys(k for r in rows
                                                                  for k in r)))])
