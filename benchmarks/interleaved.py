"""PPO on CartPole against PureJaxRL, interleaved: rounds of [PureJaxRL's ppo.py,
then jaxrl's repeated call], each in a fresh process, so that a shared host's slow
minutes fall on both sides rather than on one.

  python -m benchmarks.interleaved SNAPSHOT --site SITE --seeds 16 --rounds 2 \
      --out benchmarks/results/example/ppo_interleaved_16.json

SNAPSHOT and SITE as for benchmarks/reference/run_purejaxrl.py. Each round's ratio is
jaxrl's median repeated-call rate (training's evaluation minimal) over PureJaxRL's,
both from that round; the JSON keeps every call's seconds and a .md table beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

from benchmarks import common

HERE = os.path.dirname(os.path.abspath(__file__))
RUN_PJR = os.path.join(HERE, "reference", "run_purejaxrl.py")

# jaxrl's side of a round, in its own process: the learners suite's repeated call
# with training's evaluation minimal only (the as-called variant is not raced).
JAXRL_SIDE = """
import json, sys
from benchmarks import learners
seeds, reps, total = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
row = learners.repeated_call("ppo", learners.PUREJAXRL_SETTINGS, reps, total, (seeds,),
                             variants=("evaluation_minimal",))
json.dump(row, open(sys.argv[4], "w"))
"""


def one_round(snapshot: str, site: str, seeds: int, reps: int, total: int) -> dict:
  with tempfile.TemporaryDirectory() as tmp:
    pjr_out, jx_out = os.path.join(tmp, "pjr.json"), os.path.join(tmp, "jaxrl.json")
    cmd = [sys.executable, RUN_PJR, snapshot, "--seeds", str(seeds), "--reps", str(reps),
           "--total-steps", str(total), "--out", pjr_out]
    if site:
      cmd += ["--site", site]
    subprocess.run(cmd, check=True)
    subprocess.run([sys.executable, "-c", JAXRL_SIDE, str(seeds), str(reps), str(total),
                    jx_out], check=True, cwd=os.path.dirname(HERE))
    with open(pjr_out) as f:
      pjr = json.load(f)["repeated_call"][f"seeds_{seeds}"]
    with open(jx_out) as f:
      jx = json.load(f)[f"seeds_{seeds}"]["evaluation_minimal"]
  return {"purejaxrl": pjr, "jaxrl": jx,
          "ratio": jx["train_env_steps_per_s"] / pjr["env_steps_per_s"]}


def report(res: dict) -> str:
  rows = [{"round": i + 1, "seeds": res["seeds"],
           "PureJaxRL steps/s": r["purejaxrl"]["env_steps_per_s"],
           "jaxrl steps/s": r["jaxrl"]["train_env_steps_per_s"],
           "jaxrl traces after first": r["jaxrl"]["traces_repeated_calls"],
           "ratio": f"{r['ratio']:.2f}x"} for i, r in enumerate(res["rounds"])]
  return (f"### PPO on CartPole, PureJaxRL's settings, interleaved rounds "
          f"({res['seeds']} seed(s), {res['reps']} repeated calls a side)\n"
          + common.table(rows, list(rows[0]))
          + f"\nCommand: `{res['command']}`; machine {res['machine']}\n")


def main(argv=None) -> None:
  ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  ap.add_argument("snapshot")
  ap.add_argument("--site", default="")
  ap.add_argument("--seeds", type=int, default=16)
  ap.add_argument("--rounds", type=int, default=2)
  ap.add_argument("--reps", type=int, default=3)
  ap.add_argument("--total-steps", type=int, default=500_000)
  ap.add_argument("--out", required=True)
  a = ap.parse_args(argv)
  for name, v, lo in (("--seeds", a.seeds, 1), ("--rounds", a.rounds, 1),
                      ("--reps", a.reps, 1), ("--total-steps", a.total_steps, 1)):
    if v < lo:
      ap.error(f"{name} must be >= {lo}, got {v}")
  res = {"seeds": a.seeds, "reps": a.reps, "total_steps": a.total_steps,
         "command": "python -m benchmarks.interleaved " + " ".join(argv or sys.argv[1:]),
         "machine": common.machine(), "rounds": []}
  for i in range(a.rounds):
    res["rounds"].append(one_round(a.snapshot, a.site, a.seeds, a.reps, a.total_steps))
    print(f"round {i + 1}: ratio {res['rounds'][-1]['ratio']:.2f}x", flush=True)
    common.write_json(a.out, res)     # each round kept as it finishes
  with open(os.path.splitext(a.out)[0] + ".md", "w") as f:
    f.write(report(res))
  print(report(res))


if __name__ == "__main__":
  main()
