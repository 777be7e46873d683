"""Top-down heightmaps of the push-grasp workspace, rendered inside jit.

The renderer is an analytic vertical ray caster. Every shape is a union of
convex parts (`objects.ConvexPart`), each the intersection of half-spaces
``n . p <= d``. Moved to a slot's world pose, a vertical line through (x, y)
meets a half-space in

* ``z <= b / n_z`` when ``n_z > 0`` (an upper bound),
* ``z >= b / n_z`` when ``n_z < 0`` (a lower bound),
* everywhere or nowhere when ``n_z ~ 0`` (a 2-D constraint ``b >= 0``),

with ``b = d - n_x x - n_y y``. The part's top surface at (x, y) is the least
upper bound, provided it lies above the greatest lower bound and every 2-D
constraint holds. The heightmap is the highest part of any active slot, the
table (height 0) elsewhere. This is exact for the convex geometry the physics
uses, has no misses at mesh vertices (unlike `mjx.ray` there), and is a batch of
elementwise ops plus reductions, which XLA fuses on CPU and GPU.

Speed: an object only covers a small window of the heightmap (a 5 x 5 x 10 cm
pillar covers at most 62 x 62 of 224 x 224 pixels), so each slot is cast only
in a fixed-size window around its centre and the windows are composited into
the image. That is ~10x less work than casting every slot at every pixel.

Pixel convention (docs/design.md): pixel (r, c) has its centre at
``x = -S/2 + (c + 0.5) S / W``, ``y = -S/2 + (r + 0.5) S / H``.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Sequence

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from mjx_grasp.push_grasp import objects

# |n_z| below this makes a plane a 2-D constraint: a face this close to vertical
# moves the surface by < 1e-6 * height, far below a pixel.
_VERTICAL_EPS = 1e-6
# Slack on the inside tests, so faces exactly through a pixel centre count as
# hits for both neighbouring parts (float32 rounding of world-frame planes).
_INSIDE_TOL = 1e-7


@dataclasses.dataclass(frozen=True)
class HeightmapConfig:
  """Static heightmap settings.

  Attributes:
    workspace_size: side S of the square workspace centred on the world origin
      (m). VPG and GIT use 0.448 m; the paper states 0.224 m.
    resolution: heightmap side in pixels (H = W). 224 gives VPG's 2 mm/pixel.
    table_rgb: colour of the table in the colour heightmap, in [0, 1].
    depth_noise: standard deviation (m) of Gaussian noise added to the depth
      heightmap (0 = noise-free). When > 0 the renderer needs an `rng`.
  """

  workspace_size: float = 0.448
  resolution: int = 224
  table_rgb: tuple[float, float, float] = (0.2, 0.2, 0.2)
  depth_noise: float = 0.0

  def __post_init__(self):
    if not self.workspace_size > 0:
      raise ValueError(f"workspace_size must be > 0 m, got {self.workspace_size}")
    if int(self.resolution) != self.resolution or self.resolution < 1:
      raise ValueError(
          f"resolution must be a positive integer, got {self.resolution!r}")
    if len(self.table_rgb) != 3 or not all(0 <= v <= 1 for v in self.table_rgb):
      raise ValueError(
          f"table_rgb must be 3 values in [0, 1], got {self.table_rgb!r}")
    if self.depth_noise < 0:
      raise ValueError(f"depth_noise must be >= 0 m, got {self.depth_noise}")

  @property
  def pixel_size(self) -> float:
    """Side of one pixel (m)."""
    return self.workspace_size / self.resolution


@flax.struct.dataclass
class Heightmaps:
  """Top-down views of the workspace.

  Attributes:
    depth: (H, W) height above the table (m), >= 0.
    colour: (H, W, 3) colour of the surface seen from above, in [0, 1].
    target_mask: (H, W) 1.0 where the target object is the top surface.
  """

  depth: jax.Array
  colour: jax.Array
  target_mask: jax.Array


def pixel_to_world(row, col, cfg: HeightmapConfig):
  """World (x, y) of pixel centres; works on ints or arrays (numpy or jax)."""
  xp = jnp if isinstance(row, jax.Array) or isinstance(col, jax.Array) else np
  s, px = cfg.workspace_size, cfg.pixel_size
  x = -s / 2 + (xp.asarray(col) + 0.5) * px
  y = -s / 2 + (xp.asarray(row) + 0.5) * px
  return x, y


def world_to_pixel(x, y, cfg: HeightmapConfig):
  """(row, col) of the pixel containing world (x, y), as int32.

  Points outside the workspace map to indices outside [0, resolution); clip
  them if you need a valid pixel.
  """
  xp = jnp if isinstance(x, jax.Array) or isinstance(y, jax.Array) else np
  s, px = cfg.workspace_size, cfg.pixel_size
  col = xp.floor((xp.asarray(x) + s / 2) / px).astype(xp.int32)
  row = xp.floor((xp.asarray(y) + s / 2) / px).astype(xp.int32)
  return row, col


def quat_to_mat(quat: jax.Array) -> jax.Array:
  """Rotation matrices (..., 3, 3) from MuJoCo quaternions (..., 4) (w, x, y, z).

  Quaternions are normalised first: physics integrates them and they drift.
  """
  q = quat / jnp.linalg.norm(quat, axis=-1, keepdims=True)
  w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
  return jnp.stack([
      jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
      jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
      jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
  ], -2)


@dataclasses.dataclass(frozen=True)
class _ShapeGroup:
  """All pool slots of one shape, cast together (same planes, vmapped)."""

  slots: np.ndarray  # (n,) slot indices
  planes: np.ndarray  # (parts, planes, 4) shape-frame half-spaces


def _shape_groups(pool_shapes: Sequence[str]) -> tuple[_ShapeGroup, ...]:
  groups = []
  for name in dict.fromkeys(pool_shapes):  # first-seen order, unique
    parts = objects.shape_parts(name)
    max_planes = max(len(p.planes) for p in parts)
    # Parts with fewer planes are padded with 0 . p <= 1: always satisfied
    # (a 2-D constraint with b = 1 > 0), so it changes nothing.
    planes = np.zeros((len(parts), max_planes, 4))
    planes[..., 3] = 1.0
    for i, part in enumerate(parts):
      planes[i, :len(part.planes)] = part.planes
    slots = np.array([i for i, s in enumerate(pool_shapes) if s == name])
    groups.append(_ShapeGroup(slots=slots, planes=planes.astype(np.float32)))
  return tuple(groups)


def _window_size(pool_shapes: Sequence[str], cfg: HeightmapConfig) -> tuple[int, int]:
  """(window side, half side) in pixels covering any pose of any pool shape."""
  radius = max(float(np.linalg.norm(objects.shape_vertices(s), axis=1).max())
               for s in set(pool_shapes))
  half = int(np.ceil(radius / cfg.pixel_size)) + 1
  return min(2 * half + 1, cfg.resolution), half


def _cast_group(planes: jax.Array, pos: jax.Array, rot: jax.Array,
                xs: jax.Array, ys: jax.Array) -> jax.Array:
  """Top surface heights of n slots of one shape over their windows.

  Args:
    planes: (parts, planes, 4) shape-frame half-spaces.
    pos: (n, 3) slot positions.
    rot: (n, 3, 3) slot rotations.
    xs: (n, Wc) world x of the window's pixel columns.
    ys: (n, Wr) world y of the window's pixel rows.

  Returns:
    (n, Wr, Wc) height of the slot's top surface, -inf where the ray misses.
  """
  # n . R^T (p - t) <= d  <=>  (R n) . p <= d + (R n) . t
  # HIGHEST: on GPU a float32 einsum may run in TF32 (10-bit mantissa), which
  # would move surfaces by ~0.1 mm.
  exact = jax.lax.Precision.HIGHEST
  normals = jnp.einsum("sij,pkj->spki", rot, planes[..., :3],
                       precision=exact)  # (n, P, K, 3)
  offsets = planes[None, ..., 3] + jnp.einsum("spki,si->spk", normals, pos,
                                              precision=exact)
  vertical = jnp.abs(normals[..., 2]) <= _VERTICAL_EPS
  inv_nz = 1.0 / jnp.where(vertical, 1.0, normals[..., 2])
  xs, ys = xs[:, None, None, :], ys[:, None, :, None]  # (n, 1, 1, Wc), (n, 1, Wr, 1)
  top = bottom = inside = None
  # Unrolled over planes (few and static), vectorised over parts: the cast is
  # one elementwise chain that XLA fuses into a single loop. A reduction over
  # a planes axis instead was 10-40x slower on CPU, a fori_loop 6x.
  for k in range(planes.shape[1]):
    n = normals[:, :, k, :, None, None]  # (n, P, 3, 1, 1)
    # b = d - n_x x - n_y y; n_z z <= b bounds z when n_z != 0.
    b = offsets[:, :, k, None, None] - n[:, :, 0] * xs - n[:, :, 1] * ys
    z = b * inv_nz[:, :, k, None, None]
    up, down = n[:, :, 2] > _VERTICAL_EPS, n[:, :, 2] < -_VERTICAL_EPS
    top_k = jnp.where(up, z, jnp.inf)
    bottom_k = jnp.where(down, z, -jnp.inf)
    inside_k = up | down | (b >= -_INSIDE_TOL)
    top = top_k if top is None else jnp.minimum(top, top_k)
    bottom = bottom_k if bottom is None else jnp.maximum(bottom, bottom_k)
    inside = inside_k if inside is None else inside & inside_k
  hit = inside & (top >= bottom - _INSIDE_TOL) & (top < jnp.inf)
  part_top = jnp.where(hit, top, -jnp.inf)  # (n, P, Wr, Wc)
  best = part_top[:, 0]
  for p in range(1, planes.shape[0]):
    best = jnp.maximum(best, part_top[:, p])
  return best


def make_renderer(pool_shapes: Sequence[str], cfg: HeightmapConfig = HeightmapConfig()
                  ) -> Callable[..., Heightmaps]:
  """Builds a jittable, vmappable heightmap renderer for an object pool.

  Args:
    pool_shapes: shape name of each object slot (`objects.SHAPES`).
    cfg: heightmap settings.

  Returns:
    ``render(obj_pos (N,3), obj_quat (N,4) wxyz, obj_rgb (N,3),
    obj_active (N,) bool, target_index () int, rng=None) -> Heightmaps``.
    ``obj_pos`` is each slot's shape-frame origin in the world frame (table
    at z = 0, workspace centred on the origin). Inactive slots are invisible;
    ``target_index`` = -1 means no target (empty mask). ``rng`` is required
    only when ``cfg.depth_noise > 0``.
  """
  pool_shapes = tuple(pool_shapes)
  if not pool_shapes:
    raise ValueError("pool_shapes is empty; give at least one shape name, "
                     f"from {', '.join(objects.SHAPES)}")
  for name in pool_shapes:
    if name not in objects.SHAPES:
      raise ValueError(f"unknown shape {name!r} in pool_shapes; use one of "
                       f"{', '.join(objects.SHAPES)}")
  num_slots = len(pool_shapes)
  res = cfg.resolution
  size, px = cfg.workspace_size, cfg.pixel_size
  groups = _shape_groups(pool_shapes)
  window, half = _window_size(pool_shapes, cfg)
  # Slot order of the concatenated group outputs -> pool slot order.
  order = np.concatenate([g.slots for g in groups])
  inverse = np.argsort(order)
  table_rgb = jnp.asarray(cfg.table_rgb, jnp.float32)
  offsets = jnp.arange(window)

  def render(obj_pos, obj_quat, obj_rgb, obj_active, target_index, rng=None
             ) -> Heightmaps:
    obj_pos = jnp.asarray(obj_pos, jnp.float32)
    obj_quat = jnp.asarray(obj_quat, jnp.float32)
    obj_rgb = jnp.asarray(obj_rgb, jnp.float32)
    obj_active = jnp.asarray(obj_active, bool)
    for name, arr, last in (("obj_pos", obj_pos, 3), ("obj_quat", obj_quat, 4),
                            ("obj_rgb", obj_rgb, 3)):
      if arr.shape != (num_slots, last):
        raise ValueError(f"{name} has shape {arr.shape}; the pool has "
                         f"{num_slots} slots, so pass shape ({num_slots}, {last})")
    if obj_active.shape != (num_slots,):
      raise ValueError(f"obj_active has shape {obj_active.shape}; pass "
                       f"({num_slots},) booleans, one per slot")
    if cfg.depth_noise > 0 and rng is None:
      raise ValueError("HeightmapConfig.depth_noise > 0 needs a PRNG key: "
                       "call render(..., rng=key)")

    rot = quat_to_mat(obj_quat)
    # Window origin: the pixel of the slot centre minus `half`, kept inside
    # the image. Clamping only moves the window inwards, so it still covers
    # every in-image pixel within `half` pixels of the centre.
    centre_col = jnp.floor((obj_pos[:, 0] + size / 2) / px).astype(jnp.int32)
    centre_row = jnp.floor((obj_pos[:, 1] + size / 2) / px).astype(jnp.int32)
    col0 = jnp.clip(centre_col - half, 0, res - window)
    row0 = jnp.clip(centre_row - half, 0, res - window)
    xs = -size / 2 + (col0[:, None] + offsets[None] + 0.5) * px  # (N, window)
    ys = -size / 2 + (row0[:, None] + offsets[None] + 0.5) * px

    tops = [_cast_group(jnp.asarray(g.planes), obj_pos[g.slots], rot[g.slots],
                        xs[g.slots], ys[g.slots]) for g in groups]
    tops = jnp.concatenate(tops, axis=0)[inverse]  # (N, window, window)
    # Only surfaces above the table are seen; inactive slots are not.
    tops = jnp.where(obj_active[:, None, None] & (tops > 0), tops, 0.0)

    depth = jnp.zeros((res, res), jnp.float32)
    slot_id = jnp.full((res, res), -1, jnp.int32)
    # Unrolled: N is small and static; each step composites one window.
    for i in range(num_slots):
      start = (row0[i], col0[i])
      cur = jax.lax.dynamic_slice(depth, start, (window, window))
      cur_id = jax.lax.dynamic_slice(slot_id, start, (window, window))
      higher = tops[i] > cur
      depth = jax.lax.dynamic_update_slice(depth, jnp.where(higher, tops[i], cur), start)
      slot_id = jax.lax.dynamic_update_slice(
          slot_id, jnp.where(higher, jnp.int32(i), cur_id), start)
    # One select chain per channel fuses into a single loop; gathering
    # rgb[slot_id] per pixel was 3x slower on CPU, (H, W, 3) selects 5x.
    channels = []
    for ch in range(3):
      value = jnp.full((res, res), table_rgb[ch])
      for i in range(num_slots):
        value = jnp.where(slot_id == i, obj_rgb[i, ch], value)
      channels.append(value)
    colour = jnp.stack(channels, axis=-1)
    target_mask = ((slot_id >= 0) & (slot_id == jnp.asarray(target_index, jnp.int32))
                   ).astype(jnp.float32)
    if cfg.depth_noise > 0:
      depth = jnp.maximum(
          depth + cfg.depth_noise * jax.random.normal(rng, depth.shape), 0.0)
    return Heightmaps(depth=depth, colour=colour, target_mask=target_mask)

  return render
