"""Elman recurrent actor-critic of the ball-catching paper, and its feed-forward twin.

Raw sensor signals -> localised code (40 units) -> one sigmoid hidden layer (``hidden`` units) with recurrent
(context) connections from its own previous activity -> two sigmoid outputs, critic V and actor a, both in (0, 1).
``recurrent=False`` removes the context connections, giving the paper's feed-forward baseline with otherwise
identical layers and initialisation.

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
    hidden: hidden (and context) units.
    recurrent: False removes the context connections (feed-forward baseline).
    code: localised input code.
  """

  hidden: int = 20
  recurrent: bool = True
  code: LocalisedCodeConfig = LocalisedCodeConfig()

  @nn.compact
  def __call__(self, h_tm1, signals):
    x_t = LocalisedCode(self.code)(signals)
    pre = nn.Dense(self.hidden, name="input")(x_t)
    if self.recurrent:
      # No bias here: the input layer's bias already serves the hidden units.
      pre = pre + nn.Dense(self.hidden, use_bias=False, name="context")(h_tm1)
    h_t = nn.sigmoid(pre)
    out = nn.sigmoid(nn.Dense(2, name="output", bias_init=_output_bias)(h_t))
    return h_t, out[..., 0], out[..., 1]

  def initial_hidden(self, batch_shape=()):
    """The context at the start of a trial: all zeros."""
    return jnp.zeros((*batch_shape, self.hidden), jnp.float32)
