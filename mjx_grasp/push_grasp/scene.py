"""The push-grasp scene: table, UR5 + gripper, and a fixed pool of object slots.

`build_model(cfg)` writes one MJCF model holding every slot of
``cfg.object_pool`` as a free body. A scene uses a subset of the slots; the
others are *parked*: resting upright on the table in a row beyond the
workspace's +x edge, spaced so they never touch each other or the arm. Parked
objects are still simulated (MJX has no sleeping), but they sit still.

Contacts (bitmasks, see `robot.py`): objects collide with the table, each other
and the finger pads; the pads also touch the table; nothing else collides
(arm links, palm and finger links are visual). That keeps MJX's all-pairs
collision cost low.

Pure helpers below edit `mjx.Data` for one scene and vmap over batches.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from mjx_grasp.push_grasp import ik, objects, robot

_PARK_X_MARGIN = 0.3  # parked row: this far beyond the workspace's +x edge (m)
_PARK_SPACING = 0.16  # > the largest shape diagonal in the x-y plane (m)


@dataclasses.dataclass(frozen=True)
class SceneConfig:
  """Static settings of the push-grasp world.

  Attributes:
    workspace_size: side S of the square workspace centred on the origin (m).
    object_pool: shape names, one free body (slot) each; repeat a name for
      several copies. Default: one slot per shape of the VPG/GIT block set.
    base_pos: world position of the UR5 base, on the workspace's -x side.
    timestep: physics step (s).
    solver: MuJoCo's constraint solver, "Newton" or "CG". Newton factors an
      nv x nv Hessian every iteration; CG needs no factorisation (more
      iterations for the same accuracy). Which is faster where is measured by
      ``python -m experiments.bench --suite physics``.
    iterations, ls_iterations: solver iterations / line-search steps.
    cone: friction cone, "pyramidal" (default) or "elliptic". Both hold
      every scripted grasp of the block set with these stiff contacts (the
      oracle: 20/20 per shape at seed 0, 60/60 at seed 1, tool error
      <= 1.7 mm; platform.md's sinking pads were pyramidal cones with pad
      friction 1.5-2), and a 3-seed `cpu` sweep learned at least as well
      with pyramidal ones; they make the trainer 1.16x faster on an H200
      (a physics step 1.42x) and cost nothing on the CPU (1.04x).
      docs/results/pyramidal_2026-12-24/ and h200_2026-12-24c/.
    impratio: frictional-to-normal constraint impedance ratio.
    object_friction, table_friction: sliding friction coefficients.
    solref, solimp: contact softness of objects and table (stiff set).
    drop_half_extent: `sample_drop_poses` places objects with |x|, |y| below
      this (m): the central part of the workspace.
    drop_clearance: lowest dropped object's bottom height (m); the others are
      stacked above it in random order with ``drop_gap`` between them.
    drop_stack: "all" (default): every object above every earlier one, one
      tower (7 objects start up to ~0.45 m up and are still collapsing after
      0.6 s); "overlapping": an object is stacked only above the earlier
      ones whose footprint circle its own overlaps, so one that overlaps
      none drops from ``drop_clearance`` (docs/results/drop_stack_2026-12-24).
    robot: actuation / gripper settings.
    max_object_angular_speed, max_object_speed: after every physics step of
      `settle` and the primitives, each object's angular speed (rad/s) and
      linear speed (m/s) are clipped to these (None: off), as game engines cap
      body velocities. Pushes and grasps should move objects far slower
      (estimated < 1 m/s, < ~20 rad/s; not measured). The cap stops a known
      MJX failure: a violent contact (stacked drops landing on each other, a
      pad pressing an object into the table) leaves an object spinning at
      10^2-10^3 rad/s; at a 2 ms step the explicit gyroscopic term then grows
      exponentially until the state goes NaN.
    max_finger_speed: after the same steps, each finger slide joint's speed
      is clipped to this (m/s; None: off). Force-limited at ``finger_force``,
      the fingers otherwise hit their joint limits at 1.6-4 m/s (measured;
      `robot.RobotConfig`'s ``finger_kv`` does not slow them) and, on an
      empty grasp, bounce between them with growing amplitude until the state
      goes NaN. At 1 m/s the 0.05 m stroke takes ~0.06 s (estimated) of the
      0.1 s close segment.
    max_contacts: keep at most this many contacts per physics step, the
      deepest (MJX's ``max_contact_points``; None: every candidate's). MJX
      emits a fixed number per candidate geom pair, touching or not (4 per
      pair here: 176 in the benchmarks' 7-slot scene, of which 10-27 touched
      once settled and up to 40 in pushes and grasps, measured; 416 in the
      block set's), and the solver works on all of them, so the cap shrinks
      its matrices. Contacts that do not touch carry no force (margin
      0), so the physics is unchanged while fewer than ``max_contacts`` touch;
      `contacts_saturated` says when that fails.
    max_geom_pairs: run the narrow phase on at most this many candidate pairs
      per collision function, those whose bounding spheres are nearest (MJX's
      ``max_geom_pairs``, its only broad phase; None: all). Exact while no more
      pairs have overlapping bounding spheres; a cap that is too low lets
      objects pass through each other, unseen by `contacts_saturated`.
  """

  workspace_size: float = 0.448
  object_pool: tuple[str, ...] = objects.SHAPES
  base_pos: tuple[float, float, float] = (-0.52, 0.0, 0.0)
  timestep: float = 0.002
  iterations: int = 5
  ls_iterations: int = 6
  solver: str = "Newton"
  cone: str = "pyramidal"
  impratio: float = 1.0
  object_friction: float = 1.0
  table_friction: float = 1.0
  solref: str = "0.01 1"
  solimp: str = "0.95 0.99 0.001"
  drop_half_extent: float = 0.1
  drop_clearance: float = 0.01
  drop_gap: float = 0.01
  drop_stack: str = "all"
  robot: robot.RobotConfig = robot.RobotConfig()
  max_object_angular_speed: float | None = 50.0
  max_object_speed: float | None = 5.0
  max_finger_speed: float | None = 1.0
  max_contacts: int | None = None
  max_geom_pairs: int | None = None

  def __post_init__(self):
    if not self.workspace_size > 0:
      raise ValueError(f"SceneConfig.workspace_size must be > 0 m, got "
                       f"{self.workspace_size}")
    if isinstance(self.object_pool, str) or not self.object_pool:
      raise ValueError(
          "SceneConfig.object_pool must be a non-empty tuple of shape names, "
          f"e.g. {objects.SHAPES}; got {self.object_pool!r}")
    for name in self.object_pool:
      objects.shape_parts(name)  # raises ValueError naming the valid shapes
    if self.solver not in ("Newton", "CG"):
      raise ValueError(f"SceneConfig.solver must be 'Newton' or 'CG', got {self.solver!r}")
    if self.iterations < 1 or self.ls_iterations < 1:
      raise ValueError(f"SceneConfig.iterations and ls_iterations must be >= 1, got "
                       f"{self.iterations} and {self.ls_iterations}")
    if self.cone not in ("elliptic", "pyramidal"):
      raise ValueError(f"SceneConfig.cone must be 'elliptic' or 'pyramidal', "
                       f"got {self.cone!r}")
    if self.base_pos[0] > -self.workspace_size / 2:
      raise ValueError(
          f"SceneConfig.base_pos {self.base_pos} must lie on the workspace's -x "
          f"side (x < {-self.workspace_size / 2})")
    if not 0 < self.drop_half_extent <= self.workspace_size / 2:
      raise ValueError("SceneConfig.drop_half_extent must be in (0, S/2]")
    if self.drop_stack not in ("overlapping", "all"):
      raise ValueError(f"SceneConfig.drop_stack must be 'overlapping' or 'all', got {self.drop_stack!r}")
    for name in ("max_object_angular_speed", "max_object_speed",
                 "max_finger_speed"):
      cap = getattr(self, name)
      number = isinstance(cap, (int, float)) and not isinstance(cap, bool)
      if cap is not None and not (number and cap > 0):
        raise ValueError(f"SceneConfig.{name} must be a number > 0 or None "
                         f"(no cap), got {cap!r}")
    for name in ("max_contacts", "max_geom_pairs"):
      cap = getattr(self, name)
      whole = isinstance(cap, int) and not isinstance(cap, bool)
      if cap is not None and not (whole and cap >= 1):
        raise ValueError(f"SceneConfig.{name} must be an integer >= 1 or None "
                         f"(no cap), got {cap!r}")


@dataclasses.dataclass(frozen=True)
class SceneLayout:
  """Static addresses into the model (hashable: usable as a static argument).

  Attributes:
    arm_qpos_adr, arm_dof_adr: (6,) qpos / qvel addresses of the UR5 joints.
    finger_qpos_adr, finger_dof_adr: (2,) same for the finger slides.
    arm_actuators, finger_actuators: actuator (ctrl) indices.
    slot_shapes: shape name per slot.
    slot_qpos_adr, slot_dof_adr: first qpos (7 wide) / qvel (6 wide) address
      of each slot's free joint.
    slot_body_ids: body id per slot.
    slot_geom_ids: geom ids per slot (one per convex part).
    slot_rest_z: origin height of each shape resting upright on the table.
    park_pos, park_quat: parked pose per slot.
    pad_geom_ids: (left, right) finger pad geoms.
    table_geom_id: the table plane.
    tool_site_id: the site between the pads (tool frame).
    base_pos: UR5 base position (world).
    tool_length: flange -> tool distance (m).
    max_half_opening: finger stroke per side (m).
    pad_half_height: half the pads' extent along the approach axis (m).
    home_qpos: arm joint angles at home (out of the camera's view).
    workspace_size: S (m).
    max_object_angular_speed, max_object_speed, max_finger_speed: velocity
      caps (SceneConfig).
  """

  arm_qpos_adr: tuple[int, ...]
  arm_dof_adr: tuple[int, ...]
  finger_qpos_adr: tuple[int, ...]
  finger_dof_adr: tuple[int, ...]
  arm_actuators: tuple[int, ...]
  finger_actuators: tuple[int, ...]
  slot_shapes: tuple[str, ...]
  slot_qpos_adr: tuple[int, ...]
  slot_dof_adr: tuple[int, ...]
  slot_body_ids: tuple[int, ...]
  slot_geom_ids: tuple[tuple[int, ...], ...]
  slot_rest_z: tuple[float, ...]
  park_pos: tuple[tuple[float, float, float], ...]
  park_quat: tuple[tuple[float, float, float, float], ...]
  pad_geom_ids: tuple[int, int]
  table_geom_id: int
  tool_site_id: int
  base_pos: tuple[float, float, float]
  tool_length: float
  max_half_opening: float
  pad_half_height: float
  home_qpos: tuple[float, ...]
  workspace_size: float
  max_object_angular_speed: float | None
  max_object_speed: float | None
  max_finger_speed: float | None

  @property
  def num_slots(self) -> int:
    return len(self.slot_shapes)

  def slot_pos_index(self) -> np.ndarray:
    """(N, 3) qpos indices of the slots' positions."""
    return np.asarray(self.slot_qpos_adr)[:, None] + np.arange(3)

  def slot_quat_index(self) -> np.ndarray:
    """(N, 4) qpos indices of the slots' quaternions."""
    return np.asarray(self.slot_qpos_adr)[:, None] + 3 + np.arange(4)

  def slot_dof_index(self) -> np.ndarray:
    """(N, 6) qvel indices of the slots' free joints."""
    return np.asarray(self.slot_dof_adr)[:, None] + np.arange(6)


def _part_volume(part: objects.ConvexPart) -> float:
  u, v = part.profile[:, 0], part.profile[:, 1]
  area = 0.5 * abs(np.dot(u, np.roll(v, -1)) - np.dot(v, np.roll(u, -1)))
  return area * 2 * part.half_length


def _fmt(v) -> str:
  return " ".join(f"{float(x):.8g}" for x in np.ravel(v))


def _park_poses(cfg: SceneConfig):
  n = len(cfg.object_pool)
  x = cfg.workspace_size / 2 + _PARK_X_MARGIN
  ys = (np.arange(n) - (n - 1) / 2) * _PARK_SPACING
  pos = [(x, float(y), float(objects.shape_extents(s)[2] / 2))
         for y, s in zip(ys, cfg.object_pool)]
  quat = [(1.0, 0.0, 0.0, 0.0)] * n
  return tuple(pos), tuple(quat)


# Tool pose at home: above the robot base, well outside the workspace.
_HOME_TOOL_OFFSET = (0.12, 0.0, 0.45)
# A UR5 "elbow up, wrist down" posture reaching over the workspace (+x); the
# home IK solution, and every primitive's IK, stay on its branch.
REFERENCE_QPOS = (0.2, -1.8, -1.9, -1.0, 1.5708, 0.0)


def _contact_caps_xml(cfg: SceneConfig) -> str:
  """MJX's contact caps as the custom numerics it reads (native MuJoCo ignores them)."""
  caps = {"max_contact_points": cfg.max_contacts, "max_geom_pairs": cfg.max_geom_pairs}
  numerics = "".join(f'\n    <numeric name="{k}" data="{v}"/>' for k, v in caps.items() if v is not None)
  return f"\n  <custom>{numerics}\n  </custom>" if numerics else ""


def _model_xml(cfg: SceneConfig, park_pos, park_quat) -> str:
  assets, bodies = [], []
  meshes_done = set()
  obj_class = (f'contype="{robot.OBJECT_BIT}" '
               f'conaffinity="{robot.TABLE_BIT | robot.OBJECT_BIT | robot.PAD_BIT}" '
               f'condim="3" friction="{cfg.object_friction} 0.005 0.0001" '
               f'solref="{cfg.solref}" solimp="{cfg.solimp}"')
  for i, shape in enumerate(cfg.object_pool):
    parts = objects.shape_parts(shape)
    mass = objects.shape_mass(shape)
    total = sum(_part_volume(p) for p in parts)
    geoms = []
    for j, part in enumerate(parts):
      part_mass = mass * _part_volume(part) / total
      if part.is_box:
        geoms.append(
            f'<geom name="slot{i}_part{j}" type="box" '
            f'size="{_fmt(part.box_half_size)}" pos="{_fmt(part.box_center)}" '
            f'mass="{part_mass:.8g}" material="object_mat" {obj_class}/>')
      else:
        mesh = f"{shape}_part{j}"
        if mesh not in meshes_done:
          meshes_done.add(mesh)
          assets.append(f'<mesh name="{mesh}" vertex="{_fmt(part.vertices)}"/>')
        geoms.append(
            f'<geom name="slot{i}_part{j}" type="mesh" mesh="{mesh}" '
            f'mass="{part_mass:.8g}" material="object_mat" {obj_class}/>')
    bodies.append(
        f'<body name="slot{i}" pos="{_fmt(park_pos[i])}" '
        f'quat="{_fmt(park_quat[i])}">\n  <freejoint name="slot{i}_joint"/>\n  '
        + "\n  ".join(geoms) + "\n</body>")
  rc = cfg.robot
  return f"""<mujoco model="ur5_push_grasp">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="{cfg.timestep}" integrator="implicitfast" cone="{cfg.cone}"
          impratio="{cfg.impratio}" solver="{cfg.solver}" iterations="{cfg.iterations}"
          ls_iterations="{cfg.ls_iterations}"/>
  <default>{robot.robot_default_xml(rc)}
  </default>{_contact_caps_xml(cfg)}
  <asset>
    <material name="table_mat" rgba="0.45 0.45 0.45 1"/>
    <material name="object_mat" rgba="0.8 0.3 0.2 1"/>
    {"".join(assets)}
  </asset>
  <worldbody>
    <light pos="0 0 2" dir="0 0 -1" directional="true"/>
    <geom name="table" type="plane" size="2 2 0.05" material="table_mat"
          contype="{robot.TABLE_BIT}" conaffinity="0" condim="3"
          friction="{cfg.table_friction} 0.005 0.0001" solref="{cfg.solref}"
          solimp="{cfg.solimp}"/>
    {robot.robot_body_xml(cfg.base_pos, rc)}
    {chr(10).join(bodies)}
  </worldbody>
  <actuator>
    {robot.robot_actuator_xml(rc)}
  </actuator>
</mujoco>"""


def build_model(cfg: SceneConfig = SceneConfig()
                ) -> tuple[mujoco.MjModel, SceneLayout]:
  """Compiles the scene; every slot starts parked and the arm at home.

  Returns:
    (model, layout). ``model.qpos0`` has every slot parked but the arm at
    its DH zero; start from `initial_data` (MJX) or `home_qpos_numpy`.
  """
  park_pos, park_quat = _park_poses(cfg)
  model = mujoco.MjModel.from_xml_string(_model_xml(cfg, park_pos, park_quat))
  jnt = lambda name: model.joint(name)
  arm_q = tuple(int(jnt(j).qposadr[0]) for j in robot.ARM_JOINTS)
  arm_v = tuple(int(jnt(j).dofadr[0]) for j in robot.ARM_JOINTS)
  fin_q = tuple(int(jnt(j).qposadr[0]) for j in robot.FINGER_JOINTS)
  fin_v = tuple(int(jnt(j).dofadr[0]) for j in robot.FINGER_JOINTS)
  n = len(cfg.object_pool)
  g = cfg.robot.gripper
  home_world = ik.top_down_pose(
      np.asarray(cfg.base_pos) + np.asarray(_HOME_TOOL_OFFSET), 0.0)
  home, ok = ik.inverse_kinematics(
      ik.world_to_base(home_world, cfg.base_pos), jnp.asarray(REFERENCE_QPOS),
      g.tool_length)
  if not bool(ok):
    raise ValueError(f"home pose unreachable from base {cfg.base_pos}")
  home = tuple(float(x) for x in np.asarray(home))
  layout = SceneLayout(
      arm_qpos_adr=arm_q, arm_dof_adr=arm_v,
      finger_qpos_adr=fin_q, finger_dof_adr=fin_v,
      arm_actuators=tuple(
          int(model.actuator(f"{j}_servo").id) for j in robot.ARM_JOINTS),
      finger_actuators=tuple(
          int(model.actuator(f"{j}_servo").id) for j in robot.FINGER_JOINTS),
      slot_shapes=tuple(cfg.object_pool),
      slot_qpos_adr=tuple(int(jnt(f"slot{i}_joint").qposadr[0]) for i in range(n)),
      slot_dof_adr=tuple(int(jnt(f"slot{i}_joint").dofadr[0]) for i in range(n)),
      slot_body_ids=tuple(int(model.body(f"slot{i}").id) for i in range(n)),
      slot_geom_ids=tuple(
          tuple(int(model.geom(f"slot{i}_part{j}").id)
                for j in range(len(objects.shape_parts(s))))
          for i, s in enumerate(cfg.object_pool)),
      slot_rest_z=tuple(float(objects.shape_extents(s)[2] / 2)
                        for s in cfg.object_pool),
      park_pos=park_pos, park_quat=park_quat,
      pad_geom_ids=tuple(int(model.geom(f"{j}_pad").id)
                         for j in robot.FINGER_JOINTS),
      table_geom_id=int(model.geom("table").id),
      tool_site_id=int(model.site("tool").id),
      base_pos=tuple(float(x) for x in cfg.base_pos),
      tool_length=g.tool_length,
      max_half_opening=g.max_half_opening,
      pad_half_height=g.pad_half_height,
      home_qpos=home,
      workspace_size=cfg.workspace_size,
      max_object_angular_speed=cfg.max_object_angular_speed,
      max_object_speed=cfg.max_object_speed,
      max_finger_speed=cfg.max_finger_speed,
  )
  # model.qpos0 stays all-zero for the robot: MuJoCo measures hinge angles
  # relative to qpos0, so editing it would silently change the kinematics.
  # `initial_data` / `home_arm` put the arm at home instead.
  return model, layout


def home_qpos_numpy(model: mujoco.MjModel, layout: SceneLayout) -> np.ndarray:
  """(nq,) qpos with the arm at home, gripper open, slots parked (for MjData)."""
  qpos = np.array(model.qpos0)
  qpos[np.asarray(layout.arm_qpos_adr)] = layout.home_qpos
  qpos[np.asarray(layout.finger_qpos_adr)] = layout.max_half_opening
  return qpos


def initial_data(model: mujoco.MjModel, layout: SceneLayout) -> mjx.Data:
  """`mjx.Data` at home with all slots parked and actuators holding still."""
  data = mjx.make_data(model)
  data = data.replace(qpos=jnp.asarray(model.qpos0, data.qpos.dtype))
  return home_arm(layout, data)


def home_arm(layout: SceneLayout, data: mjx.Data) -> mjx.Data:
  """Arm at home (out of the camera's view), gripper open, robot at rest.

  The arm moves in free space above the table, so placing it directly saves
  simulating the return trip. Objects are untouched.
  """
  arm_q, fin_q = np.asarray(layout.arm_qpos_adr), np.asarray(layout.finger_qpos_adr)
  home = jnp.asarray(layout.home_qpos, data.qpos.dtype)
  qpos = data.qpos.at[arm_q].set(home).at[fin_q].set(layout.max_half_opening)
  dofs = np.asarray(layout.arm_dof_adr + layout.finger_dof_adr)
  qvel = data.qvel.at[dofs].set(0.0)
  ctrl = data.ctrl.at[np.asarray(layout.arm_actuators)].set(home)
  ctrl = ctrl.at[np.asarray(layout.finger_actuators)].set(layout.max_half_opening)
  return data.replace(qpos=qpos, qvel=qvel, ctrl=ctrl)


def _normalise(quat):
  return quat / jnp.linalg.norm(quat, axis=-1, keepdims=True)


def set_object_poses(layout: SceneLayout, data: mjx.Data, slot_pos: jax.Array,
                     slot_quat: jax.Array, active: jax.Array) -> mjx.Data:
  """Places active slots at the given poses and parks the others.

  Args:
    layout: scene layout.
    data: one scene's data.
    slot_pos: (N, 3) positions (world, shape-frame origin).
    slot_quat: (N, 4) orientations (w, x, y, z); normalised here.
    active: (N,) bool.

  Returns:
    Data with those poses and zero object velocities.
  """
  n = layout.num_slots
  slot_pos, slot_quat = jnp.asarray(slot_pos), jnp.asarray(slot_quat)
  active = jnp.asarray(active, bool)
  if slot_pos.shape != (n, 3) or slot_quat.shape != (n, 4) or active.shape != (n,):
    raise ValueError(
        f"set_object_poses expects slot_pos (N, 3), slot_quat (N, 4) and active "
        f"(N,) with N = {n} slots; got {slot_pos.shape}, {slot_quat.shape}, "
        f"{active.shape}")
  park_pos = jnp.asarray(layout.park_pos, data.qpos.dtype)
  park_quat = jnp.asarray(layout.park_quat, data.qpos.dtype)
  pos = jnp.where(active[:, None], slot_pos, park_pos)
  quat = jnp.where(active[:, None], _normalise(slot_quat), park_quat)
  qpos = data.qpos.at[layout.slot_pos_index()].set(pos.astype(data.qpos.dtype))
  qpos = qpos.at[layout.slot_quat_index()].set(quat.astype(data.qpos.dtype))
  qvel = data.qvel.at[layout.slot_dof_index()].set(0.0)
  return data.replace(qpos=qpos, qvel=qvel)


def park_object(layout: SceneLayout, data: mjx.Data, slot: jax.Array
                ) -> mjx.Data:
  """Parks one slot (traced index allowed); ``slot < 0`` leaves data as is."""
  slot = jnp.asarray(slot, jnp.int32)
  do = slot >= 0
  s = jnp.clip(slot, 0, layout.num_slots - 1)
  pos_idx = jnp.asarray(layout.slot_pos_index())[s]
  quat_idx = jnp.asarray(layout.slot_quat_index())[s]
  dof_idx = jnp.asarray(layout.slot_dof_index())[s]
  park_pos = jnp.asarray(layout.park_pos, data.qpos.dtype)[s]
  park_quat = jnp.asarray(layout.park_quat, data.qpos.dtype)[s]
  qpos = data.qpos.at[pos_idx].set(jnp.where(do, park_pos, data.qpos[pos_idx]))
  qpos = qpos.at[quat_idx].set(jnp.where(do, park_quat, data.qpos[quat_idx]))
  qvel = data.qvel.at[dof_idx].set(jnp.where(do, 0.0, data.qvel[dof_idx]))
  return data.replace(qpos=qpos, qvel=qvel)


def object_poses(layout: SceneLayout, data: mjx.Data
                 ) -> tuple[jax.Array, jax.Array]:
  """(pos (N, 3), quat (N, 4)) of every slot, read from qpos."""
  return (data.qpos[layout.slot_pos_index()],
          data.qpos[layout.slot_quat_index()])


def object_active(layout: SceneLayout, data: mjx.Data,
                  tolerance: float = 0.05) -> jax.Array:
  """(N,) bool: slots whose origin lies over the workspace (not parked)."""
  pos, _ = object_poses(layout, data)
  half = layout.workspace_size / 2 + tolerance
  return jnp.all(jnp.abs(pos[:, :2]) <= half, axis=1)


def limit_velocities(layout: SceneLayout | None, data: mjx.Data
                     ) -> mjx.Data:
  """Clips each slot's linear / angular speed and each finger slide's speed
  to the layout's caps (None: that cap is off).

  Applied after a step, so the step's position update used the speed before
  clipping: a finger gains < 0.2 m/s per 2 ms step, so the overshoot of one
  step is < 0.3 mm.
  """
  if layout is None:
    return data
  qvel = data.qvel
  if not (layout.max_object_angular_speed is None
          and layout.max_object_speed is None):
    idx = layout.slot_dof_index()  # (N, 6): linear then angular
    v = qvel[idx]

    def clip(x, cap):
      if cap is None:
        return x
      n = jnp.linalg.norm(x, axis=-1, keepdims=True)
      # NaN stays NaN (physics_ok still reports it).
      return x * jnp.minimum(1.0, cap / jnp.maximum(n, 1e-12))

    v = jnp.concatenate([clip(v[:, :3], layout.max_object_speed),
                         clip(v[:, 3:], layout.max_object_angular_speed)], -1)
    qvel = qvel.at[idx].set(v.astype(qvel.dtype))
  if layout.max_finger_speed is not None:
    fin = np.asarray(layout.finger_dof_adr)
    cap = float(layout.max_finger_speed)
    qvel = qvel.at[fin].set(jnp.clip(qvel[fin], -cap, cap))
  return data.replace(qvel=qvel)


def touching_contacts(data: mjx.Data) -> jax.Array:
  """How many of ``data``'s contact slots hold a touching contact (distance < 0), over the last axis (int32)."""
  # MJX 3.x keeps contacts in its private implementation data.
  return (data._impl.contact.dist < 0).sum(axis=-1)


def contacts_saturated(data: mjx.Data) -> jax.Array:
  """True where every contact slot of ``data``'s last step holds a touching contact (one scene; vmap for batches).

  With `SceneConfig.max_contacts` set, MJX keeps the deepest contacts and drops the rest; while some kept ones do
  not touch, no touching one was dropped and the physics is the uncapped one. When all of them touch, some
  touching contacts may have gone, and objects may sink into each other: raise the cap. Without a cap this
  is False unless every candidate contact touches.
  """
  # MJX caps each condim's contacts apart; every geom of this world has condim 3, so all of them are one group.
  slots = data._impl.contact.dist.shape[-1]
  return (touching_contacts(data) == slots) & (slots > 0)


def settle(mjx_model: mjx.Model, data: mjx.Data, num_steps: int,
           layout: SceneLayout | None) -> mjx.Data:
  """Steps physics ``num_steps`` times (a `lax.scan`; static length).

  ``layout``'s object and finger velocity caps apply after every step, as in
  the primitives (`limit_velocities`); None steps uncapped physics.
  """
  if int(num_steps) < 0:
    raise ValueError(f"settle: num_steps must be >= 0, got {num_steps}")

  def body(d, _):
    return limit_velocities(layout, mjx.step(mjx_model, d)), None

  data, _ = jax.lax.scan(body, data, None, length=int(num_steps))
  return data


def objects_moving(layout: SceneLayout, data: mjx.Data, active: jax.Array, max_speed: float,
                   max_angular_speed: float) -> jax.Array:
  """True where an ``active`` object still over the workspace moves faster than ``max_speed`` (m/s) or
  ``max_angular_speed`` (rad/s); one scene (vmap for batches). NaN speeds count as not moving."""
  v = data.qvel[layout.slot_dof_index()]
  lin = jnp.linalg.norm(v[:, :3], axis=-1)
  ang = jnp.linalg.norm(v[:, 3:], axis=-1)
  live = jnp.asarray(active, bool) & object_active(layout, data)
  return jnp.any(live & ((lin > max_speed) | (ang > max_angular_speed)))


def settle_until_rest(mjx_model: mjx.Model, data: mjx.Data, layout: SceneLayout, active: jax.Array,
                      max_steps: int, block_steps: int = 50, max_speed: float = 0.05,
                      max_angular_speed: float = 1.0, min_steps: int = 0) -> tuple[mjx.Data, jax.Array]:
  """Steps `settle` ``block_steps`` at a time: ``min_steps`` steps, then on while `objects_moving`, at most
  ``max_steps`` steps in all.

  A `lax.while_loop` around one block, so a reset's fixed settling and its settling until rest compile one physics
  step between them (MJX's step is the costly part of a compile). Vmapped, every scene runs as many blocks as the
  slowest one (a scene already at rest keeps its state; only the cost is shared), so in a large batch a reset
  usually costs the full ``max_steps``. Objects that leave the workspace meanwhile no longer count (the caller parks
  them).

  Returns:
    (data, the steps taken, int32).
  """
  block_steps, max_steps, min_steps = int(block_steps), int(max_steps), int(min_steps)
  if block_steps < 1 or not 0 <= min_steps <= max_steps or min_steps % block_steps:
    raise ValueError(f"settle_until_rest: block_steps must be >= 1 and 0 <= min_steps <= max_steps with min_steps "
                     f"a multiple of block_steps, got block_steps={block_steps}, min_steps={min_steps}, "
                     f"max_steps={max_steps}")

  def cond(carry):
    d, n = carry
    return (n < min_steps) | ((n < max_steps) & objects_moving(layout, d, active, max_speed, max_angular_speed))

  def body(carry):
    d, n = carry
    return settle(mjx_model, d, block_steps, layout), n + block_steps

  return jax.lax.while_loop(cond, body, (data, jnp.int32(0)))


def yaw_quat(yaw: jax.Array) -> jax.Array:
  """Quaternion (w, x, y, z) of a rotation by ``yaw`` about world z."""
  half = 0.5 * jnp.asarray(yaw)
  zero = jnp.zeros_like(half)
  return jnp.stack([jnp.cos(half), zero, zero, jnp.sin(half)], axis=-1)


def turn_quat(quat: jax.Array, yaw: jax.Array) -> jax.Array:
  """Quaternions (..., 4) (w, x, y, z) turned by ``yaw`` about world z: ``yaw_quat(yaw) * quat``."""
  c, s = jnp.cos(0.5 * yaw)[..., None], jnp.sin(0.5 * yaw)[..., None]
  w, x, y, z = jnp.moveaxis(quat, -1, 0)
  return c * quat + s * jnp.stack([-z, -y, x, w], -1)


def jitter_object_poses(rng: jax.Array, pos: jax.Array, quat: jax.Array, active: jax.Array,
                        position_std: float, yaw_std: float) -> tuple[jax.Array, jax.Array]:
  """Shifts the active objects' x, y (normal, std ``position_std`` m) and turns them about z (std ``yaw_std`` rad).

  ``pos`` (N, 3), ``quat`` (N, 4), ``active`` (N,) bool; inactive (parked) slots stay where they are.
  """
  k_xy, k_yaw = jax.random.split(rng)
  n = pos.shape[0]
  shift = position_std * jax.random.normal(k_xy, (n, 2))
  yaw = yaw_std * jax.random.normal(k_yaw, (n,))
  pos = pos.at[:, :2].add(jnp.where(active[:, None], shift, 0.0))
  return pos, jnp.where(active[:, None], turn_quat(quat, yaw), quat)


def sample_drop_poses(rng: jax.Array, cfg: SceneConfig, num_objects: jax.Array
                      ) -> tuple[jax.Array, jax.Array, jax.Array]:
  """Random drop poses for ``num_objects`` random slots of the pool.

  Chosen slots get a random x, y in the central square (|x|, |y| <
  ``cfg.drop_half_extent``), a random yaw, upright, and are stacked in random
  order with ``cfg.drop_gap`` between them so no two start overlapping:
  above the earlier objects whose footprint circle (radius: half the
  horizontal diagonal, so any yaw) overlaps theirs (``drop_stack``
  "overlapping"), or above all earlier ones ("all"); settling then lets them
  fall into a pile.

  Args:
    rng: PRNG key.
    cfg: scene settings.
    num_objects: how many slots to use (may be traced); clipped to the pool.

  Returns:
    (slot_pos (N, 3), slot_quat (N, 4), active (N,) bool), ready for
    `set_object_poses`.
  """
  n = len(cfg.object_pool)
  k_pick, k_xy, k_yaw = jax.random.split(rng, 3)
  rank = jnp.argsort(jax.random.permutation(k_pick, n))  # rank of each slot
  active = rank < jnp.clip(num_objects, 0, n)
  half = cfg.drop_half_extent
  xy = jax.random.uniform(k_xy, (n, 2), minval=-half, maxval=half)
  yaw = jax.random.uniform(k_yaw, (n,), minval=0.0, maxval=2 * jnp.pi)
  extents = np.asarray([objects.shape_extents(s) for s in cfg.object_pool])
  height = jnp.asarray(extents[:, 2])
  below = (rank[None, :] < rank[:, None]) & active[None, :]  # [i, j]: j is stacked before i
  if cfg.drop_stack == "all":
    bottom = cfg.drop_clearance + below.astype(height.dtype) @ (height + cfg.drop_gap)
  else:
    radius = jnp.asarray(0.5 * np.hypot(extents[:, 0], extents[:, 1]))
    gap = jnp.linalg.norm(xy[:, None] - xy[None, :], axis=-1)
    under = below & (gap < radius[:, None] + radius[None, :])

    def place(k, bottom):  # the k-th object of the order, above those placed before it that it overlaps
      i = jnp.argmax(rank == k)
      top = jnp.where(under[i], bottom + height + cfg.drop_gap, cfg.drop_clearance)
      return bottom.at[i].set(jnp.max(top))

    bottom = jax.lax.fori_loop(0, n, place, jnp.full((n,), cfg.drop_clearance, height.dtype))
  z = bottom + height / 2
  pos = jnp.concatenate([xy, z[:, None]], axis=1)
  return pos, yaw_quat(yaw), active


def sample_scenario_poses(rng: jax.Array, bank, workspace_size: float
                          ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
  """One scene of a `scenarios.ScenarioBank`, turned and moved at random as a rigid whole.

  The scene is turned by a uniform random angle about the centre of its footprint, and that centre is moved to a
  uniform random point of the square where every vertex stays over the workspace (the centre, for a scene as wide
  as the workspace). Moving the scene as a whole keeps what makes it hard: who presses against or lies on whom.

  Returns:
    (slot_pos (N, 3), slot_quat (N, 4), active (N,) bool, target_slot int32), ready for `set_object_poses`.
  """
  k_pick, k_yaw, k_xy = jax.random.split(rng, 3)
  m = jax.random.randint(k_pick, (), 0, len(bank.names))
  pos, quat = jnp.asarray(bank.pos)[m], jnp.asarray(bank.quat)[m]
  centre, reach = jnp.asarray(bank.centre)[m], jnp.asarray(bank.reach)[m]
  yaw = jax.random.uniform(k_yaw, (), minval=0.0, maxval=2 * jnp.pi)
  room = jnp.maximum(workspace_size / 2 - reach, 0.0)
  new_centre = jax.random.uniform(k_xy, (2,), minval=-1.0, maxval=1.0) * room
  c, s = jnp.cos(yaw), jnp.sin(yaw)
  rel = pos[:, :2] - centre
  xy = jnp.stack([c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]], -1) + new_centre
  return (jnp.concatenate([xy, pos[:, 2:]], -1), turn_quat(quat, yaw), jnp.asarray(bank.active)[m],
          jnp.asarray(bank.target_slot)[m])
