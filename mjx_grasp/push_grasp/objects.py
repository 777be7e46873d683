"""The VPG / GIT block set, built from geometry MJX can collide and ray-cast.

Every shape is a union of *convex parts*, and every part is a convex polygon
extruded along one local axis (a box is an extruded rectangle). That single
representation gives us, from one source of truth:

* the MJCF geoms (``box`` when the part is a rectangle, a small convex ``mesh``
  otherwise; MJX cannot collide true cylinders against boxes or meshes),
* the half-space form ``n . p <= d`` of each part, which the heightmap renderer
  uses to cast vertical rays analytically.

Frames: each shape's local frame is the frame of the VPG/GIT mesh it replaces
(the spec's extents), with the origin at the centre of its bounding box. So a
shape resting "upright" on the table has its origin at ``z = extent_z / 2``.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

# Mesh file of the VPG/GIT block set -> our shape name (5.obj does not exist).
MESH_TO_SHAPE = {
    "0.obj": "prism",
    "1.obj": "arch",
    "2.obj": "disc",
    "3.obj": "plank",
    "4.obj": "cube",
    "6.obj": "pillar",
    "7.obj": "half_cylinder",
    "8.obj": "cylinder",
}
SHAPE_TO_MESH = {v: k for k, v in MESH_TO_SHAPE.items()}
SHAPES = tuple(MESH_TO_SHAPE.values())

# Polygon resolution of round shapes. 16 sides keep a cylinder at 32 vertices,
# the upper end of what MJX's mesh-mesh collision handles fast.
ROUND_SIDES = 16
# Number of boxes that step around the arch's semicircular cut-out.
ARCH_SLABS = 4

_AXES = {"x": 0, "y": 1, "z": 2}


@dataclasses.dataclass(frozen=True)
class ConvexPart:
  """A convex polygon extruded along a local axis of the shape frame.

  Attributes:
    profile: (P, 2) polygon vertices, counter-clockwise, in the plane spanned
      by the two axes other than ``axis`` (in cyclic order: for axis x the
      plane is (y, z); for y it is (z, x); for z it is (x, y)).
    axis: extrusion axis, "x", "y" or "z".
    half_length: half the extrusion length (m).
    center: (3,) offset of the part in the shape frame (m).
  """

  profile: np.ndarray
  axis: str
  half_length: float
  center: np.ndarray

  @property
  def is_box(self) -> bool:
    p = self.profile
    if len(p) != 4:
      return False
    # Axis-aligned rectangle: every edge parallel to one profile axis.
    edges = np.roll(p, -1, axis=0) - p
    return bool(np.all(np.isclose(edges, 0.0, atol=1e-12).any(axis=1)))

  def _lift(self, uv: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Maps profile coords (u, v) and extrusion coord w to the shape frame."""
    a = _AXES[self.axis]
    u_axis, v_axis = (a + 1) % 3, (a + 2) % 3
    out = np.zeros(uv.shape[:-1] + (3,))
    out[..., u_axis] = uv[..., 0]
    out[..., v_axis] = uv[..., 1]
    out[..., a] = w
    return out + self.center

  @property
  def vertices(self) -> np.ndarray:
    """(2P, 3) vertices in the shape frame."""
    n = len(self.profile)
    lo = self._lift(self.profile, np.full(n, -self.half_length))
    hi = self._lift(self.profile, np.full(n, self.half_length))
    return np.concatenate([lo, hi], axis=0)

  @property
  def box_half_size(self) -> np.ndarray:
    """(3,) half sizes, for parts that are boxes."""
    v = self.vertices
    return (v.max(0) - v.min(0)) / 2

  @property
  def box_center(self) -> np.ndarray:
    v = self.vertices
    return (v.max(0) + v.min(0)) / 2

  @property
  def planes(self) -> np.ndarray:
    """(P + 2, 4) half-spaces [n_x, n_y, n_z, d]: inside iff n . p <= d."""
    p = self.profile
    edges = np.roll(p, -1, axis=0) - p
    # Outward normal of a counter-clockwise edge (du, dv) is (dv, -du).
    n2 = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
    n2 /= np.linalg.norm(n2, axis=1, keepdims=True)
    normals = self._lift(n2, np.zeros(len(p))) - self.center
    offsets = np.einsum("ij,ij->i", normals, self._lift(p, np.zeros(len(p))))
    a = _AXES[self.axis]
    cap = np.zeros((2, 3))
    cap[0, a], cap[1, a] = 1.0, -1.0
    cap_d = cap @ self.center + self.half_length
    return np.concatenate([
        np.concatenate([normals, offsets[:, None]], axis=1),
        np.concatenate([cap, cap_d[:, None]], axis=1),
    ])


def _rectangle(half_u: float, half_v: float, cu=0.0, cv=0.0) -> np.ndarray:
  return np.array([[cu - half_u, cv - half_v], [cu + half_u, cv - half_v],
                   [cu + half_u, cv + half_v], [cu - half_u, cv + half_v]])


def _regular_polygon(radius: float, sides: int) -> np.ndarray:
  """Polygon whose width across flats is the nominal diameter 2 * radius.

  A flat side faces each axis direction, so the extents match the mesh's.
  """
  t = np.pi / sides + 2 * np.pi * np.arange(sides) / sides
  circumradius = radius / np.cos(np.pi / sides)
  return circumradius * np.stack([np.cos(t), np.sin(t)], axis=1)


def _box(hx: float, hy: float, hz: float, center=(0.0, 0.0, 0.0)) -> ConvexPart:
  return ConvexPart(profile=_rectangle(hx, hy), axis="z", half_length=hz,
                    center=np.asarray(center, float))


def _build_shape(name: str) -> tuple[ConvexPart, ...]:
  zero = np.zeros(3)
  if name == "cube":  # 4.obj
    return (_box(0.025, 0.025, 0.025),)
  if name == "plank":  # 3.obj, flat cuboid
    return (_box(0.05, 0.025, 0.0125),)
  if name == "pillar":  # 6.obj, tall cuboid
    return (_box(0.025, 0.025, 0.05),)
  if name == "prism":  # 0.obj: triangle in x-z, base 0.093 along x, apex 0.049
    # Extruded along y: profile plane is (z, x), so profile coords are (z, x).
    hz, hx = 0.0245, 0.0465
    tri_xz = np.array([[-hx, -hz], [hx, -hz], [0.0, hz]])
    profile = tri_xz[:, ::-1]  # (z, x)
    profile = profile[::-1]  # keep counter-clockwise in (z, x)
    return (ConvexPart(profile, "y", 0.025, zero),)
  if name == "disc":  # 2.obj: short cylinder, axis along x, diameter 0.061
    poly = _regular_polygon(0.0305, ROUND_SIDES)
    return (ConvexPart(poly, "x", 0.0125, zero),)
  if name == "cylinder":  # 8.obj: axis z, diameter 0.045, height 0.05
    poly = _regular_polygon(0.0225, ROUND_SIDES)
    return (ConvexPart(poly, "z", 0.025, zero),)
  if name == "half_cylinder":  # 7.obj: flat side down, curved in x-z, along y
    r, hz = 0.025, 0.0125
    t = np.linspace(0.0, np.pi, ROUND_SIDES // 2 + 1)
    arc_xz = np.stack([r * np.cos(t), r * np.sin(t) - hz], axis=1)  # ccw in xz
    profile = arc_xz[::-1, ::-1]  # (z, x), counter-clockwise
    return (ConvexPart(profile, "y", 0.025, zero),)
  if name == "arch":  # 1.obj: 0.1 x 0.05 x 0.05 box, r=0.025 half-cylinder cut
    hx, hz, r = 0.05, 0.025, 0.025
    leg = (hx - r) / 2
    parts = [
        _box(leg, 0.025, hz, (-hx + leg, 0.0, 0.0)),
        _box(leg, 0.025, hz, (hx - leg, 0.0, 0.0)),
    ]
    # Above the cut-out: a staircase of boxes whose flat bottoms follow the
    # arc from outside (each at the higher arc end of its slab), so the
    # cut-out is a slightly enlarged half-cylinder. Boxes, not convex meshes:
    # MJX compiles one collision function per distinct mesh pair, so every
    # mesh costs compile time, while all boxes share the box-box function.
    xs = np.linspace(-r, r, ARCH_SLABS + 1)
    arc_top = np.sqrt(np.maximum(r * r - xs * xs, 0.0))  # above the base
    for i in range(ARCH_SLABS):
      bottom = max(arc_top[i], arc_top[i + 1]) - hz
      half_x, half_z = (xs[i + 1] - xs[i]) / 2, (hz - bottom) / 2
      parts.append(_box(half_x, 0.025, half_z,
                        ((xs[i] + xs[i + 1]) / 2, 0.0, bottom + half_z)))
    return tuple(parts)
  raise ValueError(
      f"unknown shape {name!r}; supported shapes are {', '.join(SHAPES)} "
      f"(VPG/GIT meshes {', '.join(MESH_TO_SHAPE)})")


@functools.cache
def shape_parts(name: str) -> tuple[ConvexPart, ...]:
  """Convex parts of a named shape, in the shape frame."""
  return _build_shape(name)


def shape_vertices(name: str) -> np.ndarray:
  return np.concatenate([p.vertices for p in shape_parts(name)], axis=0)


def shape_extents(name: str) -> np.ndarray:
  """(3,) bounding-box size of the shape in its own frame (m)."""
  v = shape_vertices(name)
  return v.max(0) - v.min(0)


def shape_volume(name: str) -> float:
  """Volume (m^3) of the union of parts (parts do not overlap)."""
  total = 0.0
  for part in shape_parts(name):
    u, v = part.profile[:, 0], part.profile[:, 1]
    area = 0.5 * abs(np.dot(u, np.roll(v, -1)) - np.dot(v, np.roll(u, -1)))
    total += area * 2 * part.half_length
  return total


# Density of the wooden/plastic blocks (kg/m^3): a 5 cm cube weighs ~75 g.
BLOCK_DENSITY = 600.0


def shape_mass(name: str) -> float:
  return BLOCK_DENSITY * shape_volume(name)
