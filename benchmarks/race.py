"""The robots race's rules (issue 36), fixed on 2026-12-20 before any run under them.

A figure is only worth what its rules are. Every rung of `benchmarks/robots.py`
obeys these, for both trainers alike:

- **Thresholds** (`THRESHOLDS`) are fixed here and never moved after results. Each is
  printed beside its measured zero-action return, and a rung whose threshold is not
  above that return is an error (`check_threshold`): reaching it shows no learning.
- **Caps** (each `Rung.cap_s` in robots.py) are fixed with them, on the same day.
- **A crossing is sustained** (`sustained_crossing`): two consecutive evaluations at
  or above the threshold; its time is the first of the two.
- **One evaluation protocol** (`EVAL_EPISODES`, `EVAL_SEED`): the deterministic
  policy over the same 16 fresh episodes (one fixed key) at every curve point of
  both trainers, by jaxrl's `evaluate_policy` on the same env. Evaluation seconds
  are reported apart; both training clocks include compile.
- **Seeds** (`REPORT_SEEDS`): the same three per side, interleaved in one invocation
  (Brax's first, jaxrl's first, Brax's second, ...). No tuning run used them
  (`TUNING_SEED_LIMIT`, `tuning_seeds`): the defaults were tuned on seeds 0-9.
  Report the median with min and max; a rung passes only if every jaxrl seed crosses.
- **Same settings** (`brax_ppo_kwargs`, `brax_sac_kwargs`): Brax's trainer given
  jaxrl's settings, mapped one to one, and the reverse (`jaxrl_ppo_settings`,
  `jaxrl_sac_settings`): jaxrl given Brax's published set. Each mapping returns
  what it could not map, in words; the report lists it. These columns run a fixed
  share (`SHARE`) of their budget.
"""

from __future__ import annotations

import functools
import glob
import math
import os
import tomllib
from typing import Iterable, Optional

import numpy as np

RULES_FIXED = "2026-12-20"
THRESHOLDS = {
    "ppo": {"inverted_pendulum": 950.0, "inverted_double_pendulum": 9000.0,
            "reacher": -60.0, "hopper": 1500.0, "halfcheetah": 2000.0, "ant": 2000.0},
    "sac": {"hopper": 1500.0, "halfcheetah": 2000.0},
}
REPORT_SEEDS = (1000, 1001, 1002)
TUNING_SEED_LIMIT = 1000     # every tuning run's seeds lie below this
EVAL_EPISODES = 16
EVAL_SEED = 20261220         # the key of the 16 episodes every evaluation runs
SHARE = 0.25                 # the share of the budget columns (b) and (c) run
# A key of the Brax kwargs the mappings return, not a train() argument: the robots
# suite then steps Brax's env through a clip of the action to [-1, 1], as jaxrl's
# Gaussian policies are stepped (Brax's actuators would clip to their ctrlrange,
# e.g. [-3, 3] on inverted_pendulum).
CLIP_ACTIONS = "clip_actions_to_unit_box"
TUNING_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "tuning")


# ------------------------------------------------------------------ crossing
def sustained_crossing(curve: dict, threshold: float
                       ) -> tuple[Optional[int], Optional[float]]:
  """(env steps, seconds) of the first of two consecutive curve points at or above
  `threshold`, or (None, None). A one-point spike does not count, nor does a last
  point with no second after it."""
  r = curve["eval_return"]
  for i in range(len(r) - 1):
    if r[i] >= threshold and r[i + 1] >= threshold:
      return curve["step"][i], curve["seconds"][i]
  return None, None


def check_threshold(env: str, threshold: float, zero_action_return: float) -> None:
  """Raises ValueError when the rung's threshold is not above the return of doing
  nothing: such a rung would time standing still, not learning."""
  if not threshold > zero_action_return:
    raise ValueError(
        f"{env if '/' in env else 'brax/' + env}: threshold {threshold:g} is not "
        f"above its zero-action return {zero_action_return:.1f}: reaching it shows no "
        "learning; fix a higher threshold before any run")


def spread(values: Iterable[Optional[float]]) -> dict:
  """{"median", "min", "max"} of per-seed values; None (never reached) counts as
  +inf, so a median of None means half the seeds or more never got there."""
  v = [np.inf if x is None else float(x) for x in values]
  if not v:
    return {"median": None, "min": None, "max": None}
  fin = lambda x: None if not np.isfinite(x) else float(x)
  return {"median": fin(float(np.median(v))), "min": fin(min(v)), "max": fin(max(v))}


# ------------------------------------------------------------------ seeds
def file_seeds(path: str) -> set:
  """The seeds a `jaxrl sweep` TOML file runs: `seeds = N` is 0..N-1, a list is
  itself (as `jaxrl.sweeps.plan` reads it)."""
  with open(path, "rb") as f:
    seeds = tomllib.load(f).get("seeds", 3)
  return set(range(seeds)) if isinstance(seeds, int) else set(seeds)


def tuning_seeds(folder: str = TUNING_DIR) -> dict:
  """file name -> the seeds it ran, for every tuning file in `folder`."""
  return {os.path.basename(p): file_seeds(p)
          for p in sorted(glob.glob(os.path.join(folder, "*.toml")))}


def check_seed_split(report: Iterable[int] = REPORT_SEEDS,
                     tuning: Optional[dict] = None) -> None:
  """Raises ValueError when a reporting seed is one a tuning file ran, or a tuning
  file ran a seed at or above TUNING_SEED_LIMIT (where reporting seeds live)."""
  tuning = tuning_seeds() if tuning is None else tuning
  report = set(report)
  for name, seeds in tuning.items():
    if seeds & report:
      raise ValueError(f"tuning file {name} ran reporting seeds "
                       f"{sorted(seeds & report)}: a reported seed chose a default")
    if seeds and max(seeds) >= TUNING_SEED_LIMIT:
      raise ValueError(f"tuning file {name} runs seed {max(seeds)} >= "
                       f"{TUNING_SEED_LIMIT}: tuning seeds stay below the reporting "
                       "range")
  if min(report) < TUNING_SEED_LIMIT:
    raise ValueError(f"reporting seeds {sorted(report)} must be >= {TUNING_SEED_LIMIT}")


# ------------------------------------------------------------------ same settings
def _activation(name: str):
  """jaxrl's activation by name, the same flax function Brax's MLPs then use."""
  from jaxrl.deep import networks  # pylint: disable=import-outside-toplevel
  return networks.ACTIVATIONS[name]


def share_of(total: int, num_evals: int, share: float) -> tuple[int, int]:
  """(steps, curve points) of a run cut to `share` of a `total`-step budget with
  `num_evals` points: the first k = ceil(share x num_evals) of its points (at least
  2, so that a sustained crossing can be read), at the same spacing in steps as the
  whole run's, so both trainers' curves are read at the same env steps."""
  k = min(num_evals, max(2, math.ceil(num_evals * share)))
  return int(total) * k // num_evals, k


def brax_ppo_kwargs(s: dict, share: float = 1.0) -> tuple[dict, list]:
  """(brax.training.agents.ppo.train keyword arguments, what cannot be mapped) for
  jaxrl's PPO settings `s` (Config and HParams fields by name, `env_kwargs`).

  One update of each: num_envs envs step num_steps (Brax: unroll_length) steps, and
  the batch is cut into num_minibatches for update_epochs passes, so Brax's
  batch_size x num_minibatches = num_envs (one unroll per env and update). The
  policy is jaxrl's: a Gaussian with a state-independent, learned log std
  (distribution_type "normal", noise_std_type "log"), orthogonal initialisation
  (gain sqrt 2; 0.01 on the mean layer)."""
  # pylint: disable=import-outside-toplevel
  import jax
  from brax.training.agents.ppo import networks as ppo_networks
  n, mb = s["num_envs"], s["num_minibatches"]
  unmapped = []
  if n % mb:
    raise ValueError(f"num_minibatches={mb} must divide num_envs={n} for Brax's "
                     "minibatches of whole env trajectories")
  hidden = tuple(s["hidden"])
  ortho = jax.nn.initializers.orthogonal
  factory = functools.partial(
      ppo_networks.make_ppo_networks, policy_hidden_layer_sizes=hidden,
      value_hidden_layer_sizes=tuple(s.get("value_hidden") or hidden),
      activation=_activation(s["activation"]),
      distribution_type="normal", noise_std_type="log",
      init_noise_std=float(np.exp(s["log_std_init"])),
      policy_network_kernel_init_fn=ortho,
      policy_network_kernel_init_kwargs={"scale": float(np.sqrt(2))},
      mean_kernel_init_fn=ortho, mean_kernel_init_kwargs={"scale": 0.01},
      value_network_kernel_init_fn=ortho,
      value_network_kernel_init_kwargs={"scale": float(np.sqrt(2))})
  env_kwargs = s.get("env_kwargs") or {}
  steps, k = share_of(s["total_steps"], s["num_evals"], share)
  repeat = env_kwargs.get("action_repeat", 1)
  kwargs = dict(
      # Brax counts env steps in physics steps (actions x action_repeat); jaxrl's
      # total_steps counts actions: the same number of actions.
      num_timesteps=steps * repeat, num_evals=k + 1,   # + Brax's untrained point
      episode_length=1000,
      action_repeat=repeat, num_envs=n,
      unroll_length=s["num_steps"], batch_size=n // mb, num_minibatches=mb,
      num_updates_per_batch=s["update_epochs"], learning_rate=s["lr"],
      discounting=s["gamma"], gae_lambda=s["gae_lambda"],
      clipping_epsilon=s["clip_eps"], entropy_cost=s["ent_coef"],
      vf_loss_coefficient=s["vf_coef"], max_grad_norm=s["max_grad_norm"],
      normalize_observations=s["normalize_obs"],
      normalize_advantage=s["normalize_advantages"], reward_scaling=1.0,
      # Not bootstrap_on_timeout: it reads info["time_out"], which of Brax's envs
      # only inverted_pendulum sets, and to its termination flag (every fall would
      # be bootstrapped as a time-out); the others lack it (a KeyError). Brax's GAE
      # handles time limits itself, from EpisodeWrapper's info["truncation"].
      bootstrap_on_timeout=False, network_factory=factory, max_devices_per_host=1)
  kwargs[CLIP_ACTIONS] = True   # jaxrl clips the Gaussian sample to [-1, 1] env-side
  if s["value_clipping"]:
    kwargs["clipping_epsilon_value"] = s["clip_eps"]
  if s["anneal_lr"]:
    unmapped.append("lr annealing (jaxrl: linear to 0 over the run; Brax: constant)")
  if s.get("anneal_clip"):
    unmapped.append("clip annealing (jaxrl: clip_eps linear to 0; Brax: constant)")
  if s["normalize_reward"]:
    unmapped.append("reward normalisation (jaxrl: running return std; Brax: none, "
                    "reward_scaling 1)")
  unmapped += ["time-limit truncation (jaxrl bootstraps from V(final obs); Brax "
               "masks the truncated step out of its GAE)",
               "advantages (Brax recomputes GAE with the current value net in every "
               "minibatch step; jaxrl once per rollout)",
               "minibatches (jaxrl: shuffled transitions; Brax: whole env "
               "trajectories)",
               "the value head's initial gain (jaxrl 1.0; Brax sqrt 2, its hidden "
               "layers')"]
  return kwargs, unmapped


def jaxrl_ppo_settings(h: dict, share: float = 1.0) -> tuple[dict, list]:
  """(jaxrl PPO settings, what cannot be mapped) for Brax's PPO set `h` (the
  train() keyword arguments; missing ones take train()'s defaults).

  Brax collects batch_size x num_minibatches env trajectories of unroll_length per
  update from num_envs envs, so each env steps unroll_length x that / num_envs
  steps: jaxrl's num_steps. GAE runs over each whole rollout (Brax cuts it at every
  unroll_length, bootstrapping there from V)."""
  n = h["num_envs"]
  trajectories = h.get("batch_size", 32) * h.get("num_minibatches", 16)
  if trajectories % n:
    raise ValueError(f"batch_size x num_minibatches = {trajectories} is not a "
                     f"multiple of num_envs = {n}")
  unroll = h.get("unroll_length", 10)
  # Brax rounds each curve point up to whole updates of `batch` actions; its
  # num_timesteps counts physics steps (actions x action_repeat), jaxrl's actions.
  batch, evals = unroll * trajectories, max(h.get("num_evals", 1) - 1, 1)
  actions = h["num_timesteps"] // h.get("action_repeat", 1)
  per_point = math.ceil(actions / (evals * batch)) * batch
  _, k = share_of(actions, evals, share)
  s = {"total_steps": per_point * k, "num_evals": k, "num_envs": n,
       "num_steps": batch // n, "num_minibatches": h.get("num_minibatches", 16),
       "update_epochs": h.get("num_updates_per_batch", 2),
       "lr": h.get("learning_rate", 1e-4), "gamma": h.get("discounting", 0.9),
       "gae_lambda": h.get("gae_lambda", 0.95),
       "clip_eps": h.get("clipping_epsilon", 0.3),
       "ent_coef": h.get("entropy_cost", 1e-4),
       "vf_coef": h.get("vf_loss_coefficient", 0.5),
       "max_grad_norm": h.get("max_grad_norm") or 1e10,
       "normalize_obs": h.get("normalize_observations", False),
       "normalize_advantages": h.get("normalize_advantage", True),
       "normalize_reward": False, "anneal_lr": False, "anneal_clip": False,
       "value_clipping": False,
       # train()'s default networks: policy 4x32, value 5x256, swish
       "hidden": (32,) * 4, "value_hidden": (256,) * 5, "activation": "swish"}
  if h.get("action_repeat", 1) > 1:
    s["env_kwargs"] = {"action_repeat": h["action_repeat"]}
  unmapped = ["initialisation (Brax: lecun_uniform; jaxrl: orthogonal)",
              "tanh-normal policy with a state-dependent std (jaxrl: Gaussian, "
              "state-independent log std, log_std_init 0)",
              "GAE horizon (Brax cuts each env's rollout at every unroll_length; "
              "jaxrl runs GAE over num_steps)",
              "minibatches (Brax: whole trajectories; jaxrl: shuffled transitions)"]
  if h.get("reward_scaling", 1.0) != 1.0:
    unmapped.append(f"reward_scaling {h['reward_scaling']:g} (jaxrl PPO has no "
                    "constant reward scale)")
  unmapped.append("time-limit truncation (Brax masks the truncated step out of its "
                  "GAE; jaxrl bootstraps from V(final obs))")
  return s, unmapped


def brax_sac_kwargs(s: dict, share: float = 1.0) -> tuple[dict, list]:
  """(brax.training.agents.sac.train keyword arguments, what cannot be mapped) for
  jaxrl's SAC settings `s`. jaxrl steps num_envs envs and every train_every such
  steps takes updates_per_step gradient steps; Brax takes grad_updates_per_step
  gradient steps after every step of its num_envs envs."""
  # pylint: disable=import-outside-toplevel
  from brax.training.agents.sac import networks as sac_networks
  if s["updates_per_step"] % s["train_every"]:
    raise ValueError(f"updates_per_step={s['updates_per_step']} is not a multiple of "
                     f"train_every={s['train_every']}: Brax cannot take a fraction "
                     "of a gradient step per env step")
  factory = functools.partial(sac_networks.make_sac_networks,
                              hidden_layer_sizes=tuple(s["hidden"]),
                              activation=_activation(s["activation"]),
                              q_network_layer_norm=bool(s.get("critic_layer_norm")))
  env_kwargs = s.get("env_kwargs") or {}
  steps, k = share_of(s["total_steps"], s["num_evals"], share)
  repeat = env_kwargs.get("action_repeat", 1)
  kwargs = dict(
      num_timesteps=steps * repeat, num_evals=k + 1,   # physics steps, as Brax counts
      episode_length=1000,
      action_repeat=repeat, num_envs=s["num_envs"],
      batch_size=s["batch_size"],
      grad_updates_per_step=s["updates_per_step"] // s["train_every"],
      learning_rate=s["lr"], discounting=s["gamma"], tau=s["tau"],
      reward_scaling=s["reward_scale"], min_replay_size=s["learning_starts"],
      max_replay_size=min(s["buffer_size"], s["total_steps"]),
      normalize_observations=s["normalize_obs"], network_factory=factory,
      max_devices_per_host=1)
  unmapped = ["warm-up actions (jaxrl: uniform random for learning_starts steps; "
              "Brax: its initial policy's samples for min_replay_size)",
              "target entropy (Brax: -0.5 |A|, fixed in its loss; jaxrl: "
              f"{s['target_entropy_per_dim']:g} |A|)"]
  if s["actor_every"] != 1:
    unmapped.append(f"actor_every {s['actor_every']} (Brax steps its actor on every "
                    "gradient step)")
  if not s["autotune"] or s["init_alpha"] != 1.0:
    unmapped.append("the temperature (Brax: learned from alpha 1)")
  if s.get("n_step", 1) != 1:
    unmapped.append(f"n_step {s['n_step']} (Brax's SAC targets are one-step)")
  return kwargs, unmapped


def jaxrl_sac_settings(h: dict, share: float = 1.0) -> tuple[dict, list]:
  """(jaxrl SAC settings, what cannot be mapped) for Brax's SAC set `h`."""
  steps, k = share_of(h["num_timesteps"] // h.get("action_repeat", 1),
                      max(h.get("num_evals", 1) - 1, 1), share)   # actions
  s = {"total_steps": steps, "num_evals": k, "num_envs": h.get("num_envs", 1), "batch_size": h.get("batch_size", 256),
       "train_every": 1, "updates_per_step": h.get("grad_updates_per_step", 1),
       "learning_starts": h.get("min_replay_size", 0),
       "buffer_size": h.get("max_replay_size") or 1_000_000,
       "lr": h.get("learning_rate", 1e-4), "gamma": h.get("discounting", 0.9),
       "tau": h.get("tau", 0.005), "reward_scale": h.get("reward_scaling", 1.0),
       "normalize_obs": h.get("normalize_observations", False),
       "hidden": (256, 256), "activation": "relu", "actor_every": 1,
       "target_entropy_per_dim": -0.5}
  if h.get("action_repeat", 1) > 1:
    s["env_kwargs"] = {"action_repeat": h["action_repeat"]}
  unmapped = ["warm-up actions (Brax: its initial policy's samples; jaxrl: uniform "
              "random)"]
  return s, unmapped


# ------------------------------------------------------------------ field scale
# The returns the field publishes for Brax's robots, and the goals of a 60-minute
# run here (3 seeds vmapped, compile included, every seed holding the goal for two
# evaluations). Found 2026-12-20; "best of 288" figures are the last reward of the
# best run in Brax's own sweep files (the 2021 engine, before the generalized /
# positional backends), "read off" ones are approximate.
FIELD_GOALS = {"ant": 6000.0, "halfcheetah": 6000.0, "hopper": 2500.0}
_SWEEPS = "google/brax datasets/ppo_{}_steps.tar.gz @ 874f985 (2021-06-07)"
PUBLISHED = {
    "ant": [
        (8274.5, "Brax PPO, best of 288 sweep runs, 500M steps, 1125 s on an "
                 "accelerator", _SWEEPS.format("500_million")),
        (5418.8, "Brax PPO, best of 288 sweep runs, 9.8M steps, 73 s",
         _SWEEPS.format("10_million")),
        (6850.0, "Brax training notebook PPO, 25M steps, read off its plot "
                 "(train 78 s)", "google/brax notebooks/training.ipynb @ 034c6da "
                                 "(2022-06-21)"),
        (8000.0, "Brax's notebook '~8000 in about 80 s' (TPU); CleanRL's Brax PPO "
                 "6000 in about 100 s on a GPU", "vwxyzjn/cleanrl pull request 313 "
                                               "(2022-11-06)")],
    "halfcheetah": [
        (8710.3, "Brax PPO, best of 288 sweep runs, 500M steps, 1366 s",
         _SWEEPS.format("500_million")),
        (4426.5, "Brax PPO, best of 288 sweep runs, 9.8M steps, 88 s",
         _SWEEPS.format("10_million"))],
    # Neither Brax's paper, README, sweep files nor notebook outputs give a hopper
    # return (the notebook trains hopper with SAC but saved only ant's output).
    "hopper": [],
}


def field_goal(robot: str) -> float:
  """The goal of `robot`'s field-scale run: FIELD_GOALS, or the highest published
  return where that is lower (none published: the goal stands)."""
  published = [x for x, _, _ in PUBLISHED[robot]]
  return min(FIELD_GOALS[robot], max(published)) if published else FIELD_GOALS[robot]
