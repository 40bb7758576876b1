"""`jaxrl.TrainResult`: what `jaxrl.train` returns (the learner's final state,
its learning curve, and the policy, evaluation, export, render and save of it),
with the checks of the keys and seeds its methods take."""

from __future__ import annotations

import dataclasses
from typing import Any, Optional

import jax
import numpy as np

import envs
from envs import checks
from jaxrl.algorithms import AlgoSpec, as_leaves
from jaxrl.runtime import compiled
from jaxrl.evaluation import evaluate_policy


class DivergenceWarning(RuntimeWarning):
  """A run's loss or parameters became non-finite; updates stopped there."""


@dataclasses.dataclass
class TrainResult:
  """What `jaxrl.train` returns. With num_seeds > 1 every array has a leading seed axis.

  Attributes:
    algo: the learner's name in `jaxrl.ALGORITHMS`.
    env_name: the env's registry name (or the name of an (env, params) pair's env).
    config: the learner's static settings (its `Config`).
    hparams: its traced hyperparameters (its `HParams`).
    state: the final train state (a pytree of jax arrays).
    metrics: the learning curve, numpy arrays [num_evals] ([num_seeds, num_evals]).
    num_seeds: 1, or the size of the leading seed axis.
    env: the `envs.Environment` trained on.
    env_params: its params.
    spec: the learner's `jaxrl.algorithms.AlgoSpec`.
    env_key: how compiled programs key the env (`jaxrl.runtime.compiled`); None: the env
      object's fingerprint.
    env_kwargs: the `envs.make` arguments of a registry env (None: none, or an
      (env, params) pair).

  `save(path)` writes it whole (`jaxrl.load(path)` reads it back) and
  `jaxrl.train(algo, env, init=result, total_steps=M)` trains on from its state.
  """
  algo: str
  env_name: str
  config: Any
  hparams: Any
  state: Any
  metrics: dict
  num_seeds: int
  env: Any = dataclasses.field(repr=False, default=None)
  env_params: Any = dataclasses.field(repr=False, default=None)
  spec: AlgoSpec = dataclasses.field(repr=False, default=None)
  env_key: Any = dataclasses.field(repr=False, default=None)
  env_kwargs: Optional[dict] = dataclasses.field(repr=False, default=None)
  # Built on first use; not constructor arguments, so `dataclasses.replace` starts
  # them afresh (a replaced config, env or params must not reuse them).
  _key: Any = dataclasses.field(init=False, repr=False, compare=False, default=None)
  _policy_fn: Any = dataclasses.field(init=False, repr=False, compare=False,
                                      default=None)
  _sample_fn: Any = dataclasses.field(init=False, repr=False, compare=False,
                                      default=None)
  _obs_space: Any = dataclasses.field(init=False, repr=False, compare=False,
                                      default=None)

  def __repr__(self) -> str:
    """One short line: what ran and where it ended (the arrays stay attributes:
    .state, .metrics, .params; printing them all would dump the replay buffer)."""
    m = self.metrics
    steps = np.asarray(m.get("step", [0]))[..., -1]
    finals = np.atleast_1d(np.asarray(m.get("eval_return", [np.nan]))[..., -1])
    rets = ", ".join(f"{x:.4g}" for x in finals[:8]) + (", ..." if finals.size > 8 else "")
    return (f"TrainResult(algo={self.algo!r}, env={self.env_name!r}, "
            f"seeds={self.num_seeds}, steps={int(np.max(steps)):,}, "
            f"final eval_return=[{rets}])")

  @property
  def diverged_at(self) -> Optional[int]:
    """Env step of the first non-finite update (the largest over seeds), or None."""
    d = self.metrics.get("diverged_at")
    if d is None or int(np.max(d)) < 0:
      return None
    return int(np.max(d))

  @property
  def params(self) -> Any:
    """The learned parameters (a Q table for tabular learners)."""
    return self.spec.learned(self.state)

  @property
  def q(self) -> np.ndarray:
    """The learned Q table [S, A] ([num_seeds, S, A]) of a tabular learner."""
    if not hasattr(self.state, "q"):
      raise AttributeError(f"{self.algo} learns no Q table")
    return np.asarray(self.state.q)

  @property
  def recurrent(self) -> bool:
    """Whether the policy carries a recurrent core's state (core "gru" or "lstm"):
    then `policy` takes and returns a carry (see `jaxrl.deep.memory`)."""
    return getattr(self.config, "core", "none") != "none"

  def initial_carry(self, batch_shape: Any = ()) -> tuple:
    """A recurrent policy's carry for `batch_shape` episodes at their first
    observation: (core, first), numpy (see `jaxrl.deep.memory`)."""
    if not self.recurrent:
      raise ValueError(f"this {self.algo} policy is feed-forward (core='none'): it has "
                       "no carry")
    from jaxrl.deep import memory
    return memory.initial_carry(self, batch_shape)

  def policy_episode(self, obs: Any) -> np.ndarray:
    """A recurrent policy's deterministic actions [T, ...] for one episode's
    observations [T, ...] (or [T, B, ...]), from its first step: no carry to keep."""
    if not self.recurrent:
      raise ValueError(f"this {self.algo} policy is feed-forward: use policy(obs)")
    from jaxrl.deep import memory
    return memory.policy_episode(self, obs)

  def policy(self, obs: Any, deterministic: bool = True,
             key: Optional[Any] = None, carry: Any = None) -> Any:
    """Actions for raw observations as the env emits them.

    deterministic=True (the default): the greedy action of a Q table or Q-network,
    the argmax or mean action of an actor-critic. deterministic=False: an action
    drawn with `key` (a PRNG key, required) from the policy the learner acts with:
    a categorical or Gaussian draw (PPO, A2C, REINFORCE; Box draws clipped onto the
    bounds as in the rollout), epsilon-greedy at the schedule's epsilon where the
    run ended (DQN, q_learning, sarsa), the squashed Gaussian (SAC) or the mean
    plus exploration noise (TD3). Observation normalisers are applied as in
    training. One key draws independent actions for every observation of a batch
    (and every seed: it is split over seeds); the same key gives the same actions.

    numpy in, numpy out; any leading batch axes. With num_seeds > 1 the result
    gains a leading seed axis: every seed's policy acts on the same observations.
    A recurrent policy (`recurrent`) returns (actions, carry): pass the carry back
    with the next observations (carry=None: the observations start their episodes;
    see `initial_carry`, `policy_episode` and `jaxrl.deep.memory`).
    The jitted policy is built once per result and shared by results of the same
    static setting (`jaxrl.runtime.compiled`): a call is one dispatch, traced again only
    for a new observation shape.
    """
    if not isinstance(deterministic, (bool, np.bool_)):
      raise TypeError(f"deterministic must be True or False, got {deterministic!r}")
    if self.recurrent:
      from jaxrl.deep import memory
      if deterministic and key is not None:
        raise ValueError("key is for policy(obs, deterministic=False): the "
                         "deterministic policy draws nothing")
      return memory.policy(self, obs, bool(deterministic),
                           None if deterministic else _check_key(key), carry)
    if carry is not None:
      raise ValueError(f"carry is for a recurrent policy (core 'gru' or 'lstm'); this "
                       f"{self.algo} policy is feed-forward")
    if not deterministic:
      key = _check_key(key)
      return self._sample(self._checked_obs(obs), key)
    if key is not None:
      raise ValueError("key is for policy(obs, deterministic=False): the deterministic "
                       "policy draws nothing")
    obs = self._checked_obs(obs)
    if self._policy_fn is None:
      self._policy_fn = compiled.Bound("policy", self._static_key(), self._build_policy,
                                       self.env_params)
    return np.asarray(self._policy_fn(self.state, obs))

  def _checked_obs(self, obs: Any) -> np.ndarray:
    """Raw observations of this result's env (a clear error for others)."""
    obs = np.asarray(obs)
    space = self._observation_space()
    if isinstance(space, envs.Discrete):
      if obs.dtype.kind not in "iu" or (obs.size and (obs.min() < 0 or obs.max() >= space.n)):
        raise ValueError(f"observations of {self.env_name} are state indices in "
                         f"[0, {space.n}), got {obs.dtype} values")
    elif obs.shape[-len(space.shape):] != space.shape:
      raise ValueError(f"observations of {self.env_name} have shape {space.shape}, got "
                       f"{obs.shape}")
    return obs

  def _sample(self, obs: np.ndarray, key: Any) -> np.ndarray:
    """Actions drawn from the learner's acting policy, jitted once per static setting."""
    spec, config, env, num_seeds = self.spec, self.config, self.env, self.num_seeds
    if spec.make_sample_policy is None:
      raise ValueError(f"{self.algo} defines no stochastic policy; use "
                       "policy(obs) (deterministic)")

    def build(env_params):
      fn = spec.make_sample_policy(config, env, env_params)
      if num_seeds == 1:
        return fn
      return lambda state, hp, obs, key: jax.vmap(fn, in_axes=(0, None, None, 0))(
          state, hp, obs, jax.random.split(key, num_seeds))

    if self._sample_fn is None:
      self._sample_fn = (compiled.Bound("sample_policy", self._static_key(), build,
                                        self.env_params), as_leaves(self.hparams))
    fn, hp = self._sample_fn
    return np.asarray(fn(self.state, hp, obs, key))

  def _observation_space(self):
    if self._obs_space is None:
      self._obs_space = self.env.observation_space(self.env_params)
    return self._obs_space

  def _static_key(self) -> tuple:
    """What every program of this result depends on besides the env params."""
    if self._key is None:
      env_key = self.env_key if self.env_key is not None else compiled.fingerprint(
          self.env)
      self._key = (self.algo, compiled.Identity(self.spec), env_key,
                   compiled.fingerprint(self.config), self.num_seeds)
    return self._key

  def _build_policy(self, env_params):
    fn = self.spec.make_policy(self.config, self.env, env_params)
    return jax.vmap(fn, in_axes=(0, None)) if self.num_seeds > 1 else fn

  def save(self, path: str) -> str:
    """Writes the whole result to the folder `path` (orbax; see `jaxrl.policy_io.saving`): the
    train state with optimiser, normaliser, replay buffer, PRNG keys and counters,
    the learning curve and the settings. `jaxrl.load(path)` reads it back, and
    `jaxrl.train(algo, env, init=jaxrl.load(path), total_steps=M)` trains on."""
    from jaxrl.policy_io.saving import save
    return save(self, path)

  def export(self, path: str, seed_index: int = 0) -> str:
    """The deterministic policy (normaliser included) as a StableHLO file that
    `jaxrl.load_policy(path)` runs with jax and numpy only; see `jaxrl.policy_io.export`."""
    from jaxrl.policy_io.export import export_policy
    return export_policy(self, path, seed_index=seed_index)

  def render(self, path: str, episodes: int = 1, *, seed: int = 0,
             seed_index: int = 0) -> str:
    """Episodes of the deterministic policy as .mp4/.gif (.html for Brax envs);
    see `jaxrl.policy_io.video`."""
    from jaxrl.policy_io.video import render_episodes
    return render_episodes(self, path, episodes, seed=seed, seed_index=seed_index)

  def evaluate(self, episodes: int = 100, seed: int = 0) -> np.ndarray:
    """Mean undiscounted return of the deterministic policy over `episodes` episodes
    (per seed with num_seeds > 1). Compiled once per static setting and episodes."""
    episodes = checks.int_at_least(episodes, "episodes", 1)
    seed = _check_seed(seed, 1)
    env, config, spec, num_seeds = self.env, self.config, self.spec, self.num_seeds

    def build(env_params):
      if self.recurrent:
        from jaxrl.deep import memory
        run = memory.evaluate_fn(spec, config, env, env_params, episodes)
        return jax.vmap(run, in_axes=(0, None)) if num_seeds > 1 else run
      policy = spec.make_policy(config, env, env_params)

      def run(state, seed):
        return evaluate_policy(env, env_params, episodes, lambda obs: policy(state, obs),
                               jax.random.PRNGKey(seed))
      return jax.vmap(run, in_axes=(0, None)) if num_seeds > 1 else run

    fn = compiled.Bound("evaluate", (self._static_key(), episodes), build, self.env_params)
    return np.asarray(fn(self.state, np.uint32(seed)))   # every seed < 2**32 fits


def _check_key(key: Any) -> Any:
  """One PRNG key: a raw uint32 key (`jax.random.PRNGKey`) or a typed one
  (`jax.random.key`)."""
  if key is None:
    raise ValueError("policy(obs, deterministic=False) draws actions at random: pass "
                     "key=, e.g. key=jax.random.PRNGKey(0)")
  if isinstance(key, jax.Array) and jax.dtypes.issubdtype(key.dtype,
                                                          jax.dtypes.prng_key):
    if key.shape != ():
      raise ValueError(f"key must be one PRNG key, got a typed key array of shape "
                       f"{key.shape}")
    return key
  k = key if isinstance(key, jax.Array) else np.asarray(key)
  if k.dtype != np.uint32 or k.ndim != 1:
    raise TypeError(f"key must be one PRNG key (jax.random.PRNGKey(seed) or "
                    f"jax.random.key(seed)), got a {k.dtype} array of shape {k.shape}")
  return k


def _check_seed(seed: Any, num_seeds: int) -> int:
  """seed, seed + 1, ..., seed + num_seeds - 1 must be PRNG seeds: `checks.seed`,
  the range sweeps take too (train passes them to the program as uint32)."""
  seed = checks.seed(seed)
  checks.seed(seed + num_seeds - 1, f"seed + num_seeds - 1 (seed={seed}, "
              f"num_seeds={num_seeds})")
  return seed
