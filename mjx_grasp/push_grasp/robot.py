"""UR5 arm + RG2-like parallel-jaw gripper, written as MJCF for MJX.

The arm is built link by link from the UR5's standard DH parameters, so the
MJCF chain *is* the kinematic model that `ik.py` inverts: body ``link_i`` holds
joint ``i`` (a hinge about its local z) and places its child at
``Tz(d_i) Tx(a_i) Rx(alpha_i)``. With every joint at zero the arm lies
stretched along the base's -x axis (a2, a3 < 0), as the real UR5's DH frames do.

Collisions: arm links are visual only (contype = conaffinity = 0). MJX evaluates
every candidate geom pair every step, so only the two finger pads collide
(with objects and the table). The palm and finger links are visual too; the
primitives keep them above the objects (grasps descend at most a few cm below
the local surface and the fingers are longer than that).

Control: position actuators with UR5-like torque limits. Arm bodies have
gravity compensation (as the UR5 controller does), so the proportional gain
only fights dynamics and contacts; the primitives add velocity feed-forward by
leading the position command (see `primitives.py`). The fingers are two slide
joints driven by the same command, each force-limited (RG2: 40 N max), which
closes them on an object with a constant squeeze.
"""

from __future__ import annotations

import dataclasses

import numpy as np

# UR5 DH parameters (Universal Robots' published values), metres / radians.
DH_D = (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823)
DH_A = (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)
DH_ALPHA = (np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0)

ARM_JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2",
              "wrist_3")
FINGER_JOINTS = ("finger_left", "finger_right")
# Link masses from the UR5 datasheet / URDF (kg): shoulder, upper arm,
# forearm, wrist 1, wrist 2, wrist 3. The base (3.7 kg) is fixed to the world.
LINK_MASSES = (3.7, 8.393, 2.275, 1.219, 1.219, 0.1879)
BASE_MASS = 3.7
# UR5 joint torque limits (Nm).
TORQUE_LIMITS = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
# Joint ranges: +-2 pi everywhere except the elbow (+-pi, as UR's URDF).
JOINT_RANGES = ((-2 * np.pi, 2 * np.pi),) * 2 + ((-np.pi, np.pi),) + (
    (-2 * np.pi, 2 * np.pi),) * 3


@dataclasses.dataclass(frozen=True)
class GripperGeometry:
  """RG2-like gripper dimensions (m) in the flange frame (z = approach axis).

  The tool frame sits between the finger pads' centres, ``tool_length`` below
  the flange; its x axis is the jaw closing axis (the line through both pads).
  Finger joint q is the distance from the tool frame to that finger's inner pad
  face, so the gap between the pads is ``q_left + q_right``.
  """

  palm_length: float = 0.06
  palm_half_width: float = 0.03
  tool_length: float = 0.145
  pad_half_thickness: float = 0.005
  pad_half_width: float = 0.012
  pad_half_height: float = 0.015
  max_half_opening: float = 0.05  # 0.1 m stroke, as the RG2
  palm_mass: float = 0.55
  finger_mass: float = 0.05

  @property
  def max_opening(self) -> float:
    return 2 * self.max_half_opening


@dataclasses.dataclass(frozen=True)
class RobotConfig:
  """Actuation and contact settings of the arm and gripper.

  Attributes:
    arm_kp: position gain per arm joint (Nm/rad).
    arm_kv: velocity gain per arm joint (Nm s/rad), about critical damping for
      the joint's effective inertia including armature.
    arm_armature: reflected rotor inertia per joint (kg m^2); harmonic drives
      make it large, and it keeps stiff gains stable at a 2 ms step.
    finger_kp: finger position gain (N/m); high, so a "close" command beyond
      the stroke saturates at ``finger_force``.
    finger_kv: finger damping (N s/m). It does not cap the closing speed at
      finger_force / finger_kv: the servo force kp * error - kv * speed is
      clamped to ``finger_force``, so kv only slows the finger once
      kv * speed > finger_kp * error - finger_force, i.e. above ~3.8 m/s for
      the full 0.07 m close command here. The closing speed is bounded
      instead by `SceneConfig.max_finger_speed` (the velocity limiter).
    finger_force: force limit per finger (N) -- the squeeze (RG2: 3-40 N).
    finger_armature: reflected inertia of the finger drive (kg); MuJoCo's
      constraint softness scales with effective mass, so a bare 50 g finger
      would sink ~1 cm into its own joint limit under the closing force.
    finger_limit_solref: stiffer finger joint limits (time constant >= 2 dt).
    pad_friction: sliding friction of the pads.
    solref, solimp: contact softness of the pads (platform.md's stiff set).
  """

  arm_kp: tuple[float, ...] = (8000.0, 8000.0, 8000.0, 800.0, 800.0, 800.0)
  arm_kv: tuple[float, ...] = (300.0, 300.0, 200.0, 18.0, 18.0, 18.0)
  arm_armature: tuple[float, ...] = (0.5, 0.5, 0.5, 0.1, 0.1, 0.1)
  finger_kp: float = 3000.0
  finger_kv: float = 50.0
  finger_force: float = 20.0
  finger_armature: float = 0.2
  finger_limit_solref: str = "0.004 1"
  pad_friction: float = 1.0
  solref: str = "0.01 1"
  solimp: str = "0.95 0.99 0.001"
  gripper: GripperGeometry = GripperGeometry()

  def __post_init__(self):
    for name in ("arm_kp", "arm_kv", "arm_armature"):
      value = getattr(self, name)
      if len(value) != 6 or min(value) < 0:
        raise ValueError(
            f"RobotConfig.{name} must hold 6 non-negative values (one per UR5 "
            f"joint), got {value!r}")
    if self.finger_force <= 0 or self.finger_kp <= 0:
      raise ValueError("RobotConfig.finger_force and finger_kp must be > 0")


# Collision bits shared with scene.py: table = 1, objects = 2, pads = 4.
TABLE_BIT, OBJECT_BIT, PAD_BIT = 1, 2, 4


def _fmt(v) -> str:
  return " ".join(f"{float(x):.6g}" for x in np.ravel(v))


def _rx_quat(angle: float) -> np.ndarray:
  return np.array([np.cos(angle / 2), np.sin(angle / 2), 0.0, 0.0])


def _rod_inertia(mass: float, length: float, radius: float,
                 axis: int) -> np.ndarray:
  """Diagonal inertia of a solid cylinder along ``axis`` (about its COM)."""
  axial = 0.5 * mass * radius**2
  transverse = mass * (3 * radius**2 + length**2) / 12
  out = np.full(3, transverse)
  out[axis] = axial
  return out


# Visual radius of each link's capsule (m), roughly the UR5's tube sizes.
_LINK_RADII = (0.06, 0.054, 0.045, 0.04, 0.04, 0.035)


def robot_body_xml(base_pos, cfg: RobotConfig = RobotConfig()) -> str:
  """MJCF ``<body>`` tree of the arm and gripper, to place in ``<worldbody>``.

  Args:
    base_pos: (3,) world position of the UR5 base frame (frame 0 of the DH
      chain; the base is not rotated).
    cfg: actuation / contact settings.

  Returns:
    An XML string.
  """
  g = cfg.gripper
  lines = [f'<body name="ur5_base" pos="{_fmt(base_pos)}" gravcomp="1">',
           f'  <inertial pos="0 0 0.03" mass="{BASE_MASS}" '
           'diaginertia="0.0072 0.0072 0.0066"/>',
           '  <geom class="robot_visual" type="cylinder" size="0.075 0.04" '
           'pos="0 0 0.04" rgba="0.3 0.3 0.35 1"/>']
  indent = "  "
  for i in range(6):
    d, a, alpha = DH_D[i], DH_A[i], DH_ALPHA[i]
    # Body link_i sits at frame i-1 (its joint turns about local z) and its
    # link runs from the origin to the child's origin (a_i, 0, d_i).
    end = np.array([a, 0.0, d])
    length = float(np.linalg.norm(end))
    axis = 0 if abs(a) > abs(d) else 2
    com = end / 2
    inertia = _rod_inertia(LINK_MASSES[i], max(length, 0.05), _LINK_RADII[i],
                           axis)
    lo, hi = JOINT_RANGES[i]
    lines += [
        f'{indent}<body name="link{i + 1}" gravcomp="1">',
        f'{indent}  <joint name="{ARM_JOINTS[i]}" type="hinge" axis="0 0 1" '
        f'range="{lo:.6f} {hi:.6f}" armature="{cfg.arm_armature[i]}" '
        'damping="0.5"/>',
        f'{indent}  <inertial pos="{_fmt(com)}" mass="{LINK_MASSES[i]}" '
        f'diaginertia="{_fmt(inertia)}"/>',
    ]
    if length > 1e-9:
      lines.append(
          f'{indent}  <geom class="robot_visual" type="capsule" '
          f'fromto="0 0 0 {_fmt(end)}" size="{_LINK_RADII[i]}"/>')
    else:
      lines.append(f'{indent}  <geom class="robot_visual" type="sphere" '
                   f'size="{_LINK_RADII[i]}"/>')
    # Child frame i (the next body, or the flange after the last joint).
    quat = _rx_quat(alpha)
    lines.append(f'{indent}  <frame pos="{_fmt(end)}" quat="{_fmt(quat)}">')
    indent += "    "
  # Flange frame = DH frame 6: gripper welded to it, approach axis = +z.
  pad_z = g.tool_length
  finger_top = g.palm_length
  finger_len = pad_z - finger_top
  lines += [
      f'{indent}<body name="gripper" gravcomp="1">',
      f'{indent}  <inertial pos="0 0 {g.palm_length / 2}" mass="{g.palm_mass}" '
      'diaginertia="0.0008 0.0008 0.0005"/>',
      f'{indent}  <geom class="robot_visual" type="box" '
      f'size="{g.palm_half_width + g.max_half_opening} {g.palm_half_width} '
      f'{g.palm_length / 2}" pos="0 0 {g.palm_length / 2}"/>',
      f'{indent}  <site name="tool" pos="0 0 {g.tool_length}"/>',
  ]
  for side, name in ((1.0, FINGER_JOINTS[0]), (-1.0, FINGER_JOINTS[1])):
    # q = distance of the inner pad face from the tool axis.
    pad_x = side * g.pad_half_thickness
    link_x = side * (g.pad_half_thickness + 0.004)
    lines += [
        f'{indent}  <body name="{name}_link" gravcomp="1">',
        f'{indent}    <joint name="{name}" type="slide" axis="{side:g} 0 0" '
        f'range="0 {g.max_half_opening}" damping="1" '
        f'armature="{cfg.finger_armature}" solreflimit="{cfg.finger_limit_solref}"/>',
        f'{indent}    <inertial pos="{link_x:.6g} 0 {finger_top + finger_len / 2:.6g}" '
        f'mass="{g.finger_mass}" diaginertia="2e-5 2e-5 5e-6"/>',
        f'{indent}    <geom class="robot_visual" type="box" '
        f'size="0.004 {g.pad_half_width} {finger_len / 2:.6g}" '
        f'pos="{link_x + side * 0.001:.6g} 0 {finger_top + finger_len / 2:.6g}"/>',
        f'{indent}    <geom name="{name}_pad" class="finger_pad" type="box" '
        f'size="{g.pad_half_thickness} {g.pad_half_width} {g.pad_half_height}" '
        f'pos="{pad_x:.6g} 0 {pad_z:.6g}"/>',
        f'{indent}  </body>',
    ]
  lines.append(f"{indent}</body>")
  for _ in range(6):
    indent = indent[:-4]
    lines += [f"{indent}  </frame>", f"{indent}</body>"]
  lines.append("</body>")
  return "\n".join(lines)


def robot_default_xml(cfg: RobotConfig = RobotConfig()) -> str:
  """``<default>`` classes used by `robot_body_xml` (put inside <default>)."""
  return f"""
    <default class="robot_visual">
      <geom contype="0" conaffinity="0" group="1" density="0"
            rgba="0.6 0.62 0.66 1"/>
    </default>
    <default class="finger_pad">
      <geom contype="{PAD_BIT}" conaffinity="{TABLE_BIT}" condim="3"
            friction="{cfg.pad_friction} 0.005 0.0001" solref="{cfg.solref}"
            solimp="{cfg.solimp}" density="0" group="1" rgba="0.15 0.15 0.15 1"/>
    </default>"""


def robot_actuator_xml(cfg: RobotConfig = RobotConfig()) -> str:
  """``<actuator>`` children: 6 arm position servos, then 2 finger servos.

  Arm commands are unlimited (the primitives lead the command by kv/kp times
  the desired velocity, which may step slightly past a joint limit); the torque
  is clipped to the UR5's limits. Finger commands range over [-0.05, 0.05] so a
  "close" command of a negative half-opening saturates the force limit.
  """
  lines = []
  for i, joint in enumerate(ARM_JOINTS):
    lim = TORQUE_LIMITS[i]
    lines.append(
        f'<position name="{joint}_servo" joint="{joint}" kp="{cfg.arm_kp[i]}" '
        f'kv="{cfg.arm_kv[i]}" forcerange="{-lim} {lim}" ctrllimited="false"/>')
  g = cfg.gripper
  for joint in FINGER_JOINTS:
    lines.append(
        f'<position name="{joint}_servo" joint="{joint}" kp="{cfg.finger_kp}" '
        f'kv="{cfg.finger_kv}" forcerange="{-cfg.finger_force} '
        f'{cfg.finger_force}" ctrlrange="{-g.max_half_opening} '
        f'{g.max_half_opening}"/>')
  return "\n".join(lines)
