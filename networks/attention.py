"""Channel attention module (CAM) of the paper, as CBAM's channel branch.

M_c(F) = sigmoid(MLP(AvgPool(F)) + MLP(MaxPool(F))), with ONE two-layer MLP shared by both pooled descriptors
(C -> C / reduction -> C, ReLU in between, biases as in CBAM), and the module returns M_c(F) * F.
"""

from __future__ import annotations

from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from networks.initializers import VarianceScaling


class ChannelAttention(nn.Module):
  """CAM over NHWC features.

  Attributes:
    reduction: the MLP's reduction ratio r (hidden width max(C // r, 1)).
    dtype: compute dtype (the gate is computed in float32 whatever this is, because the sigmoid of a sum of two
      bf16 MLP outputs loses the small differences that make the gate useful).
    param_dtype: parameter dtype (float32 for mixed precision).
  """

  reduction: int = 16
  dtype: Any = jnp.float32
  param_dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, features: jax.Array) -> jax.Array:
    channels = features.shape[-1]
    hidden = max(channels // self.reduction, 1)
    # One MLP, two inputs: declare the layers once and call them twice (shared weights, as the paper writes).
    lecun = VarianceScaling(1.0, "fan_in", "truncated_normal")  # flax's Dense default, drawn in the flat draw
    fc1 = nn.Dense(hidden, dtype=self.dtype, param_dtype=self.param_dtype, kernel_init=lecun, name="fc1")
    fc2 = nn.Dense(channels, dtype=self.dtype, param_dtype=self.param_dtype, kernel_init=lecun, name="fc2")

    def mlp(v: jax.Array) -> jax.Array:
      return fc2(nn.relu(fc1(v)))

    # Spatial pooling in float32: a mean over up to 10^5 bf16 values would otherwise round visibly.
    f32 = features.astype(jnp.float32)
    avg = jnp.mean(f32, axis=(-3, -2))
    mx = jnp.max(f32, axis=(-3, -2))
    gate = jax.nn.sigmoid(mlp(avg.astype(self.dtype)).astype(jnp.float32)
                          + mlp(mx.astype(self.dtype)).astype(jnp.float32))
    return (gate[..., None, None, :] * f32).astype(features.dtype)


def cam_param_count(channels: int, reduction: int) -> int:
  """Number of parameters of one CAM on `channels` channels (two Dense layers with biases)."""
  hidden = max(channels // reduction, 1)
  return channels * hidden + hidden + hidden * channels + channels
