"""Scenario files: the native JSON scene format and VPG / GIT test cases.

Native format, one JSON file per scene::

  {"name": "walled_in",                      # optional, default: file stem
   "workspace": {"size": 0.448},
   "objects": [{"shape": "cube", "rgb": [r, g, b], "pos": [x, y, z],
                "euler": [rx, ry, rz], "target": true}, ...]}

``pos`` is the shape frame's origin (its bounding-box centre) in metres,
relative to the workspace centre, table surface at z = 0. ``euler`` (radians)
gives R = Rx(rx) Ry(ry) Rz(rz), applied to the shape's local frame
(`objects.py`). Exactly one object has ``"target": true``. Objects settle by
physics from the given pose; one whose lowest point is a few mm into the table
is lifted to rest on it when loaded, and what rests on it goes up with it.

VPG / GIT test-case text files (one object per line) are imported into the same
`Scenario`:

* VPG: ``mesh.obj r g b x y z rx ry rz`` (colour 0-1). VPG files name no
  target: **the first object in the workspace is the target** (the
  `vpg_target_index` argument picks another).
* GIT: ``<colour-name|block> mesh.obj x y z rx ry rz``; the one object with a
  colour name is the target, ``block`` objects are grey distractors.

Their positions are in the simulator's world frame: workspace x in
[-0.724, -0.276], y in [-0.224, 0.224], table at z = 0.001. Objects whose centre
lies outside that workspace are parked there and are left out of the scene.
Orientation: the mesh is pre-rotated by a fixed P (spec, push_grasp.md) and
then by Rx Ry Rz; the result is stored as native Euler angles.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import math
import os
from typing import Iterable, Sequence

import numpy as np

from mjx_grasp.push_grasp import objects

# Simulator frame of the VPG / GIT test cases.
REFERENCE_WORKSPACE_CENTER = np.array([-0.5, 0.0])
REFERENCE_WORKSPACE_SIZE = 0.448
REFERENCE_TABLE_Z = 0.001

# Fixed pre-rotation of three meshes, fitted against the reference files.
MESH_PRE_ROTATION = {
    "0.obj": np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]]),
    "1.obj": np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]]),
    "7.obj": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
}

# VPG's ten object colours (Tableau), by the names GIT's test cases use.
COLOUR_NAMES = {
    "blue": (78, 121, 167), "green": (89, 161, 79), "brown": (156, 117, 95),
    "orange": (242, 142, 43), "yellow": (237, 201, 72), "gray": (186, 176, 172),
    "grey": (186, 176, 172), "red": (255, 87, 89), "purple": (176, 122, 161),
    "cyan": (118, 183, 178), "pink": (255, 157, 167),
}
COLOUR_NAMES = {k: tuple(v / 255.0 for v in rgb) for k, rgb in COLOUR_NAMES.items()}
# GIT's `block` distractors.
BLOCK_RGB = (0.5, 0.5, 0.5)

# Deeper than this into the table is a broken file, not rounding (m).
MAX_TABLE_PENETRATION = 0.01
# Two objects may sink this far into each other (m): rounding and settled poses; deeper, MuJoCo would throw them
# apart on the first step.
MAX_OBJECT_PENETRATION = 2e-3
# An object carried up with the one it rests on may end this much deeper in it than written (m).
CARRY_TOLERANCE = 1e-4
# Footprints may poke this far past the workspace edge (m): rounding only.
EDGE_TOLERANCE = 1e-3


class ScenarioError(ValueError):
  """A scenario file or object that cannot be used; the message says the fix."""


@dataclasses.dataclass(frozen=True)
class ScenarioObject:
  """One object of a scene (native frame: workspace centre, table z = 0)."""

  shape: str
  rgb: tuple[float, float, float]
  pos: tuple[float, float, float]
  euler: tuple[float, float, float]
  target: bool = False


@dataclasses.dataclass(frozen=True)
class Scenario:
  """A scene: objects on the table of a square workspace."""

  name: str
  workspace_size: float
  objects: tuple[ScenarioObject, ...]

  @property
  def target_index(self) -> int:
    return next(i for i, o in enumerate(self.objects) if o.target)

  @property
  def shapes(self) -> tuple[str, ...]:
    return tuple(o.shape for o in self.objects)


# ----------------------------------------------------------------- rotations


def euler_to_matrix(rx: float, ry: float, rz: float) -> np.ndarray:
  """R = Rx(rx) @ Ry(ry) @ Rz(rz)."""
  cx, sx, cy, sy, cz, sz = (math.cos(rx), math.sin(rx), math.cos(ry),
                            math.sin(ry), math.cos(rz), math.sin(rz))
  rot_x = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
  rot_y = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
  rot_z = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
  return rot_x @ rot_y @ rot_z


def matrix_to_euler(rot: np.ndarray) -> tuple[float, float, float]:
  """Inverse of `euler_to_matrix` (ry in [-pi/2, pi/2])."""
  ry = math.asin(float(np.clip(rot[0, 2], -1.0, 1.0)))
  if abs(rot[0, 2]) < 1 - 1e-9:
    rx = math.atan2(-rot[1, 2], rot[2, 2])
    rz = math.atan2(-rot[0, 1], rot[0, 0])
  else:  # gimbal lock: only rx + rz (or rx - rz) is defined; put it in rx.
    rx = math.atan2(rot[2, 1], rot[1, 1])
    rz = 0.0
  return (rx, ry, rz)


def euler_to_quat(rx: float, ry: float, rz: float) -> np.ndarray:
  """MuJoCo quaternion (w, x, y, z) of R = Rx Ry Rz."""
  def mul(a, b):
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
                     w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                     w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])
  qx = np.array([math.cos(rx / 2), math.sin(rx / 2), 0, 0])
  qy = np.array([math.cos(ry / 2), 0, math.sin(ry / 2), 0])
  qz = np.array([math.cos(rz / 2), 0, 0, math.sin(rz / 2)])
  return mul(mul(qx, qy), qz)


# ------------------------------------------------------------------ geometry


def world_vertices(obj: ScenarioObject) -> np.ndarray:
  """(V, 3) vertices of the object at its pose (native frame)."""
  rot = euler_to_matrix(*obj.euler)
  return objects.shape_vertices(obj.shape) @ rot.T + np.asarray(obj.pos)


def resting_height(shape: str, euler: Sequence[float]) -> float:
  """z of the shape origin that puts its lowest point on the table."""
  rot = euler_to_matrix(*euler)
  return float(-(objects.shape_vertices(shape) @ rot.T)[:, 2].min())


def _world_parts(obj: ScenarioObject):
  rot = euler_to_matrix(*obj.euler)
  pos = np.asarray(obj.pos)
  out = []
  for part in objects.shape_parts(obj.shape):
    verts = part.vertices @ rot.T + pos
    normals = part.planes[:, :3] @ rot.T
    offsets = part.planes[:, 3] + normals @ pos
    # Probe points over the whole surface: a 5 x 5 grid on every side face and
    # rings on both caps. Faces pressed flat against a neighbour have all
    # vertices on its boundary, so vertices alone would miss that overlap.
    n = len(part.profile)
    lo, hi = verts[:n], verts[n:]
    s = np.linspace(0.0, 1.0, 5)
    u, w = np.meshgrid(s, s, indexing="ij")
    u, w = u.ravel()[None, :, None], w.ravel()[None, :, None]
    a, b = lo[:, None], np.roll(lo, -1, 0)[:, None]
    c, d = hi[:, None], np.roll(hi, -1, 0)[:, None]
    sides = ((1 - u) * ((1 - w) * a + w * c) + u * ((1 - w) * b + w * d)).reshape(-1, 3)
    caps = []
    for cap in (lo, hi):
      centre = cap.mean(0)
      for t in (0.0, 0.33, 0.67):
        caps.append(centre + t * (cap - centre))
    surface = np.concatenate([sides] + caps)
    # And inside: two parts placed almost into each other have every surface probe near the other's surface
    # (two cubes 1 mm apart: 1 mm deep), while the centre lies deep inside the other.
    centre = verts.mean(0)
    probes = np.concatenate([surface, centre + 0.5 * (surface - centre), centre[None]])
    out.append((probes, normals, offsets))
  return out


def penetration_depth(a: ScenarioObject, b: ScenarioObject) -> float:
  """How deep (m) probe points of one object lie inside the other (0 = apart).

  Approximate (probes sampled over both surfaces and inside each part): enough
  to catch objects placed into each other, not an exact convex-convex distance.
  """
  return _parts_depth(_world_parts(a), _world_parts(b))


def _parts_depth(parts_a: list, parts_b: list) -> float:
  """`penetration_depth` of two objects' `_world_parts`."""
  deepest = 0.0
  for first, second in ((parts_a, parts_b), (parts_b, parts_a)):
    for probes, _, _ in first:
      for _, normals, offsets in second:
        signed = probes @ normals.T - offsets  # <= 0 inside each plane
        depth = -signed.max(axis=1)  # distance inside the part (if > 0)
        deepest = max(deepest, float(depth.max()))
  return deepest


def overlapping_pairs(scenario: Scenario, tolerance: float = 1e-3
                      ) -> list[tuple[int, int, float]]:
  """Pairs (i, j, depth) of objects that penetrate by more than `tolerance`."""
  return _overlapping_objects(scenario.objects, tolerance)


def _overlapping_objects(objs: Sequence[ScenarioObject], tolerance: float) -> list[tuple[int, int, float]]:
  """`overlapping_pairs` of a list of objects."""
  parts = [_world_parts(o) for o in objs]  # once per object, not once per pair
  out = []
  for i in range(len(objs)):
    for j in range(i + 1, len(objs)):
      d = _parts_depth(parts[i], parts[j])
      if d > tolerance:
        out.append((i, j, d))
  return out


# ------------------------------------------------------------ laying out banks


def yawed(euler: Sequence[float], angle: float) -> tuple[float, float, float]:
  """Euler angles of the orientation ``euler`` turned by ``angle`` about world z (rounded to 1e-6 rad)."""
  return tuple(round(a, 6) for a in matrix_to_euler(euler_to_matrix(0, 0, angle) @ euler_to_matrix(*euler)))


def turned_about_z(obj: ScenarioObject, angle: float) -> ScenarioObject:
  """``obj`` turned by ``angle`` about the z axis through the workspace centre (position rounded to 10 um)."""
  c, s = math.cos(angle), math.sin(angle)
  x, y, z = obj.pos
  return dataclasses.replace(obj, pos=(round(c * x - s * y, 5), round(s * x + c * y, 5), z),
                             euler=yawed(obj.euler, angle))


def laid_out(name: str, objs: Sequence[ScenarioObject], angle: float, workspace_size: float = 0.448,
             tolerance: float = 1e-3) -> Scenario:
  """A scene drawn in a local frame about the workspace centre, turned by ``angle`` about z and validated.

  Training banks are drawn this way (a target at the origin, its neighbours placed face to face with millimetre
  gaps), so a drawn layout is held to ``tolerance`` (m) of overlap, stricter than a loaded file's
  ``MAX_OBJECT_PENETRATION``: a layout error must fail here, by name, rather than be thrown apart by the physics.
  """
  turned = tuple(turned_about_z(o, angle) for o in objs)
  return validate(Scenario(name, workspace_size, turned), name, max_overlap=tolerance,
                  overlap_limit_in=" in a drawn layout")


# ---------------------------------------------------------------- validation


def _finite_triple(value, what: str, where: str, fix: str) -> tuple[float, float, float]:
  try:
    out = tuple(float(v) for v in value)
  except (TypeError, ValueError):
    out = ()
  if len(out) != 3 or not all(math.isfinite(v) for v in out):
    raise ScenarioError(f"{where}: {what} must be 3 finite numbers, got {value!r}; {fix}")
  return out  # type: ignore[return-value]


def _check_shape(shape, where: str) -> str:
  if shape not in objects.SHAPES:
    raise ScenarioError(f"{where}: unknown shape {shape!r}; use one of "
                        f"{', '.join(objects.SHAPES)}")
  return shape


def _check_rgb(rgb, where: str) -> tuple[float, float, float]:
  rgb = _finite_triple(rgb, "rgb", where, "give [r, g, b] in [0, 1]")
  if not all(0.0 <= v <= 1.0 for v in rgb):
    raise ScenarioError(f"{where}: rgb {list(rgb)} is outside [0, 1]; colours "
                        "are 0-1 floats (divide 0-255 values by 255)")
  return rgb


def _settle_on_table(obj: ScenarioObject, where: str,
                     max_penetration: float) -> ScenarioObject:
  """Lifts an object a few mm into the table so it rests on it."""
  lowest = float(world_vertices(obj)[:, 2].min())
  if lowest < -max_penetration:
    raise ScenarioError(
        f"{where}: the {obj.shape} reaches {-lowest * 1000:.1f} mm below the table "
        f"surface; raise its z to {obj.pos[2] - lowest:.4f} to rest it on the table")
  if lowest < 0.0:
    obj = dataclasses.replace(obj, pos=(obj.pos[0], obj.pos[1], obj.pos[2] - lowest))
  return obj


def _raised(obj: ScenarioObject, dz: float) -> ScenarioObject:
  return dataclasses.replace(obj, pos=(obj.pos[0], obj.pos[1], obj.pos[2] + dz))


def _rest_on_table(objs: Sequence[ScenarioObject], wheres: Sequence[str],
                   max_penetration: float) -> list[ScenarioObject]:
  """Lifts objects a few mm into the table onto it, and carries what rests on a lifted object up with it.

  Lifting only the lowest object of a stack would press it into the one above by as much as it rose (up to
  ``max_penetration``). Each object, taken from the lowest up, is raised as little as keeps it no deeper in every
  object lifted more than itself than it was as written (bisection along z; the relative pose as written is always
  such a lift). The pass repeats until nothing rises: a tilted object can sort below one it leans on (a plank from the
  table onto a block carried up by the block under it), and that one only rises after the plank was visited.
  """
  lift = [_settle_on_table(o, w, max_penetration).pos[2] - o.pos[2] for o, w in zip(objs, wheres)]
  if max(lift, default=0.0) <= 0.0:
    return list(objs)
  order = sorted(range(len(objs)), key=lambda i: float(world_vertices(objs[i])[:, 2].min()))
  as_written = [_world_parts(o) for o in objs]  # once per object, not once per pair and pass
  for _ in range(len(objs)):  # each pass carries a lift at least one object further up a chain
    raised_any = False
    for i in order:
      for j in order:
        if lift[j] <= lift[i]:  # also j == i
          continue
        allowed = _parts_depth(as_written[i], as_written[j]) + CARRY_TOLERANCE
        other = _world_parts(_raised(objs[j], lift[j]))  # once, not once per bisection step
        depth_at = lambda dz: _parts_depth(_world_parts(_raised(objs[i], dz)), other)  # noqa: E731
        if depth_at(lift[i]) <= allowed:
          continue
        low, high = lift[i], lift[j]
        for _ in range(12):  # 10 mm / 2^12: a few micrometres
          mid = 0.5 * (low + high)
          if depth_at(mid) <= allowed:
            high = mid
          else:
            low = mid
        lift[i], raised_any = high, True
    if not raised_any:
      break
  return [_raised(o, dz) if dz else o for o, dz in zip(objs, lift)]


def _check_no_overlaps(objs: Sequence[ScenarioObject], wheres: Sequence[str],
                       tolerance: float = MAX_OBJECT_PENETRATION, allowed_in: str = "") -> None:
  """Refuses objects that pass into each other by more than ``tolerance`` (m): the physics would fling them apart
  at the first step.

  ``wheres[i]`` says where object i was read ("file: entry"); the message names the second by its entry alone, and
  ``allowed_in`` says where the limit holds (e.g. " in a drawn layout"). Run on the poses as written: lifting one
  object out of the table below can press it into one stacked on it.
  """
  overlaps = _overlapping_objects(objs, tolerance)
  if overlaps:
    i, j, depth = max(overlaps, key=lambda p: p[2])
    second = wheres[j].rsplit(": ", 1)[-1]
    raise ScenarioError(f"{wheres[i]} ({objs[i].shape}) and {second} ({objs[j].shape}) overlap "
                        f"by {depth * 1e3:.1f} mm ({len(overlaps)} overlapping pair(s) in all, at most "
                        f"{tolerance * 1e3:g} mm allowed{allowed_in}); move them apart: objects may touch, not "
                        "pass into each other")


def _check_in_workspace(obj: ScenarioObject, size: float, where: str) -> None:
  xy = world_vertices(obj)[:, :2]
  limit = size / 2 + EDGE_TOLERANCE
  if np.abs(xy).max() > limit:
    raise ScenarioError(
        f"{where}: the {obj.shape} at x, y = {obj.pos[0]:.3f}, {obj.pos[1]:.3f} "
        f"reaches {np.abs(xy).max():.3f} m from the centre, outside the "
        f"{size} m workspace (|x|, |y| <= {size / 2}); move it inwards")


def _check_one_target(objs: Sequence[ScenarioObject], path: str, fix: str) -> None:
  count = sum(o.target for o in objs)
  if count != 1:
    raise ScenarioError(f"{path}: {count} target objects; a scene needs exactly "
                        f"one target ({fix})")


def validate(scenario: Scenario, where: str = "", max_penetration: float = MAX_TABLE_PENETRATION,
             max_overlap: float = MAX_OBJECT_PENETRATION, overlap_limit_in: str = "") -> Scenario:
  """Checks a scenario and lifts objects slightly into the table onto it.

  ``max_overlap`` (m): how far two objects may pass into each other; ``overlap_limit_in`` names where a limit
  other than a loaded file's holds, in the refusal (e.g. " in a drawn layout", ``laid_out``)."""
  where = where or scenario.name
  if not scenario.workspace_size > 0:
    raise ScenarioError(f"{where}: workspace size must be > 0 m, got "
                        f"{scenario.workspace_size}")
  if not scenario.objects:
    raise ScenarioError(f"{where}: the scene has no objects; add at least one")
  written = []
  for i, obj in enumerate(scenario.objects):
    at = f"{where}: objects[{i}]"
    _check_shape(obj.shape, at)
    written.append(dataclasses.replace(
        obj, rgb=_check_rgb(obj.rgb, at),
        pos=_finite_triple(obj.pos, "pos", at, "give [x, y, z] in metres"),
        euler=_finite_triple(obj.euler, "euler", at, "give [rx, ry, rz] in radians"),
        target=bool(obj.target)))
  wheres = [f"{where}: objects[{i}]" for i in range(len(written))]
  _check_no_overlaps(written, wheres, max_overlap, overlap_limit_in)
  fixed = _rest_on_table(written, wheres, max_penetration)
  for obj, at in zip(fixed, wheres):
    _check_in_workspace(obj, scenario.workspace_size, at)
  _check_one_target(fixed, where, 'mark one object "target": true')
  return dataclasses.replace(scenario, objects=tuple(fixed))


# --------------------------------------------------------------- native JSON

_TOP_KEYS = {"name", "description", "workspace", "objects"}
_OBJECT_KEYS = {"shape", "rgb", "pos", "euler", "target"}


def _from_json(data, path: str, max_penetration: float) -> Scenario:
  if not isinstance(data, dict):
    raise ScenarioError(f"{path}: the file must hold one JSON object with "
                        '"workspace" and "objects"')
  unknown = set(data) - _TOP_KEYS
  if unknown:
    raise ScenarioError(f"{path}: unknown top-level keys {sorted(unknown)}; "
                        f"allowed: {sorted(_TOP_KEYS)}")
  workspace = data.get("workspace", {"size": REFERENCE_WORKSPACE_SIZE})
  if not isinstance(workspace, dict) or set(workspace) - {"size"}:
    raise ScenarioError(f'{path}: "workspace" must be {{"size": metres}}, got {workspace!r}')
  try:
    size = float(workspace.get("size", REFERENCE_WORKSPACE_SIZE))
  except (TypeError, ValueError):
    raise ScenarioError(f'{path}: workspace "size" must be a number of metres, '
                        f"got {workspace.get('size')!r}") from None
  items = data.get("objects")
  if not isinstance(items, list):
    raise ScenarioError(f'{path}: "objects" must be a list of objects')
  objs = []
  for i, item in enumerate(items):
    at = f"{path}: objects[{i}]"
    if not isinstance(item, dict):
      raise ScenarioError(f"{at}: must be a JSON object with keys {sorted(_OBJECT_KEYS)}")
    unknown = set(item) - _OBJECT_KEYS
    missing = {"shape", "pos"} - set(item)
    if unknown or missing:
      raise ScenarioError(f"{at}: unknown keys {sorted(unknown)} / missing keys "
                          f"{sorted(missing)}; allowed keys: {sorted(_OBJECT_KEYS)}")
    target = item.get("target", False)
    if not isinstance(target, bool):
      raise ScenarioError(f'{at}: "target" must be true or false, got {target!r}')
    objs.append(ScenarioObject(
        shape=_check_shape(item["shape"], at),
        rgb=_check_rgb(item.get("rgb", BLOCK_RGB), at),
        pos=_finite_triple(item["pos"], "pos", at, "give [x, y, z] in metres"),
        euler=_finite_triple(item.get("euler", (0, 0, 0)), "euler", at,
                             "give [rx, ry, rz] in radians"),
        target=target))
  name = data.get("name", os.path.splitext(os.path.basename(path))[0])
  return validate(Scenario(str(name), size, tuple(objs)), path, max_penetration)


def scenario_to_json(scenario: Scenario) -> dict:
  return {
      "name": scenario.name,
      "workspace": {"size": scenario.workspace_size},
      "objects": [{"shape": o.shape, "rgb": list(o.rgb), "pos": list(o.pos),
                   "euler": list(o.euler), "target": o.target}
                  for o in scenario.objects],
  }


def save_scenario(path: str, scenario: Scenario) -> None:
  """Writes a scenario as native JSON (validated first; atomic rename)."""
  scenario = validate(scenario, path)
  directory = os.path.dirname(os.path.abspath(path))
  os.makedirs(directory, exist_ok=True)
  tmp = f"{path}.tmp"
  data = scenario_to_json(scenario)
  # One object per line keeps scene files readable and diffs small.
  lines = ",\n".join(f"    {json.dumps(o)}" for o in data["objects"])
  text = (f'{{\n  "name": {json.dumps(data["name"])},\n'
          f'  "workspace": {json.dumps(data["workspace"])},\n'
          f'  "objects": [\n{lines}\n  ]\n}}\n')
  with open(tmp, "w") as f:
    f.write(text)
  os.replace(tmp, path)


# ------------------------------------------------------------ VPG / GIT text


def _parse_floats(tokens: Sequence[str], where: str, layout: str) -> list[float]:
  try:
    values = [float(t) for t in tokens]
  except ValueError:
    raise ScenarioError(f"{where}: expected numbers in {tokens}; each line must "
                        f"read '{layout}'") from None
  if not all(math.isfinite(v) for v in values):
    raise ScenarioError(f"{where}: non-finite number in {tokens}; each line must "
                        f"read '{layout}'")
  return values


def _reference_object(mesh: str, rgb, xyz, euler, target: bool, where: str
                      ) -> ScenarioObject | None:
  """Converts one object from the VPG/GIT simulator frame; None if parked."""
  mesh_name = os.path.basename(mesh)
  if mesh_name not in objects.MESH_TO_SHAPE:
    raise ScenarioError(f"{where}: unknown mesh {mesh!r}; the block set has "
                        f"{', '.join(objects.MESH_TO_SHAPE)}")
  x, y, z = xyz
  local = np.array([x, y]) - REFERENCE_WORKSPACE_CENTER
  if np.abs(local).max() > REFERENCE_WORKSPACE_SIZE / 2:
    return None  # parked outside the workspace by the reference's convention
  rot = euler_to_matrix(*euler) @ MESH_PRE_ROTATION.get(mesh_name, np.eye(3))
  return ScenarioObject(shape=objects.MESH_TO_SHAPE[mesh_name], rgb=tuple(rgb),
                        pos=(float(local[0]), float(local[1]), z - REFERENCE_TABLE_Z),
                        euler=matrix_to_euler(rot), target=target)


def _data_lines(path: str) -> list[tuple[int, list[str]]]:
  with open(path) as f:
    lines = f.read().splitlines()
  out = []
  for number, line in enumerate(lines, start=1):
    line = line.split("#", 1)[0].strip()
    if line:
      out.append((number, line.split()))
  return out


def _from_text(path: str, vpg_target_index: int, max_penetration: float) -> Scenario:
  lines = _data_lines(path)
  if not lines:
    raise ScenarioError(f"{path}: no objects; a VPG line reads 'mesh.obj r g b x y z "
                        "rx ry rz', a GIT line '<colour|block> mesh.obj x y z rx ry rz'")
  is_vpg = lines[0][1][0].endswith(".obj")
  layout = ("mesh.obj r g b x y z rx ry rz" if is_vpg
            else "<colour-name|block> mesh.obj x y z rx ry rz")
  fmt = "VPG" if is_vpg else "GIT"
  objs, wheres = [], []
  for number, tokens in lines:
    where = f"{path}: line {number}"
    expected = 10 if is_vpg else 8
    if len(tokens) != expected:
      raise ScenarioError(f"{where}: {len(tokens)} fields, a {fmt} line has "
                          f"{expected}: '{layout}'")
    if is_vpg:
      if not tokens[0].endswith(".obj"):
        raise ScenarioError(f"{where}: expected a mesh file (*.obj) first; "
                            f"{fmt} lines read '{layout}'")
      values = _parse_floats(tokens[1:], where, layout)
      rgb = _check_rgb(values[:3], where)
      obj = _reference_object(tokens[0], rgb, values[3:6], values[6:9], False, where)
    else:
      label = tokens[0].lower()
      if label != "block" and label not in COLOUR_NAMES:
        raise ScenarioError(f"{where}: unknown colour {tokens[0]!r}; use 'block' "
                            f"or one of {', '.join(sorted(COLOUR_NAMES))}")
      values = _parse_floats(tokens[2:], where, layout)
      rgb = BLOCK_RGB if label == "block" else COLOUR_NAMES[label]
      obj = _reference_object(tokens[1], rgb, values[0:3], values[3:6],
                              label != "block", where)
      if obj is None and label != "block":
        raise ScenarioError(f"{where}: the target ({tokens[0]}) lies outside the "
                            "workspace x in [-0.724, -0.276], y in [-0.224, 0.224]; "
                            "move it inside")
    if obj is not None:
      objs.append(obj)
      wheres.append(where)
  if not objs:
    raise ScenarioError(f"{path}: every object lies outside the workspace "
                        "x in [-0.724, -0.276], y in [-0.224, 0.224]")
  _check_no_overlaps(objs, wheres)
  objs = _rest_on_table(objs, wheres, max_penetration)
  if is_vpg:
    if not 0 <= vpg_target_index < len(objs):
      raise ScenarioError(f"{path}: vpg_target_index {vpg_target_index} but the "
                          f"file has {len(objs)} objects in the workspace")
    objs[vpg_target_index] = dataclasses.replace(objs[vpg_target_index], target=True)
  else:
    _check_one_target(objs, path, "give one object a colour name, the rest 'block'")
  name = os.path.splitext(os.path.basename(path))[0]
  # Footprints crossing the edge stay: the reference simulator allowed them.
  return Scenario(name, REFERENCE_WORKSPACE_SIZE, tuple(objs))


# ------------------------------------------------------------------- loading


def load_scenario(path: str, vpg_target_index: int = 0,
                  max_penetration: float = MAX_TABLE_PENETRATION) -> Scenario:
  """Loads a native .json scene or a VPG / GIT .txt test case."""
  if not os.path.isfile(path):
    raise FileNotFoundError(f"scenario file {path} does not exist")
  if path.endswith(".json"):
    with open(path) as f:
      try:
        data = json.load(f)
      except json.JSONDecodeError as e:
        raise ScenarioError(f"{path}: line {e.lineno}: invalid JSON ({e.msg}); "
                            "fix the syntax there") from None
    return _from_json(data, path, max_penetration)
  if path.endswith(".txt"):
    return _from_text(path, vpg_target_index, max_penetration)
  raise ScenarioError(f"{path}: unknown scenario file type; use .json (native) "
                      "or .txt (VPG / GIT test case)")


def load_scenarios(directory: str, vpg_target_index: int = 0) -> list[Scenario]:
  """Loads every *.json and *.txt scenario in a directory, sorted by file name."""
  if not os.path.isdir(directory):
    raise FileNotFoundError(f"scenario directory {directory} does not exist")
  names = sorted(n for n in os.listdir(directory) if n.endswith((".json", ".txt")))
  if not names:
    raise FileNotFoundError(f"no *.json or *.txt scenario files in {directory}")
  return [load_scenario(os.path.join(directory, n), vpg_target_index) for n in names]


# ------------------------------------------------------------ model slots


def pool_for_scenarios(scenarios: Iterable[Scenario]) -> tuple[str, ...]:
  """Smallest object pool (shape per slot) that can hold each of the scenes."""
  need = collections.Counter()
  for scenario in scenarios:
    for shape, count in collections.Counter(scenario.shapes).items():
      need[shape] = max(need[shape], count)
  return tuple(s for s in objects.SHAPES for _ in range(need[s]))


def default_parking(pool_shapes: Sequence[str]) -> np.ndarray:
  """Parked slot positions: a row on the floor well beyond the +x edge."""
  pos = np.zeros((len(pool_shapes), 3))
  for i, shape in enumerate(pool_shapes):
    pos[i] = (2.0 + 0.2 * i, 0.0, objects.shape_extents(shape)[2] / 2)
  return pos


def scenario_to_slots(scenario: Scenario, pool_shapes: Sequence[str],
                      parked_pos: np.ndarray | None = None):
  """Assigns the scene's objects to slots of a model's object pool.

  Objects take the first free slot of their shape, in file order.

  Args:
    scenario: the scene.
    pool_shapes: shape name per slot of the model.
    parked_pos: (N, 3) positions for unused slots (default `default_parking`).

  Returns:
    (slot_pos (N, 3), slot_quat (N, 4) wxyz, slot_rgb (N, 3), active (N,) bool,
    target_slot int), numpy arrays in the native world frame.
  """
  pool_shapes = tuple(pool_shapes)
  n = len(pool_shapes)
  pos = (default_parking(pool_shapes) if parked_pos is None
         else np.array(parked_pos, dtype=float))
  if pos.shape != (n, 3):
    raise ValueError(f"parked_pos has shape {pos.shape}; the pool has {n} slots, "
                     f"pass ({n}, 3)")
  have = collections.Counter(pool_shapes)
  need = collections.Counter(scenario.shapes)
  short = {s: c for s, c in need.items() if c > have[s]}
  if short:
    detail = ", ".join(f"{c} {s!r} (pool has {have[s]})" for s, c in short.items())
    raise ValueError(f"scenario {scenario.name!r} needs {detail} slots; give the "
                     "world a scene.object_pool that holds them (pool_for_scenarios"
                     "([...]) over the scenes you load), or leave the scene out")
  quat = np.tile([1.0, 0, 0, 0], (n, 1))
  rgb = np.tile(BLOCK_RGB, (n, 1))
  active = np.zeros(n, bool)
  target_slot = -1
  free = {s: [i for i, p in enumerate(pool_shapes) if p == s] for s in have}
  for obj in scenario.objects:
    slot = free[obj.shape].pop(0)
    pos[slot] = obj.pos
    quat[slot] = euler_to_quat(*obj.euler)
    rgb[slot] = obj.rgb
    active[slot] = True
    if obj.target:
      target_slot = slot
  return (pos.astype(np.float32), quat.astype(np.float32), rgb.astype(np.float32),
          active, target_slot)


# ------------------------------------------------------------ training banks


@dataclasses.dataclass(frozen=True)
class ScenarioBank:
  """Scenes stacked as slot arrays, for resets drawn from them (`scene.sample_scenario_poses`).

  Attributes:
    names: scenario names, one per scene (M).
    pos, quat, active, target_slot: `scenario_to_slots` of each scene, stacked: (M, N, 3), (M, N, 4), (M, N),
      (M,).
    centre: (M, 2) x, y of the middle of each scene's footprint (its bounding box over every vertex).
    reach: (M,) largest distance (m) of a vertex of the scene from its ``centre``: the scene turned by any
      angle about its centre stays inside a circle of this radius.
  """

  names: tuple[str, ...]
  pos: np.ndarray
  quat: np.ndarray
  active: np.ndarray
  target_slot: np.ndarray
  centre: np.ndarray
  reach: np.ndarray


def scenario_bank(scenarios: Sequence[Scenario], pool_shapes: Sequence[str], workspace_size: float) -> ScenarioBank:
  """Stacks scenes for a model whose slots hold ``pool_shapes``; the message of a failure names the fix.

  Raises:
    ScenarioError: a scene is laid out for another workspace or is too wide to turn inside it (its reach is over
      half the side).
    ValueError: a scene needs more slots of a shape than the pool has (`scenario_to_slots`).
  """
  if not scenarios:
    raise ScenarioError("the scenario bank is empty; give at least one scene")
  slots, centres, reaches = [], [], []
  for s in scenarios:
    if abs(s.workspace_size - workspace_size) > 1e-9:
      raise ScenarioError(f"scenario {s.name!r} is for a {s.workspace_size} m workspace but the world's is "
                          f"{workspace_size} m; use scenes of the world's workspace")
    xy = np.concatenate([world_vertices(o)[:, :2] for o in s.objects])
    centre = (xy.min(0) + xy.max(0)) / 2
    reach = float(np.linalg.norm(xy - centre, axis=1).max())
    if reach > workspace_size / 2 + EDGE_TOLERANCE:
      raise ScenarioError(f"scenario {s.name!r} reaches {reach:.3f} m from its centre: turned, it would not fit "
                          f"the {workspace_size} m workspace (at most {workspace_size / 2} m); use a more compact "
                          "scene for training")
    slots.append(scenario_to_slots(s, pool_shapes))
    centres.append(centre)
    reaches.append(reach)
  pos, quat, _, active, target = (np.stack([np.asarray(x) for x in col]) for col in zip(*slots))
  return ScenarioBank(names=tuple(s.name for s in scenarios), pos=pos, quat=quat, active=active,
                      target_slot=target.astype(np.int32), centre=np.asarray(centres, np.float32),
                      reach=np.asarray(reaches, np.float32))
