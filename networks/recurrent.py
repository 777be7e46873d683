"""Elman recurrent actor-critic of the ball-catching paper, and its feed-forward twin.

Raw sensor signals -> localised code (40 units) -> one sigmoid hidden layer (``hidden`` units) with recurrent
(context) connections from its own previous activity -> two sigmoid outputs, critic V and actor a, both in (0, 1).
``recurrent=False`` removes the context connections, giving the paper's feed-forward baseline with otherwise
identical layers and initialisation. ``separate=True`` gives the critic and the actor a hidden layer (and context)
each, ``hidden`` units apiece, instead of the paper's single shared one: with a shared layer the critic's squared TD
errors dominate the hidden weights once the exploration noise (and with it the actor's alpha r_hat rnd signal) has
decayed, so the actor's features stop improving. The carried state is then both layers side by side (2 * hidden).

The module is a single step: ``apply(params, h_tm1, signals) -> (h_t, value_t, actor_t)``; unroll it with
``lax.scan`` (the agent does, so BPTT is the plain gradient through that scan).
"""

from __future__ import annotations

import jax.numpy as jnp
from flax import linen as nn

from mjx_grasp.ball_catch.encoding import LocalisedCode, LocalisedCodeConfig


def _output_bias(key, shape, dtype=jnp.float32):
  """Critic starts pessimistic (V ~ 0.12: no reward expected yet), actor at 0.5 (zero torque)."""
  del key
  return jnp.array([-2.0, 0.0], dtype)[: shape[0]]


class ElmanActorCritic(nn.Module):
  """One step of the Elman actor-critic.

  Attributes:
    hidden: hidden (and context) units, per layer.
    recurrent: False removes the context connections (feed-forward baseline).
    separate: True gives critic and actor their own hidden layer (state size 2 * hidden); False is the paper's
      single shared layer.
    code: localised input code.
  """

  hidden: int = 20
  recurrent: bool = True
  separate: bool = False
  code: LocalisedCodeConfig = LocalisedCodeConfig()

  def _layer(self, x_t, h_tm1, prefix):
    pre = nn.Dense(self.hidden, name=f"{prefix}input")(x_t)
    if self.recurrent:
      # No bias here: the input layer's bias already serves the hidden units.
      pre = pre + nn.Dense(self.hidden, use_bias=False, name=f"{prefix}context")(h_tm1)
    return nn.sigmoid(pre)

  @nn.compact
  def __call__(self, h_tm1, signals):
    x_t = LocalisedCode(self.code)(signals)
    if not self.separate:
      h_t = self._layer(x_t, h_tm1, "")
      out = nn.sigmoid(nn.Dense(2, name="output", bias_init=_output_bias)(h_t))
      return h_t, out[..., 0], out[..., 1]
    h_c = self._layer(x_t, h_tm1[..., :self.hidden], "critic_")
    h_a = self._layer(x_t, h_tm1[..., self.hidden:], "actor_")
    # Same starting outputs as the shared net: V ~ 0.12 (_output_bias's first entry), a = 0.5 (zero bias).
    v = nn.sigmoid(nn.Dense(1, name="critic_output", bias_init=_output_bias)(h_c))[..., 0]
    a = nn.sigmoid(nn.Dense(1, name="actor_output")(h_a))[..., 0]
    return jnp.concatenate([h_c, h_a], axis=-1), v, a

  @property
  def state_size(self) -> int:
    return 2 * self.hidden if self.separate else self.hidden

  def initial_hidden(self, batch_shape=()):
    """The context at the start of a trial: all zeros."""
    return jnp.zeros((*batch_shape, self.state_size), jnp.float32)
