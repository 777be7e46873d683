"""Push / grasp primitives by physics, and the scene helpers they rely on."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from mujoco.mjx._src import support as mjx_support

from mjx_grasp.push_grasp import objects, primitives, robot, scene

CUBE_Z = 0.025  # cube origin height resting on the table
PUSH_ANGLE = 3 * 2 * np.pi / 16  # rotation k = 3 (67.5 deg): not axis-aligned


def _scenarios():
  """Batch of 3: grasp a cube, grasp an empty table, push a cube."""
  cube_a = np.array([0.05, 0.03, CUBE_Z])
  cube_c = np.array([-0.02, -0.06, CUBE_Z])
  push_dir = np.array([np.cos(PUSH_ANGLE), np.sin(PUSH_ANGLE), 0.0])
  push_start = cube_c - 0.06 * push_dir
  push_start[2] = 0.0  # local surface = the table beside the cube
  return dict(
      primitive_id=np.array([primitives.GRASP, primitives.GRASP,
                             primitives.PUSH], np.int32),
      cube_pos=np.stack([cube_a, cube_a, cube_c]).astype(np.float32),
      # The pushed cube faces the pusher squarely: an oblique push makes the
      # cube's spin depend chaotically on float rounding.
      cube_yaw=np.array([0.3, 0.3, PUSH_ANGLE], np.float32),
      active=np.array([True, False, True]),
      # Grasp across the cube (jaw axis at yaw + 90 deg), from its top face.
      position=np.stack([[cube_a[0], cube_a[1], 2 * CUBE_Z],
                         [cube_a[0], cube_a[1], 0.0],
                         push_start]).astype(np.float32),
      angle=np.array([0.3 + np.pi / 2, 0.3 + np.pi / 2, PUSH_ANGLE],
                     np.float32),
  )


ARG_ORDER = ("primitive_id", "cube_pos", "cube_yaw", "active", "position",
             "angle")


@pytest.fixture(scope="module")
def batch_result(cube_primitive):
  _, run_batch = cube_primitive
  s = _scenarios()
  out = run_batch(*(jnp.asarray(s[k]) for k in ARG_ORDER))
  return s, jax.device_get(out)


def test_grasp_lifts_isolated_cube(batch_result):
  _, (_, _, outcome) = batch_result
  assert bool(outcome.physics_ok[0]) and bool(outcome.ik_ok[0])
  assert bool(outcome.grasp_success[0])
  assert int(outcome.lifted_slot[0]) == 0
  # Lifted by (nearly) the full lift height, pads holding ~the cube's width.
  assert outcome.slot_rise[0, 0] > 0.12
  assert 0.035 < outcome.finger_gap[0] < 0.051


def test_successful_grasp_parks_object_and_homes_arm(batch_result,
                                                     cube_scene):
  _, _, layout, _ = cube_scene
  _, (_, after, _) = batch_result
  pos, _ = scene.object_poses(layout, jax.tree.map(lambda x: x[0], after))
  np.testing.assert_allclose(np.asarray(pos[0]), layout.park_pos[0], atol=1e-6)
  np.testing.assert_allclose(after.qpos[0, np.asarray(layout.arm_qpos_adr)],
                             layout.home_qpos, atol=1e-6)


def test_grasp_on_empty_table_fails(batch_result):
  _, (_, _, outcome) = batch_result
  assert bool(outcome.physics_ok[1])
  assert not bool(outcome.grasp_success[1])
  assert int(outcome.lifted_slot[1]) == -1
  assert outcome.finger_gap[1] < primitives.PrimitiveConfig().closed_gap


def test_push_moves_cube_along_push_direction(batch_result, cube_scene):
  _, _, layout, _ = cube_scene
  _, (before, after, outcome) = batch_result
  assert bool(outcome.physics_ok[2])
  assert not bool(outcome.grasp_success[2])
  p0 = np.asarray(before.qpos[2, np.asarray(layout.slot_pos_index()[0])])
  p1 = np.asarray(after.qpos[2, np.asarray(layout.slot_pos_index()[0])])
  move = p1 - p0
  direction = np.array([np.cos(PUSH_ANGLE), np.sin(PUSH_ANGLE)])
  along = move[:2] @ direction
  across = abs(move[0] * -direction[1] + move[1] * direction[0])
  # Contact after ~2.5 cm of the 10 cm stroke: the cube travels ~7 cm.
  assert along > 0.04, move
  assert across < 0.3 * along, move
  assert abs(move[2]) < 0.005  # still on the table


def test_vmap_equals_single_scenes(batch_result, cube_primitive, cube_scene):
  run_single, _ = cube_primitive
  _, _, layout, _ = cube_scene
  s, (_, after_b, out_b) = batch_result
  for i in (0, 1, 2):
    _, after, out = jax.device_get(
        run_single(*(jnp.asarray(s[k][i]) for k in ARG_ORDER)))
    assert bool(out.grasp_success) == bool(out_b.grasp_success[i])
    assert int(out.lifted_slot) == int(out_b.lifted_slot[i])
    np.testing.assert_allclose(out.finger_gap, out_b.finger_gap[i], atol=1e-4)
    np.testing.assert_allclose(out.slot_rise, out_b.slot_rise[i], atol=1e-3)
    # Batched and single programs round differently (float32) and contacts
    # amplify that a little (measured: <1 mm, ~1 deg of spin after a push), so
    # object poses agree to a mm and a few degrees, not to the bit.
    robot_q = np.asarray(layout.arm_qpos_adr + layout.finger_qpos_adr)
    np.testing.assert_allclose(after.qpos[robot_q], after_b.qpos[i, robot_q],
                               atol=1e-5)
    pos_idx = layout.slot_pos_index()[0]
    np.testing.assert_allclose(after.qpos[pos_idx], after_b.qpos[i, pos_idx],
                               atol=1e-3)
    q1 = after.qpos[layout.slot_quat_index()[0]]
    q2 = after_b.qpos[i, layout.slot_quat_index()[0]]
    angle = 2 * np.degrees(np.arccos(min(1.0, abs(float(q1 @ q2)))))
    assert angle < 3.0


# --- a grasp whose open pad would land on a neighbour's top ----------------

GRASP_AXIS = 0.3 + np.pi / 2  # across the target cube (yaw 0.3)
TARGET = np.array([0.05, 0.03, CUBE_Z])
# The neighbour's centre sits 62 mm along the jaw axis: under one open pad.
NEIGHBOUR = TARGET + 0.062 * np.array([np.cos(GRASP_AXIS),
                                       np.sin(GRASP_AXIS), 0.0])


@pytest.fixture(scope="module")
def blocked_grasps():
  """Per-step records of the grasp of a cube whose neighbour lies under a pad.

  Returns {"floor", "guard", "unguarded"}: the default config given the
  neighbour's top as pad floor; the default config without it (only the
  press limit acts); and without either (`max_press_depth` huge), the code
  before docs/results/grasp_floor_2026-12-17.
  """
  cfg = scene.SceneConfig(object_pool=("cube", "cube"))
  model, layout = scene.build_model(cfg)
  mjx_model = mjx.put_model(model)
  pads = np.asarray(layout.pad_geom_ids)

  def record(d, command):
    del command
    con = d._impl.contact
    # contact_force takes a static contact index.
    normal = jnp.stack([mjx_support.contact_force(mjx_model, d, i)[0]
                        for i in range(con.dist.shape[0])])
    on_pad = jnp.isin(con.geom, pads).any(axis=1) & (con.dist < 0)
    pos, _ = scene.object_poses(layout, d)
    return dict(pad_force=jnp.max(jnp.where(on_pad, normal, 0.0)),
                pad_force_sum=jnp.sum(jnp.where(on_pad, normal, 0.0)),
                pad_bottom=d.geom_xpos[pads, 2].min() - layout.pad_half_height,
                obj_pos=pos)

  def run(pcfg, pad_floor):
    data = scene.initial_data(model, layout)
    data = scene.set_object_poses(
        layout, data, jnp.asarray(np.stack([TARGET, NEIGHBOUR]), jnp.float32),
        scene.yaw_quat(jnp.array([0.3, 0.3])), jnp.array([True, True]))
    position = jnp.array([TARGET[0], TARGET[1], 2 * CUBE_Z], jnp.float32)
    _, outcome, trace = primitives.execute_recorded(
        mjx_model, layout, pcfg, data, primitives.GRASP, position,
        jnp.float32(GRASP_AXIS), pad_floor, record)
    return outcome, trace

  default = primitives.PrimitiveConfig()
  unguarded = dataclasses.replace(default, max_press_depth=10.0)
  both = jax.jit(jax.vmap(lambda f: run(default, f)))(jnp.array([2 * CUBE_Z, 0.0]))
  both = jax.device_get(both)
  return dict(floor=jax.tree.map(lambda x: x[0], both),
              guard=jax.tree.map(lambda x: x[1], both),
              unguarded=jax.device_get(jax.jit(lambda: run(unguarded, 0.0))()),
              layout=layout, config=default)


def test_pad_floor_keeps_open_pads_off_a_neighbour(blocked_grasps):
  outcome, trace = blocked_grasps["floor"]
  # The pads never touch the neighbour's top (5 cm), servo overshoot included.
  assert trace["pad_bottom"].min() > 2 * CUBE_Z + 0.001
  moved = np.linalg.norm(trace["obj_pos"][-1] - trace["obj_pos"][0], axis=1)
  assert moved.max() < 0.002, moved
  # Closing above both cube tops grasps nothing, and says so.
  assert not bool(outcome.grasp_success) and bool(outcome.physics_ok)


def test_press_depth_limits_how_hard_a_blocked_grasp_presses(blocked_grasps):
  _, guarded = blocked_grasps["guard"]
  _, unguarded = blocked_grasps["unguarded"]
  b = blocked_grasps["config"].boundaries(blocked_grasps["config"].grasp_steps)
  close = slice(b[1], b[2])
  # Without a floor the pad lands on the neighbour either way and rests on its
  # top, ~4 cm above its command (the landing itself, at ~1 m/s, is a brief
  # ~250 N impact in both); through the close the limit decides how hard the
  # arm presses a 75 g cube into the table: the median of the close's steps,
  # measured ~23 N against ~81 N (pyramidal cones; elliptic 21.5 against 83).
  # Not its maximum: the largest single contact's normal force peaks briefly
  # where the cones differ (pyramidal 45 N, elliptic 29 N). Summed over the
  # pads' contacts the peak is the same ~153 N in both against 281-336 N
  # unguarded, which bounds a short hard press too.
  for trace in (guarded, unguarded):
    assert abs(trace["pad_bottom"][b[2] - 1] - 2 * CUBE_Z) < 0.004
  guarded_press = np.median(guarded["pad_force"][close])
  assert guarded_press < 35.0
  assert np.median(unguarded["pad_force"][close]) > 2.5 * guarded_press
  assert guarded["pad_force_sum"][close].max() < 220.0
  assert unguarded["pad_force_sum"][close].max() > 250.0


def test_grasp_height_clears_objects_under_the_pads_not_the_table(cube_scene):
  _, _, layout, _ = cube_scene
  cfg = primitives.PrimitiveConfig()
  def grasp_z(surface, pad_floor):
    point, _ = primitives._action_points(layout, cfg, jnp.array([0.0, 0.0, surface]), jnp.float32(pad_floor))
    return float(point[2])
  # Over bare table: grasp_depth below the surface, clamped at grasp_min_height.
  assert grasp_z(0.05, 0.0) == pytest.approx(cfg.grasp_min_height)
  assert grasp_z(0.10, 0.0) == pytest.approx(0.10 - cfg.grasp_depth)
  # A 5 cm neighbour under a pad lifts the pads' bottoms pad_clearance above it.
  bottom = grasp_z(0.05, 0.05) - layout.pad_half_height
  assert bottom == pytest.approx(0.05 + cfg.pad_clearance)


def test_execute_rejects_bad_position(cube_scene):
  _, _, layout, mjx_model = cube_scene
  ex = primitives.make_execute(layout)
  with pytest.raises(ValueError, match="position"):
    ex(mjx_model, None, 1, jnp.zeros(2), 0.0)


def test_primitive_config_validation():
  with pytest.raises(ValueError, match="grasp_steps"):
    primitives.PrimitiveConfig(grasp_steps=(10, 10, 10))
  cfg = primitives.PrimitiveConfig(grasp_steps=(10, 10, 10, 10),
                                   push_steps=(10, 20, 10, 5))
  assert cfg.num_steps == 45
  with pytest.raises(ValueError, match="max_press_depth"):
    primitives.PrimitiveConfig(max_press_depth=0.0)
  assert cfg.boundaries(cfg.grasp_steps) == (0, 10, 20, 30, 45)


# --- scene model and helpers (no MJX compile) ------------------------------


def test_scene_model_contents():
  model, layout = scene.build_model(scene.SceneConfig())
  assert layout.num_slots == len(objects.SHAPES)
  for body, shape in zip(layout.slot_body_ids, layout.slot_shapes):
    assert model.body_mass[body] == pytest.approx(objects.shape_mass(shape),
                                                  rel=1e-4)
  assert model.nmat >= 1
  # Only pads, objects and the table collide; arm links are visual only.
  colliding = {g for g in range(model.ngeom)
               if model.geom_contype[g] or model.geom_conaffinity[g]}
  expected = set(layout.pad_geom_ids) | {layout.table_geom_id}
  expected |= {g for ids in layout.slot_geom_ids for g in ids}
  assert colliding == expected
  # The pads do not collide with each other.
  l, r = layout.pad_geom_ids
  assert not (model.geom_contype[l] & model.geom_conaffinity[r]
              or model.geom_contype[r] & model.geom_conaffinity[l])
  # Masses and torque limits are the UR5's.
  arm_bodies = [model.body(f"link{i}").id for i in range(1, 7)]
  np.testing.assert_allclose(model.body_mass[arm_bodies], robot.LINK_MASSES)
  np.testing.assert_allclose(
      model.actuator_forcerange[np.asarray(layout.arm_actuators), 1],
      robot.TORQUE_LIMITS)


def test_parked_slots_rest_apart_outside_workspace():
  cfg = scene.SceneConfig()
  model, layout = scene.build_model(cfg)
  data = mujoco.MjData(model)
  data.qpos[:] = scene.home_qpos_numpy(model, layout)
  mujoco.mj_forward(model, data)
  # Parked objects touch only the table (no object-object or pad contacts).
  for c in data.contact[:data.ncon]:
    assert layout.table_geom_id in (c.geom1, c.geom2)
  park = np.asarray(layout.park_pos)
  assert np.all(np.abs(park[:, 0]) > cfg.workspace_size / 2)
  for _ in range(200):
    mujoco.mj_step(model, data)
  np.testing.assert_allclose(data.qpos[layout.slot_pos_index()], park,
                             atol=2e-3)


def test_object_pose_helpers_round_trip(cube_scene):
  cfg = scene.SceneConfig(object_pool=("cube", "plank", "arch"))
  model, layout = scene.build_model(cfg)
  data = scene.initial_data(model, layout)
  pos = jnp.array([[0.0, 0.0, 0.1], [0.1, 0.0, 0.1], [0.0, 0.1, 0.1]])
  quat = scene.yaw_quat(jnp.array([0.1, 0.2, 0.3]))
  active = jnp.array([True, False, True])
  data = scene.set_object_poses(layout, data, pos, 2 * quat, active)
  got_pos, got_quat = scene.object_poses(layout, data)
  np.testing.assert_allclose(got_pos[0], pos[0], atol=1e-6)
  np.testing.assert_allclose(got_pos[1], layout.park_pos[1], atol=1e-6)
  np.testing.assert_allclose(got_quat[2], quat[2], atol=1e-6)  # normalised
  np.testing.assert_array_equal(np.asarray(scene.object_active(layout, data)),
                                [True, False, True])
  data = jax.jit(scene.park_object, static_argnums=0)(layout, data, 2)
  got_pos, _ = scene.object_poses(layout, data)
  np.testing.assert_allclose(got_pos[2], layout.park_pos[2], atol=1e-6)
  unchanged = scene.park_object(layout, data, -1)
  np.testing.assert_array_equal(np.asarray(unchanged.qpos),
                                np.asarray(data.qpos))
  with pytest.raises(ValueError, match="N = 3"):
    scene.set_object_poses(layout, data, pos[:2], quat, active)


def test_sample_drop_poses():
  import dataclasses

  cfg = scene.SceneConfig()
  keys = jax.random.split(jax.random.PRNGKey(0), 16)
  n = jnp.arange(16) % 8
  extents = np.array([objects.shape_extents(s) for s in cfg.object_pool])
  heights, radius = extents[:, 2], 0.5 * np.hypot(extents[:, 0], extents[:, 1])
  tower_tops = []
  for stack in ("overlapping", "all"):
    c = dataclasses.replace(cfg, drop_stack=stack)
    sample = jax.jit(jax.vmap(lambda k, m: scene.sample_drop_poses(k, c, m)))
    pos, quat, active = map(np.asarray, sample(keys, n))
    np.testing.assert_array_equal(active.sum(1), np.asarray(n))
    assert np.all(np.abs(pos[..., :2]) <= cfg.drop_half_extent)
    np.testing.assert_allclose(np.linalg.norm(quat, axis=-1), 1.0, atol=1e-6)
    tops = []
    for p, a in zip(pos, active):
      lo, hi = p[a, 2] - heights[a] / 2, p[a, 2] + heights[a] / 2
      assert np.all(lo >= cfg.drop_clearance - 1e-6)
      if stack == "all":  # one tower: no two overlap vertically
        order = np.argsort(lo)
        assert np.all(lo[order][1:] >= hi[order][:-1] + cfg.drop_gap - 1e-6)
      else:
        # Two objects whose footprint circles overlap are apart vertically by the gap; every object rests at the
        # clearance or just above one it overlaps (nothing hangs higher than it must).
        xy, r = p[a, :2], radius[a]
        touch = np.linalg.norm(xy[:, None] - xy[None], axis=-1) < r[:, None] + r[None]
        for i in range(len(lo)):
          for j in range(len(lo)):
            if i != j and touch[i, j]:
              assert lo[i] >= hi[j] + cfg.drop_gap - 1e-6 or lo[j] >= hi[i] + cfg.drop_gap - 1e-6
          support = [hi[j] + cfg.drop_gap for j in range(len(lo)) if j != i and touch[i, j]]
          assert np.isclose(lo[i], cfg.drop_clearance) or np.isclose(lo[i], support, atol=1e-6).any()
      tops.append(hi.max() if a.any() else 0.0)
    tower_tops.append(np.asarray(tops))
  # Stacking only where footprints overlap starts the piles lower, never higher.
  assert np.all(tower_tops[0] <= tower_tops[1] + 1e-6) and tower_tops[0].sum() < 0.8 * tower_tops[1].sum()
  with pytest.raises(ValueError, match="drop_stack"):
    scene.SceneConfig(drop_stack="tower")


def test_scene_config_validation():
  with pytest.raises(ValueError, match="unknown shape"):
    scene.SceneConfig(object_pool=("cube", "banana"))
  with pytest.raises(ValueError, match="object_pool"):
    scene.SceneConfig(object_pool="cube")
  with pytest.raises(ValueError, match="-x side"):
    scene.SceneConfig(base_pos=(0.0, 0.0, 0.0))
  with pytest.raises(ValueError, match="workspace_size"):
    scene.SceneConfig(workspace_size=0.0)
  with pytest.raises(ValueError, match="max_finger_speed must be a number > 0 or None"):
    scene.SceneConfig(max_finger_speed=0.0)
  with pytest.raises(ValueError, match="max_object_speed must be a number"):
    scene.SceneConfig(max_object_speed=True)


def test_limit_velocities_caps_objects_and_fingers_and_keeps_nan():
  """The caps that keep violent contacts from spinning an object (or bouncing
  a finger) up to NaN: over-fast motion is scaled back along its own
  direction, slot by slot, slow motion and the arm are untouched, and NaN
  still reaches physics_ok."""
  cfg = scene.SceneConfig(object_pool=("cube", "plank"))
  model, layout = scene.build_model(cfg)  # MuJoCo only: the limiter needs no MJX compile
  data = scene.initial_data(model, layout)
  dof = layout.slot_dof_index()
  fin = np.asarray(layout.finger_dof_adr)
  arm = np.asarray(layout.arm_dof_adr)
  qvel = np.zeros(model.nv, np.float32)
  qvel[arm] = np.linspace(-2.0, 2.0, arm.size)  # the arm is never capped
  qvel[dof[0, :3]], qvel[dof[0, 3:]] = [6.0, 8.0, 0.0], [0.0, 300.0, 400.0]  # slot 0: too fast both ways
  qvel[dof[1, :3]], qvel[dof[1, 3:]] = [0.3, 0.0, -0.1], [1.0, 2.0, 0.0]  # slot 1: slow, untouched
  qvel[fin] = [3.0, -3.0]  # opening and closing
  out = np.asarray(scene.limit_velocities(layout, data.replace(qvel=jnp.asarray(qvel))).qvel)
  np.testing.assert_allclose(out[dof[0, :3]], np.array([6.0, 8.0, 0.0]) * cfg.max_object_speed / 10.0, rtol=1e-6)
  np.testing.assert_allclose(out[dof[0, 3:]], np.array([0.0, 300.0, 400.0]) * cfg.max_object_angular_speed / 500.0,
                             rtol=1e-6)
  np.testing.assert_array_equal(out[dof[1]], qvel[dof[1]])
  np.testing.assert_allclose(out[fin], [cfg.max_finger_speed, -cfg.max_finger_speed])
  rest = np.setdiff1d(np.arange(model.nv), np.r_[dof[0], fin])
  np.testing.assert_array_equal(out[rest], qvel[rest])

  blown = qvel.copy()
  blown[dof[0, 3]] = np.nan
  blown_out = np.asarray(scene.limit_velocities(layout, data.replace(qvel=jnp.asarray(blown))).qvel)
  assert np.isnan(blown_out[dof[0, 3:]]).all()
  assert scene.limit_velocities(None, data) is data  # None: uncapped, as settle(..., layout=None)


def test_settle_applies_the_velocity_caps(cube_scene):
  """settle caps after every step (the primitives' scan calls the same limiter after each mjx.step)."""
  cfg, model, layout, mjx_model = cube_scene
  data = scene.initial_data(model, layout)
  data = scene.set_object_poses(layout, data, jnp.array([[0.0, 0.0, 0.2]]), scene.yaw_quat(0.0)[None],
                                jnp.array([True]))  # in the air: no contact slows it
  dof = layout.slot_dof_index()[0]
  data = data.replace(qvel=data.qvel.at[dof[3:]].set(jnp.array([0.0, 0.0, 500.0])))
  capped = jax.jit(lambda d: scene.settle(mjx_model, d, 1, layout))(data)
  # One free-flight step barely slows a 500 rad/s spin; exactly the cap means the limiter ran.
  assert np.linalg.norm(np.asarray(capped.qvel)[dof[3:]]) == pytest.approx(cfg.max_object_angular_speed, rel=1e-5)
