"""What a rollout step costs on XLA:CPU, counted (not timed), so a regression fails.

XLA:CPU runs a compiled program as a sequence of kernels ("thunks"): every
top-level instruction of a computation that is not a parameter, tuple, constant
or bitcast; a loop runs its body's kernels once per trip; a small loop XLA
compiles into one kernel (`xla_cpu_small_call`) counts 1. For PPO on CartPole
with 4 envs the kernels are microseconds or less, so their number is the cost.
Counted before the throughput work (issue 15): 82 kernels per rollout step (1
seed) and 524 (16 seeds vmapped: jax's Threefry loops and the pool's lax.cond,
which vmap turns into running both branches), 162 per PPO minibatch step
(PureJaxRL's own ppo.py: 193 per rollout step, 613 for 16 seeds; 151).
"""

import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import envs
from jaxrl import algorithms
from jaxrl.deep import _xla, common, ppo
from jaxrl.deep import rollout as ro

TRIVIAL = {"parameter", "get-tuple-element", "tuple", "constant", "bitcast"}


# ------------------------------------------------------------- counting kernels
def _computations(text: str) -> dict:
  """{name: [instruction lines]} of an optimised HLO module's text."""
  comps, name = {}, None
  for line in text.splitlines():
    if not line.startswith(" ") and line.rstrip().endswith("{") and "(" in line:
      name = re.match(r"^(?:ENTRY )?%?([^\s(]+)", line).group(1)
      comps[name] = []
    elif line.startswith("}"):
      name = None
    elif name and " = " in line:
      comps[name].append(line.strip())
  return comps


def _opcode(line: str) -> str:
  rhs, depth = line.split(" = ", 1)[1], 0
  for i, c in enumerate(rhs):   # skip the result shape (tuples hold spaces)
    depth += c in "({[" and 1 or -(c in ")}]")
    if c == " " and depth == 0:
      break
  m = re.match(r"\s*([\w\-]+)\(", rhs[i:])
  return m.group(1) if m else "?"


def _attr(line: str, name: str) -> str:
  return re.search(name + r"=%?([^\s,]+)", line).group(1)


def _kernels(comps: dict, name: str) -> int:
  """Kernels one run of computation `name` executes (a conditional: its cheaper branch)."""
  total = 0
  for line in comps[name]:
    op = _opcode(line)
    if op in TRIVIAL:
      continue
    if op == "while":
      trips = int(re.search(r'known_trip_count":\{"n":"(\d+)"', line).group(1))
      total += trips * (_kernels(comps, _attr(line, "body"))
                        + _kernels(comps, _attr(line, "condition")))
    elif op == "call" and "xla_cpu_small_call" not in line:
      total += _kernels(comps, _attr(line, "to_apply"))
    elif op == "conditional":
      branches = re.search(r"branch_computations=\{([^}]*)\}", line).group(1)
      total += 1 + min(_kernels(comps, b.strip().lstrip("%")) for b in branches.split(","))
    else:
      total += 1
  return total


def loop_kernels(compiled_text: str, trips: int) -> int:
  """Kernels per iteration of the costliest loop of `trips` iterations."""
  comps = _computations(compiled_text)
  bodies = [_attr(line, "body") for lines in comps.values() for line in lines
            if _opcode(line) == "while" and f'"n":"{trips}"' in line]
  assert bodies, f"no loop of {trips} trips in the program"
  return max(_kernels(comps, b) for b in bodies)


# ------------------------------------------------------------- PPO on CartPole
def _ppo_cartpole(num_steps: int):
  spec = algorithms.ALGORITHMS["ppo"]
  env, params = envs.make("gymnax/CartPole-v1")
  # 2 epochs, so that the 4-trip loop is the minibatch loop.
  config, hp = algorithms.split_settings(spec, {"num_envs": 4, "num_steps": num_steps,
                                                "update_epochs": 2})
  ac = ro.make_actor_critic(env, params, config)
  hp = algorithms.as_leaves(hp)
  init = lambda k: common.init_actor_critic(ac, common.optimizer(hp, step=False, eps=1e-5), k, hp)
  return config, hp, ac, init


T = 24   # rollout steps: the loop body, not the trip count, is what is counted


@pytest.mark.parametrize("seeds, bound", [(1, 48), (16, 48)])
def test_rollout_step_kernels(seeds, bound):
  # Now 42 (1 seed) and 39 (16 seeds) kernels per step: the fused Threefry keys,
  # reset-every-step auto-reset (no branch) and the transition written by kind.
  _, _, ac, init = _ppo_cartpole(T)
  keys = jax.random.split(jax.random.PRNGKey(0), seeds)
  state = jax.vmap(init)(keys) if seeds > 1 else init(keys[0])

  def run(s):
    return common.rollout(ac, s, T)
  fn = jax.vmap(run) if seeds > 1 else run
  n = loop_kernels(jax.jit(fn).lower(state).compile().as_text(), T)
  assert n <= bound, f"{n} kernels per rollout step (bound {bound})"


def test_ppo_minibatch_step_kernels():
  # 86 at this size with Adam on the raveled parameters (144 with kernels per
  # layer's leaf; 104 and 162 at PureJaxRL's 128-step rollouts).
  config, hp, ac, init = _ppo_cartpole(T)
  state = init(jax.random.PRNGKey(0))
  text = jax.jit(lambda s: ppo.update(ac, config, 10, hp, s)).lower(state).compile().as_text()
  n = loop_kernels(text, config.num_minibatches)
  assert n <= 100, f"{n} kernels per PPO minibatch step (bound 100)"


# ------------------------------------------------------------- fused keys
def test_fused_keys_give_jax_randoms_bits():
  # Every jax.random draw on a fused key equals the draw on the raw key, bit for
  # bit (so fusing changed no run), eager, under jit and under vmap.
  key = jax.random.PRNGKey(2024)
  draws = {
      "split": lambda k: jax.random.key_data(jax.random.split(k, 5)) if
      jax.dtypes.issubdtype(k.dtype, jax.dtypes.prng_key) else jax.random.split(k, 5),
      "fold_in": lambda k: _xla.unfused_key(jax.random.fold_in(k, 7)),
      "uniform": lambda k: jax.random.uniform(k, (3, 5)),
      "normal": lambda k: jax.random.normal(k, (4, 2)),
      "categorical": lambda k: jax.random.categorical(k, jnp.zeros((6, 3))),
      "permutation": lambda k: jax.random.permutation(k, 64),
      "randint": lambda k: jax.random.randint(k, (9,), 0, 1000),
      "bits8": lambda k: jax.random.bits(k, (5,), jnp.uint8),
      "bits16": lambda k: jax.random.bits(k, (5,), jnp.uint16),
      "bits32": lambda k: jax.random.bits(k, (2, 3), jnp.uint32),
  }
  for name, draw in draws.items():
    want = np.asarray(draw(key))
    np.testing.assert_array_equal(np.asarray(draw(_xla.fused_key(key))), want, err_msg=name)
    got = jax.jit(lambda k: draw(_xla.fused_key(k)))(key)
    np.testing.assert_array_equal(np.asarray(got), want, err_msg=name)
  keys = jax.random.split(key, 3)
  np.testing.assert_array_equal(
      jax.vmap(lambda k: jax.random.uniform(_xla.fused_key(k), (4,)))(keys),
      jax.vmap(lambda k: jax.random.uniform(k, (4,)))(keys))
  # Round trip, and keys that are not raw Threefry data pass through untouched.
  np.testing.assert_array_equal(_xla.unfused_key(_xla.fused_key(key)), key)
  typed = jax.random.key(0)
  assert _xla.fused_key(typed) is typed and _xla.unfused_key(key) is key


def test_rollout_draws_as_with_raw_keys():
  # The whole rollout (policy samples, every-step resets) equals the same scan of
  # env_step on the raw key, leaf for leaf: fused keys and the packed transition
  # change no number.
  _, _, ac, init = _ppo_cartpole(T)
  state = init(jax.random.PRNGKey(5))
  carry = ro.Carry(state.obs, state.env_state, state.key)
  got = jax.jit(lambda p, c: ro.rollout(ac, p, c, T))(state.params, carry)
  want = jax.jit(lambda p, c: jax.lax.scan(lambda c, _: ro.env_step(ac, p, c), c, None,
                                           T))(state.params, carry)
  for g, w in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
    np.testing.assert_array_equal(np.asarray(g), np.asarray(w))
  # A dropped field is neither computed nor returned.
  _, traj = ro.rollout(ac, state.params, carry, 4, drop=("log_prob", "value"))
  assert traj.log_prob is None and traj.value is None and traj.reward.shape == (4, 4)


# ------------------------------------------------------------- tracing cost
def test_rollout_and_brax_env_trace_the_physics_once(monkeypatch):
  """Tracing is most of a Brax program's compile time (a generalized pipeline
  step costs seconds to trace): a rollout traces the env's step once (not once
  more for its output shapes), and building a Brax env runs no reset eagerly
  (Brax's observation_size does one op by op, 8 s on generalized)."""
  env, params = envs.make("brax/inverted_pendulum", backend="spring")
  brax_env = env.unwrapped.brax_env
  counts = {"reset": 0, "step": 0}
  cls = type(brax_env)

  def counted(name):
    orig = getattr(cls, name)
    def f(self, *a, **k):
      counts[name] += 1
      return orig(self, *a, **k)
    return f
  monkeypatch.setattr(cls, "reset", counted("reset"))
  monkeypatch.setattr(cls, "step", counted("step"))
  # Sizes another test's build left in this process would skip the one trace counted.
  monkeypatch.setattr(envs.core, "_BUILT_OBS_SIZES", {})
  env2, _ = envs.make("brax/inverted_pendulum", backend="spring")
  assert env2.observation_space(params).shape == (4,)
  env2.observation_space(params)
  assert counts["reset"] == 1 and counts["step"] == 0   # one trace, shape only
  env3, _ = envs.make("brax/inverted_pendulum", backend="spring")
  assert env3.observation_space(params).shape == (4,)
  assert counts["reset"] == 1                           # same build: none more
  spec = algorithms.ALGORITHMS["ppo"]
  config, hp = algorithms.split_settings(spec, {"num_envs": 4, "num_steps": 8})
  ac = ro.make_actor_critic(env, params, config)
  hp = algorithms.as_leaves(hp)
  state = common.init_actor_critic(ac, common.optimizer(hp, step=False, eps=1e-5),
                                   jax.random.PRNGKey(0), hp)
  counts.update(reset=0, step=0)
  jax.jit(lambda s: common.rollout(ac, s, 8)).trace(state)
  assert counts["step"] == 1, counts


def test_a_run_of_one_chunk_keeps_its_loops_off_the_top_of_the_program():
  # XLA drops a loop of one trip, and XLA:CPU spreads a top-level loop's small
  # kernels over its threads (measured 1.5x slower for PPO on CartPole, 1 seed).
  # `Program.train` with num_evals=1 runs its chunk inside a loop XLA keeps, and
  # gives what the plain one-trip scan gives, bit for bit.
  spec = algorithms.ALGORITHMS["ppo"]
  env, params = envs.make("gymnax/CartPole-v1")
  config, hp = algorithms.split_settings(spec, {"num_envs": 4, "num_steps": 8,
                                                "total_steps": 7 * 32, "num_evals": 1,
                                                "eval_episodes": 1})
  prog = spec.make_program(config, env, params)
  hp = algorithms.as_leaves(hp)
  key = jax.random.PRNGKey(4)
  new = jax.jit(prog.train).lower(key, hp).compile()
  text = new.as_text()
  comps = _computations(text)
  entry = re.search(r"^ENTRY %?([^\s(]+)", text, re.M).group(1)
  top = [line for line in comps[entry] if _opcode(line) == "while"]
  assert top and not any('"n":"7"' in line for line in top)   # the 7 updates: nested
  bodies = [_attr(line, "body") for line in top]
  assert any(_opcode(x) == "while" and '"n":"7"' in x for b in bodies for x in comps[b])
  old = jax.jit(lambda k, h: jax.lax.scan(lambda s, c: prog.chunk(s, h, c),
                                          prog.init(k, h), jnp.arange(1, dtype=jnp.int32)))
  for a, b in zip(jax.tree.leaves(old(key, hp)), jax.tree.leaves(new(key, hp))):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
