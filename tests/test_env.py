"""The push-grasp world end to end: jitted reset / step on a small scene (MuJoCo Playground style).

The pool is a cube and a plank (box geometry only), so the MJX step compiles fast; the other shapes are
exercised by tests/test_primitives.py and the oracle.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_grasp.push_grasp import env as env_lib
from mjx_grasp.push_grasp import scenarios as scen_lib
from mjx_grasp.push_grasp import scene as scene_lib
from mjx_grasp.push_grasp import heightmap as heightmap_lib
from mjx_grasp.push_grasp.heightmap import HeightmapConfig, world_to_pixel

RES = 32


@pytest.fixture(scope="module")
def small_env():
  cfg = env_lib.EnvConfig(scene=scene_lib.SceneConfig(object_pool=("cube", "plank")),
                          heightmap=HeightmapConfig(resolution=RES), num_objects=2, settle_steps=150,
                          rest_steps=600)  # the opt-in settling until rest, which these tests also exercise
  env = env_lib.PushGraspEnv(cfg)
  reset_to = jax.jit(jax.vmap(env.reset_to))
  step = jax.jit(jax.vmap(env.step, in_axes=(0, 0, None, None)))
  reset = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))
  return env, reset, reset_to, step


def _scene(env, cube_xy, plank_xy=(0.0, 0.12), cube_target=True):
  """Slot arrays for a cube and a plank resting on the table."""
  objs = [scen_lib.ScenarioObject(shape="cube", rgb=(0.9, 0.2, 0.2), pos=(*cube_xy, 0.025), euler=(0, 0, 0),
                                  target=cube_target),
          scen_lib.ScenarioObject(shape="plank", rgb=(0.5, 0.5, 0.5), pos=(*plank_xy, 0.0125), euler=(0, 0, 0),
                                  target=not cube_target)]
  scenario = scen_lib.Scenario(name="t", workspace_size=0.448, objects=tuple(objs))
  return scen_lib.scenario_to_slots(scenario, env.layout.slot_shapes)


def _batch(*slot_tuples):
  return [np.stack(x) for x in zip(*slot_tuples)]


def _action(prim, rot, rows, cols):
  n = len(rows)
  return env_lib.Action(primitive=jnp.full((n,), prim, jnp.int32), rotation=jnp.full((n,), rot, jnp.int32),
                        row=jnp.asarray(rows, jnp.int32), col=jnp.asarray(cols, jnp.int32))


def test_config_errors_name_the_field():
  with pytest.raises(ValueError, match="num_objects"):
    env_lib.EnvConfig(num_objects=0)
  with pytest.raises(ValueError, match="rest_steps"):
    env_lib.EnvConfig(rest_steps=-1)
  with pytest.raises(ValueError, match="rest_speed"):
    env_lib.EnvConfig(rest_speed=0.0)
  with pytest.raises(ValueError, match="settle_steps=130 must be a multiple of rest_block_steps=50"):
    env_lib.EnvConfig(settle_steps=130, rest_steps=600)
  assert env_lib.EnvConfig(settle_steps=130).settle_steps == 130  # rest_steps=0 (default): no constraint
  with pytest.raises(ValueError, match="workspace"):
    env_lib.EnvConfig(heightmap=HeightmapConfig(workspace_size=0.224))
  assert env_lib.EnvConfig().with_workspace(0.224).heightmap.workspace_size == 0.224


def test_random_reset_settles_without_nans(small_env):
  env, reset, _, _ = small_env
  state = reset(jax.random.split(jax.random.PRNGKey(0), 2), 2)
  assert bool(jnp.all(state.info["physics_ok"]))
  assert np.all(np.isfinite(np.asarray(state.data.qpos)))
  active = np.asarray(state.active)
  assert active.sum(1).tolist() == [2, 2]
  target = np.asarray(state.target_slot)
  assert all(active[i, target[i]] for i in range(2))
  # Settled objects are at rest (the reset settles on until nothing moves) and on the table: the depth map peaks
  # at the tallest resting height.
  moving = jax.vmap(lambda d, a: scene_lib.objects_moving(env.layout, d, a, env.config.rest_speed,
                                                         env.config.rest_angular_speed))(state.data, state.active)
  assert not np.any(np.asarray(moving))
  depth_max = np.asarray(state.obs.depth).max(axis=(1, 2))
  assert np.all(depth_max > 0.02) and np.all(depth_max < 0.06), depth_max
  assert np.all(np.asarray(state.obs.target_mask).sum(axis=(1, 2)) > 0)
  # Different keys give different scenes; the target has its own colour.
  assert not np.allclose(np.asarray(state.data.qpos[0]), np.asarray(state.data.qpos[1]))
  rgb = np.asarray(state.slot_rgb)
  for i in range(2):
    others = [s for s in range(env.num_slots) if s != target[i]]
    assert all(not np.allclose(rgb[i, target[i]], rgb[i, s]) for s in others)


def test_settle_until_rest_takes_no_steps_at_rest_and_settles_a_drop(small_env):
  env = small_env[0]
  pos, quat, _, active, _ = _scene(env, (0.0, -0.1))
  dropped = np.array(pos)
  dropped[0, 2] += 0.1  # the cube 10 cm above its resting height, falling after 20 steps (speed is the test)

  def settle_one(p, q, a):
    data = scene_lib.settle(env.mjx_model, scene_lib.set_object_poses(env.layout, env._data0, p, q, a), 20,
                            env.layout)
    return scene_lib.settle_until_rest(env.mjx_model, data, env.layout, a, max_steps=300)

  settle = jax.jit(jax.vmap(settle_one))
  data, steps = settle(np.stack([pos, dropped]), np.stack([quat, quat]), np.stack([active, active]))
  # Vmapped, both scenes run the slowest one's blocks, but the resting one counts none and keeps its state.
  assert int(steps[0]) == 0 and 0 < int(steps[1]) <= 300 and int(steps[1]) % 50 == 0, steps
  np.testing.assert_allclose(np.asarray(data.qpos[0])[env.layout.slot_pos_index()], pos, atol=1e-3)
  moving = jax.vmap(lambda d, a: scene_lib.objects_moving(env.layout, d, a, 0.05, 1.0))(data, np.stack([active] * 2))
  assert not np.any(np.asarray(moving))
  cube_z = np.asarray(data.qpos[1])[env.layout.slot_pos_index()][0, 2]
  assert abs(cube_z - 0.025) < 2e-3, cube_z  # fell and came to rest on the table
  with pytest.raises(ValueError, match="block_steps"):
    scene_lib.settle_until_rest(env.mjx_model, env._data0, env.layout, active, max_steps=100, block_steps=0)
  with pytest.raises(ValueError, match="min_steps"):
    scene_lib.settle_until_rest(env.mjx_model, env._data0, env.layout, active, max_steps=100, min_steps=70)


def test_grasp_on_target_succeeds_and_ends_episode(small_env):
  env, _, reset_to, step = small_env
  slots = _batch(_scene(env, (0.0, 0.0)), _scene(env, (0.05, -0.05)))
  state = reset_to(jax.random.split(jax.random.PRNGKey(1), 2), *slots)
  rows, cols = zip(*[world_to_pixel(x, y, env.config.heightmap) for x, y in [(0.0, 0.0), (0.05, -0.05)]])
  after = step(state, _action(1, 0, rows, cols), None, env.default_reward_weights())
  np.testing.assert_array_equal(np.asarray(after.info["grasp_success"]), [1.0, 1.0])
  np.testing.assert_array_equal(np.asarray(after.info["target_grasped"]), [1.0, 1.0])
  np.testing.assert_allclose(np.asarray(after.reward), [1.0, 1.0])
  assert bool(jnp.all(after.done))
  cube_slot = env.layout.slot_shapes.index("cube")
  assert not bool(jnp.any(after.active[:, cube_slot]))  # the grasped cube left the workspace
  assert float(jnp.abs(after.obs.target_mask).sum()) == 0.0


def test_grasp_on_empty_table_fails_and_push_moves_target(small_env):
  env, _, reset_to, step = small_env
  slots = _batch(_scene(env, (0.0, 0.0)), _scene(env, (0.0, 0.0)))
  state = reset_to(jax.random.split(jax.random.PRNGKey(2), 2), *slots)
  hm = env.config.heightmap
  # Scene 0: grasp an empty spot. Scene 1 (same scene): push from 6 cm at -x towards +x (rotation 0) through the cube.
  r0, c0 = world_to_pixel(-0.15, -0.15, hm)
  r1, c1 = world_to_pixel(-0.07, 0.0, hm)
  grasp = step(state, _action(1, 0, [r0, r0], [c0, c0]), None, env.default_reward_weights())
  assert float(grasp.info["grasp_success"][0]) == 0.0 and float(grasp.reward[0]) == 0.0
  push = step(state, _action(0, 0, [r1, r1], [c1, c1]), None, env.default_reward_weights())
  cube_slot = env.layout.slot_shapes.index("cube")
  before = np.asarray(scene_lib.object_poses(env.layout, jax.tree.map(lambda x: x[1], state.data))[0][cube_slot])
  moved = np.asarray(scene_lib.object_poses(env.layout, jax.tree.map(lambda x: x[1], push.data))[0][cube_slot])
  assert moved[0] - before[0] > 0.01, (before, moved)  # moved along +x
  assert abs(moved[1] - before[1]) < 0.02
  assert float(push.info["push_touched_target"][1]) == 1.0
  assert float(push.reward[1]) >= 0.25
  assert not bool(push.done[1])
  assert int(push.num_actions[1]) == 1


def test_pad_floor_reads_the_surface_under_the_open_pads(small_env):
  env = small_env[0]
  hm = env.config.heightmap
  # A 4 cm ledge 5-7 cm along +x of the grasp point: under the pads when the
  # jaw axis is along x (either way round), clear of them across it.
  rows, cols = np.meshgrid(np.arange(RES), np.arange(RES), indexing="ij")
  x, y = (np.asarray(v) for v in heightmap_lib.pixel_to_world(rows, cols, hm))
  depth = np.where((x > 0.05) & (x < 0.07) & (np.abs(y) < 0.02), 0.04, 0.0)
  obs = env_lib.Observation(colour=jnp.zeros((RES, RES, 3)), depth=jnp.asarray(depth, jnp.float32),
                            target_mask=jnp.zeros((RES, RES)))
  r, c = world_to_pixel(0.0, 0.0, hm)
  floor = jax.jit(jax.vmap(env.pad_floor, in_axes=(None, 0)))
  got = floor(obs, _action(1, 0, [r] * 3, [c] * 3).replace(rotation=jnp.array([0, 8, 4])))
  np.testing.assert_allclose(np.asarray(got), [0.04, 0.04, 0.0])
  # At the map's corner the pads hang over the edge: the surface there counts as the table.
  assert float(floor(obs, _action(1, 4, [0], [0]))[0]) == 0.0


def test_batch_equals_single_scenes(small_env):
  """A scene's result does not depend on the other scenes of its batch (vmap = independent scenes).

  Compared within one compiled batch size (a new batch size would recompile the MJX step): (a, b), (b, a), (a, a).
  """
  env, _, reset_to, step = small_env
  a = _scene(env, (0.0, 0.0))
  b = _scene(env, (0.05, 0.02), plank_xy=(-0.1, -0.1))
  keys = jax.random.split(jax.random.PRNGKey(3), 2)

  def run(pair, rows, cols):
    return step(reset_to(keys, *_batch(*pair)), _action(1, 4, rows, cols), None, env.default_reward_weights())

  ab = run((a, b), [10, 20], [12, 18])
  ba = run((b, a), [20, 10], [18, 12])
  aa = run((a, a), [10, 10], [12, 12])
  for (s1, i), (s2, j) in [((ab, 0), (ba, 1)), ((ab, 1), (ba, 0)), ((ab, 0), (aa, 1))]:
    np.testing.assert_allclose(np.asarray(s1.obs.depth[i]), np.asarray(s2.obs.depth[j]), atol=1e-5)
    np.testing.assert_allclose(np.asarray(s1.data.qpos[i]), np.asarray(s2.data.qpos[j]), atol=1e-5)
    assert float(s1.reward[i]) == float(s2.reward[j])
  assert not np.allclose(np.asarray(ab.obs.depth[0]), np.asarray(ab.obs.depth[1]))


def test_reset_draws_a_share_of_scenes_from_a_scenario_bank(tmp_path):
  """With ``scenario_dir``, a share of resets starts from its scenes, turned and moved as a whole; the rest drop."""
  pressed = scen_lib.Scenario(name="pressed", workspace_size=0.448, objects=(
      scen_lib.ScenarioObject("cube", (1.0, 0.0, 0.0), (0.0, 0.0, 0.025), (0, 0, 0), True),
      scen_lib.ScenarioObject("plank", (0.5, 0.5, 0.5), (0.0, 0.0505, 0.0125), (0, 0, 0))))
  scen_lib.save_scenario(str(tmp_path / "pressed.json"), pressed)
  cfg = env_lib.EnvConfig(scene=scene_lib.SceneConfig(object_pool=("cube", "plank")),
                          heightmap=HeightmapConfig(resolution=RES), num_objects=2, settle_steps=100,
                          scenario_dir=str(tmp_path), scenario_fraction=0.5)
  env = env_lib.PushGraspEnv(cfg)
  state = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(jax.random.split(jax.random.PRNGKey(4), 8), 2)
  assert bool(jnp.all(state.info["physics_ok"])) and not bool(jnp.any(state.done))
  pos, _ = jax.vmap(lambda d: scene_lib.object_poses(env.layout, d))(state.data)
  pos = np.asarray(pos)
  cube, plank = env.layout.slot_shapes.index("cube"), env.layout.slot_shapes.index("plank")
  # The file's scene: the plank flat against the cube's side, the cube the target. A drop piles them at random.
  gap = np.linalg.norm(pos[:, cube, :2] - pos[:, plank, :2], axis=1)
  from_bank = (np.abs(gap - 0.0505) < 0.003) & (np.abs(pos[:, plank, 2] - 0.0125) < 0.002)
  assert 2 <= from_bank.sum() <= 6, (gap, pos[:, plank, 2])  # both sources drawn (this seed: a fixed mix)
  assert np.all(np.asarray(state.target_slot)[from_bank] == cube)
  # Turned and moved: the bank's scenes differ in place and in the direction from cube to plank.
  where = pos[from_bank, cube, :2]
  assert np.ptp(where, axis=0).max() > 0.02
  direction = np.arctan2(*(pos[from_bank, plank, :2] - pos[from_bank, cube, :2]).T[::-1])
  assert np.ptp(np.unwrap(direction)) > 0.3


def test_the_learners_push_direction_on_the_heightmap_is_the_worlds(small_env):
  """`dqn.push_direction_pixels` (inward exploratory pushes) follows `env.action_angle` and the heightmap's axes."""
  from mjx_grasp.agents import dqn

  env = small_env[0]
  hm = env.config.heightmap
  row, col = RES // 2, RES // 2
  x, y = heightmap_lib.pixel_to_world(row, col, hm)
  for k in range(env.num_rotations):
    angle = float(env.action_angle(env_lib.Action(primitive=0, rotation=k, row=row, col=col)))
    reach = 5 * hm.pixel_size  # five pixels along the push
    moved = world_to_pixel(x + reach * np.cos(angle), y + reach * np.sin(angle), hm)
    d_row, d_col = (float(v) for v in dqn.push_direction_pixels(jnp.int32(k), env.num_rotations))
    np.testing.assert_allclose((moved[0] - row, moved[1] - col), (5 * d_row, 5 * d_col), atol=1.0)
