"""A small PureJaxRL-style program: actor-critic on gymnax CartPole-v1, vmapped over
seeds, whole loop in one jit (scan over updates, scan over rollout steps, optax).

jaxlib 0.10.0/0.10.2 deadlocked on this shape of program on a 2-core CPU machine
(2, 4 and 16 seeds), which is why pyproject.toml pins jax < 0.10. Run by
tests/test_jax_pin.py in a subprocess under a timeout.

Usage: python _vmapped_training_program.py NUM_SEEDS
"""

import sys

import flax.linen as nn
import gymnax
import jax
import jax.numpy as jnp
import optax

NUM_ENVS, STEPS, UPDATES = 4, 32, 16


class ActorCritic(nn.Module):
  num_actions: int

  @nn.compact
  def __call__(self, x):
    h = nn.tanh(nn.Dense(32)(x))
    return nn.Dense(self.num_actions)(h), nn.Dense(1)(h)[..., 0]


def make_train():
  env, params = gymnax.make("CartPole-v1")
  net = ActorCritic(env.action_space(params).n)
  opt = optax.chain(optax.clip_by_global_norm(0.5), optax.adam(2.5e-4))

  def train(key):
    key, k_init, k_reset = jax.random.split(key, 3)
    obs, state = jax.vmap(env.reset, (0, None))(jax.random.split(k_reset, NUM_ENVS),
                                                params)
    theta = net.init(k_init, obs)
    carry = (theta, opt.init(theta), obs, state, key)

    def update(carry, _):
      theta, opt_state, obs, state, key = carry

      def step(c, _):
        obs, state, key = c
        key, k_act, k_step = jax.random.split(key, 3)
        logits, value = net.apply(theta, obs)
        action = jax.random.categorical(k_act, logits)
        # gymnax 1.0: (obs, state, reward, terminated, truncated, info).
        obs2, state, reward, term, trunc, _ = jax.vmap(env.step, (0, 0, 0, None))(
            jax.random.split(k_step, NUM_ENVS), state, action, params)
        done = term | trunc
        return (obs2, state, key), (obs, action, reward, done)

      (obs, state, key), (o, a, r, d) = jax.lax.scan(step, (obs, state, key), None,
                                                     STEPS)

      def loss(theta):
        logits, value = net.apply(theta, o)
        ret = jax.lax.scan(lambda g, x: ((x[0] + 0.99 * g * (1 - x[1])),) * 2,
                           jnp.zeros(NUM_ENVS), (r, d.astype(jnp.float32)),
                           reverse=True)[1]
        adv = jax.lax.stop_gradient(ret - value)
        logp = jnp.take_along_axis(jax.nn.log_softmax(logits), a[..., None], -1)[..., 0]
        return -(logp * adv).mean() + 0.5 * ((ret - value) ** 2).mean()

      l, g = jax.value_and_grad(loss)(theta)
      upd, opt_state = opt.update(g, opt_state)
      return (optax.apply_updates(theta, upd), opt_state, obs, state, key), l

    _, losses = jax.lax.scan(update, carry, None, UPDATES)
    return losses

  return train


if __name__ == "__main__":
  n = int(sys.argv[1])
  losses = jax.jit(jax.vmap(make_train()))(jax.random.split(jax.random.PRNGKey(0), n))
  losses = jax.block_until_ready(losses)
  assert losses.shape == (n, UPDATES) and bool(jnp.isfinite(losses).all())
  print(f"ok {n} seeds, final losses {losses[:, -1].tolist()}")
