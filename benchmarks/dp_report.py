"""The exact-DP suite's report: its tables and notes (markdown) and plot, from the
results `benchmarks.dp.run` returns."""

from __future__ import annotations

from benchmarks import common
from benchmarks.dp_peers import AGREE


PEER_LABELS = {"jaxdp": "jaxdp 0.4, jit(vmap(while_loop))",
               "mdpax_block": "mdpax 0.2, one block-diagonal problem",
               "mdpax_per_mdp": "mdpax 0.2, one solver per MDP"}


def plot(res: dict, path: str) -> str:
  """Bar chart of value-iteration throughput (MDP-sweeps/s, log scale)."""
  plt = common.pyplot()
  g = res["garnet_batch"]
  bars = [("jaxrl dense", g["jaxrl_dense"]["sweeps_per_s"], "C0"),
          ("jaxrl sparse", g["jaxrl_sparse"]["sweeps_per_s"], "C1")]
  if "jaxrl_dense_all_devices" in g:
    bars.append((f"jaxrl dense\n{g['devices']} devices",
                 g["jaxrl_dense_all_devices"]["sweeps_per_s"], "C2"))
  if "sweeps_per_s" in g["baseline"]:
    bars.append(("pymdptoolbox", g["baseline"]["sweeps_per_s"], "C7"))
  for i, (key, label) in enumerate(PEER_LABELS.items()):
    peer = g.get("peers", {}).get(key, {})
    if "sweeps_per_s" in peer:
      bars.append((label.replace(", ", "\n"), peer["sweeps_per_s"], f"C{3 + i}"))
  fig, ax = plt.subplots(figsize=(8, 3.8))
  ax.bar([b[0] for b in bars], [b[1] for b in bars], color=[b[2] for b in bars])
  ax.set_yscale("log")
  ax.set_ylabel("MDP-sweeps / s")
  ax.set_title(f"Value iteration, {g['num_mdps']} Garnet MDPs (S=50, A=4)", fontsize=9)
  for i, (_, v, _) in enumerate(bars):
    ax.text(i, v, f"{v:,.0f}", ha="center", va="bottom", fontsize=8)
  return common.save_plot(fig, path)


def report(res: dict) -> str:
  g, d, s = res["garnet_batch"], res["large_dense"], res["large_sparse"]
  lines = [f"### Batched value iteration: {g['num_mdps']} Garnet MDPs (S=50, A=4, "
           f"K=10, gamma={g['gamma']}, tol={g['tol']}), median of "
           f"{g['jaxrl_dense']['reps']} after warm-up",
           "\nEvery solver runs the sweeps jaxrl's stopping rule needs on each MDP "
           "(sup-norm change <= tol, floored at 4 float32-eps |V|); MDP-sweeps/s counts "
           "the sweeps each did (a block-diagonal problem sweeps every MDP as often as "
           f"the slowest); values agree with jaxrl's to {AGREE:g} (asserted).", ""]
  lines.append(common.table(_garnet_rows(g), ["solver", "MDP-sweeps/s", "MDPs/s",
                                              "median s", "spread s", "compile+run s",
                                              "cores busy", "jaxrl x (MDPs/s)",
                                              "max |dV|"]))
  lines += _garnet_notes(g)
  lines += [
      f"\n### One dense MDP, S={d['S']}, A={d['A']} (P = {d['P_bytes'] / 2**20:.0f} MiB)",
      common.table([{"time/sweep ms": d["sweep_s"] * 1e3,
                     "bound ms": d["bound_s"] * 1e3,
                     "copy GB/s": d["copy_bandwidth_GBps"],
                     "sweep reads GB/s": d["sweep_read_GBps"],
                     "ratio to bound": d["ratio_to_bound"], "target": "<= 1.25"}],
                   ["time/sweep ms", "bound ms", "copy GB/s", "sweep reads GB/s",
                    "ratio to bound", "target"]),
      f"\n### One sparse MDP, S={s['S']:,}, A={s['A']}, K={s['K']}",
      common.table([{"time/sweep ms": s["sweep_s"] * 1e3,
                     "model MiB": s["model_bytes"] / 2**20,
                     "dense would be GiB": s["dense_equivalent_bytes"] / 2**30,
                     "peak RSS GiB": s["peak_rss_gib"]}],
                   ["time/sweep ms", "model MiB", "dense would be GiB",
                    "peak RSS GiB"]),
  ]
  if res.get("plot"):
    lines.append(f"\nPlot: {res['plot']}")
  return "\n".join(lines)


def _garnet_rows(g: dict) -> list:
  rows = []
  for name, r in g.items():
    if not (name.startswith("jaxrl_") and isinstance(r, dict)):
      continue
    label = {"jaxrl_dense": f"jaxrl dense (test every {g.get('check_every', 1)} sweeps)",
             "jaxrl_sparse": "jaxrl sparse",
             "jaxrl_dense_all_devices": f"jaxrl dense, devices='all' ({g['devices']} "
                                        "CPU devices)"}.get(name)
    if label is None:
      label = f"jaxrl dense, test every {r.get('check_every')} sweeps"
    rows.append(_row(label, r))
  base = g["baseline"]
  if "sweeps_per_s" in base:
    rows.append({**_row(f"pymdptoolbox (one by one, {base['mdps']} MDPs)", base),
                 "median s": base["seconds"] * g["num_mdps"] / base["mdps"],
                 "jaxrl x (MDPs/s)": g.get("ratio_mdps")})
  for key, label in PEER_LABELS.items():
    peer = g.get("peers", {}).get(key, {})
    if "sweeps_per_s" in peer:
      if "mdps" in peer:  # run on a few MDPs: scaled to the batch
        label = f"{label} ({peer['mdps']} MDPs, compile included)"
      rows.append({**_row(label, peer), "jaxrl x (MDPs/s)": peer.get("ratio_mdps")})
  f = g.get("fixed_sweeps")
  if f:
    rows.append(_row(f"jaxrl dense sweeps, {f['sweeps_per_mdp']} on every MDP, no "
                     "stopping test (ceiling)", f))
  return rows


def _row(label: str, r: dict) -> dict:
  row = {"solver": label, "MDP-sweeps/s": r["sweeps_per_s"],
         "MDPs/s": r.get("mdps_per_s", ""), "max |dV|": r.get("max_abs_diff_V", "")}
  if "median_s" in r:
    row.update({"median s": r["median_s"], "spread s": f"{r['min_s']:.3f}-{r['max_s']:.3f}",
                "compile+run s": r["first_s"] + r.get("compile_s", 0.0)})
  elif "seconds" in r:
    row["median s"] = r["seconds"]
  if "cores" in r:  # CPU seconds per wall second while it ran
    row["cores busy"] = f"{r['cores']:.2f}"
  return row


def _garnet_notes(g: dict) -> list:
  b, lines = g["baseline"], []
  if "ratio_sweeps" in g:
    lines.append(f"\nRatio (dense, sweeps/s): **{g['ratio_sweeps']:.1f}x** pymdptoolbox "
                 f"(target >= 50x); MDPs solved/s: {g['ratio_mdps']:.1f}x; "
                 f"max |V_jaxrl - V_pymdptoolbox| = {b['max_abs_diff_V']:.2e}.")
    if "ratio_sweeps_all_devices" in g:
      lines.append(f"Spread over {g['devices']} CPU devices (one per core): "
                   f"**{g['ratio_sweeps_all_devices']:.1f}x** pymdptoolbox (which runs "
                   "on one core).")
  else:
    lines.append(f"\nBaseline skipped: {b.get('skipped')}")
  lines.append("cores busy: the process's CPU seconds per wall second over the timed "
               "calls (one device may still run XLA's kernels on both cores; "
               "pymdptoolbox's is its whole loop).")
  if "all_devices_over_one" in g:
    lines.append(f"devices='all' ({g['devices']} CPU devices) against one device: "
                 f"**{g['all_devices_over_one']:.2f}x** (target >= 1.8x).")
  if "fastest_peer" in g:
    lines.append(f"Fastest JAX peer (MDPs solved/s): {PEER_LABELS[g['fastest_peer']]}; "
                 f"jaxrl dense is **{g['ratio_mdps_fastest_peer']:.1f}x** it "
                 "(target >= 10x).")
  for key, peer in g.get("peers", {}).items():
    if "skipped" in peer:
      lines.append(f"{PEER_LABELS[key]}: skipped, {peer['skipped']}.")
  fl = g.get("flops")
  if fl:
    lines.append(f"\nArithmetic rate of the sweep's einsum ({fl['dense_flop_per_sweep']:,} "
                 f"FLOP per dense MDP-sweep, {fl['sparse_flop_per_sweep']:,} sparse): "
                 f"dense {fl['jaxrl_dense_flops_per_s'] / 1e9:.2f} GFLOP/s, sparse "
                 f"{fl['jaxrl_sparse_flops_per_s'] / 1e9:.2f} GFLOP/s, fixed-count "
                 f"{fl['fixed_sweeps_flops_per_s'] / 1e9:.2f} GFLOP/s, against a "
                 f"float32 2048^2 matmul measured here at "
                 f"{fl['matmul_flops_per_s'] / 1e9:.1f} GFLOP/s (dense: "
                 f"{100 * fl['jaxrl_dense_fraction_of_matmul']:.1f}% of it).")
  rl = g.get("roofline")
  if rl and "skipped" in rl:
    lines.append(f"Roofline of one core: skipped, {rl['skipped']}.")
  elif rl:
    l1 = (f", more than the core's {rl['l1d_bytes'] // 1024} KiB L1d"
          if rl.get("l1d_bytes") and rl["l1d_bytes"] < rl["p_bytes"] else "")
    line = (f"Roofline of one device (one core): a dense sweep reads each float of P "
            f"once for one multiply-add ({rl['p_bytes']:,} B per MDP{l1}); "
            "benchmarks/l2stream.c, the same loads and FMAs pinned to one core, reads "
            + ", ".join(f"{v:.1f} GB/s over {int(k) // 1024} KiB"
                        for k, v in sorted(rl["read_GBps_by_working_set"].items(),
                                           key=lambda kv: int(kv[0])))
            + (" (one MDP, a chunk)" if len(rl["read_GBps_by_working_set"]) > 1
               else " (one MDP)") + ", so one core sweeps at most "
            f"**{rl['sweeps_per_s'] / 1e6:.2f}M MDP-sweeps/s**")
    if b.get("sweeps_per_s"):
      line += (f" = {rl['sweeps_per_s'] / b['sweeps_per_s']:.1f}x pymdptoolbox (50x "
               f"needs {50 * b['sweeps_per_s'] / 1e6:.2f}M)")
    dense, fixed = g["jaxrl_dense"], g.get("fixed_sweeps")
    line += (f"; jaxrl dense runs at {100 * dense['sweeps_per_s'] / rl['sweeps_per_s']:.0f}"
             "% of it")
    if fixed:
      line += (f", the fixed-count loop at "
               f"{100 * fixed['sweeps_per_s'] / rl['sweeps_per_s']:.0f}%")
    lines.append(line + ".")
  if "chunk_wait_fraction" in g:
    lines.append(f"Chunks of {g['chunk_size']} MDPs wait for their slowest: "
                 f"{100 * g['chunk_wait_fraction']:.1f}% sweeps beyond those needed "
                 "(from the counts).")
  return lines
