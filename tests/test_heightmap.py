"""Heightmap renderer: analytic heights, MuJoCo's own ray caster, vmap."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_grasp.push_grasp import heightmap as hm
from mjx_grasp.push_grasp import objects

# Every shape once, plus a second cube: exercises boxes, meshes and the arch's
# six parts in one compiled renderer.
POOL = ("cube", "cube", "plank", "pillar", "prism", "arch", "disc",
        "half_cylinder", "cylinder")
# Reduced resolution keeps the mj_ray loop and the compile short; the pixel
# formula is the same at any resolution.
SMALL = hm.HeightmapConfig(resolution=64)


def _quat_from_euler(rx, ry, rz):
  """(w, x, y, z) of R = Rx(rx) Ry(ry) Rz(rz)."""
  def axis_quat(angle, axis):
    q = np.zeros(4)
    q[0] = np.cos(angle / 2)
    q[1 + axis] = np.sin(angle / 2)
    return q
  out = np.zeros(4)
  mujoco.mju_mulQuat(out, axis_quat(rx, 0), axis_quat(ry, 1))
  res = np.zeros(4)
  mujoco.mju_mulQuat(res, out, axis_quat(rz, 2))
  return res


def _mjcf(pool, pos, quat):
  """A MuJoCo model with each slot's convex parts as box / mesh geoms."""
  assets, bodies = [], []
  for i, (name, p, q) in enumerate(zip(pool, pos, quat)):
    geoms = []
    for j, part in enumerate(objects.shape_parts(name)):
      if part.is_box:
        size = " ".join(f"{v:.9g}" for v in part.box_half_size)
        c = " ".join(f"{v:.9g}" for v in part.box_center)
        geoms.append(f'<geom type="box" size="{size}" pos="{c}"/>')
      else:
        verts = " ".join(f"{v:.9g}" for v in part.vertices.ravel())
        assets.append(f'<mesh name="m{i}_{j}" vertex="{verts}"/>')
        geoms.append(f'<geom type="mesh" mesh="m{i}_{j}"/>')
    ps = " ".join(f"{v:.9g}" for v in p)
    qs = " ".join(f"{v:.9g}" for v in q)
    bodies.append(f'<body pos="{ps}" quat="{qs}">{"".join(geoms)}</body>')
  return f"""<mujoco><asset>{''.join(assets)}</asset><worldbody>
    <geom name="table" type="plane" size="1 1 0.1"/>
    {''.join(bodies)}</worldbody></mujoco>"""


def _mj_ray_heights(pool, pos, quat, cfg):
  """Height per pixel centre from MuJoCo's CPU `mj_ray`, cast straight down."""
  model = mujoco.MjModel.from_xml_string(_mjcf(pool, pos, quat))
  data = mujoco.MjData(model)
  mujoco.mj_forward(model, data)
  res = cfg.resolution
  rows, cols = np.meshgrid(np.arange(res), np.arange(res), indexing="ij")
  xs, ys = hm.pixel_to_world(rows, cols, cfg)
  out = np.zeros((res, res))
  geomid = np.zeros(1, np.int32)
  down = np.array([0.0, 0.0, -1.0])
  for r in range(res):
    for c in range(res):
      dist = mujoco.mj_ray(model, data, np.array([xs[r, c], ys[r, c], 1.0]),
                           down, None, 1, -1, geomid)
      if dist >= 0 and geomid[0] != 0:  # geom 0 is the table
        out[r, c] = 1.0 - dist
  return np.maximum(out, 0.0)


@pytest.fixture(scope="module")
def render_small():
  return jax.jit(hm.make_renderer(POOL, SMALL))


def _rgb(n):
  return np.linspace(0.1, 0.9, 3 * n).reshape(n, 3)


def _scattered_scene(rng, tilt):
  """Slots on a 3 x 3 grid (jittered), random yaw, optional random tilt."""
  n = len(POOL)
  grid = np.array([(x, y) for y in (-0.13, 0.0, 0.13) for x in (-0.13, 0.0, 0.13)])
  pos = np.zeros((n, 3))
  pos[:, :2] = grid[:n] + rng.uniform(-0.01, 0.01, (n, 2))
  quat = np.zeros((n, 4))
  for i, name in enumerate(POOL):
    angles = rng.uniform(-np.pi, np.pi, 3) * np.array([tilt, tilt, 1.0])
    quat[i] = _quat_from_euler(*angles)
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat[i])
    lowest = (objects.shape_vertices(name) @ mat.reshape(3, 3).T)[:, 2].min()
    pos[i, 2] = -lowest + rng.uniform(0.0, 0.01)
  return pos, quat


def test_pixel_world_round_trip():
  cfg = hm.HeightmapConfig()
  x, y = hm.pixel_to_world(0, 0, cfg)
  np.testing.assert_allclose([x, y], [-0.224 + 0.001, -0.224 + 0.001])
  x, y = hm.pixel_to_world(10, 200, cfg)  # columns run along +x, rows along +y
  np.testing.assert_allclose([x, y], [-0.224 + 200.5 * 0.002, -0.224 + 10.5 * 0.002])
  rows, cols = np.meshgrid(np.arange(224), np.arange(224), indexing="ij")
  back = hm.world_to_pixel(*hm.pixel_to_world(rows, cols, cfg), cfg)
  np.testing.assert_array_equal(back[0], rows)
  np.testing.assert_array_equal(back[1], cols)
  jr, jc = hm.world_to_pixel(jnp.float32(0.0005), jnp.float32(-0.2235), cfg)
  assert (int(jr), int(jc)) == (0, 112)


def test_axis_aligned_cube_exact_heights():
  cfg = hm.HeightmapConfig()  # the real 224 x 224 at 2 mm / pixel
  render = jax.jit(hm.make_renderer(("cube", "plank"), cfg))
  # Centres off the pixel grid so no face passes through a pixel centre.
  pos = np.array([[0.0303, -0.0507, 0.025], [-0.1, 0.1, 0.5]])
  quat = np.array([[1.0, 0, 0, 0], [1.0, 0, 0, 0]])
  rgb = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
  out = render(pos, quat, rgb, np.array([True, False]), 0)
  rows, cols = np.meshgrid(np.arange(224), np.arange(224), indexing="ij")
  x, y = hm.pixel_to_world(rows, cols, cfg)
  inside = (np.abs(x - pos[0, 0]) < 0.025) & (np.abs(y - pos[0, 1]) < 0.025)
  assert inside.sum() == 25 * 25
  depth = np.asarray(out.depth)
  np.testing.assert_allclose(depth[inside], 0.05, atol=1e-6)
  assert np.all(depth[~inside] == 0.0)  # the inactive plank is invisible
  np.testing.assert_array_equal(np.asarray(out.target_mask), inside.astype(np.float32))
  colour = np.asarray(out.colour)
  np.testing.assert_allclose(colour[inside], np.tile([1.0, 0, 0], (625, 1)), atol=1e-6)
  np.testing.assert_allclose(colour[~inside][0], cfg.table_rgb, atol=1e-6)
  # No target: empty mask, same depth.
  out2 = render(pos, quat, rgb, np.array([True, False]), -1)
  assert float(out2.target_mask.sum()) == 0.0
  np.testing.assert_array_equal(np.asarray(out2.depth), depth)


def test_rotated_and_tilted_analytic_heights():
  cfg = hm.HeightmapConfig()
  render = jax.jit(hm.make_renderer(("plank", "prism"), cfg))
  yaw = 0.3
  pos = np.array([[0.05, 0.05, 0.0125], [-0.1, -0.1, 0.0245]])
  quat = np.array([_quat_from_euler(0, 0, yaw), _quat_from_euler(np.pi / 2, 0, 0)])
  out = render(pos, quat, np.ones((2, 3)), np.array([True, True]), 1)
  rows, cols = np.meshgrid(np.arange(224), np.arange(224), indexing="ij")
  x, y = hm.pixel_to_world(rows, cols, cfg)
  depth = np.asarray(out.depth)
  # Plank yawed by 0.3 rad: flat top at 0.025 inside its rotated footprint.
  u = np.cos(yaw) * (x - 0.05) + np.sin(yaw) * (y - 0.05)
  v = -np.sin(yaw) * (x - 0.05) + np.cos(yaw) * (y - 0.05)
  plank = (np.abs(u) < 0.05 - 1e-4) & (np.abs(v) < 0.025 - 1e-4)
  np.testing.assert_allclose(depth[plank], 0.025, atol=1e-6)
  # Prism rolled 90 deg about x: local (x, y, z) -> world (x, -z, y), so the
  # prism lies on a triangular face, its triangle in the world x-y plane, with
  # a flat top 0.025 (half its extrusion) above its centre.
  lx = x + 0.1
  ly = y + 0.1
  local_z = -ly
  inside_tri = (local_z >= -0.0245 + 1e-4) & (
      np.abs(lx) <= 0.0465 * (0.0245 - local_z) / 0.049 - 1e-4)
  np.testing.assert_allclose(depth[inside_tri], 0.0245 + 0.025, atol=1e-6)
  np.testing.assert_array_equal(np.asarray(out.target_mask) > 0, depth > 0.03)
  # An upright prism: the roof rises linearly to the apex ridge.
  out = render(pos, np.array([quat[0], [1.0, 0, 0, 0]]), np.ones((2, 3)),
               np.array([False, True]), 1)
  depth = np.asarray(out.depth)
  ridge = 0.0245 + 0.0245 - 0.049 * np.abs(lx) / 0.0465
  inside = (np.abs(lx) < 0.0465 - 1e-3) & (np.abs(ly) < 0.025 - 1e-4)
  np.testing.assert_allclose(depth[inside], ridge[inside], atol=1e-6)


@pytest.mark.parametrize("seed,tilt", [(0, 0.0), (1, 1.0)])
def test_matches_mujoco_mj_ray(render_small, seed, tilt):
  """Heights within 1 mm of MuJoCo's own CPU ray caster, every pixel.

  Poses are random (off the pixel grid), so no pixel centre lies within
  float rounding of a vertical face or edge; on such a pixel the two casters
  may legitimately disagree, which is why fixed poses are avoided here.
  """
  rng = np.random.default_rng(seed)
  pos, quat = _scattered_scene(rng, tilt)
  out = render_small(pos, quat, _rgb(len(POOL)), np.ones(len(POOL), bool), 0)
  expected = _mj_ray_heights(POOL, pos, quat, SMALL)
  depth = np.asarray(out.depth)
  assert (expected > 0).sum() > 200  # the scene is really there
  err = np.abs(depth - expected)
  assert err.max() < 1e-3, f"max error {err.max()} m at {np.unravel_index(err.argmax(), err.shape)}"


def test_inactive_and_overlap_rules(render_small):
  n = len(POOL)
  pos = np.zeros((n, 3))
  pos[:, 0] = 1.0  # parked outside the workspace
  pos[0] = [0.0, 0.0, 0.025]
  pos[1] = [0.0, 0.0, 0.075]  # a second cube stacked on the first
  quat = np.tile([1.0, 0, 0, 0], (n, 1))
  active = np.ones(n, bool)
  rgb = _rgb(n)
  out = render_small(pos, quat, rgb, active, 0)
  centre = SMALL.resolution // 2
  assert float(out.depth[centre, centre]) == pytest.approx(0.1, abs=1e-6)
  np.testing.assert_allclose(out.colour[centre, centre], rgb[1], atol=1e-6)
  assert float(out.target_mask.sum()) == 0.0  # the target is covered
  active[1] = False
  out = render_small(pos, quat, rgb, active, 0)
  assert float(out.depth[centre, centre]) == pytest.approx(0.05, abs=1e-6)
  assert float(out.target_mask[centre, centre]) == 1.0
  assert float(out.depth.sum()) > 0 and float(out.depth.max()) < 0.051
  # An object sunk fully below the table is not seen.
  pos[0, 2] = -0.03
  out = render_small(pos, quat, rgb, active, 0)
  assert float(out.depth.max()) == 0.0


def test_vmap_equals_single_renders():
  # A smaller pool than POOL (still boxes, meshes and the multi-part arch):
  # the vmapped renderer is compiled separately, and compile time grows with
  # the number of slots and planes.
  pool = ("cube", "arch", "cylinder", "cube")
  cfg = hm.HeightmapConfig(resolution=48)
  rng = np.random.default_rng(3)
  pos = np.zeros((3, 4, 3))
  pos[..., :2] = rng.uniform(-0.08, 0.08, (3, 4, 2))
  pos[..., 2] = rng.uniform(0.02, 0.06, (3, 4))
  quat = rng.normal(size=(3, 4, 4))
  rgb = rng.uniform(size=(3, 4, 3))
  active = np.array([[True, True, True, False], [True, False, True, True],
                     [False, True, True, True]])
  target = np.array([0, 3, -1])
  render = hm.make_renderer(pool, cfg)
  batched = jax.jit(jax.vmap(render))(pos, quat, rgb, active, target)
  single_fn = jax.jit(render)
  for b in range(3):
    single = single_fn(pos[b], quat[b], rgb[b], active[b], target[b])
    assert float(single.depth.max()) > 0.02
    for field in ("depth", "colour", "target_mask"):
      np.testing.assert_allclose(getattr(batched, field)[b], getattr(single, field),
                                 atol=1e-6, err_msg=field)
  assert float(batched.target_mask[2].sum()) == 0.0


def test_depth_noise_and_errors():
  cfg = hm.HeightmapConfig(resolution=16, depth_noise=0.002)
  render = jax.jit(hm.make_renderer(("cube",), cfg))
  args = (np.array([[0.0, 0.0, 0.025]]), np.array([[1.0, 0, 0, 0]]),
          np.ones((1, 3)), np.array([True]), 0)
  with pytest.raises(ValueError, match="rng"):
    render(*args)
  noisy = render(*args, rng=jax.random.PRNGKey(0))
  assert float(noisy.depth.min()) >= 0.0
  clean = jax.jit(hm.make_renderer(("cube",), hm.HeightmapConfig(resolution=16)))(*args)
  diff = np.asarray(noisy.depth - clean.depth)
  assert 0.0005 < diff.std() < 0.004
  with pytest.raises(ValueError, match="unknown shape 'sphere'"):
    hm.make_renderer(("cube", "sphere"))
  with pytest.raises(ValueError, match="pass shape \\(1, 3\\)"):
    render(np.zeros((2, 3)), *args[1:], rng=jax.random.PRNGKey(0))
  with pytest.raises(ValueError, match="resolution"):
    hm.HeightmapConfig(resolution=0)
