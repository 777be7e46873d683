"""A flax ResNet family (NHWC, no classifier) with optional channel attention in every residual block.

Layout choices that matter downstream:
- Every conv uses explicit symmetric padding (k - 1) / 2 * dilation, as torchvision's ResNet, not 'SAME': with
  'SAME' a stride-2 layer on an even input pads only the high side and shifts the feature grid by half an input
  pixel per layer. With symmetric padding feature cell (i, j) of a stride-s map is centred exactly on input pixel
  (s * i, s * j), which `networks/rotation.py` relies on to map Q cells back to heightmap pixels.
- Bottleneck blocks put the stride on the 3x3 conv ("ResNet v1.5"); the parameter count is the same as v1.
- CAM sits on the residual branch after its last norm and before the addition (the paper's Fig. 2, CBAM's channel
  module). `cam=False` removes exactly those modules and nothing else.
- `output_stride` smaller than the native stride replaces the stride of the last stage(s) by dilation (DeepLab),
  giving a finer Q map for the same parameters.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Callable, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from networks.attention import ChannelAttention
from networks.initializers import VarianceScaling


@dataclasses.dataclass(frozen=True)
class ArchSpec:
  """Static description of one ResNet depth.

  Attributes:
    block: "basic" (two 3x3 convs) or "bottleneck" (1x1, 3x3, 1x1 with 4x expansion).
    stage_sizes: residual blocks per stage; stage i has width base_width * 2**i.
    default_base_width: base width used when the config leaves it unset.
  """

  block: str
  stage_sizes: tuple[int, ...]
  default_base_width: int = 64

  @property
  def expansion(self) -> int:
    return 4 if self.block == "bottleneck" else 1

  @property
  def native_stride(self) -> int:
    # Stem (conv stride 2 + max-pool stride 2) then stride 2 at the start of every stage after the first.
    return 4 * 2 ** (len(self.stage_sizes) - 1)

  def out_channels(self, base_width: int) -> int:
    return base_width * 2 ** (len(self.stage_sizes) - 1) * self.expansion


ARCHS: dict[str, ArchSpec] = {
    "resnet18": ArchSpec("basic", (2, 2, 2, 2)),
    "resnet34": ArchSpec("basic", (3, 4, 6, 3)),
    "resnet50": ArchSpec("bottleneck", (3, 4, 6, 3)),
    "resnet101": ArchSpec("bottleneck", (3, 4, 23, 3)),
    # CPU tests and smoke runs: stem + two basic stages (stride 8), 8 channels.
    "tiny": ArchSpec("basic", (1, 1), default_base_width=8),
}

# He-normal over fan-out, torchvision's ResNet conv init (drawn in one flat draw under `init_with_one_draw`).
_conv_init = VarianceScaling(2.0, "fan_out", "normal")


def conv(features: int, kernel: int, stride: int = 1, dilation: int = 1, *, dtype: Any, param_dtype: Any,
         name: str | None = None, use_bias: bool = False) -> nn.Conv:
  """A conv with torchvision-style symmetric padding (see the module docstring for why)."""
  pad = (kernel - 1) // 2 * dilation
  return nn.Conv(features, (kernel, kernel), strides=(stride, stride), padding=((pad, pad), (pad, pad)),
                 kernel_dilation=(dilation, dilation), use_bias=use_bias, dtype=dtype, param_dtype=param_dtype,
                 kernel_init=_conv_init, name=name)


def norm_layer(kind: str, train: bool, *, groups: int, momentum: float, dtype: Any, param_dtype: Any,
               name: str | None = None) -> Callable[[jax.Array], jax.Array]:
  """BatchNorm or GroupNorm with the settings the Q-network uses, or none.

  BatchNorm normalises over every image of the call in train mode (for the Q-network: B scenes x K rotations) and
  uses its running averages otherwise. GroupNorm normalises each image alone, so train and acting modes agree.
  "none" is the identity: it exists to measure what the normalisation layers cost (`bench --suite networks
  --breakdown`); a deep ResNet without them trains poorly from this initialisation.
  """
  if kind == "batch":
    return nn.BatchNorm(use_running_average=not train, momentum=momentum, epsilon=1e-5, dtype=dtype,
                        param_dtype=param_dtype, name=name)
  if kind == "group":

    def group_norm(x: jax.Array) -> jax.Array:
      # gcd keeps the group count a divisor of the channels for narrow test networks (8 channels -> 8 groups).
      g = math.gcd(x.shape[-1], groups)
      return nn.GroupNorm(num_groups=g, epsilon=1e-5, dtype=dtype, param_dtype=param_dtype, name=name)(x)

    return group_norm
  if kind == "none":
    return lambda x: x
  raise ValueError(f"norm={kind!r} is unknown; use 'batch', 'group' or 'none'")


class _ResidualBlock(nn.Module):
  """Fields and the shared tail of both block kinds: CAM on the residual, then the (projected) shortcut."""

  width: int
  stride: int = 1
  dilation: int = 1
  first_dilation: int = 1
  norm: str = "group"
  norm_groups: int = 32
  bn_momentum: float = 0.9
  cam: bool = True
  cam_reduction: int = 16
  dtype: Any = jnp.float32
  param_dtype: Any = jnp.float32

  def _kwargs(self) -> tuple[dict, dict]:
    """(conv kwargs, norm kwargs)."""
    kw = dict(dtype=self.dtype, param_dtype=self.param_dtype)
    return kw, dict(groups=self.norm_groups, momentum=self.bn_momentum, **kw)

  def _merge(self, x: jax.Array, y: jax.Array, train: bool) -> jax.Array:
    """relu(CAM(y) + shortcut(x)); the shortcut projects when the stride or the width changes."""
    kw, nkw = self._kwargs()
    if self.cam:
      y = ChannelAttention(self.cam_reduction, name="cam", **kw)(y)
    out = y.shape[-1]
    shortcut = x
    if self.stride != 1 or x.shape[-1] != out:
      shortcut = conv(out, 1, self.stride, name="proj", **kw)(x)
      shortcut = norm_layer(self.norm, train, name="proj_norm", **nkw)(shortcut)
    return nn.relu(y + shortcut)


class BasicBlock(_ResidualBlock):
  """Two 3x3 convs (+ CAM) with an identity or projection shortcut."""

  @nn.compact
  def __call__(self, x: jax.Array, train: bool) -> jax.Array:
    kw, nkw = self._kwargs()
    y = conv(self.width, 3, self.stride, self.first_dilation, name="conv1", **kw)(x)
    y = nn.relu(norm_layer(self.norm, train, name="norm1", **nkw)(y))
    y = conv(self.width, 3, 1, self.dilation, name="conv2", **kw)(y)
    y = norm_layer(self.norm, train, name="norm2", **nkw)(y)
    return self._merge(x, y, train)


class BottleneckBlock(_ResidualBlock):
  """1x1 -> 3x3 (strided) -> 1x1 (4x width) convs (+ CAM) with an identity or projection shortcut."""

  @nn.compact
  def __call__(self, x: jax.Array, train: bool) -> jax.Array:
    kw, nkw = self._kwargs()
    y = conv(self.width, 1, name="conv1", **kw)(x)
    y = nn.relu(norm_layer(self.norm, train, name="norm1", **nkw)(y))
    y = conv(self.width, 3, self.stride, self.first_dilation, name="conv2", **kw)(y)
    y = nn.relu(norm_layer(self.norm, train, name="norm2", **nkw)(y))
    y = conv(self.width * 4, 1, name="conv3", **kw)(y)
    y = norm_layer(self.norm, train, name="norm3", **nkw)(y)
    return self._merge(x, y, train)


def stage_plan(spec: ArchSpec, output_stride: int) -> list[tuple[int, int, int]]:
  """(stride, first_dilation, dilation) per stage, trading the last strides for dilation (torchvision rule)."""
  plan = []
  current, dilation = 4, 1  # the stem already has stride 4
  for i in range(len(spec.stage_sizes)):
    stride = 1 if i == 0 else 2
    first = dilation
    if stride == 2 and current * 2 > output_stride:
      dilation *= 2
      stride = 1
    current *= stride
    plan.append((stride, first, dilation))
  return plan


def stem(x: jax.Array, width: int, norm: str, train: bool, *, groups: int, momentum: float, dtype: Any,
         param_dtype: Any) -> jax.Array:
  """torchvision's ResNet and DenseNet stem, stride 4: 7x7/2 conv, norm, ReLU, 3x3/2 max-pool (call it inside a
  compact module: its layers are that module's ``stem_conv`` and ``stem_norm``)."""
  kw = dict(dtype=dtype, param_dtype=param_dtype)
  x = conv(width, 7, 2, name="stem_conv", **kw)(x)
  x = nn.relu(norm_layer(norm, train, groups=groups, momentum=momentum, name="stem_norm", **kw)(x))
  # Symmetric -inf padding for the pool too, so the feature grid stays centred (see the module docstring).
  return nn.max_pool(x, (3, 3), strides=(2, 2), padding=((1, 1), (1, 1)))


class ResNetTrunk(nn.Module):
  """Stem (7x7/2 conv, norm, ReLU, 3x3/2 max-pool) and the residual stages; no pooling, no classifier.

  Input (N, H, W, C_in) with H, W multiples of the stride; output (N, H / s, W / s, C_out).
  """

  arch: str = "resnet50"
  base_width: int = 64
  output_stride: int = 32
  norm: str = "group"
  norm_groups: int = 32
  bn_momentum: float = 0.9
  cam: bool = True
  cam_reduction: int = 16
  dtype: Any = jnp.float32
  param_dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, x: jax.Array, train: bool) -> jax.Array:
    spec = ARCHS[self.arch]
    kw = dict(dtype=self.dtype, param_dtype=self.param_dtype)
    x = x.astype(self.dtype)
    x = stem(x, self.base_width, self.norm, train, groups=self.norm_groups, momentum=self.bn_momentum, **kw)
    block_cls = BottleneckBlock if spec.block == "bottleneck" else BasicBlock
    for i, (n_blocks, (stride, first_dilation, dilation)) in enumerate(
        zip(spec.stage_sizes, stage_plan(spec, self.output_stride))):
      for j in range(n_blocks):
        x = block_cls(width=self.base_width * 2 ** i, stride=stride if j == 0 else 1, dilation=dilation,
                      first_dilation=first_dilation if j == 0 else dilation, norm=self.norm,
                      norm_groups=self.norm_groups, bn_momentum=self.bn_momentum, cam=self.cam,
                      cam_reduction=self.cam_reduction, name=f"stage{i + 1}_block{j + 1}", **kw)(x, train)
    return x


def count_params(tree: Any, exclude: Sequence[str] = ()) -> int:
  """Counts array elements of a params tree, skipping subtrees whose key is in `exclude` (e.g. "cam")."""
  total = 0
  for path, leaf in jax.tree_util.tree_flatten_with_path(tree)[0]:
    keys = [getattr(k, "key", getattr(k, "name", None)) for k in path]
    if any(k in exclude for k in keys):
      continue
    total += math.prod(leaf.shape)
  return total
