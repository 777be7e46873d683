"""Fully convolutional push / grasp Q maps over R rotations: ResNet (+ CAM) trunks and VPG / GIT heads.

Usage:
  net = make_q_network(QNetConfig(arch="tiny"), heightmap_size=64)
  variables = net.init(rng)
  q_push, q_grasp = net.apply(variables, colour, depth, target_mask)            # (B, R, H, W) each
  (q_push_k, q_grasp_k), variables = net.apply_rotations(variables, colour, depth, target_mask, rotations, True)

Inputs (5 channels, normalised inside the network with the constants below):
  colour (B, H, W, 3) in [0, 1]  -> (c - IMAGENET_MEAN) / IMAGENET_STD, VPG's colour normalisation;
  depth (B, H, W) metres above the table -> (d - 0.01) / 0.03, VPG's depth normalisation (blocks are 2.5-10 cm);
  target_mask (B, H, W) in {0, 1}   -> (m - 0.5) / 0.5, i.e. -1 / +1.
The rotation canvas is padded in raw units ("zeros": black, table height, not target; or "edge": the border
pixels extended), then normalised.

Normalisation layers (`norm`): the default is "group" (GroupNorm, 32 groups). The Q-network's batch is
B scenes x K rotations. With BatchNorm statistics in train mode the 16 rotations of one scene would normalise each
other, a DQN batch of 1 scene with K = 1-2 executed rotations gives statistics of 1-2 images, and acting and
learning would then see different networks. GroupNorm normalises every image by itself: results never depend on
which other images share the call, there is no state to thread through vmapped/jitted loops, and `apply` equals
`apply_rotations` in both modes. "batch" is available (ImageNet ResNets use it): train=True then uses the batch of
B x K images and updates running averages (momentum `bn_momentum`), while `apply` (acting) always uses the running
averages, so Q values of a rotation never depend on the other rotations.

Resolution: the ResNet-50 trunk has stride 32. The heightmap is padded to its diagonal rounded up to the stride
(224 -> 320 canvas, 10 x 10 Q cells per rotation), the Q map is rotated back, cropped and bilinearly upsampled to
H x W. `output_stride` 16 or 8 trades the last strides for dilation (same parameters, finer maps, more FLOPs).
VPG reached an effective stride 16 by upsampling its heightmap 2x before a stride-32 DenseNet.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import flax.linen as nn
import jax
import jax.numpy as jnp

from networks import chunks, densenet, resnet, rotation
from networks.densenet import DenseNetTrunk
from networks.initializers import VarianceScaling, init_with_one_draw
from networks.resnet import ResNetTrunk, conv, norm_layer

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
DEPTH_MEAN = 0.01  # metres
DEPTH_STD = 0.03  # metres
MASK_MEAN = 0.5
MASK_STD = 0.5

HEADS = ("vpg", "git")
# Trunk depths: the ResNets (CAM-capable) and VPG / GIT's DenseNet-121.
ARCHS = {**resnet.ARCHS, **densenet.ARCHS}
# "joint": one trunk sees all five channels; "colour_depth": VPG's two trunks per network, one on the colour image
# (with the target mask, which is a segmentation of it) and one on the depth heightmap, features concatenated.
STREAMS = ("joint", "colour_depth")
COLOUR_STREAM_CHANNELS = (0, 1, 2, 4)  # r, g, b, mask of the [r, g, b, depth, mask] canvas
DEPTH_STREAM_CHANNELS = (3,)
NORMS = ("batch", "group", "none")
DTYPES = {"float32": jnp.float32, "bfloat16": jnp.bfloat16}


@dataclasses.dataclass(frozen=True)
class QNetConfig:
  """Static settings of the push / grasp Q-networks.

  Attributes:
    arch: trunk depth, one of `ARCHS`: the ResNets of `networks.resnet` ("resnet50" is the paper's; "resnet18",
      "tiny" for CPU) or "densenet121" (`networks.densenet`, VPG's and GIT's trunk; no CAM).
    base_width: channels of the stem / first stage; None uses the arch default (64, or 8 for "tiny").
    cam: channel attention in every residual block (the paper's method); False is the ablation. A DenseNet has no
      residual blocks: it needs False.
    streams: "joint" (one trunk on all five channels) or "colour_depth" (VPG: per network a colour + mask trunk
      and a depth trunk, features concatenated before the head).
    cam_reduction: reduction ratio r of the CAM's shared MLP.
    head: "vpg" (norm-ReLU-1x1 conv to 64-ReLU-1x1 conv to 1) or "git" (the same with 3x3 convs and a norm before
      the last ReLU).
    shared_trunk: False = two separate networks, PushNet and GraspNet (the paper); True = one trunk, two heads (GIT).
    num_rotations: R, rotations of 2 pi / R (16 = 22.5 degrees).
    compute_dtype: "float32", or "bfloat16" (params stay float32, outputs are float32).
    norm: "group" (default) or "batch"; see the module docstring for why. "none" drops every normalisation layer,
      to measure their cost (`bench --suite networks --breakdown`), not to train.
    norm_groups: GroupNorm groups (reduced to gcd(channels, norm_groups) for narrow layers).
    bn_momentum: BatchNorm running-average momentum (0.9: a DQN run has only thousands of updates).
    output_stride: None = the arch's native stride (32 for the ResNets, 8 for "tiny"); a smaller power of two
      dilates the last stages instead.
    rotation_padding: "zeros" or "edge": what the rotated canvas shows outside the heightmap.
    scenes_per_call: acting (`apply`, all R rotations) runs the scenes through the trunks in sequential chunks of
      this many (`networks.chunks`), so peak memory is one chunk's activations; 0 = all scenes at once. Results
      do not depend on it (every canvas is normalised by itself, and `apply` never uses batch statistics).
  """

  arch: str = "resnet50"
  base_width: int | None = None
  cam: bool = True
  cam_reduction: int = 16
  head: str = "vpg"
  streams: str = "joint"
  shared_trunk: bool = False
  num_rotations: int = 16
  compute_dtype: str = "float32"
  norm: str = "group"
  norm_groups: int = 32
  bn_momentum: float = 0.9
  output_stride: int | None = None
  rotation_padding: str = "zeros"
  scenes_per_call: int = 0

  def __post_init__(self):
    if self.arch not in ARCHS:
      raise ValueError(f"QNetConfig.arch={self.arch!r} is unknown; use one of {sorted(ARCHS)}")
    if self.base_width is not None and (not isinstance(self.base_width, int) or self.base_width < 1):
      raise ValueError(f"QNetConfig.base_width={self.base_width!r} must be a positive int or None (arch default)")
    if not isinstance(self.cam_reduction, int) or self.cam_reduction < 1:
      raise ValueError(f"QNetConfig.cam_reduction={self.cam_reduction!r} must be a positive int (paper: 16)")
    if self.head not in HEADS:
      raise ValueError(f"QNetConfig.head={self.head!r} is unknown; use one of {HEADS}")
    if self.streams not in STREAMS:
      raise ValueError(f"QNetConfig.streams={self.streams!r} is unknown; use one of {STREAMS}")
    if self.cam and self.arch in densenet.ARCHS:
      raise ValueError(f"QNetConfig.cam=True needs a ResNet arch: channel attention sits on residual branches, and "
                       f"arch={self.arch!r} has none; set cam=False or use one of {sorted(resnet.ARCHS)}")
    if (not isinstance(self.num_rotations, int) or self.num_rotations < 2 or self.num_rotations % 2):
      raise ValueError(f"QNetConfig.num_rotations={self.num_rotations!r} must be an even int >= 2 (grasps k and "
                       "k + R/2 are the same grasp); the paper uses 16")
    if self.compute_dtype not in DTYPES:
      raise ValueError(f"QNetConfig.compute_dtype={self.compute_dtype!r} is unknown; use one of {tuple(DTYPES)}")
    if self.norm not in NORMS:
      raise ValueError(f"QNetConfig.norm={self.norm!r} is unknown; use one of {NORMS}")
    if not isinstance(self.norm_groups, int) or self.norm_groups < 1:
      raise ValueError(f"QNetConfig.norm_groups={self.norm_groups!r} must be a positive int")
    if not 0.0 <= self.bn_momentum < 1.0:
      raise ValueError(f"QNetConfig.bn_momentum={self.bn_momentum!r} must be in [0, 1)")
    native = ARCHS[self.arch].native_stride
    if self.output_stride is not None:
      # Dilating the last stages is built for the ResNets only.
      valid = [s for s in (4, 8, 16, 32, 64) if s <= native] if self.arch in resnet.ARCHS else [native]
      if self.output_stride not in valid:
        raise ValueError(f"QNetConfig.output_stride={self.output_stride!r} is not possible for arch "
                         f"{self.arch!r}; use one of {valid} or None (native {native})")
    if self.rotation_padding not in rotation.PADDING_MODES:
      raise ValueError(f"QNetConfig.rotation_padding={self.rotation_padding!r} is unknown; use one of "
                       f"{rotation.PADDING_MODES}")
    if not isinstance(self.scenes_per_call, int) or self.scenes_per_call < 0:
      raise ValueError(f"QNetConfig.scenes_per_call={self.scenes_per_call!r} must be an int >= 0 (0 = all scenes "
                       "in one call)")

  @property
  def width(self) -> int:
    return self.base_width if self.base_width is not None else ARCHS[self.arch].default_base_width

  @property
  def stride(self) -> int:
    return self.output_stride if self.output_stride is not None else ARCHS[self.arch].native_stride

  @property
  def dtype(self) -> Any:
    return DTYPES[self.compute_dtype]


class QHead(nn.Module):
  """Per-pixel Q value from trunk features: VPG's 1x1 head or GIT's 3x3 variant."""

  kind: str = "vpg"
  norm: str = "group"
  norm_groups: int = 32
  bn_momentum: float = 0.9
  dtype: Any = jnp.float32

  @nn.compact
  def __call__(self, features: jax.Array, train: bool) -> jax.Array:
    kw = dict(dtype=self.dtype, param_dtype=jnp.float32)
    nkw = dict(groups=self.norm_groups, momentum=self.bn_momentum, **kw)
    kernel = 1 if self.kind == "vpg" else 3
    x = nn.relu(norm_layer(self.norm, train, name="norm0", **nkw)(features))
    x = conv(64, kernel, name="conv0", use_bias=True, **kw)(x)
    if self.kind == "git":
      x = norm_layer(self.norm, train, name="norm1", **nkw)(x)
    x = nn.relu(x)
    # The Q value itself: float32 output so the Huber loss and argmax never see bf16 rounding of the last layer.
    # Small init: He-initialised deep trunks give |Q| ~ 10-30 at init, while the rewards are in [0, 1] and
    # gamma = 0.5 keeps true Q values in [0, 2]; starting near 0 saves the DQN hundreds of updates.
    pad = (kernel - 1) // 2
    q = nn.Conv(1, (kernel, kernel), padding=((pad, pad), (pad, pad)), use_bias=True, dtype=jnp.float32,
                param_dtype=jnp.float32, kernel_init=VarianceScaling(1e-3, "fan_in", "normal"),
                name="conv1")(x.astype(jnp.float32))
    return q[..., 0]


class QMapModel(nn.Module):
  """Trunk(s) + heads on already rotated, normalised canvases (N, P, P, 5) -> two (N, P/s, P/s) maps."""

  cfg: QNetConfig

  @nn.compact
  def __call__(self, x: jax.Array, train: bool) -> tuple[jax.Array, jax.Array]:
    cfg = self.cfg
    head_kw = dict(kind=cfg.head, norm=cfg.norm, norm_groups=cfg.norm_groups, bn_momentum=cfg.bn_momentum,
                   dtype=cfg.dtype)

    def trunk(name: str) -> nn.Module:
      kw = dict(arch=cfg.arch, base_width=cfg.width, norm=cfg.norm, norm_groups=cfg.norm_groups,
                bn_momentum=cfg.bn_momentum, dtype=cfg.dtype, param_dtype=jnp.float32, name=name)
      if cfg.arch in densenet.ARCHS:
        return DenseNetTrunk(**kw)
      return ResNetTrunk(output_stride=cfg.stride, cam=cfg.cam, cam_reduction=cfg.cam_reduction, **kw)

    def features(prefix: str) -> jax.Array:
      if cfg.streams == "joint":
        return trunk(f"{prefix}trunk")(x, train)
      colour = trunk(f"{prefix}colour_trunk")(x[..., list(COLOUR_STREAM_CHANNELS)], train)
      depth = trunk(f"{prefix}depth_trunk")(x[..., list(DEPTH_STREAM_CHANNELS)], train)
      return jnp.concatenate([colour, depth], axis=-1)

    if cfg.shared_trunk:
      push_features = grasp_features = features("")
    else:
      push_features, grasp_features = features("push_"), features("grasp_")
    q_push = QHead(name="push_head", **head_kw)(push_features, train)
    q_grasp = QHead(name="grasp_head", **head_kw)(grasp_features, train)
    return q_push, q_grasp


def normalise_inputs(canvas: jax.Array) -> jax.Array:
  """Raw (..., 5) channels [r, g, b, depth, mask] -> network units (see the module docstring)."""
  mean = jnp.asarray(IMAGENET_MEAN + (DEPTH_MEAN, MASK_MEAN), jnp.float32)
  std = jnp.asarray(IMAGENET_STD + (DEPTH_STD, MASK_STD), jnp.float32)
  return (canvas - mean) / std


@dataclasses.dataclass(frozen=True)
class QNetwork:
  """Pure functions of a Q-network for one heightmap size; jit / vmap them freely.

  Attributes:
    config: the `QNetConfig`.
    heightmap_size: H = W of the observations.
    padded_size: side P of each rotated canvas the trunk sees (diagonal rounded up to the stride).
    feature_size: P / stride, side of the trunk's Q map per rotation.
  """

  config: QNetConfig
  heightmap_size: int
  padded_size: int
  feature_size: int

  @property
  def model(self) -> QMapModel:
    return QMapModel(self.config)

  def init(self, rng: jax.Array) -> dict:
    """Returns the variables: {"params": ...} (+ "batch_stats" with norm="batch")."""
    # Conv weights do not depend on the spatial size: initialise on the smallest canvas the stride allows
    # (one image of 2 x 2 cells) instead of running a full 16-rotation forward pass.
    side = 2 * self.config.stride
    dummy = jnp.zeros((1, side, side, 5), jnp.float32)
    # All parameters come from one flat draw sliced into the tensors (`init_with_one_draw`), not one draw per tensor:
    # per-tensor draws made the init slow to compile (README, "Push-grasp trainer: compile"). The draw uses XLA's
    # RandomBitGenerator ("rbg"), seeded from `rng`: chosen when each tensor had its own draw (threefry then unrolled
    # a hash per tensor: 45-47 s of compile against 22-26 s on the 2-core CPU), and kept so that the parameters stay
    # those of the measured runs since the flat draw. Same `rng`, same parameters on one machine; under `jax.vmap`
    # over keys an rbg draw gives other numbers than the same key unvmapped (each is deterministic).
    init_key = jax.random.wrap_key_data(jax.random.bits(rng, (4,), jnp.uint32), impl="rbg")
    variables = init_with_one_draw(self.model.init, init_key, dummy, False)
    return dict(variables)

  def _check_obs(self, colour: jax.Array, depth: jax.Array, target_mask: jax.Array) -> None:
    n = self.heightmap_size
    if colour.ndim != 4 or colour.shape[1:] != (n, n, 3):
      raise ValueError(f"colour has shape {colour.shape}; expected (B, {n}, {n}, 3) for heightmap_size={n}")
    if depth.shape != colour.shape[:3]:
      raise ValueError(f"depth has shape {depth.shape}; expected {colour.shape[:3]} (B, H, W), like colour")
    if target_mask.shape != colour.shape[:3]:
      raise ValueError(f"target_mask has shape {target_mask.shape}; expected {colour.shape[:3]} (B, H, W)")

  def apply_rotations(self, variables: dict, colour: jax.Array, depth: jax.Array, target_mask: jax.Array,
                      rotations: jax.Array, train: bool) -> tuple[tuple[jax.Array, jax.Array], dict]:
    """Q maps of the given rotations only (e.g. the executed k, and k + R/2 for grasps).

    Args:
      variables: from `init`.
      colour, depth, target_mask: (B, H, W, 3), (B, H, W), (B, H, W) observations.
      rotations: (B, K) int rotation indices (taken modulo R).
      train: BatchNorm uses batch statistics of the B x K canvases and updates its running averages when True;
        GroupNorm is unaffected.

    Returns:
      ((q_push, q_grasp), new_variables): (B, K, H, W) float32 maps, and the variables with updated batch_stats
      (unchanged unless norm="batch" and train).
    """
    self._check_obs(colour, depth, target_mask)
    rotations = jnp.asarray(rotations)
    if rotations.ndim != 2 or rotations.shape[0] != colour.shape[0]:
      raise ValueError(f"rotations has shape {rotations.shape}; expected (B, K) with B = {colour.shape[0]}")
    if not jnp.issubdtype(rotations.dtype, jnp.integer):
      raise ValueError(f"rotations has dtype {rotations.dtype}; pass integer rotation indices")
    if not isinstance(train, bool):
      raise ValueError(f"train={train!r} must be a Python bool (under jax.jit mark it static, "
                       "static_argnames='train'; under jax.vmap bind it first, functools.partial(..., train=True)): "
                       "it selects the normalisation mode at trace time")
    cfg = self.config
    angles = rotation.rotation_angles(rotations, cfg.num_rotations)
    x = self.rotated_canvases(colour, depth, target_mask, angles)
    mutable = ["batch_stats"] if (train and cfg.norm == "batch") else False
    if mutable:
      (push, grasp), updates = self.model.apply(variables, x, True, mutable=mutable)
      new_variables = {**variables, **updates}
    else:
      push, grasp = self.model.apply(variables, x, train)
      new_variables = variables
    return (self.maps_over_heightmap(push, angles), self.maps_over_heightmap(grasp, angles)), new_variables

  def rotated_canvases(self, colour: jax.Array, depth: jax.Array, target_mask: jax.Array,
                       angles: jax.Array) -> jax.Array:
    """The trunk's input: the observations rotated by each of the (B, K) `angles` into P x P canvases, normalised,
    as one (B * K, P, P, 5) batch in the compute dtype (the big batched convs are what the GPU is fast at)."""
    b, k = angles.shape
    p = self.padded_size
    raw = jnp.concatenate([colour.astype(jnp.float32), depth.astype(jnp.float32)[..., None],
                           target_mask.astype(jnp.float32)[..., None]], axis=-1)
    canvas = rotation.rotate_and_pad(raw, angles, p, self.config.rotation_padding)  # (B, K, P, P, 5)
    return normalise_inputs(canvas).reshape(b * k, p, p, 5).astype(self.config.dtype)

  def maps_over_heightmap(self, cells: jax.Array, angles: jax.Array) -> jax.Array:
    """(B * K, P/s, P/s) trunk Q cells of the canvases of `rotated_canvases` -> (B, K, H, W) float32 maps, each
    rotated back, cropped to the heightmap and upsampled."""
    b, k = angles.shape
    f, n = self.feature_size, self.heightmap_size
    m = cells.astype(jnp.float32).reshape(b, k, f, f)
    return rotation.unrotate_crop_upsample(m, angles, (n, n), self.padded_size, self.config.stride)

  def apply(self, variables: dict, colour: jax.Array, depth: jax.Array,
            target_mask: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Acting: both Q maps at all R rotations, (B, R, H, W) float32 each (BatchNorm uses running averages).

    Scenes go through in chunks of `config.scenes_per_call` (0 = all at once)."""
    self._check_obs(colour, depth, target_mask)
    num_rotations = self.config.num_rotations

    def all_rotations(colour, depth, target_mask):
      rotations = jnp.broadcast_to(jnp.arange(num_rotations, dtype=jnp.int32), (colour.shape[0], num_rotations))
      (q_push, q_grasp), _ = self.apply_rotations(variables, colour, depth, target_mask, rotations, False)
      return q_push, q_grasp

    return chunks.map_rows(all_rotations, (colour, depth, target_mask), self.config.scenes_per_call)


def make_q_network(cfg: QNetConfig, heightmap_size: int) -> QNetwork:
  """Builds the pure Q-network functions for heightmaps of `heightmap_size` x `heightmap_size` pixels.

  Raises:
    ValueError: if `cfg` is not a QNetConfig, or `heightmap_size` is not an int of at least one trunk stride (the
      Q map would then have less than one cell per heightmap side).
  """
  if not isinstance(cfg, QNetConfig):
    raise ValueError(f"cfg must be a QNetConfig, got {type(cfg).__name__}")
  if not isinstance(heightmap_size, int) or isinstance(heightmap_size, bool):
    raise ValueError(f"heightmap_size={heightmap_size!r} must be an int (pixels per side)")
  if heightmap_size < cfg.stride:
    raise ValueError(f"heightmap_size={heightmap_size} is smaller than the network stride {cfg.stride} "
                     f"(arch={cfg.arch!r}, output_stride={cfg.output_stride}); use a heightmap of at least "
                     f"{cfg.stride} pixels, a smaller arch or a smaller output_stride")
  p = rotation.padded_size(heightmap_size, cfg.stride)
  return QNetwork(config=cfg, heightmap_size=heightmap_size, padded_size=p, feature_size=p // cfg.stride)
