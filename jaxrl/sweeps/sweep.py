"""`jaxrl.sweep`: configs x seeds in one compiled program, sharded over devices.

    result = jaxrl.sweep("ppo", "brax/inverted_pendulum", {"lr": [3e-4, 1e-3, 3e-3]},
                         seeds=3, total_steps=200_000, out="runs/pendulum")
    print(result.table())

Only traced hyperparameters (the algorithm's `HParams`) vary inside one program;
a swept static field (`Config`: network width, num_envs, ...) splits the sweep into
one program per static setting ("groups", reported). Every run is reproducible
from its config and seed alone: seed s gets `PRNGKey(s)` in every config.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
import warnings
from typing import Any, Optional, Sequence, Union

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec

from envs import checks
from jaxrl import cache as compile_cache_mod
from jaxrl import algorithms, training
from jaxrl.checkpoint import Checkpoints
from jaxrl.devices import select_devices
from jaxrl.sweeps import execute, metrics as mlog, space as space_mod, summary as summ


METRICS_VIA = ("return", "callback")
LAYOUT_FILE = "layout.json"


@dataclasses.dataclass
class Plan:
  """A validated sweep, resolved down to each config's static and traced settings."""
  algo: str
  env_name: str
  env_kwargs: dict
  spec: Any
  env: Any
  env_params: Any
  seeds: list
  space: dict
  num_samples: Optional[int]
  sample_seed: int
  total_steps: Optional[int]
  fixed: dict
  configs: list            # swept values per config
  settings: list           # every setting per config (defaults, fixed, swept)
  statics: list            # Config per config
  hparams: list            # HParams per config
  groups: list             # [(Config, [config indices])]

  @property
  def swept(self) -> list:
    return list(self.space)

  @property
  def static_swept(self) -> list:
    names = set(algorithms.field_names(self.spec.config_cls))
    return [k for k in self.space if k in names]

  def labels(self) -> list:
    return [f"c{i}" + ("" if not c else " " + ", ".join(f"{k}={summ._fmt(v)}"
                                                        for k, v in c.items()))
            for i, c in enumerate(self.configs)]

  def resolved(self) -> dict:
    """What defines the computation, as JSON (the run directory's config.json)."""
    return {"algo": self.algo, "env": self.env_name, "env_kwargs": self.env_kwargs,
            "seeds": self.seeds, "space": space_mod.to_json(self.space),
            "num_samples": self.num_samples, "sample_seed": self.sample_seed,
            "total_steps": self.total_steps, "fixed": _jsonable(self.fixed),
            "configs": _jsonable(self.configs),
            "settings": [_jsonable(s) for s in self.settings],
            "groups": [idx for _, idx in self.groups]}


def _jsonable(x: Any) -> Any:
  if isinstance(x, dict):
    return {k: _jsonable(v) for k, v in x.items()}
  if isinstance(x, (list, tuple)):
    return [_jsonable(v) for v in x]
  if isinstance(x, (np.integer,)):
    return int(x)
  if isinstance(x, (np.floating,)):
    return float(x)
  return x


def make_plan(algo: str, env: Union[str, tuple], space: Optional[dict] = None, *,
              seeds: Union[int, Sequence[int]] = 3, total_steps: Optional[int] = None,
              num_samples: Optional[int] = None, sample_seed: int = 0,
              env_kwargs: Optional[dict] = None, **fixed: Any) -> Plan:
  """Validates a sweep eagerly (names, types, ranges of every config) -> Plan."""
  checks.one_of(algo, "algorithm", algorithms.ALGORITHMS)
  spec = algorithms.ALGORITHMS[algo]
  space = dict(space or {})
  seeds = _seed_list(seeds)
  checks.int_at_least(sample_seed, "sample_seed", 0)
  known = algorithms.field_names(spec.config_cls) + algorithms.field_names(spec.hparams_cls)
  for name in list(space) + list(fixed):
    if name not in known:
      where = "space" if name in space else "setting"
      raise ValueError(f"unknown {where} {name!r} for {algo}{checks.suggest(name, known)}")
  both = sorted(set(space) & set(fixed))
  if both:
    raise ValueError(f"{both} given both in the space and as fixed settings")
  if "total_steps" in space:
    raise ValueError("total_steps cannot be swept (it fixes the learning-curve x axis)")
  env_name, env_obj, params = algorithms.resolve_env(env, env_kwargs)
  configs = space_mod.expand(space, num_samples, sample_seed)
  base = {**spec.defaults(env_name), **fixed}
  if total_steps is not None:
    base["total_steps"] = total_steps
  settings, statics, hps, groups = [], [], [], {}
  for i, c in enumerate(configs):
    s = {**base, **c}
    try:
      config, hp = algorithms.split_settings(spec, s)
      spec.validate(config, hp, env_obj, params)
    except (ValueError, TypeError) as e:
      label = ", ".join(f"{k}={v!r}" for k, v in c.items())
      raise type(e)(f"config {i} ({label}): {e}" if c else str(e)) from None
    settings.append({**{f.name: getattr(config, f.name)
                        for f in dataclasses.fields(config)},
                     **{f.name: getattr(hp, f.name) for f in dataclasses.fields(hp)}})
    statics.append(config)
    hps.append(hp)
    groups.setdefault(config, []).append(i)
  return Plan(algo, env_name, dict(env_kwargs or {}), spec, env_obj, params, seeds,
              space, num_samples, sample_seed, total_steps, dict(fixed), configs,
              settings, statics,
              hps, list(groups.items()))


def _seed_list(seeds) -> list:
  if isinstance(seeds, (list, tuple)):
    out = [checks.int_at_least(s, "seed", 0) for s in seeds]
    if not out or len(set(out)) != len(out):
      raise ValueError(f"seeds must be a non-empty list of distinct integers, got {seeds}")
    return out
  n = checks.int_at_least(seeds, "seeds", 1)
  return list(range(n))


@dataclasses.dataclass
class SweepResult:
  """What `jaxrl.sweep` returns.

  Attributes:
    plan: the validated sweep (configs, settings, seeds, groups).
    steps: env steps per run at each learning-curve point, [K, E].
    metrics: name -> [K, S, E] numpy array (NaN where a metric was not finite).
    ranking: summary rows, best first (mean/median/IQM with 95% CIs per config).
    best: index of the best config; best_result: its TrainResult (all seeds).
    out: the run directory (None when nothing was written).
  """
  plan: Plan
  steps: np.ndarray
  metrics: dict
  ranking: list
  best: int
  best_result: Any
  out: Optional[str]
  compile_s: float
  run_s: float
  devices: int
  batches: list
  plots: list = dataclasses.field(default_factory=list)

  @property
  def configs(self) -> list:
    return self.plan.configs

  @property
  def final_returns(self) -> np.ndarray:
    """[K, S] final evaluation return of every run."""
    return self.metrics["eval_return"][:, :, -1]

  def table(self) -> str:
    return summ.table(self.ranking, self.plan.swept)


def sweep(algo: str, env: Union[str, tuple], space: Optional[dict] = None, *,
          seeds: Union[int, Sequence[int]] = 3, total_steps: Optional[int] = None,
          num_samples: Optional[int] = None, sample_seed: int = 0,
          env_kwargs: Optional[dict] = None, out: Optional[str] = None,
          resume: bool = False, devices: Any = None, max_parallel: Optional[int] = None,
          checkpoint_every: int = 1, tensorboard: bool = False, progress: bool = True,
          metrics_via: str = "return", compile_cache: Optional[str] = compile_cache_mod.DEFAULT,
          **fixed: Any) -> SweepResult:
  """Runs every config of `space` for every seed, as few compiled programs as the
  static settings allow, sharded over `devices`.

  Args:
    algo, env: as for `jaxrl.train`.
    space: name -> list (grid) or `Uniform`/`LogUniform`/`Choice` (random search).
    seeds: number of seeds (0..n-1) or a list of seeds; the same in every config.
    total_steps: env steps per run.
    num_samples, sample_seed: draws of the space's distributions.
    out: run directory (config.json, metrics.jsonl, summary.json/md, plots,
      checkpoints/, best/); None writes nothing.
    resume: continue the sweep in `out` from its checkpoints.
    devices: None (all of `jax.devices()`, every host's under
      jax.distributed), a count (the first n) or a list of devices/ids.
    max_parallel: most runs in one program; more are run in batches. Without it a
      batch is halved until XLA's memory estimate fits 60% of the memory.
    checkpoint_every: learning-curve points between checkpoints (with `out`).
    tensorboard: also write TensorBoard event files, one run per (config, seed).
    progress: show progress (a bar on a terminal, plain lines otherwise).
    metrics_via: "return" (metrics come back from every per-chunk call; the
      programs can use the persistent compilation cache) or "callback" (the
      chunks of one checkpoint interval run in one program and metrics leave it
      through io_callback; JAX does not cache such programs on disk).
    compile_cache: folder of JAX's persistent compilation cache (default:
      `jaxrl.cache.default_dir()`), or None to leave it off.
    **fixed: settings shared by every config.
  """
  plan = make_plan(algo, env, space, seeds=seeds, total_steps=total_steps,
                   num_samples=num_samples, sample_seed=sample_seed,
                   env_kwargs=env_kwargs, **fixed)
  checks.one_of(metrics_via, "metrics_via", METRICS_VIA)
  checkpoint_every = checks.int_at_least(checkpoint_every, "checkpoint_every", 1)
  if max_parallel is not None:
    max_parallel = checks.int_at_least(max_parallel, "max_parallel", 1)
  if resume and out is None:
    raise ValueError("resume needs the run directory `out`")
  devs = select_devices(devices)
  compile_cache_mod.enable(compile_cache)
  runner = _Runner(plan, out, resume, devs, max_parallel, checkpoint_every, tensorboard,
                   progress, metrics_via)
  return runner.run()


class _Runner:
  """Runs a plan batch by batch, writing metrics, checkpoints and the summary."""

  def __init__(self, plan, out, resume, devices, max_parallel, checkpoint_every,
               tensorboard, progress, metrics_via):
    self.plan, self.out, self.resume = plan, out, resume
    self.devices, self.max_parallel = devices, max_parallel
    self.checkpoint_every, self.metrics_via = checkpoint_every, metrics_via
    self.mesh = execute.make_mesh(devices)
    self.runs_sharding = NamedSharding(self.mesh, PartitionSpec(execute.RUNS))
    self.S = len(plan.seeds)
    K = len(plan.configs)
    self.labels = plan.labels()
    self.writer = jax.process_index() == 0 and out is not None
    self.tensorboard = tensorboard
    self.progress_on = progress and jax.process_index() == 0
    self.lines: dict = {}           # (config, seed_index, eval) -> metrics dict
    self.latest: dict = {}          # (config, seed_index) -> latest eval_return
    self.latest_step: dict = {}     # (config, seed_index) -> env steps done
    self.diverged: set = set()
    self.done_steps = 0
    self.compile_s = 0.0
    self.run_s = 0.0
    self.batches: list = []         # [(group, [(config, seed_index)], batch_size)]
    self.best_states: dict = {}     # candidate config -> {seed_index: state}
    self.best_score = (-math.inf, None)
    self.positions: dict = {}       # (group, batch) -> learning-curve points done
    self.batch_sizes: dict = {}     # group -> runs per program, as run
    self.K = K

  # ----------------------------------------------------------------- layout
  def _layout(self) -> list:
    """Batches: (group, runs, batch size), runs config-major within a group."""
    n_dev = len(self.devices)
    layout = []
    for g, (_, idx) in enumerate(self.plan.groups):
      runs = [(c, s) for c in idx for s in range(self.S)]
      cap = min(self.max_parallel or len(runs), len(runs))
      nb = -(-len(runs) // cap)
      size = -(-(-(-len(runs) // nb)) // n_dev) * n_dev
      layout.append((g, runs, self.batch_sizes.get(g, size)))
    return layout

  def _record_batch_size(self, g: int, size: int) -> None:
    """Batch sizes as run (after any halving), so a resume splits runs alike."""
    self.batch_sizes[g] = size
    if self.writer:
      path = os.path.join(self.out, LAYOUT_FILE)
      with open(path + ".tmp", "w", encoding="utf-8") as f:
        json.dump({str(k): v for k, v in self.batch_sizes.items()}, f)
      os.replace(path + ".tmp", path)

  def _split(self, runs, size):
    return [runs[i:i + size] for i in range(0, len(runs), size)]

  # ------------------------------------------------------------------- run
  def run(self) -> SweepResult:
    plan = self.plan
    self._prepare_out()
    self.log = mlog.MetricsLog(self.out if self.writer else None,
                               tensorboard=self.tensorboard, labels=self.labels)
    self.group_steps = {}           # group -> exact env steps per run (once seen)
    self.progress_total = lambda: sum(
        self.group_steps.get(g, cfg.total_steps) * len(idx) * self.S
        for g, (cfg, idx) in enumerate(plan.groups))
    total = self.progress_total()
    self.progress = mlog.Progress(total, self.labels, enabled=self.progress_on)
    groups_note = ""
    if len(plan.groups) > 1:
      groups_note = (f"; static settings {plan.static_swept} vary, so "
                     f"{len(plan.groups)} programs (one per static setting)")
    self.progress.message(
        f"[jaxrl] sweep {plan.algo} on {plan.env_name}: {self.K} configs x {self.S} "
        f"seeds = {self.K * self.S} runs on {len(self.devices)} "
        f"{self.devices[0].platform} device(s){groups_note}")
    try:
      for g, runs, size in self._layout():
        self._run_group(g, runs, size)
    finally:
      self.progress.close()
      self.log.close()
    return self._finish()

  def _prepare_out(self):
    if self.out is None:
      return
    if self.writer:
      os.makedirs(self.out, exist_ok=True)
    path = os.path.join(self.out, "config.json")
    record = {**self.plan.resolved(), "devices": len(self.devices),
              "max_parallel": self.max_parallel, "metrics_via": self.metrics_via,
              "checkpoint_every": self.checkpoint_every}
    exists = os.path.exists(path)
    _barrier("jaxrl-sweep-looked")  # every process looks before process 0 writes
    if exists:
      with open(path, encoding="utf-8") as f:
        old = json.load(f)
      if not self.resume:
        raise ValueError(f"{self.out} already holds a run; pass resume=True (--resume) "
                         "to continue it, or choose a new directory")
      diff = [k for k in record if _jsonable(old.get(k)) != _jsonable(
          json.loads(json.dumps(record[k])))]
      if diff:
        raise ValueError(f"cannot resume {self.out}: it holds a different sweep "
                         f"(differs in {', '.join(diff)}); resume with the same "
                         "settings and device count, or use a new directory")
    elif self.resume:
      raise ValueError(f"nothing to resume in {self.out} (no config.json)")
    if self.writer:
      tmp = path + ".tmp"
      with open(tmp, "w", encoding="utf-8") as f:
        json.dump(record, f, indent=2)
      os.replace(tmp, path)
    if self.resume:
      layout = os.path.join(self.out, LAYOUT_FILE)
      if os.path.exists(layout):
        with open(layout, encoding="utf-8") as f:
          self.batch_sizes = {int(k): v for k, v in json.load(f).items()}
      self._restore_positions()
    _barrier("jaxrl-sweep-prepared")

  def _restore_positions(self):
    """Where each batch stopped (its latest checkpoint), and the metrics before it."""
    self.positions = {}
    order = []
    for g, runs, size in self._layout():
      for b, batch in enumerate(self._split(runs, size)):
        ck = Checkpoints(self._ckpt_dir(g, b))
        self.positions[(g, b)] = ck.latest() or 0
        ck.close()
        order.append(((g, b), batch))
    where = {}
    for key, batch in order:
      for run in batch:
        where[run] = key
    seed_index = {s: i for i, s in enumerate(self.plan.seeds)}
    keep = lambda l: l["eval"] < self.positions[where[(l["config"], seed_index[l["seed"]])]]
    lines = mlog.truncate(self.out, keep) if self.writer else [
        l for l in mlog.read_lines(self.out) if keep(l)]
    for l in lines:
      self._remember(l["config"], seed_index[l["seed"]], l["eval"], l)

  def _ckpt_dir(self, g, b):
    return os.path.join(self.out, "checkpoints", f"group-{g}-batch-{b}")

  def _run_group(self, g, runs, size):
    plan = self.plan
    config, _ = plan.groups[g]
    program = plan.spec.make_program(config, plan.env, plan.env_params)
    num_evals = program.num_evals
    per_call = _divisor_at_most(num_evals, self.checkpoint_every) \
        if self.metrics_via == "callback" else 1
    sink = self._sink if self.metrics_via == "callback" else None
    example = algorithms.as_leaves(plan.hparams[plan.groups[g][1][0]])
    exe = self._compile(program, example, size, per_call, sink,
                        fixed=g in self.batch_sizes)
    if self.out is not None:
      self._record_batch_size(g, exe.batch_size)
    for b, batch in enumerate(self._split(runs, exe.batch_size)):
      tag = len(self.batches)
      self.batches.append((g, batch, exe.batch_size))
      self._run_batch(g, b, tag, batch, exe, num_evals)

  def _compile(self, program, example, size, per_call, sink, fixed):
    budget = None if (self.max_parallel or fixed) else execute.memory_budget(self.devices)
    n_dev = len(self.devices)
    while True:
      exe = execute.build(program, example, self.mesh, size, evals_per_call=per_call,
                          sink=sink)
      self.compile_s += exe.compile_s
      fits = budget is None or exe.memory_bytes is None or exe.memory_bytes <= budget
      if fits or size <= n_dev:
        break
      self.progress.message(f"[jaxrl] {size} runs need ~{exe.memory_bytes / 2**30:.1f} "
                            f"GiB > budget {budget / 2**30:.1f} GiB: halving the batch")
      size = max(n_dev, (size // 2 // n_dev) * n_dev)
    self.progress.message(f"[jaxrl] compiled {size} runs per program in "
                          f"{exe.compile_s:.1f} s (tracing and lowering {exe.lower_s:.1f} "
                          f"s, XLA {exe.xla_s:.1f} s)")
    return exe

  def _inputs(self, batch, size):
    plan = self.plan
    padded = batch + [batch[-1]] * (size - len(batch))
    keys = np.stack([np.asarray(jax.random.PRNGKey(plan.seeds[s])) for _, s in padded])
    hps = jax.tree.map(lambda *xs: np.stack([np.asarray(x) for x in xs]),
                       *[algorithms.as_leaves(plan.hparams[c]) for c, _ in padded])
    sh = self.runs_sharding
    return (execute.global_array(keys, sh),
            jax.tree.map(lambda x: execute.global_array(x, sh), hps))

  def _run_batch(self, g, b, tag, batch, exe, num_evals):
    keys, hps = self._inputs(batch, exe.batch_size)
    ck = Checkpoints(self._ckpt_dir(g, b)) if self.out is not None else None
    try:
      states = self._train_batch(tag, batch, exe, num_evals, keys, hps, ck,
                                 self.positions.get((g, b), 0) if self.resume else 0)
    finally:
      # Also when a run stops early (an error, an interrupt): the manager's
      # threads and files are released now, not whenever it is collected.
      if ck is not None:
        ck.close()
    self._keep_best(batch, execute.host_copy(states))

  def _train_batch(self, tag, batch, exe, num_evals, keys, hps, ck, start):
    if start:
      states, _ = ck.restore(start, exe.state_shapes)
      self.progress.message(f"[jaxrl] batch {tag}: resumed at learning-curve point "
                            f"{start}/{num_evals}")
    else:
      states = exe.init(keys, hps)
    self.done_steps = self._steps_done()
    self.progress.start(self.done_steps)
    t0 = time.perf_counter()
    for c in range(start, num_evals, exe.evals_per_call):
      states, m = exe.step(states, hps, jnp.int32(c), jnp.int32(tag))
      if m != ():
        self._sink(tag, c, m)
      else:
        jax.block_until_ready(states)
      done = c + exe.evals_per_call
      if ck is not None and (done % self.checkpoint_every == 0 or done == num_evals):
        ck.save(done, states, {"batch": tag, "next_eval": done,
                               "runs": [list(r) for r in batch]})
    self.run_s += time.perf_counter() - t0
    return states

  def _steps_done(self) -> int:
    return sum(self.latest_step.values())

  # --------------------------------------------------------------- metrics
  def _sink(self, tag, c, m):
    """Host side of a chunk's metrics: [B] arrays of one batch -> lines."""
    tag, c = int(tag), int(c)
    g, batch, _ = self.batches[tag]
    m = {k: np.asarray(v) for k, v in m.items()}
    if g not in self.group_steps:  # totals round up to whole updates: now known
      num_evals = self.plan.groups[g][0].num_evals
      self.group_steps[g] = int(m["step"][0]) // (c + 1) * num_evals
      self.progress.total = self.progress_total()
    for i, (config, s) in enumerate(batch):
      values = {k: v[i] for k, v in m.items()}
      self._remember(config, s, c, values)
      self.log.write(config, self.plan.seeds[s], c, values)
      d = int(values.get("diverged_at", -1))
      if d >= 0 and (config, s) not in self.diverged:
        self.diverged.add((config, s))
        self.progress.message(
            f"[jaxrl] {self.labels[config]} seed {self.plan.seeds[s]}: loss or parameters "
            f"became non-finite at env step {d}; its updates stopped there (last finite "
            "parameters kept), the other runs go on")
    self.log.flush()
    self.progress.update(self._steps_done(), mlog.best_so_far(self.latest))

  def _remember(self, config, s, c, values):
    values = {k: v for k, v in values.items() if k not in ("config", "seed", "eval")}
    self.lines[(config, s, c)] = values
    v = values.get("eval_return")
    # Points of a run arrive in order, so the latest is also the final one.
    self.latest[(config, s)] = None if v is None else float(v)
    self.latest_step[(config, s)] = int(values["step"])
    if int(values.get("diverged_at", -1) if values.get("diverged_at") is not None
           else -1) >= 0:
      self.diverged.add((config, s))

  # ------------------------------------------------------------ best states
  def _keep_best(self, batch, states):
    """Keeps the final states of the best complete config so far (memory: one
    config's seeds, plus configs still waiting for seeds in a later batch)."""
    for i, (c, s) in enumerate(batch):
      self.best_states.setdefault(c, {})[s] = jax.tree.map(lambda x: x[i], states)
    for c in list(self.best_states):
      if len(self.best_states[c]) < self.S or c == self.best_score[1]:
        continue
      score = self._score(c)
      if score > self.best_score[0] or self.best_score[1] is None:
        if self.best_score[1] is not None:
          del self.best_states[self.best_score[1]]
        self.best_score = (score, c)
      else:
        del self.best_states[c]

  def _score(self, c):
    finals = [self._final(c, s) for s in range(self.S)]
    row = summ.aggregate(finals)
    return row["iqm"] if row["iqm"] is not None else -math.inf

  def _final(self, c, s):
    return self.latest.get((c, s))

  # ---------------------------------------------------------------- finish
  def _finish(self) -> SweepResult:
    plan = self.plan
    E = max(program_evals for program_evals in
            [s.num_evals for s in plan.statics])
    names = sorted({k for v in self.lines.values() for k in v})
    arrays = {k: np.full((self.K, self.S, E), np.nan) for k in names}
    for (c, s, e), v in self.lines.items():
      for k in names:
        x = v.get(k)
        arrays[k][c, s, e] = np.nan if x is None else float(x)
    steps = np.nanmax(arrays["step"], axis=1)
    rows = []
    for c in range(self.K):
      finals = [self._final(c, s) for s in range(self.S)]
      rows.append({"config": c, "settings": _jsonable(plan.configs[c]),
                   "finals": finals, **summ.aggregate(finals, seed=c),
                   "diverged": sum((c, s) in self.diverged for s in range(self.S))})
    ranking = summ.rank(rows)
    best = ranking[0]["config"]
    best_result = self._best_result(best)
    steps_total = self._steps_done()
    summary = {"algo": plan.algo, "env": plan.env_name, "seeds": plan.seeds,
               "total_steps": int(plan.statics[0].total_steps),
               "swept": plan.swept, "configs": _jsonable(plan.configs),
               "programs": len(plan.groups), "static_swept": plan.static_swept,
               "ranking": ranking,
               "best": {"config": best, "settings": _jsonable(plan.settings[best])},
               "compile_s": self.compile_s, "run_s": self.run_s,
               "steps_per_s": steps_total / self.run_s if self.run_s > 0 else None,
               "devices": len(self.devices)}
    if self.writer:
      summary["plots"] = summ.plot(self.out, steps, arrays["eval_return"], rows,
                                   plan.configs, plan.swept, self.labels)
      summ.write(self.out, summary)
    if self.out is not None:  # orbax: every process takes part in a save
      self._save_best(best, best_result)
    _barrier("jaxrl-sweep-finished")
    n_div = sum(r["diverged"] for r in rows)
    if n_div:
      warnings.warn(training.DivergenceWarning(
          f"{n_div} of {self.K * self.S} runs diverged (see the 'diverged' column); "
          "their updates stopped at the first non-finite loss"), stacklevel=3)
    return SweepResult(plan, steps, arrays, ranking, best, best_result, self.out,
                       self.compile_s, self.run_s, len(self.devices), self.batches,
                       summary.get("plots", []))

  def _best_result(self, best):
    plan = self.plan
    if best not in self.best_states or len(self.best_states[best]) < self.S:
      return None
    per_seed = [self.best_states[best][s] for s in range(self.S)]
    # TrainResult keeps a seed axis only with several seeds.
    state = per_seed[0] if self.S == 1 else jax.tree.map(lambda *xs: jnp.stack(xs),
                                                         *per_seed)
    state = jax.tree.map(jnp.asarray, state)
    metrics = {k: np.stack([[self.lines[(best, s, e)].get(k, np.nan)
                             for e in range(plan.statics[best].num_evals)]
                            for s in range(self.S)]).astype(np.float64)
               for k in self.lines[(best, 0, 0)]}
    if self.S == 1:
      metrics = {k: v[0] for k, v in metrics.items()}
    return training.TrainResult(plan.algo, plan.env_name, plan.statics[best],
                              plan.hparams[best], state, metrics, self.S, plan.env,
                              plan.env_params, plan.spec)

  def _save_best(self, best, result):
    if result is None:
      return
    ck = Checkpoints(os.path.join(self.out, "best"), max_to_keep=1)
    # numpy (host) values: in a multi-host run orbax writes them from process 0.
    ck.save(int(result.config.num_evals), jax.tree.map(np.asarray, result.state),
            {"config": best, "settings": _jsonable(self.plan.settings[best]),
             "seeds": self.plan.seeds})
    ck.close()


def _barrier(name: str) -> None:
  """All processes of a multi-host run meet here (a no-op in one process)."""
  if jax.process_count() > 1:
    from jax.experimental import multihost_utils
    multihost_utils.sync_global_devices(name)


def _divisor_at_most(n: int, k: int) -> int:
  """The largest divisor of n that is <= k (chunks per program call)."""
  return max(d for d in range(1, min(n, k) + 1) if n % d == 0)
