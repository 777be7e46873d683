"""Push and grasp primitives, executed purely by physics.

A primitive is a Cartesian tool path through 5 waypoints (4 segments), each
segment with a fixed number of physics steps, a smooth (cubic) time law and a
gripper command. The tool points straight down and its yaw is fixed for the
whole primitive. Every step, the analytic IK turns the next path point into
joint targets (the solution nearest the previous target, so the branch never
flips); the position servos track them with velocity feed-forward (the command
leads the target by kv/kp times the target velocity, turning the servo's
``kp (q* - q) - kv q'`` into ``kp (q* - q) + kv (q*' - q')``). Both primitives
have the same segment count and total length, and the primitive id only
selects waypoints and timings with `jnp.where`, so a batch of mixed pushes and
grasps costs one `lax.scan` under `vmap`.

Shortcut (documented, physical): at the start the arm is placed directly at
the IK configuration of the approach point, 15 cm above the action (arm and
fingers only, at rest, in free space above the scene), and after the
primitive it is placed back at home. Nothing the objects feel is skipped:
every contact happens inside the simulated part. Objects are never moved to
fake an outcome; only an object that was *physically* lifted in a successful
grasp is parked afterwards (it "leaves the workspace", as in VPG), when
``PrimitiveConfig.return_home`` is on.

Grasp: descend from ``approach_height`` above to ``grasp_depth`` below the local
surface (clamped so the pads stay above the table, and so the open pads stop
``pad_clearance`` above the highest surface under them, ``pad_floor``), close
(force-limited), lift by ``lift_height``, hold. Without the pad floor, pads that
land on a neighbour's top stop there while the arm servo, still commanded
centimetres lower, presses ~100 N into a 75 g block until a solver step lets it
tunnel and fly (docs/results/fling_probe_2026-12-17). ``max_press_depth`` is
the safety net for what the heightmap misses: the tool is never commanded more
than that below where it is, so an unforeseen contact is pressed with tens of
newtons, not hundreds. Success = the gap between the pads stays above
``closed_gap`` (not fully closed) AND some slot rose by more than
``lift_fraction * lift_height``; the slot that rose most is ``lifted_slot``.

Push: descend with the fingers closed to ``push_clearance`` above the local
surface, move ``push_length`` along the push angle (the direction of motion;
the pad's outer face leads), lift.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Callable

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from mjx_grasp.push_grasp import ik, scene

PUSH, GRASP = 0, 1
# Pad floors below this (m) are the table: every object stands >= 25 mm tall.
_TABLE_SURFACE = 0.005


@dataclasses.dataclass(frozen=True)
class PrimitiveConfig:
  """Static settings of the primitives (heights in m, durations in steps).

  Attributes:
    approach_height: start this far above the action point.
    grasp_depth: grasp this far below the local surface (VPG: 3-4 cm).
    grasp_min_height: lowest tool height (pad centre) for a grasp: keeps the
      pad bottoms a few mm above the table.
    lift_height: how far a grasp lifts.
    lift_fraction: a slot counts as lifted if it rose by more than this
      fraction of ``lift_height``.
    closed_gap: pad gap (m) below which the gripper counts as fully closed.
    close_overdrive: the "close" command is this far past the closed stroke, so
      the finger force saturates at its limit (constant squeeze).
    push_length: push distance along the push direction (VPG: 0.1 m).
    push_clearance: pad bottom height above the local surface during a push.
    push_min_height: lowest tool height for a push.
    push_lift: how far the tool rises after a push.
    pad_clearance: a grasp's open pads are sent this far above ``pad_floor``,
      the highest surface under them, when that is an object (over bare
      table ``grasp_min_height`` applies): 5 mm of margin plus the ~6 mm the
      velocity feed-forward overshoots the end of a 15 cm descent.
    max_press_depth: the tool is never commanded more than this below its
      current height (caps how hard the arm presses on what it lands on; the
      feed-forward servo tracks free motion well inside it).
    grasp_steps: (descend, close, lift, hold) physics steps.
    push_steps: (descend, push, lift, hold) physics steps. The shorter
      primitive's last segment is extended so both have the same length.
    return_home: after the primitive, park a successfully lifted object and
      put the arm back at home (gripper open, at rest).
  """

  approach_height: float = 0.15
  grasp_depth: float = 0.03
  grasp_min_height: float = 0.022
  lift_height: float = 0.15
  lift_fraction: float = 0.5
  closed_gap: float = 0.006
  close_overdrive: float = 0.02
  push_length: float = 0.1
  push_clearance: float = 0.005
  push_min_height: float = 0.018
  push_lift: float = 0.03
  pad_clearance: float = 0.011
  max_press_depth: float = 0.005
  grasp_steps: tuple[int, int, int, int] = (110, 50, 110, 30)
  push_steps: tuple[int, int, int, int] = (110, 150, 30, 10)
  return_home: bool = True

  def __post_init__(self):
    for name in ("grasp_steps", "push_steps"):
      steps = getattr(self, name)
      if len(steps) != 4 or min(steps) < 1:
        raise ValueError(
            f"PrimitiveConfig.{name} must be 4 positive step counts "
            f"(descend, close/push, lift, hold), got {steps!r}")
    if not 0 < self.lift_fraction < 1:
      raise ValueError("PrimitiveConfig.lift_fraction must be in (0, 1)")
    if self.approach_height <= 0 or self.lift_height <= 0:
      raise ValueError("PrimitiveConfig heights must be > 0")
    if self.max_press_depth <= 0 or self.pad_clearance < 0:
      raise ValueError("PrimitiveConfig.max_press_depth must be > 0 and "
                       "pad_clearance >= 0")

  @property
  def num_steps(self) -> int:
    """Physics steps of one primitive (either kind)."""
    return max(sum(self.grasp_steps), sum(self.push_steps))

  def boundaries(self, steps: tuple[int, ...]) -> tuple[int, ...]:
    """Segment start steps + the end, last segment padded to `num_steps`."""
    out = [0]
    for s in steps:
      out.append(out[-1] + s)
    out[-1] = self.num_steps
    return tuple(out)


@flax.struct.dataclass
class PrimitiveOutcome:
  """What a primitive did, read from the physics (one scene; batch by vmap).

  Attributes:
    grasp_success: grasp primitive, pads not fully closed, a slot lifted.
    lifted_slot: int32 slot that rose most, -1 if none rose enough (or push).
    finger_gap: pad gap at the end (m).
    slot_rise: (N,) height change of each slot over the primitive (m).
    slot_displacement: (N,) distance each slot moved (m).
    max_displacement: largest slot displacement (m).
    tool_error: distance of the tool from its final target (m), tracking
      quality.
    ik_ok: every waypoint of the path had an IK solution.
    physics_ok: the state stayed finite.
    contacts_saturated: at some physics step every contact slot held a
      touching contact (`scene.contacts_saturated`): with
      `scene.SceneConfig.max_contacts` too low, touching contacts were dropped.
  """

  grasp_success: jax.Array
  lifted_slot: jax.Array
  finger_gap: jax.Array
  slot_rise: jax.Array
  slot_displacement: jax.Array
  max_displacement: jax.Array
  tool_error: jax.Array
  ik_ok: jax.Array
  physics_ok: jax.Array
  contacts_saturated: jax.Array


def _smooth(s):
  s = jnp.clip(s, 0.0, 1.0)
  return s * s * (3.0 - 2.0 * s)


def _action_points(layout: scene.SceneLayout, cfg: PrimitiveConfig,
                   position: jax.Array, pad_floor: jax.Array
                   ) -> tuple[jax.Array, jax.Array]:
  """Tool points where the grasp closes / the push starts."""
  x, y, surface = position[0], position[1], position[2]
  gz = jnp.maximum(surface - cfg.grasp_depth, cfg.grasp_min_height)
  # The tool point is the pads' centre: their bottoms are pad_half_height lower.
  # A floor at table height is grasp_min_height's business (the table is
  # static: touching it costs nothing), so only an object under a pad counts.
  above_object = pad_floor + cfg.pad_clearance + layout.pad_half_height
  gz = jnp.where(pad_floor > _TABLE_SURFACE, jnp.maximum(gz, above_object), gz)
  # The pad bottoms ride push_clearance above the local surface (or table).
  pz = jnp.maximum(
      jnp.maximum(surface, 0.0) + cfg.push_clearance + layout.pad_half_height,
      cfg.push_min_height)
  return jnp.stack([x, y, gz]), jnp.stack([x, y, pz])


Record = Callable[[mjx.Data, jax.Array], object]


def execute(mjx_model: mjx.Model, layout: scene.SceneLayout,
            cfg: PrimitiveConfig, data: mjx.Data, primitive_id: jax.Array,
            position: jax.Array, angle: jax.Array,
            pad_floor: jax.Array | None = None
            ) -> tuple[mjx.Data, PrimitiveOutcome]:
  """Runs one push or grasp by physics (one scene; vmap for batches).

  Args:
    mjx_model: the scene model (`mjx.put_model(build_model(...)[0])`).
    layout: its layout (static).
    cfg: primitive settings (static).
    data: the scene before the action (objects at rest, arm anywhere).
    primitive_id: 0 = push, 1 = grasp (int, may be traced).
    position: (3,) [x, y, local surface height] in world metres.
    angle: push: direction of motion; grasp: jaw closing axis (rad, world x-y
      plane, from +x towards +y).
    pad_floor: highest surface (world z, m) under a grasp's open pads, e.g.
      `PushGraspEnv.pad_floor`; None = the table.

  Returns:
    (data after the primitive, PrimitiveOutcome).
  """
  data, outcome, _ = execute_recorded(mjx_model, layout, cfg, data,
                                      primitive_id, position, angle,
                                      pad_floor, record=None)
  return data, outcome


def execute_recorded(mjx_model: mjx.Model, layout: scene.SceneLayout,
                     cfg: PrimitiveConfig, data: mjx.Data,
                     primitive_id: jax.Array, position: jax.Array,
                     angle: jax.Array, pad_floor: jax.Array | None,
                     record: Record | None):
  """`execute`, also returning ``record(data, command)`` after every physics
  step, stacked along a leading step axis (None if ``record`` is None).

  ``command`` is the (3,) tool point commanded that step. Probes and figures
  use this to see inside a primitive without copying its control loop.
  """
  position = jnp.asarray(position, jnp.float32)
  if position.shape != (3,):
    raise ValueError(f"execute: position must be (3,) [x, y, surface z], got "
                     f"shape {position.shape}; vmap for batches")
  angle = jnp.asarray(angle, jnp.float32)
  is_grasp = jnp.asarray(primitive_id) == GRASP
  dtype = data.qpos.dtype
  if pad_floor is None:
    pad_floor = 0.0
  pad_floor = jnp.asarray(pad_floor, jnp.float32)
  g_pt, p_pt = _action_points(layout, cfg, position, pad_floor)
  up = jnp.array([0.0, 0.0, 1.0])
  g_way = jnp.stack([g_pt + cfg.approach_height * up, g_pt, g_pt,
                     g_pt + cfg.lift_height * up,
                     g_pt + cfg.lift_height * up])
  direction = jnp.stack([jnp.cos(angle), jnp.sin(angle), 0.0])
  p_end = p_pt + cfg.push_length * direction
  p_way = jnp.stack([p_pt + cfg.approach_height * up, p_pt, p_end,
                     p_end + cfg.push_lift * up, p_end + cfg.push_lift * up])
  way = jnp.where(is_grasp, g_way, p_way)
  bounds = jnp.where(is_grasp, jnp.asarray(cfg.boundaries(cfg.grasp_steps)),
                     jnp.asarray(cfg.boundaries(cfg.push_steps)))
  open_cmd = layout.max_half_opening
  close_cmd = -cfg.close_overdrive
  fingers = jnp.where(is_grasp,
                      jnp.array([open_cmd, close_cmd, close_cmd, close_cmd]),
                      jnp.full((4,), close_cmd))

  base = jnp.asarray(layout.base_pos, jnp.float32)
  home = jnp.asarray(layout.home_qpos, jnp.float32)

  def solve(point, q_ref):
    pose = ik.world_to_base(ik.top_down_pose(point, angle), base)
    return ik.inverse_kinematics(pose, q_ref, layout.tool_length)

  def target(t):
    """Path point at (fractional) step t."""
    k = jnp.clip(jnp.searchsorted(bounds, t, side="right") - 1, 0, 3)
    t0, t1 = bounds[k], bounds[k + 1]
    s = _smooth((t - t0) / jnp.maximum(t1 - t0, 1))
    return way[k] + s * (way[k + 1] - way[k]), fingers[k]

  # Start: arm at rest at the approach configuration (free space).
  q_start, ok_start = solve(way[0], home)
  f_start = jnp.clip(fingers[0], 0.0, open_cmd)
  arm_q, fin_q = np.asarray(layout.arm_qpos_adr), np.asarray(layout.finger_qpos_adr)
  dofs = np.asarray(layout.arm_dof_adr + layout.finger_dof_adr)
  arm_u, fin_u = np.asarray(layout.arm_actuators), np.asarray(layout.finger_actuators)
  data = data.replace(
      qpos=data.qpos.at[arm_q].set(q_start.astype(dtype)).at[fin_q].set(f_start),
      qvel=data.qvel.at[dofs].set(0.0),
      ctrl=data.ctrl.at[arm_u].set(q_start.astype(dtype)).at[fin_u].set(
          fingers[0]))
  pos0, _ = scene.object_poses(layout, data)

  kp = mjx_model.actuator_gainprm[jnp.asarray(arm_u), 0]
  kv = -mjx_model.actuator_biasprm[jnp.asarray(arm_u), 2]
  lead = kv / kp
  dt = mjx_model.opt.timestep

  def tool_height(q):
    return ik.forward_kinematics(q, layout.tool_length)[2, 3] + base[2]

  def body(carry, t):
    d, q_prev, ok_all, saturated = carry
    point, finger_cmd = target(t + 1.0)
    # Never command the tool more than max_press_depth below where it is:
    # where the path is blocked, the arm presses gently instead of hard.
    floor = tool_height(d.qpos[arm_q]) - cfg.max_press_depth
    point = point.at[2].set(jnp.maximum(point[2], floor))
    q_des, ok = solve(point, q_prev)
    qd_des = (q_des - q_prev) / dt
    ctrl = d.ctrl.at[arm_u].set((q_des + lead * qd_des).astype(dtype))
    ctrl = ctrl.at[fin_u].set(finger_cmd)
    d = mjx.step(mjx_model, d.replace(ctrl=ctrl))
    d = scene.limit_velocities(layout, d)
    trace = None if record is None else record(d, point)
    return (d, q_des, ok_all & ok, saturated | scene.contacts_saturated(d)), trace

  steps = jnp.arange(cfg.num_steps, dtype=jnp.float32)
  (data, _, ik_ok, saturated), trace = jax.lax.scan(
      body, (data, q_start, ok_start, jnp.bool_(False)), steps)

  pos1, _ = scene.object_poses(layout, data)
  rise = pos1[:, 2] - pos0[:, 2]
  displacement = jnp.linalg.norm(pos1 - pos0, axis=1)
  gap = data.qpos[fin_q[0]] + data.qpos[fin_q[1]]
  threshold = cfg.lift_fraction * cfg.lift_height
  best = jnp.argmax(rise)
  lifted = is_grasp & (rise[best] > threshold)
  lifted_slot = jnp.where(lifted, best, -1).astype(jnp.int32)
  success = lifted & (gap > cfg.closed_gap)
  tool_pos = data.site_xpos[layout.tool_site_id]
  tool_error = jnp.linalg.norm(tool_pos - way[4])
  physics_ok = (jnp.all(jnp.isfinite(data.qpos)) &
                jnp.all(jnp.isfinite(data.qvel)))
  outcome = PrimitiveOutcome(
      grasp_success=success,
      lifted_slot=lifted_slot,
      finger_gap=gap,
      slot_rise=rise,
      slot_displacement=displacement,
      max_displacement=jnp.max(displacement),
      tool_error=tool_error,
      ik_ok=ik_ok,
      physics_ok=physics_ok,
      contacts_saturated=saturated,
  )
  if cfg.return_home:
    data = scene.park_object(layout, data,
                             jnp.where(success, lifted_slot, -1))
    data = scene.home_arm(layout, data)
  return data, outcome, trace


def make_execute(layout: scene.SceneLayout,
                 cfg: PrimitiveConfig = PrimitiveConfig()) -> Callable:
  """``execute(mjx_model, data, primitive_id, position, angle[, pad_floor])``
  bound to a layout and config (static), ready for `jax.vmap` / `jax.jit`."""
  return functools.partial(_bound_execute, layout, cfg)


def _bound_execute(layout, cfg, mjx_model, data, primitive_id, position,
                   angle, pad_floor=None):
  return execute(mjx_model, layout, cfg, data, primitive_id, position, angle,
                 pad_floor)
