"""Analytic UR5 IK / FK against MuJoCo's own forward kinematics."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_grasp.push_grasp import ik, scene


def _mujoco_tool_pose(model, layout, data, q):
  """World tool pose (site between the pads) from MuJoCo for joints q."""
  data.qpos[np.asarray(layout.arm_qpos_adr)] = q
  mujoco.mj_kinematics(model, data)
  pose = np.eye(4)
  pose[:3, :3] = data.site_xmat[layout.tool_site_id].reshape(3, 3)
  pose[:3, 3] = data.site_xpos[layout.tool_site_id]
  return pose


def _rotation_error_deg(r1, r2):
  cos = (np.trace(r1.T @ r2) - 1) / 2
  return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


@pytest.fixture(scope="module")
def cpu_scene(cube_scene):
  _, model, layout, _ = cube_scene
  return model, layout, mujoco.MjData(model)


def test_forward_kinematics_matches_mujoco(cpu_scene):
  model, layout, data = cpu_scene
  rng = np.random.default_rng(0)
  fk = jax.jit(jax.vmap(lambda q: ik.forward_kinematics(q, layout.tool_length)))
  qs = rng.uniform(-np.pi, np.pi, (20, 6))
  ours = np.asarray(fk(jnp.asarray(qs)))
  for q, pose in zip(qs, ours):
    ref = _mujoco_tool_pose(model, layout, data, q)
    np.testing.assert_allclose(pose[:3, 3] + layout.base_pos, ref[:3, 3],
                               atol=1e-5)
    np.testing.assert_allclose(pose[:3, :3], ref[:3, :3], atol=1e-5)


def test_ik_reaches_random_poses_within_tolerance(cpu_scene):
  """Random joint configs -> MuJoCo pose -> our IK -> MuJoCo pose again."""
  model, layout, data = cpu_scene
  rng = np.random.default_rng(1)
  qs = rng.uniform(-np.pi, np.pi, (40, 6))
  targets = np.stack([_mujoco_tool_pose(model, layout, data, q) for q in qs])
  base_frame = targets.copy()
  base_frame[:, :3, 3] -= layout.base_pos
  # Reference far from the truth (home), so IK must really search.
  solve = jax.jit(jax.vmap(
      lambda t: ik.inverse_kinematics(t, jnp.asarray(layout.home_qpos),
                                      layout.tool_length)))
  q_ik, ok = map(np.asarray, solve(jnp.asarray(base_frame, jnp.float32)))
  assert ok.all()
  for q, target in zip(q_ik, targets):
    got = _mujoco_tool_pose(model, layout, data, q)
    assert np.linalg.norm(got[:3, 3] - target[:3, 3]) < 1e-3
    assert _rotation_error_deg(got[:3, :3], target[:3, :3]) < 0.5


def test_ik_all_solutions_and_nearest_choice(cpu_scene):
  model, layout, data = cpu_scene
  q_true = np.array([0.4, -1.9, -1.7, -1.1, 1.4, 0.7])
  target = _mujoco_tool_pose(model, layout, data, q_true)
  target[:3, 3] -= layout.base_pos
  sols, valid = ik.inverse_kinematics_all(jnp.asarray(target, jnp.float32),
                                          layout.tool_length)
  sols, valid = np.asarray(sols), np.asarray(valid)
  assert valid.sum() == 8  # a generic pose well inside the reach: 8 branches
  fk = [np.asarray(ik.forward_kinematics(jnp.asarray(s), layout.tool_length))
        for s in sols]
  for pose in fk:
    np.testing.assert_allclose(pose, target, atol=2e-5)
  # Distinct branches, and the one nearest the true joints is the truth.
  assert len({tuple(np.round(s, 3)) for s in sols}) == 8
  q, ok = ik.inverse_kinematics(jnp.asarray(target, jnp.float32),
                                jnp.asarray(q_true + 0.05), layout.tool_length)
  assert bool(ok)
  np.testing.assert_allclose(np.asarray(q), q_true, atol=1e-4)


def test_ik_prefers_nearest_2pi_equivalent():
  q_true = np.array([0.4, -1.9, -1.7, -1.1, 1.4, -0.7])
  pose = ik.forward_kinematics(jnp.asarray(q_true), 0.1)
  ref = q_true + np.array([0, 0, 0, 0, 0, 2 * np.pi - 0.1])
  q, ok = ik.inverse_kinematics(pose, jnp.asarray(ref), 0.1)
  assert bool(ok)
  # Wrist 3 may turn +-2 pi: the solution near the reference is 2 pi away.
  np.testing.assert_allclose(np.asarray(q)[5], q_true[5] + 2 * np.pi,
                             atol=1e-4)


def test_whole_workspace_reachable_top_down(cube_scene):
  """Corners and centre, at grasp and approach heights, all 16 rotations.

  0.3 m covers a grasp approach 15 cm above a 15 cm pile (the far corners
  reach up to ~0.32 m with the base at its default place).
  """
  cfg, _, layout, _ = cube_scene
  half = cfg.workspace_size / 2
  points = [(x, y, z) for x in (-half, 0.0, half) for y in (-half, 0.0, half)
            for z in (0.018, 0.15, 0.3)]
  angles = np.arange(16) * 2 * np.pi / 16
  grid = np.array([(*p, a) for p in points for a in angles], np.float32)

  def solve(row):
    world = ik.top_down_pose(row[:3], row[3])
    pose = ik.world_to_base(world, jnp.asarray(layout.base_pos))
    q, ok = ik.inverse_kinematics(pose, jnp.asarray(layout.home_qpos),
                                  layout.tool_length)
    back = ik.forward_kinematics(q, layout.tool_length)
    return ok, jnp.linalg.norm(back[:3, 3] - pose[:3, 3]), q

  ok, err, q = map(np.asarray, jax.jit(jax.vmap(solve))(jnp.asarray(grid)))
  assert ok.all(), grid[~ok]
  assert err.max() < 1e-4
  # Every solution stays on the home posture's branch (elbow and wrist signs).
  home = np.asarray(layout.home_qpos)
  assert np.all(np.sign(q[:, 2]) == np.sign(home[2]))
  assert np.all(np.sign(q[:, 4]) == np.sign(home[4]))


def test_unreachable_pose_reports_not_ok():
  far = ik.top_down_pose(jnp.array([2.0, 0.0, 0.1]), 0.0)
  ref = jnp.zeros(6)
  q, ok = ik.inverse_kinematics(far, ref, 0.1)
  assert not bool(ok)
  np.testing.assert_array_equal(np.asarray(q), np.zeros(6))


def test_bad_shapes_raise():
  with pytest.raises(ValueError, match="6"):
    ik.forward_kinematics(jnp.zeros(5))
  with pytest.raises(ValueError, match="4, 4"):
    ik.inverse_kinematics_all(jnp.zeros((3, 4)))
