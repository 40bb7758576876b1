"""Flax networks: MLP torso, categorical and Gaussian policies, value and Q heads."""

from __future__ import annotations

from typing import Any, Callable, Sequence

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

ACTIVATIONS = {"tanh": nn.tanh, "relu": nn.relu, "elu": nn.elu, "swish": nn.swish}


class MLP(nn.Module):
  """Dense layers with orthogonal initialisation; the last layer is linear.
  layer_norm: LayerNorm after each hidden layer's activation (as Brax's MLP with
  layer_norm=True, the critic of MuJoCo Playground's SAC)."""
  hidden: Sequence[int]
  out: int
  activation: str = "tanh"
  out_scale: float = 1.0
  layer_norm: bool = False

  @nn.compact
  def __call__(self, x):
    act = ACTIVATIONS[self.activation]
    for width in self.hidden:
      x = act(nn.Dense(width, kernel_init=nn.initializers.orthogonal(np.sqrt(2)))(x))
      x = nn.LayerNorm()(x) if self.layer_norm else x
    return nn.Dense(self.out, kernel_init=nn.initializers.orthogonal(self.out_scale))(x)


class ActorCritic(nn.Module):
  """Separate policy and value MLPs on the same observation.

  Discrete actions: the policy outputs logits [..., A]. Box actions: the mean
  [..., D] and a state-independent log standard deviation (a parameter) [D].
  """
  action_dim: int
  discrete: bool
  hidden: Sequence[int] = (64, 64)
  activation: str = "tanh"
  value_hidden: Sequence[int] = ()   # the value MLP's widths (empty: hidden's)

  @nn.compact
  def __call__(self, obs):
    x = obs.reshape(obs.shape[:-1] + (-1,)) if obs.ndim > 1 else obs
    pi = MLP(self.hidden, self.action_dim, self.activation, 0.01, name="policy")(x)
    value = MLP(tuple(self.value_hidden) or self.hidden, 1, self.activation, 1.0,
                name="value")(x)[..., 0]
    if self.discrete:
      return pi, value
    log_std = self.param("log_std", nn.initializers.zeros, (self.action_dim,))
    return (pi, jnp.broadcast_to(log_std, pi.shape)), value


# ------------------------------------------------------------- recurrent cores
CORES = ("none", "gru", "lstm")


def initial_core(core: str, size: int, batch_shape: tuple) -> Any:
  """The zero hidden state of a recurrent core for `batch_shape` envs: GRU h, LSTM
  (c, h), each float32 [*batch_shape, size] (flax's cells start from zeros)."""
  z = jnp.zeros(tuple(batch_shape) + (size,), jnp.float32)
  return (z, z) if core == "lstm" else z


class RecurrentActorCritic(nn.Module):
  """An actor-critic with memory: observation -> MLP torso (`hidden`) -> a GRU or
  LSTM core (`core_size`, flax's cells) -> policy and value heads (MLPs of
  `head_hidden`; linear when empty), the core shared by both (as PureJaxRL's
  ppo_rnn: hidden (128,), relu, core_size 128, head_hidden (128,)).

  __call__(core, obs, first) -> (core, (pi, value)): obs [B, ...], first [B] bool
  marks an episode's first observation, where the core starts from zeros again
  (inside the rollout's scan, after the auto-reset); pi and value as ActorCritic's.
  """
  action_dim: int
  discrete: bool
  hidden: Sequence[int] = (64, 64)
  activation: str = "tanh"
  core: str = "gru"
  core_size: int = 128
  head_hidden: Sequence[int] = ()    # the heads' hidden widths (empty: linear heads)

  @nn.compact
  def __call__(self, core, obs, first, part: str = "all"):
    """part "all": one step as above. The loss's replay runs the parts apart, the
    sequential core alone inside its scan (`rollout.replay`): "torso" (obs -> x,
    core and first unused), "core" ((core, x, first) -> (core, y)) and "heads"
    (y -> (pi, value), core and first unused); the parameters are the same."""
    act = ACTIVATIONS[self.activation]
    x = obs.astype(jnp.float32)
    if part in ("all", "torso"):
      for width in self.hidden:
        x = act(nn.Dense(width, kernel_init=nn.initializers.orthogonal(np.sqrt(2)))(x))
      if part == "torso":
        return x
    y = x
    if part in ("all", "core"):
      zero = initial_core(self.core, self.core_size, first.shape)
      core = jax.tree.map(lambda z, h: jnp.where(first[..., None], z, h), zero, core)
      cell = (nn.GRUCell(self.core_size, name="core") if self.core == "gru" else
              nn.OptimizedLSTMCell(self.core_size, name="core"))
      core, y = cell(core, x)
      if part == "core":
        return core, y
    heads = tuple(self.head_hidden)
    pi = MLP(heads, self.action_dim, self.activation, 0.01, name="policy")(y)
    value = MLP(heads, 1, self.activation, 1.0, name="value")(y)
    if not self.discrete:
      log_std = self.param("log_std", nn.initializers.zeros, (self.action_dim,))
      pi = (pi, jnp.broadcast_to(log_std, pi.shape))
    return (pi, value[..., 0]) if part == "heads" else (core, (pi, value[..., 0]))


class QNetwork(nn.Module):
  """Q_theta(x, .): one output per discrete action."""
  num_actions: int
  hidden: Sequence[int] = (64, 64)
  activation: str = "relu"

  @nn.compact
  def __call__(self, obs):
    return MLP(self.hidden, self.num_actions, self.activation, 1.0)(obs)


# ------------------------------------------------------------- custom networks
def custom(factory: Callable, args: tuple, signature: str) -> nn.Module:
  """The flax module a user's `network` factory builds from `args` (a clear error when
  it is not a callable or builds something else). signature: how the learner calls
  it, for the messages (e.g. "network(action_dim, discrete)")."""
  if not callable(factory):
    raise TypeError(f"network must be a factory {signature} -> flax.linen.Module, got "
                    f"{factory!r}")
  try:
    module = factory(*args)
  except TypeError as e:   # most often a factory of other arguments
    raise TypeError(f"{signature} failed for {signature.split('(')[0]}{args}: {e}") from e
  if not isinstance(module, nn.Module):
    raise TypeError(f"{signature} must return a flax.linen.Module; "
                    f"{getattr(factory, '__qualname__', factory)!r}{args} returned "
                    f"{type(module).__name__}")
  return module


def output_shapes(module: nn.Module, *inputs: Any) -> Any:
  """The output of `module.init_with_output` on `inputs` as ShapeDtypeStructs (traced
  abstractly: nothing is computed); a failing module is reported with the inputs'
  shapes."""
  try:
    return jax.eval_shape(lambda k: module.init_with_output(k, *inputs)[0],
                          jax.random.PRNGKey(0))
  except Exception as e:  # the user's module: any error it raises
    shapes = ", ".join(str(tuple(x.shape)) for x in inputs)
    raise ValueError(f"network: {type(module).__name__} failed on inputs of shape "
                     f"{shapes}: {type(e).__name__}: {e}") from e


# ------------------------------------------------------------- distributions
def categorical_log_prob(logits: chex.Array, action: chex.Array) -> chex.Array:
  return jnp.take_along_axis(jax.nn.log_softmax(logits), action[..., None], -1)[..., 0]


def categorical_entropy(logits: chex.Array) -> chex.Array:
  logp = jax.nn.log_softmax(logits)
  return -jnp.sum(jnp.exp(logp) * logp, axis=-1)


def gaussian_log_prob(mean: chex.Array, log_std: chex.Array, x: chex.Array) -> chex.Array:
  """log N(x; mean, diag(exp(log_std))^2), summed over the action dimensions."""
  z = (x - mean) * jnp.exp(-log_std)
  return jnp.sum(-0.5 * z ** 2 - log_std - 0.5 * jnp.log(2 * jnp.pi), axis=-1)


def gaussian_entropy(log_std: chex.Array) -> chex.Array:
  """Differential entropy of a diagonal Gaussian: sum(log_std + 0.5 log(2 pi e))."""
  return jnp.sum(log_std + 0.5 * jnp.log(2 * jnp.pi * jnp.e), axis=-1)


def to_bounds(u: chex.Array, low: chex.Array, high: chex.Array) -> chex.Array:
  """A Gaussian sample in the policy's space [-1, 1] (clipped) mapped onto [low, high].

  The log-probabilities are those of the unclipped sample: the clip belongs to
  the environment's side, as in CleanRL/PureJaxRL PPO.
  """
  return low + (jnp.clip(u, -1.0, 1.0) + 1.0) * 0.5 * (high - low)


# ------------------------------------------------------------- off-policy (SAC, TD3)
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0


class SquashedGaussianActor(nn.Module):
  """SAC's policy: the mean and log-std [..., D] of a Gaussian over pre-tanh
  actions; the log-std is squashed smoothly into [LOG_STD_MIN, LOG_STD_MAX] (as
  CleanRL and Brax bound it), starting at their midpoint."""
  action_dim: int
  hidden: Sequence[int] = (256, 256)
  activation: str = "relu"

  @nn.compact
  def __call__(self, obs):
    out = MLP(self.hidden, 2 * self.action_dim, self.activation, 0.01)(obs)
    mean, raw = jnp.split(out, 2, axis=-1)
    log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (jnp.tanh(raw) + 1.0)
    return mean, log_std


class DeterministicActor(nn.Module):
  """TD3's policy: tanh(MLP(x)) in [-1, 1]^D."""
  action_dim: int
  hidden: Sequence[int] = (256, 256)
  activation: str = "relu"

  @nn.compact
  def __call__(self, obs):
    return jnp.tanh(MLP(self.hidden, self.action_dim, self.activation, 0.01)(obs))


class TwinQ(nn.Module):
  """Two independent Q_theta(x, u) MLPs on [x, u], as one batched network (flax
  `nn.vmap` over a stacked parameter axis: one kernel per layer for both).
  Returns [..., 2]."""
  hidden: Sequence[int] = (256, 256)
  activation: str = "relu"
  layer_norm: bool = False

  @nn.compact
  def __call__(self, obs, action):
    x = jnp.concatenate([obs, action.astype(obs.dtype)], axis=-1)
    twins = nn.vmap(MLP, variable_axes={"params": 0}, split_rngs={"params": True},
                    in_axes=None, out_axes=-1, axis_size=2)
    return twins(self.hidden, 1, self.activation, 1.0, self.layer_norm,
                 name="q")(x)[..., 0, :]


def squashed_gaussian_sample(key: chex.PRNGKey, mean: chex.Array,
                             log_std: chex.Array) -> tuple[chex.Array, chex.Array]:
  """(a, log pi(a)): a = tanh(u), u ~ N(mean, diag(exp(log_std))^2), with the exact
  change of variables log pi(a) = log N(u) - sum_i log(1 - tanh(u_i)^2), the
  Jacobian term written as 2 (log 2 - u - softplus(-2u)) (finite for any u)."""
  u = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape)
  return jnp.tanh(u), squashed_log_prob(mean, log_std, u)


def squashed_log_prob(mean: chex.Array, log_std: chex.Array, u: chex.Array) -> chex.Array:
  """log pi(tanh(u)) for a pre-tanh sample u of N(mean, diag(exp(log_std))^2)."""
  log_det = jnp.sum(2.0 * (jnp.log(2.0) - u - jax.nn.softplus(-2.0 * u)), axis=-1)
  return gaussian_log_prob(mean, log_std, u) - log_det
