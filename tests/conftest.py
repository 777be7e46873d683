"""Shared, session-scoped fixtures: MJX compiles cost 10-60 s on CPU, so every
test that needs a compiled scene or primitive reuses these."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile

import jax
import jax.numpy as jnp
import pytest
from mujoco import mjx

from experiments.common import CACHE_ENV
from mjx_grasp.push_grasp import primitives, scene

# The command-line tools turn JAX's persistent compilation cache on (experiments/common.py). The tests' runs, in
# this process and in the subprocesses they start, share one folder of their own, never the user's ~/.cache.
if CACHE_ENV not in os.environ:
  os.environ[CACHE_ENV] = tempfile.mkdtemp(prefix="mjx_grasp_test_cache_")
  atexit.register(shutil.rmtree, os.environ[CACHE_ENV], True)


@pytest.fixture(scope="session")
def cube_scene():
  """(SceneConfig, MjModel, SceneLayout, mjx.Model) with one cube slot."""
  cfg = scene.SceneConfig(object_pool=("cube",))
  model, layout = scene.build_model(cfg)
  return cfg, model, layout, mjx.put_model(model)


@pytest.fixture(scope="session")
def cube_primitive(cube_scene):
  """Jitted single-scene and batched runners of one primitive on the cube scene.

  ``run(primitive_id, cube_pos (3,), cube_yaw, active, position (3,), angle)``
  places the cube (at rest height, no settling, so only one scan compiles),
  executes the primitive and returns (data_before, data_after, outcome).
  """
  _, model, layout, mjx_model = cube_scene
  execute = primitives.make_execute(layout, primitives.PrimitiveConfig())

  def run(primitive_id, cube_pos, cube_yaw, active, position, angle):
    data = scene.initial_data(model, layout)
    data = scene.set_object_poses(layout, data, cube_pos[None],
                                  scene.yaw_quat(cube_yaw)[None],
                                  jnp.reshape(active, (1,)))
    after, outcome = execute(mjx_model, data, primitive_id, position, angle)
    return data, after, outcome

  return jax.jit(run), jax.jit(jax.vmap(run))


@pytest.fixture(scope="session")
def sliding_pair():
  """(MjModel, SceneLayout, mjx.Model, data): a cube and a plank settled on the table, then the cube (slot 0) given
  0.4 m/s along x, not yet stepped: contacts resting, sliding and in every zone of the friction cone."""
  import numpy as np

  cfg = scene.SceneConfig(object_pool=("cube", "plank"), cone="elliptic")  # the cones mjx_solver's Hessian is for
  model, layout = scene.build_model(cfg)
  m = mjx.put_model(model)
  pos, quat, active = scene.sample_drop_poses(jax.random.PRNGKey(3), cfg, 2)
  d = scene.set_object_poses(layout, scene.initial_data(model, layout), pos, quat, active)
  d = jax.jit(lambda d: scene.settle(m, d, 100, layout))(d)
  slide = np.zeros(model.nv, np.float32)
  slide[layout.slot_dof_adr[0]] = 0.4
  return model, layout, m, d.replace(qvel=d.qvel + slide)
