"""The on-policy rollout that PPO, A2C and REINFORCE share: T steps of N auto-reset envs.

    env = training_env(env, num_envs=N, normalize_obs=True, normalize_reward=False)
    carry, traj = rollout(ac, net_params, carry, T)   # traj: Transition of [T, N] leaves

Every stepped transition is a real one: a finished episode is replaced at once by
a fresh one (`envs.AutoReset`), so no budget goes to masked padding. Episode ends
inside the rollout are marked by `terminated` / `truncated`, and `final_obs` is the
observation each step really reached, so a learner bootstraps from V(final_obs)
at a time-limit cut and at the rollout's end, never at a termination.

Its keys and stored outputs go through two XLA:CPU workarounds (`_xla.fused_key`,
`_xla.packed_scan`): the same numbers as plain `jax.random` and `lax.scan`, fewer
kernels.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Optional

import chex
import jax
import jax.numpy as jnp

import envs
from jaxrl.deep import _xla
from jaxrl.deep import networks as nets
from jaxrl.deep import policy as pol


class ActorCritic(NamedTuple):
  """Static facts a policy-gradient learner acts with (closed over, not traced)."""
  spec: pol.PolicySpec
  net: nets.ActorCritic    # or nets.RecurrentActorCritic (`recurrent`)
  venv: envs.Environment   # the wrapped training env (N copies)
  params: Any              # env params
  recurrent: bool = False  # net(core, obs, first) -> (core, out), not net(obs) -> out


class Carry(NamedTuple):
  """What a rollout advances: the current observations, env state and PRNG key
  (and, with a recurrent core, its hidden state per env and which envs start an
  episode at the current observation)."""
  obs: chex.Array          # [N, ...] (normalised when the env normalises)
  env_state: Any
  key: chex.PRNGKey
  core: Any = None         # [N, core_size] (LSTM: (c, h)); None: feed-forward
  first: Any = None        # [N] bool: obs is its episode's first (the core restarts)


class Transition(NamedTuple):
  """One step of every env; a rollout stacks them to [T, N, ...]."""
  obs: chex.Array          # x_t, as the network saw it
  action: chex.Array       # u_t, raw (before mapping onto a Box's bounds)
  log_prob: chex.Array     # log pi_old(u_t | x_t)
  value: chex.Array        # V_old(x_t)
  reward: chex.Array       # r_t (scaled when the env normalises rewards)
  terminated: chex.Array
  truncated: chex.Array
  final_obs: chex.Array    # x'_t: the observation step t reached (before any reset)
  episode_return: chex.Array   # undiscounted return of an episode ending at t, else 0
  episode_done: chex.Array
  first: Any = None        # recurrent: x_t starts an episode (the loss replays it)
  core: Any = None         # recurrent: the core after step t (V(x'_t) reads it)


def training_env(env: envs.Environment, num_envs: int, normalize_obs: bool,
                 normalize_reward: bool = False, reward_gamma: float = 0.99):
  """N auto-reset copies with episode statistics and optional normalisers.

  EpisodeStats sits inside the reward normaliser, so reported returns are raw.
  The auto-reset draws on every step where `envs.cheap_reset(env)` (gymnax,
  tabular), from a pool else; the draws differ from the pool's, so such a run
  differs from a pooled run of the same seed.
  """
  venv = envs.learner_env(env, num_envs)
  if normalize_reward:
    venv = envs.NormalizeReward(venv, gamma=reward_gamma)
  return envs.NormalizeObservation(venv) if normalize_obs else venv


def observation_stats(env_state: Any, normalize_obs: bool) -> Optional[envs.RunningStats]:
  """The observation normaliser's statistics inside a `training_env` state (None when off)."""
  return env_state.stats if normalize_obs else None


def make_actor_critic(env: envs.Environment, params: Any, config: Any) -> ActorCritic:
  """From a Config with num_envs, hidden, value_hidden, activation, normalize_obs,
  normalize_reward."""
  spec = pol.policy_spec(env, params)
  net = pol.make_network(spec, config)
  venv = training_env(env, config.num_envs, config.normalize_obs,
                      config.normalize_reward)
  return ActorCritic(spec, net, venv, params, pol.recurrent(config))


def env_step(ac: ActorCritic, net_params: Any, carry: Carry, _=None):
  """One step of every env under the current (stochastic) policy."""
  key, k_act, k_env = jax.random.split(carry.key, 3)
  core, (pi, value) = apply(ac, net_params, carry.core, carry.obs, carry.first)
  a, logp = pol.sample(ac.spec, k_act, pi)
  out = ac.venv.step(k_env, carry.env_state, pol.env_action(ac.spec, a), ac.params)
  tr = Transition(carry.obs, a, logp, value, out.reward, out.terminated, out.truncated,
                  out.info["final_obs"], out.info["episode_return"],
                  out.info["episode_done"], carry.first, core)
  # After the auto-reset an ended episode's env holds the next one's first obs.
  first = (out.terminated | out.truncated) if ac.recurrent else None
  return Carry(out.obs, out.state, key, core, first), tr


def apply(ac: ActorCritic, net_params: Any, core: Any, obs: chex.Array,
          first: Any) -> tuple[Any, Any]:
  """(core, (pi, value)) of the network on obs [B, ...] (feed-forward: core None)."""
  if ac.recurrent:
    return ac.net.apply(net_params, core, obs, first)
  return None, ac.net.apply(net_params, obs)


def replay(ac: ActorCritic, net_params: Any, core0: Any, obs: chex.Array,
           first: chex.Array) -> tuple[Any, chex.Array]:
  """(pi, value) [T, B, ...] of rollout segments replayed through a recurrent core
  from their initial state core0 [B, ...] (obs [T, B, ...], first [T, B]): the
  rollout's hidden states (to float32 rounding: the torso and heads run on all
  T x B at once here, on N envs a step there), gradients through all T steps
  (truncated backpropagation through time over the segment). As PureJaxRL's
  ppo_rnn, only the core is sequential (measured on masked CartPole, PureJaxRL's
  ppo_rnn settings, 131k steps: the whole run 17.1 s with the network in the
  scan, 13.9 s with the core alone, 11.3 s with a GRU's input half out too, 8.6 s
  with its hand-written backward pass)."""
  if not isinstance(ac.net, nets.RecurrentActorCritic):
    return jax.lax.scan(lambda core, x: ac.net.apply(net_params, core, *x), core0,
                        (obs, first))[1]
  # The torso and the heads on all T x B at once; only the core steps in the scan
  # (a GRU's input projections too: only its recurrent half is sequential).
  x = ac.net.apply(net_params, None, obs, None, part="torso")
  if ac.net.core == "gru":
    y = _gru_replay(net_params["params"]["core"], core0, x, first)
  else:
    _, y = jax.lax.scan(lambda core, xs: ac.net.apply(net_params, core, *xs, part="core"),
                        core0, (x, first))
  return ac.net.apply(net_params, None, y, None, part="heads")


def _gru_replay(p: Any, h0: chex.Array, x: chex.Array, first: chex.Array) -> chex.Array:
  """flax.linen.GRUCell's outputs [T, B, H] over x [T, B, D] from h0 [B, H], reset
  to zeros where `first`, in the cell's arithmetic: its input projections (ir, iz,
  in) for all T at once, its recurrent ones (hr, hz, hn) as one matmul a step, and
  a hand-written backward pass (`_gru_scan`) whose loop carries only dh: the
  kernel's gradient is one matmul over all T x B after it, as cuDNN does."""
  dense = lambda q, v: v @ q["kernel"] + q["bias"] if "bias" in q else v @ q["kernel"]
  xr, xz, xn = (dense(p[k], x) for k in ("ir", "iz", "in"))
  wh = jnp.concatenate([p["hr"]["kernel"], p["hz"]["kernel"], p["hn"]["kernel"]], -1)
  return _gru_scan(wh, p["hn"]["bias"], xr, xz, xn, first, h0)


def _gru_forward(wh, b_hn, xr, xz, xn, first, h0):
  """The GRU's steps: (outputs [T, B, H], the per-step values the backward reads)."""
  H = h0.shape[-1]

  def step(h, xs):
    r_in, z_in, n_in, f = xs
    h = jnp.where(f[..., None], jnp.zeros_like(h), h)
    g = h @ wh
    r = jax.nn.sigmoid(r_in + g[..., :H])
    z = jax.nn.sigmoid(z_in + g[..., H:2 * H])
    hn = g[..., 2 * H:] + b_hn
    n = jnp.tanh(n_in + r * hn)
    new = (1.0 - z) * n + z * h
    return new, (new, (h, r, z, n, hn))
  _, (y, saved) = jax.lax.scan(step, h0, (xr, xz, xn, first))
  return y, saved


@jax.custom_vjp
def _gru_scan(wh, b_hn, xr, xz, xn, first, h0):
  return _gru_forward(wh, b_hn, xr, xz, xn, first, h0)[0]


def _gru_scan_fwd(wh, b_hn, xr, xz, xn, first, h0):
  y, saved = _gru_forward(wh, b_hn, xr, xz, xn, first, h0)
  return y, (wh, first, saved)


def _gru_scan_bwd(res, dy):
  wh, first, (h, r, z, n, hn) = res

  def step(dh_next, xs):
    dy_t, f, h_t, r_t, z_t, n_t, hn_t = xs
    d = dy_t + dh_next                          # into this step's output
    dn = d * (1.0 - z_t) * (1.0 - n_t * n_t)    # through tanh
    dz = d * (h_t - n_t) * z_t * (1.0 - z_t)
    dhn = dn * r_t
    dr = dn * hn_t * r_t * (1.0 - r_t)
    dg = jnp.concatenate([dr, dz, dhn], -1)
    dh = d * z_t + dg @ wh.T                     # into the (reset) previous state
    dh = jnp.where(f[..., None], jnp.zeros_like(dh), dh)
    return dh, (dn, dg)
  dh0, (dxn, dg) = jax.lax.scan(
      step, jnp.zeros_like(h[0]), (dy, first, h, r, z, n, hn), reverse=True)
  H = h.shape[-1]   # dg = [dr, dz, dhn]: the r and z gates' cotangents are their inputs'
  dwh = jnp.einsum("tbh,tbk->hk", h, dg)
  return dwh, dg[..., 2 * H:].sum((0, 1)), dg[..., :H], dg[..., H:2 * H], dxn, None, dh0


_gru_scan.defvjp(_gru_scan_fwd, _gru_scan_bwd)


def rollout(ac: ActorCritic, net_params: Any, carry: Carry, num_steps: int,
            drop: tuple = ()) -> tuple[Carry, Transition]:
  """`num_steps` steps of all envs: (new carry, Transition with [T, N, ...] leaves).

  `drop`: Transition fields the caller does not read (None in the result), so
  they are neither computed nor stored.
  """
  carry = carry._replace(key=_xla.fused_key(carry.key))

  def step(c, _):
    c, tr = env_step(ac, net_params, c)
    return c, tr._replace(**{name: None for name in drop})

  carry, traj = _xla.packed_scan(step, carry, num_steps)
  return carry._replace(key=_xla.unfused_key(carry.key)), traj


def next_values(ac: ActorCritic, net_params: Any, traj: Transition) -> chex.Array:
  """V(x'_t) [T, N] of the observation each step really reached, in one batched pass
  (recurrent: from the core after step t, x'_t continuing its episode)."""
  if ac.recurrent:
    return ac.net.apply(net_params, traj.core, traj.final_obs,
                        jnp.zeros(traj.reward.shape, bool))[1][1]
  return ac.net.apply(net_params, traj.final_obs)[1]
