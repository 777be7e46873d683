"""`experiments.scenario_oracle`: scripted centre grasps and pushes by physics on a scenario file, at a small size."""

import json
import os

import jax.numpy as jnp
import numpy as np
import pytest

from experiments import scenario_oracle
from mjx_grasp.agents import dqn

SCENARIOS = os.path.join(os.path.dirname(__file__), "..", "experiments", "scenarios")


def test_a_lone_cube_is_grasped_directly_and_pushed_on_bare_table(tmp_path):
  folder = tmp_path / "scenes"
  folder.mkdir()
  src = os.path.join(SCENARIOS, "easy", "easy_01_single_cube.json")
  (folder / "easy_01_single_cube.json").write_text(open(src).read())
  out = str(tmp_path / "oracle.json")

  assert scenario_oracle.main(["--scenarios", str(folder), "--config", "smoke", "--trials", "1", "--out", out]) == 0

  result = json.load(open(out))
  s = result["scenarios"]["easy_01_single_cube"]
  assert s["trials"] == 1
  # Alone on the table a centre grasp takes the cube: for most of the 8 jaw axes (the diagonal ones close on
  # its corners).
  assert s["direct_grasp_success"] == 1.0
  assert s["direct_grasp_axes_that_work"] >= 0.5
  # Every push starts on bare table within its stroke of the cube and runs through it: it moves the cube (the
  # reward's touch needs a change) and crosses it.
  assert s["pushes_changing_the_scene"] == 1.0
  assert s["pushes_touching_the_target"] >= 0.9
  assert s["pushes_losing_the_target"] == 0.0
  assert s["push_then_grasp_success"] == 1.0
  assert os.path.exists(os.path.splitext(out)[0] + ".md")


def test_clear_push_starts_walk_back_to_bare_table():
  # One 3 x 3 block of height 0.05 in the middle of a 16 x 16 map; pushes of rotation 0 run along +col.
  depth = np.zeros((1, 16, 16), np.float32)
  depth[0, 7:10, 7:10] = 0.05
  anchor = jnp.array([8 * 16 + 8], jnp.int32)  # the block's centre
  start = int(dqn.clear_push_starts(anchor, jnp.asarray(depth), jnp.array([0], jnp.int32), 16, 16, 1)[0])
  row, col = divmod(start, 16)
  # Walking against +col from col 8: col 7 is the block, col 6 is next to it, col 5 is the first with no block
  # pixel within one pixel.
  assert (row, col) == (8, 5)
  # Rotation 4 pushes along +row: the walk goes up the rows instead.
  start = int(dqn.clear_push_starts(anchor, jnp.asarray(depth), jnp.array([4], jnp.int32), 16, 16, 1)[0])
  assert divmod(start, 16) == (5, 8)


def test_the_oracle_refuses_a_bad_setting(tmp_path):
  with pytest.raises(ValueError, match="--trials"):
    scenario_oracle.run(str(tmp_path), trials=0)
  with pytest.raises(ValueError, match="--clearance"):
    scenario_oracle.run(str(tmp_path), clearance=0.0)
