"""A flax DenseNet trunk (NHWC, no classifier): VPG's and GIT's DenseNet-121 feature extractor.

Layout as torchvision's ``densenet121().features`` (VPG and GIT use it): a 7x7/2 conv stem, norm, ReLU and 3x3/2
max-pool; dense blocks of (norm, ReLU, 1x1 conv to ``bn_size * growth_rate``, norm, ReLU, 3x3 conv to
``growth_rate``) layers, each concatenating its output to its input; a transition (norm, ReLU, 1x1 conv halving the
channels, 2x down-sampling) between blocks; and a final norm. The parameter count of DenseNet-121 is torchvision's
(6,953,856 without the classifier).

One change, for the Q maps: a transition down-samples with a 3x3/2 average pool padded by one pixel on every side
(padding not counted), where torchvision uses a 2x2/2 pool. A 2x2 pool centres output cell i on input 2i + 1/2, so
the three transitions of DenseNet-121 would shift its stride-32 grid by 14 heightmap pixels (2.8 cm at 2 mm per
pixel) against the cell centres that `networks/rotation.py` maps back to heightmap pixels, as the ResNets' symmetric
padding keeps them (`networks/resnet.py`). The pool has no parameters, so the count is unchanged.

No channel attention: DenseNet has no residual branch to put the paper's CAM on, and neither VPG nor GIT used one.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from networks.resnet import conv, norm_layer, stem


@dataclasses.dataclass(frozen=True)
class DenseArchSpec:
  """Static description of one DenseNet depth.

  Attributes:
    block_sizes: dense layers per block.
    growth_rate: channels each dense layer adds.
    default_base_width: channels of the stem (torchvision's ``num_init_features``).
    bn_size: the bottleneck 1x1 conv has ``bn_size * growth_rate`` channels.
  """

  block_sizes: tuple[int, ...]
  growth_rate: int
  default_base_width: int = 64
  bn_size: int = 4

  @property
  def native_stride(self) -> int:
    # Stem (conv stride 2 + max-pool stride 2), then one stride-2 transition between consecutive blocks.
    return 4 * 2 ** (len(self.block_sizes) - 1)

  def out_channels(self, base_width: int) -> int:
    channels = base_width
    for i, n in enumerate(self.block_sizes):
      channels += n * self.growth_rate
      if i < len(self.block_sizes) - 1:
        channels //= 2  # the transition's compression 0.5
    return channels


ARCHS: dict[str, DenseArchSpec] = {
    "densenet121": DenseArchSpec((6, 12, 24, 16), growth_rate=32),
}


class _DenseLayer(nn.Module):
  growth_rate: int
  bn_size: int
  norm: str
  norm_groups: int
  bn_momentum: float
  dtype: Any
  param_dtype: Any

  @nn.compact
  def __call__(self, x: jax.Array, train: bool) -> jax.Array:
    kw = dict(dtype=self.dtype, param_dtype=self.param_dtype)
    nkw = dict(groups=self.norm_groups, momentum=self.bn_momentum, **kw)
    y = nn.relu(norm_layer(self.norm, train, name="norm1", **nkw)(x))
    y = conv(self.bn_size * self.growth_rate, 1, name="conv1", **kw)(y)
    y = nn.relu(norm_layer(self.norm, train, name="norm2", **nkw)(y))
    y = conv(self.growth_rate, 3, name="conv2", **kw)(y)
    return jnp.concatenate([x, y], axis=-1)


class DenseNetTrunk(nn.Module):
  """Stem, dense blocks and transitions, final norm; no pooling, no classifier.

  Input (N, H, W, C_in) with H, W multiples of the stride; output (N, H / s, W / s, C_out) (1,024 channels for
  DenseNet-121).
  """

  arch: str = "densenet121"
  base_width: int = 64
  norm: str = "group"
  norm_groups: int = 32
  bn_momentum: float = 0.9
  dtype: Any = jnp.float32
  param_dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, x: jax.Array, train: bool) -> jax.Array:
    spec = ARCHS[self.arch]
    kw = dict(dtype=self.dtype, param_dtype=self.param_dtype)
    nkw = dict(groups=self.norm_groups, momentum=self.bn_momentum, **kw)
    x = x.astype(self.dtype)
    x = stem(x, self.base_width, self.norm, train, **nkw)
    for i, n_layers in enumerate(spec.block_sizes):
      for j in range(n_layers):
        x = _DenseLayer(spec.growth_rate, spec.bn_size, self.norm, self.norm_groups, self.bn_momentum,
                        name=f"block{i + 1}_layer{j + 1}", **kw)(x, train)
      if i < len(spec.block_sizes) - 1:
        x = nn.relu(norm_layer(self.norm, train, name=f"transition{i + 1}_norm", **nkw)(x))
        x = conv(x.shape[-1] // 2, 1, name=f"transition{i + 1}_conv", **kw)(x)
        # 3x3/2, padded symmetrically and not counting the padding: cells stay centred (module docstring).
        x = nn.avg_pool(x, (3, 3), strides=(2, 2), padding=((1, 1), (1, 1)), count_include_pad=False)
    return norm_layer(self.norm, train, name="final_norm", **nkw)(x)
