"""Rewards of the push-grasp world, computed on heightmaps inside jit.

Two named reward schemes (`RewardConfig.variant`):

* ``"dense"`` — the paper's reward: the paper's values, GIT's definitions
  except where the two flags below say otherwise (spec: push_grasp.md, "Dense
  reward"):

  - push whose line crosses the target by more than ~1 cm
    (`push_touched_target`): 0.25 (`RewardWeights.push_touch`); with
    `RewardConfig.touch_needs_change` only if the push changed the scene (the
    spec's "touches / moves the target"), see below;
  - push after which the free margin around the target grew
    (`margin_increased`): 0.5 (`RewardWeights.push_margin`); a push that does
    both gets the larger of the two;
  - target grasped and lifted: 1.0 (`RewardWeights.target_grasp`);
  - the second 0.5 case (`RewardWeights.partial_grasp`), chosen by
    `RewardConfig.partial_grasp`:

    * ``"non_target_grasped"`` (default since 2026-12-25): a successful grasp
      of a non-target object, one of the two 0.5 cases the paper's OCR lists;
    * ``"lands_on_target"`` (GIT's, the default before): a grasp centred on a
      target pixel that does not lift the target (failed, or lifted a
      neighbour);
    * ``"either"``: both cases.

    Why not GIT's rule: with gamma 0.5 a failed grasp on the target that
    changes nothing earns 0.5 and leaves the same state, so repeating it has
    the value 0.5 / (1 - 0.5) = 1.0, as much as grasping the target. The
    paper-scale run with it learned exactly that (best grasp Q 0.92 on the
    hard scenarios, no pushes, 75 % of trials ended repeating a grasp that
    changed nothing; 18.8 % target success); with ``"non_target_grasped"`` a
    failed grasp earns 0 and taking a neighbour out earns 0.5, and the same
    schedule, with pyramidal friction cones as well, reached 61-66 %. The
    A/B with pyramidal cones in both and nothing else changed: GIT's rule
    15-17.5 % (README, "GPU results"; one training seed per arm).

  - `RewardConfig.touch_needs_change` (default True since 2026-12-25): the
    same trap for pushes. GIT pays a push whose line crosses the target even
    when nothing moved (it ran into a wall, or passed over the target), so
    repeating it is worth 0.25 / (1 - 0.5) = 0.5. A `cpu`-scale seed learned
    exactly that (push Q 0.48, 13 pushes per hard trial, no target taken);
    with the flag it took the target in 60 % of them (README, "Measured
    results"). With the flag such a push earns nothing: the touch must come with a scene change (VPG's change detection
    below: anything in the scene, not necessarily the target, moved), and the
    `push_touched_target` flag means the same.
  - anything else: 0.

* ``"sparse"`` — VPG-Target's: a push that changes the scene (VPG's change
  detection) 0.5 (`RewardWeights.push_change`), target grasped 1.0, else 0.

Thresholds are physical lengths and areas, fixed to VPG/GIT's values at their
2 mm/pixel and converted to pixels at the heightmap's own resolution:
a scene change is > 300 pixels at 2 mm (12 cm^2) whose depth changed by
0.01-0.3 m; a push touches the target when > 5 pixels (1 cm) of its line lie on
the target; the margin is a 10-pixel (2 cm) ring around the target whose
occupancy must drop by > 0.1.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp

from mjx_grasp.push_grasp.heightmap import Heightmaps

VARIANTS = ("dense", "sparse")
PARTIAL_GRASP_RULES = ("lands_on_target", "non_target_grasped", "either")

# VPG/GIT's thresholds were set in pixels at 2 mm/pixel.
_REFERENCE_PIXEL = 0.002


@flax.struct.dataclass
class RewardWeights:
  """Reward values (traced: vmap over them for sweeps).

  Attributes:
    target_grasp: target grasped and lifted (both variants).
    partial_grasp: dense only; the case chosen by `RewardConfig.partial_grasp`.
    push_touch: dense only; the push line crosses the target.
    push_margin: dense only; the free margin around the target increased.
    push_change: sparse only; the push changed the scene.
  """

  target_grasp: Any = 1.0
  partial_grasp: Any = 0.5
  push_touch: Any = 0.25
  push_margin: Any = 0.5
  push_change: Any = 0.5


@dataclasses.dataclass(frozen=True)
class RewardConfig:
  """Static reward settings (the variant and the detection thresholds).

  Attributes:
    variant: "dense" (the paper's) or "sparse" (VPG-Target).
    partial_grasp: which grasp gets `RewardWeights.partial_grasp` in the dense
      variant: "non_target_grasped" (default; see the module docstring for
      why), "lands_on_target" (GIT's) or "either".
    touch_needs_change: the dense variant's push-touch reward needs a scene
      change as well (default since 2026-12-25; False: GIT's, the line
      crossing the target suffices).
    workspace_size: side of the heightmaps' workspace (m); sets the pixel size.
    num_rotations: K; rotation k points at k * 2 pi / K.
    push_length: push stroke (m).
    change_min_depth, change_max_depth: a pixel changed when its depth moved by
      more than min and less than max (m); the max drops objects that left.
    change_area: changed area that counts as a scene change (m^2);
      300 pixels at 2 mm as VPG.
    touch_length: length of the push line on the target that counts as a touch
      (m); 5 pixels at 2 mm as GIT.
    margin_width: width of the ring around the target (m); 10 pixels at 2 mm.
    margin_drop: drop of the ring's occupancy (fraction) that counts as more
      free margin.
    occupied_height: a ring pixel is occupied when its height exceeds this (m).
  """

  variant: str = "dense"
  partial_grasp: str = "non_target_grasped"
  touch_needs_change: bool = True
  workspace_size: float = 0.448
  num_rotations: int = 16
  push_length: float = 0.1
  change_min_depth: float = 0.01
  change_max_depth: float = 0.3
  change_area: float = 300 * _REFERENCE_PIXEL**2
  touch_length: float = 5 * _REFERENCE_PIXEL
  margin_width: float = 10 * _REFERENCE_PIXEL
  margin_drop: float = 0.1
  occupied_height: float = 0.01

  def __post_init__(self):
    if self.variant not in VARIANTS:
      raise ValueError(f"unknown reward variant {self.variant!r}; use one of "
                       f"{', '.join(VARIANTS)}")
    if not isinstance(self.touch_needs_change, bool):
      raise ValueError(f"RewardConfig.touch_needs_change={self.touch_needs_change!r} must be True or False")
    if self.partial_grasp not in PARTIAL_GRASP_RULES:
      raise ValueError(f"unknown partial_grasp rule {self.partial_grasp!r}; use "
                       f"one of {', '.join(PARTIAL_GRASP_RULES)}")
    if not 0 <= self.change_min_depth < self.change_max_depth:
      raise ValueError("need 0 <= change_min_depth < change_max_depth, got "
                       f"{self.change_min_depth}, {self.change_max_depth}")
    for name in ("workspace_size", "push_length", "change_area", "touch_length",
                 "margin_width", "num_rotations"):
      if not getattr(self, name) > 0:
        raise ValueError(f"RewardConfig.{name} must be > 0, got {getattr(self, name)}")

  def pixel_size(self, resolution: int) -> float:
    return self.workspace_size / resolution


def _resolution(maps: Heightmaps) -> int:
  shape = maps.depth.shape
  if len(shape) != 2 or shape[0] != shape[1]:
    raise ValueError(f"rewards take one scene's (H, H) heightmaps, got depth "
                     f"shape {shape}; vmap the reward over a batch")
  return shape[0]


def scene_changed(depth_tm1: jax.Array, depth_t: jax.Array, cfg: RewardConfig
                  ) -> tuple[jax.Array, jax.Array]:
  """VPG's change detection. Returns (changed bool, number of changed pixels)."""
  px = cfg.pixel_size(depth_t.shape[-1])
  diff = jnp.abs(depth_t - depth_tm1)
  changed = (diff > cfg.change_min_depth) & (diff < cfg.change_max_depth)
  count = jnp.sum(changed, dtype=jnp.int32)
  return count > cfg.change_area / px**2, count


def push_line_on_target(target_mask: jax.Array, rotation, row, col,
                        cfg: RewardConfig) -> jax.Array:
  """Length (pixels) of the push line from (row, col) that lies on the target.

  The line is sampled once per pixel of length along the push direction
  (d_col, d_row) = (cos theta_k, sin theta_k); samples off the image count 0.
  """
  res = target_mask.shape[-1]
  length = cfg.push_length / cfg.pixel_size(res)
  steps = jnp.arange(int(math.ceil(length)) + 1, dtype=jnp.float32)
  theta = jnp.asarray(rotation, jnp.float32) * (2 * jnp.pi / cfg.num_rotations)
  r = jnp.floor(jnp.asarray(row, jnp.float32) + 0.5 + steps * jnp.sin(theta)).astype(jnp.int32)
  c = jnp.floor(jnp.asarray(col, jnp.float32) + 0.5 + steps * jnp.cos(theta)).astype(jnp.int32)
  inside = (r >= 0) & (r < res) & (c >= 0) & (c < res)
  on = target_mask[jnp.clip(r, 0, res - 1), jnp.clip(c, 0, res - 1)] > 0.5
  return jnp.sum(inside & on, dtype=jnp.int32)


def _dilate(mask: jax.Array, radius: int) -> jax.Array:
  """Square dilation by `radius` pixels (separable max filter)."""
  window = 2 * radius + 1
  # -inf (max's identity, in the operand's dtype) pads the borders.
  lowest = jnp.array(-jnp.inf, mask.dtype)
  out = jax.lax.reduce_window(mask, lowest, jax.lax.max, (window, 1), (1, 1), "SAME")
  return jax.lax.reduce_window(out, lowest, jax.lax.max, (1, window), (1, 1), "SAME")


def margin_occupancy(maps: Heightmaps, cfg: RewardConfig
                     ) -> tuple[jax.Array, jax.Array]:
  """Occupied fraction of the ring around the target.

  Returns:
    (occupancy in [0, 1], valid): valid is False when no target is visible.
  """
  res = _resolution(maps)
  radius = max(1, int(round(cfg.margin_width / cfg.pixel_size(res))))
  target = (maps.target_mask > 0.5).astype(jnp.float32)
  ring = (_dilate(target, radius) > 0.5) & (target < 0.5)
  occupied = ring & (maps.depth > cfg.occupied_height)
  ring_pixels = jnp.sum(ring, dtype=jnp.float32)
  occupancy = jnp.sum(occupied, dtype=jnp.float32) / jnp.maximum(ring_pixels, 1.0)
  return occupancy, ring_pixels > 0


def compute_reward(before: Heightmaps, after: Heightmaps, action, grasp_success,
                   target_grasped, weights: RewardWeights, cfg: RewardConfig
                   ) -> tuple[jax.Array, dict[str, jax.Array]]:
  """Reward of one executed primitive (one scene; vmap for a batch).

  Args:
    before: heightmaps the action was chosen on.
    after: heightmaps after the primitive (the grasped object already gone).
    action: has int scalars `primitive` (0 push, 1 grasp), `rotation`, `row`,
      `col` (e.g. `env.Action`).
    grasp_success: physics outcome: the gripper holds an object after lifting.
    target_grasped: physics outcome: the lifted object is the target.
    weights: reward values (traced).
    cfg: variant and thresholds (static).

  Returns:
    (reward float32, flags): flags holds bools `scene_changed`,
    `push_touched_target`, `margin_increased`, `grasp_on_target`,
    `target_grasped`, `non_target_grasped`, `push`, `grasp` and the measures
    `changed_pixels`, `push_target_pixels`, `margin_before`, `margin_after`.
  """
  res = _resolution(before)
  if _resolution(after) != res:
    raise ValueError(f"before/after heightmaps differ in size: {res} vs "
                     f"{_resolution(after)}; render both with one HeightmapConfig")
  primitive = jnp.asarray(action.primitive, jnp.int32)
  row = jnp.asarray(action.row, jnp.int32)
  col = jnp.asarray(action.col, jnp.int32)
  is_push = primitive == 0
  is_grasp = primitive == 1
  grasp_success = jnp.asarray(grasp_success, bool) & is_grasp
  target_grasped = jnp.asarray(target_grasped, bool) & grasp_success
  non_target_grasped = grasp_success & ~target_grasped

  changed, changed_pixels = scene_changed(before.depth, after.depth, cfg)
  touch_pixels = cfg.touch_length / cfg.pixel_size(res)
  on_target = push_line_on_target(before.target_mask, action.rotation, row, col, cfg)
  touched = is_push & (on_target > touch_pixels)
  if cfg.touch_needs_change:
    touched = touched & changed
  occ_before, valid_before = margin_occupancy(before, cfg)
  occ_after, valid_after = margin_occupancy(after, cfg)
  margin_increased = (is_push & valid_before & valid_after
                      & (occ_before - occ_after > cfg.margin_drop))
  centre_on_target = before.target_mask[jnp.clip(row, 0, res - 1),
                                        jnp.clip(col, 0, res - 1)] > 0.5
  grasp_on_target = is_grasp & centre_on_target & ~target_grasped

  w = weights
  zero = jnp.float32(0.0)
  if cfg.variant == "dense":
    push_reward = jnp.maximum(jnp.where(touched, w.push_touch, zero),
                              jnp.where(margin_increased, w.push_margin, zero))
    partial = {"lands_on_target": grasp_on_target,
               "non_target_grasped": non_target_grasped,
               "either": grasp_on_target | non_target_grasped}[cfg.partial_grasp]
    grasp_reward = jnp.where(target_grasped, w.target_grasp,
                             jnp.where(partial, w.partial_grasp, zero))
  else:  # sparse, VPG-Target
    push_reward = jnp.where(changed, w.push_change, zero)
    grasp_reward = jnp.where(target_grasped, w.target_grasp, zero)
  reward = jnp.where(is_push, push_reward, jnp.where(is_grasp, grasp_reward, zero))

  flags = {
      "scene_changed": changed,
      "push_touched_target": touched,
      "margin_increased": margin_increased,
      "grasp_on_target": grasp_on_target,
      "target_grasped": target_grasped,
      "non_target_grasped": non_target_grasped,
      "push": is_push,
      "grasp": is_grasp,
      "changed_pixels": changed_pixels,
      "push_target_pixels": on_target,
      "margin_before": occ_before,
      "margin_after": occ_after,
  }
  return jnp.asarray(reward, jnp.float32), flags
