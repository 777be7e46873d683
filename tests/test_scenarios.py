"""Scenario files: shipped sets, round trips, VPG/GIT import, clear errors."""

from __future__ import annotations

import dataclasses
import json
import math
import os

import jax
import mujoco
import numpy as np
import pytest

from mjx_grasp.push_grasp import heightmap as hm
from mjx_grasp.push_grasp import objects
from mjx_grasp.push_grasp import scenarios as sc

ROOT = os.path.join(os.path.dirname(__file__), "..", "experiments", "scenarios")
HARD, EASY, FORMATS, TRAIN_CPU, TRAIN_PAPER = (os.path.join(ROOT, d) for d in
                                               ("hard", "easy", "formats", "train_cpu", "train_paper"))
CPU_POOL = ("cube", "cube", "plank", "cylinder")  # experiments.configs.cpu()'s object pool
# experiments/gpu_run.sh's POOL for the `paper` runs (the shapes of the four hard scenarios they evaluate on)
PAPER_RUN_POOL = ("cube", "plank", "pillar", "cylinder", "cube", "plank", "pillar")


def _all_scenarios():
  return (sc.load_scenarios(HARD) + sc.load_scenarios(EASY) + sc.load_scenarios(FORMATS)
          + sc.load_scenarios(TRAIN_CPU) + sc.load_scenarios(TRAIN_PAPER))


def _gap(a: sc.ScenarioObject, b: sc.ScenarioObject) -> float:
  """Approximate surface gap: closest pair of surface probe points (m)."""
  pa = np.concatenate([p for p, _, _ in sc._world_parts(a)])
  pb = np.concatenate([p for p, _, _ in sc._world_parts(b)])
  return float(np.sqrt(((pa[:, None] - pb[None]) ** 2).sum(-1)).min())


def test_shipped_sets_are_complete_and_valid():
  hard, easy = sc.load_scenarios(HARD), sc.load_scenarios(EASY)
  assert len(hard) == 8 and len(easy) == 4
  assert all(4 <= len(s.objects) <= 8 for s in hard)
  names = sorted(os.listdir(FORMATS))
  assert names == ["git_01.txt", "git_02.txt", "vpg_01.txt", "vpg_02.txt"]
  for s in hard + easy:
    assert s.workspace_size == 0.448
    assert sum(o.target for o in s.objects) == 1
    for o in s.objects:
      assert np.abs(sc.world_vertices(o)[:, :2]).max() <= 0.224
      # Every object rests on the table or on another object: none floats
      # more than 1 mm or sinks into the table.
      assert sc.world_vertices(o)[:, 2].min() >= 0.0
  # Every shape of the library appears in some scene.
  assert set(sc.pool_for_scenarios(hard + easy)) == set(objects.SHAPES)


def test_no_two_objects_penetrate():
  for s in _all_scenarios():
    assert sc.overlapping_pairs(s, tolerance=5e-4) == [], s.name
  # The check can fail: push a neighbour 5 mm into the walled-in target.
  s = sc.load_scenario(os.path.join(HARD, "hard_01_walled_in.json"))
  moved = list(s.objects)
  d = np.subtract(moved[1].pos[:2], moved[0].pos[:2])
  new = np.array(moved[1].pos)
  new[:2] -= 0.005 * d / np.linalg.norm(d)
  moved[1] = dataclasses.replace(moved[1], pos=tuple(new))
  pairs = sc.overlapping_pairs(dataclasses.replace(s, objects=tuple(moved)))
  assert len(pairs) == 1 and pairs[0][:2] == (0, 1)
  assert pairs[0][2] == pytest.approx(0.003, abs=2e-4)


def test_hard_targets_are_hemmed_in_and_easy_ones_free():
  for s in sc.load_scenarios(HARD) + sc.load_scenarios(TRAIN_CPU) + sc.load_scenarios(TRAIN_PAPER):
    target = s.objects[s.target_index]
    others = [o for i, o in enumerate(s.objects) if i != s.target_index]
    pressed = sum(_gap(target, o) < 0.004 for o in others)
    covered = any(
        min(v[2] for v in sc.world_vertices(o)) >= max(sc.world_vertices(target)[:, 2]) - 1e-3
        and _gap(target, o) < 0.004 for o in others)
    assert pressed >= 2 or covered, s.name
  for s in sc.load_scenarios(EASY):
    target = s.objects[s.target_index]
    assert all(_gap(target, o) > 0.03 for i, o in enumerate(s.objects)
               if i != s.target_index), s.name


def test_rotation_helpers_agree_with_mujoco():
  rng = np.random.default_rng(0)
  for _ in range(20):
    e = rng.uniform(-math.pi, math.pi, 3) * [1, 0.5, 1]
    rot = sc.euler_to_matrix(*e)
    np.testing.assert_allclose(sc.euler_to_matrix(*sc.matrix_to_euler(rot)), rot, atol=1e-12)
    np.testing.assert_allclose(_matrix(sc.euler_to_quat(*e)), rot, atol=1e-12)
  # Gimbal lock still reproduces the matrix.
  rot = sc.euler_to_matrix(0.3, math.pi / 2, 0.2)
  np.testing.assert_allclose(sc.euler_to_matrix(*sc.matrix_to_euler(rot)), rot, atol=1e-9)


def test_round_trip(tmp_path):
  for s in _all_scenarios():
    path = str(tmp_path / f"{s.name}.json")
    sc.save_scenario(path, s)
    assert sc.load_scenario(path) == s
  # Objects a few mm into the table are lifted onto it when loaded.
  cube = sc.ScenarioObject("cube", (1.0, 0.0, 0.0), (0.0, 0.0, 0.022), (0.0, 0.0, 0.3), True)
  path = str(tmp_path / "sunk.json")
  with open(path, "w") as f:
    json.dump(sc.scenario_to_json(sc.Scenario("sunk", 0.448, (cube,))), f)
  assert sc.load_scenario(path).objects[0].pos[2] == pytest.approx(0.025)


def _write(tmp_path, name, text):
  path = tmp_path / name
  path.write_text(text)
  return str(path)


GOOD = {"shape": "cube", "rgb": [1, 0, 0], "pos": [0, 0, 0.025], "euler": [0, 0, 0],
        "target": True}


def _json(tmp_path, objects_list, **top):
  return _write(tmp_path, "s.json", json.dumps(
      {"workspace": {"size": 0.448}, "objects": objects_list, **top}))


@pytest.mark.parametrize("objs,match", [
    ([dict(GOOD, shape="sphere")], r"objects\[0\]: unknown shape 'sphere'; use one of prism"),
    ([GOOD, dict(GOOD, pos=[0.1, 0, 0.025])], r"2 target objects; a scene needs exactly one"),
    ([dict(GOOD, target=False)], r"0 target objects"),
    ([GOOD, dict(GOOD, pos=[0.21, 0, 0.025], target=False)],
     r"objects\[1\]: the cube .* outside the 0.448 m workspace .* move it inwards"),
    ([dict(GOOD, rgb=[255, 0, 0])], r"objects\[0\]: rgb .* \(divide 0-255 values by 255\)"),
    ([dict(GOOD, pos=[0, 0])], r"objects\[0\]: pos must be 3 finite numbers"),
    ([dict(GOOD, pos=[0, 0, 0.0])], r"reaches 25.0 mm below the table surface; raise its z to 0.0250"),
    ([dict(GOOD, positon=[0, 0, 0])], r"unknown keys \['positon'\]"),
    ([dict(GOOD, target="yes")], r'"target" must be true or false'),
    ([GOOD, dict(GOOD, pos=[0.001, 0, 0.025], target=False)],
     r"objects\[0\] \(cube\) and objects\[1\] \(cube\) overlap by 2\d\.\d mm .* move them apart"),
])
def test_malformed_json_fails_clearly(tmp_path, objs, match):
  path = _json(tmp_path, objs)
  with pytest.raises(ValueError, match=match) as info:
    sc.load_scenario(path)
  assert path in str(info.value)


def test_a_stack_lifted_out_of_the_table_is_not_an_overlap(tmp_path):
  """The overlap check reads the poses as written: lifting a block 5 mm out of the table must not count as
  pressing it into the block resting on it."""
  path = _json(tmp_path, [dict(GOOD, pos=[0, 0, 0.020]), dict(GOOD, pos=[0, 0, 0.070], target=False)])
  assert len(sc.load_scenario(path).objects) == 2


def test_what_rests_on_a_lifted_object_goes_up_with_it(tmp_path):
  """A cube 5 mm into the table is lifted onto it; the cube resting on it as written, and the one on that, must
  rise with it (not be pressed 5 mm in), while a neighbour beside the stack stays where it was written."""
  stack = [dict(GOOD, pos=[0, 0, 0.020]), dict(GOOD, pos=[0, 0, 0.070], target=False),
           dict(GOOD, pos=[0.004, 0, 0.120], target=False), dict(GOOD, pos=[0.06, 0, 0.025], target=False)]
  loaded = sc.load_scenario(_json(tmp_path, stack)).objects
  assert [o.pos[2] for o in loaded] == pytest.approx([0.025, 0.075, 0.125, 0.025], abs=2e-4)
  assert not sc.overlapping_pairs(sc.Scenario("s", 0.448, loaded), tolerance=5e-4)
  # The same in a VPG text file (simulator frame, table at z = 0.001): bottom cube 4 mm into the table.
  text = "4.obj 0.9 0.3 0.3 -0.5 0.0 0.022 0 0 0\n4.obj 0.3 0.9 0.3 -0.5 0.0 0.072 0 0 0\n"
  loaded = sc.load_scenario(_write(tmp_path, "stack.txt", text)).objects
  assert [o.pos[2] for o in loaded] == pytest.approx([0.025, 0.075], abs=2e-4)


def test_a_plank_leaning_on_a_carried_block_is_carried_too(tmp_path):
  """A plank tilted from the table onto a block that rises with the cube under it sorts below that block (its
  low end is on the table), so a single lowest-first pass would visit it before the block rises and leave the
  block pressed ~3 mm into it; it must instead rise until it is no deeper in the block than as written."""
  cube = dict(GOOD, pos=[0, 0, 0.020])  # 5 mm into the table
  block = dict(GOOD, shape="plank", pos=[0.04, 0, 0.0575], target=False)  # flat on the cube, overhanging +x
  leaning = dict(GOOD, shape="plank", pos=[0.11786, 0, 0.04883], euler=[0, 1.0, 0], target=False)
  written = sc.load_scenario(_json(tmp_path, [dict(cube, pos=[0, 0, 0.025]), dict(block, pos=[0.04, 0, 0.0625]),
                                              dict(leaning, pos=[0.11786, 0, 0.05383])])).objects
  as_written = sc.penetration_depth(written[2], written[1])  # the same scene 5 mm up: nothing to lift
  assert 3e-4 < as_written < 1e-3
  loaded = sc.load_scenario(_json(tmp_path, [cube, block, leaning])).objects
  assert loaded[0].pos[2] == pytest.approx(0.025, abs=1e-6)
  assert loaded[1].pos[2] == pytest.approx(0.0625, abs=2e-4)
  assert sc.penetration_depth(loaded[2], loaded[1]) <= as_written + sc.CARRY_TOLERANCE + 1e-6
  assert loaded[2].pos[2] > leaning["pos"][2] + 4e-3


def test_json_syntax_error_names_line(tmp_path):
  path = _write(tmp_path, "bad.json", '{\n  "workspace": {"size": 0.448},\n  "objects": [\n    {"shape": "cube",,}\n  ]\n}\n')
  with pytest.raises(ValueError, match=r"bad.json: line 4: invalid JSON"):
    sc.load_scenario(path)
  with pytest.raises(FileNotFoundError, match="does not exist"):
    sc.load_scenario(str(tmp_path / "missing.json"))
  empty = tmp_path / "empty"
  empty.mkdir()
  with pytest.raises(FileNotFoundError, match=r"no \*.json or \*.txt scenario files"):
    sc.load_scenarios(str(empty))


VPG_OK = "4.obj 0.9 0.3 0.3 -0.5 0.0 0.026 0 0 0\n"


@pytest.mark.parametrize("name,text,match", [
    ("v.txt", VPG_OK + "\n3.obj 0.3 0.4 0.6 -0.4 -0.09 0.0135 0 0\n",
     r"v.txt: line 3: 9 fields, a VPG line has 10: 'mesh.obj r g b x y z rx ry rz'"),
    ("v.txt", VPG_OK + "9.obj 0.3 0.4 0.6 -0.4 -0.09 0.0135 0 0 0\n",
     r"line 2: unknown mesh '9.obj'; the block set has 0.obj"),
    ("v.txt", VPG_OK + "3.obj 0.3 0.4 six -0.4 -0.09 0.0135 0 0 0\n",
     r"line 2: expected numbers"),
    ("v.txt", "4.obj 0.9 0.3 0.3 -0.5 0.0 0.001 0 0 0\n",
     r"line 1: the cube reaches 25.0 mm below the table"),
    ("g.txt", "red 4.obj -0.5 0 0.026 0 0 0\nmagenta 3.obj -0.4 0 0.0135 0 0 0\n",
     r"g.txt: line 2: unknown colour 'magenta'; use 'block' or one of"),
    ("g.txt", "red 4.obj -0.5 0 0.026 0 0 0\nblue 3.obj -0.4 0 0.0135 0 0 0\n",
     r"2 target objects; .*give one object a colour name, the rest 'block'"),
    ("g.txt", "block 4.obj -0.5 0 0.026 0 0 0\nred 3.obj -0.9 0 0.0135 0 0 0\n",
     r"line 2: the target \(red\) lies outside the workspace"),
    ("g.txt", "red 4.obj -0.5 0 0.026 0 0 0\nblock 3.obj -0.4 0 0.0135 0 0\n",
     r"line 2: 7 fields, a GIT line has 8"),
    # Comment and blank lines count: the message names the file's own line numbers.
    ("v.txt", "# two cubes\n" + VPG_OK + "\n4.obj 0.3 0.4 0.6 -0.49 0.0 0.026 0 0 0\n",
     r"v.txt: line 2 \(cube\) and line 4 \(cube\) overlap by \d+\.\d mm .* move them apart"),
    ("g.txt", "block 4.obj -0.5 0 0.026 0 0 0\nred 4.obj -0.5 0.04 0.026 0 0 0.3\n",
     r"g.txt: line 1 \(cube\) and line 2 \(cube\) overlap by .* mm"),
])
def test_malformed_text_fails_with_line(tmp_path, name, text, match):
  with pytest.raises(ValueError, match=match):
    sc.load_scenario(_write(tmp_path, name, text))


def _file_rows(path):
  return [line.split() for line in open(path) if line.strip()]


def test_vpg_and_git_import_rest_on_table():
  for name in ("vpg_01", "vpg_02", "git_01", "git_02"):
    path = os.path.join(FORMATS, f"{name}.txt")
    s = sc.load_scenario(path)
    rows = _file_rows(path)
    vpg = name.startswith("vpg")
    in_ws = [r for r in rows if abs(float(r[-6]) + 0.5) <= 0.224 and abs(float(r[-5])) <= 0.224]
    assert len(s.objects) == len(in_ws)  # rows outside the workspace are parked
    for obj, row in zip(s.objects, in_ws):
      mesh = row[0] if vpg else row[1]
      assert obj.shape == objects.MESH_TO_SHAPE[mesh]
      verts = sc.world_vertices(obj)
      # Rests on the table: lowest point at z = 0 (within 0.1 mm).
      assert abs(verts[:, 2].min()) < 1e-4, (name, mesh)
      # Upright as the mesh's own frame says, thanks to the pre-rotation P:
      # the vertical extent is the shape's local z extent.
      expected = objects.shape_extents(obj.shape)[2]
      if mesh == "2.obj":  # the disc lies flat: its thickness (local x)
        expected = objects.shape_extents(obj.shape)[0]
      assert verts[:, 2].max() - verts[:, 2].min() == pytest.approx(expected, abs=1e-4), (name, mesh)
      # Positions move from the simulator frame to the workspace frame.
      assert obj.pos[0] == pytest.approx(float(row[-6]) + 0.5)
      assert obj.pos[1] == pytest.approx(float(row[-5]))
      dz = obj.pos[2] - (float(row[-4]) - 0.001)
      assert dz == pytest.approx(0.0, abs=1e-9) or 0 < dz < 0.005  # lifted a few mm
  vpg = sc.load_scenario(os.path.join(FORMATS, "vpg_01.txt"))
  assert len(vpg.objects) == 4  # the pillar at x = -0.9 is parked: left out
  assert vpg.target_index == 0 and vpg.objects[3].pos[2] == pytest.approx(0.025)  # lifted 3 mm
  assert sc.load_scenario(os.path.join(FORMATS, "vpg_01.txt"), vpg_target_index=2).target_index == 2
  git = sc.load_scenario(os.path.join(FORMATS, "git_02.txt"))
  assert git.objects[git.target_index].rgb == sc.COLOUR_NAMES["yellow"]
  assert all(o.rgb == sc.BLOCK_RGB for o in git.objects if not o.target)


def test_slots_pool_and_render():
  scenes = sc.load_scenarios(HARD)
  pool = sc.pool_for_scenarios(scenes)
  # Smallest pool: the dense cluster needs 6 cubes, no scene more.
  assert pool.count("cube") == max(s.shapes.count("cube") for s in scenes) == 6
  assert list(pool) == sorted(pool, key=objects.SHAPES.index)
  cfg = hm.HeightmapConfig(resolution=64)
  render = jax.jit(hm.make_renderer(pool, cfg))
  for s in scenes[:3]:
    pos, quat, rgb, active, target = sc.scenario_to_slots(s, pool)
    assert active.sum() == len(s.objects) and pool[target] == s.objects[s.target_index].shape
    np.testing.assert_allclose(pos[target], s.objects[s.target_index].pos, atol=1e-6)
    assert np.all(pos[~active, 0] > 1.0)  # unused slots parked off the table
    out = render(pos, quat, rgb, active, target)
    mask = np.asarray(out.target_mask)
    assert mask.sum() > 10, s.name
    rows, cols = np.nonzero(mask)
    x, y = hm.pixel_to_world(rows, cols, cfg)
    tx, ty = s.objects[s.target_index].pos[:2]
    assert np.hypot(x.mean() - tx, y.mean() - ty) < 0.03, s.name
  with pytest.raises(ValueError, match=r"needs 6 'cube' \(pool has 2\) slots; give the world a scene.object_pool that holds"):
    sc.scenario_to_slots(scenes[4], ("cube", "cube", "cylinder", "cylinder"))


def _signature(s: sc.Scenario) -> str:
  """The target's neighbours by shape, distance and height: equal for two scenes that are one scene turned."""
  t = s.objects[s.target_index]
  return json.dumps(sorted((o.shape, round(float(np.hypot(*np.subtract(o.pos[:2], t.pos[:2]))), 3), round(o.pos[2], 3))
                           for o in s.objects))


@pytest.mark.parametrize("folder, pool, slots_used, max_reach", [(TRAIN_CPU, CPU_POOL, [4] * 6, 0.1),
                                                                 (TRAIN_PAPER, PAPER_RUN_POOL, [5] * 5 + [6], 0.11)])
def test_training_scenes_fit_their_pool_and_are_held_out(folder, pool, slots_used, max_reach):
  train = sc.load_scenarios(folder)
  assert len(train) == 6
  bank = sc.scenario_bank(train, pool, 0.448)
  assert bank.pos.shape == (6, len(pool), 3) and bank.quat.shape == (6, len(pool), 4)
  assert bank.active.sum(1).tolist() == slots_used
  assert [pool[t] for t in bank.target_slot] == [s.objects[s.target_index].shape for s in train]
  # Compact enough to turn anywhere near the centre: every vertex within reach of the footprint's middle.
  assert np.all(bank.reach < max_reach) and np.all(bank.reach > 0.05)
  # No training scene is an evaluation scene, however turned: the target's neighbours differ in shape or distance.
  evaluation = {_signature(s) for s in sc.load_scenarios(HARD) + sc.load_scenarios(EASY)}
  assert not evaluation & {_signature(s) for s in train}


def _walled_sides(s: sc.Scenario, max_gap: float = 0.004, min_cover: float = 0.6, min_height: float = 0.049) -> set:
  """The sides of the target (in its own frame) along which a neighbour at least ``min_height`` tall stands within
  ``max_gap`` and covers at least ``min_cover`` of the side's length."""
  target = s.objects[s.target_index]
  rot = sc.euler_to_matrix(*target.euler)
  local = lambda o: (sc.world_vertices(o) - np.asarray(target.pos)) @ rot  # noqa: E731  (world -> target frame)
  t_lo, t_hi = local(target).min(0), local(target).max(0)
  sides = set()
  for o in s.objects:
    if o is target or sc.world_vertices(o)[:, 2].max() < min_height:
      continue
    lo, hi = local(o).min(0), local(o).max(0)
    for axis, other, name in ((0, 1, "x"), (1, 0, "y")):
      cover = min(hi[other], t_hi[other]) - max(lo[other], t_lo[other])
      if cover < min_cover * (t_hi[other] - t_lo[other]):
        continue
      if -1e-4 <= lo[axis] - t_hi[axis] <= max_gap:
        sides.add("+" + name)
      if -1e-4 <= t_lo[axis] - hi[axis] <= max_gap:
        sides.add("-" + name)
  return sides


def test_paper_training_scenes_wall_the_target_in_on_four_sides():
  # The design that the scenario oracle found to need a push on every scene (docs/results/paper_bank_2026-12-25/).
  for s in sc.load_scenarios(TRAIN_PAPER):
    assert _walled_sides(s) == {"+x", "-x", "+y", "-y"}, s.name
  # A scene whose target only touches neighbours at two corners is open on those sides.
  cube = lambda x, y, target=False: sc.ScenarioObject(shape="cube", rgb=(1, 0, 0), pos=(x, y, 0.025),  # noqa: E731
                                                      euler=(0, 0, 0), target=target)
  corners = sc.Scenario(name="corners", workspace_size=0.448, objects=(
      cube(0, 0, True), cube(-0.051, 0), cube(0, -0.051), cube(0.051, 0.04), cube(-0.04, 0.06)))
  assert _walled_sides(corners) == {"-x", "-y"}


@pytest.mark.parametrize("script, folder", [("cpu_reproduce_bank_2026-12-17", TRAIN_CPU),
                                            ("paper_bank_2026-12-25", TRAIN_PAPER)])
def test_bank_scripts_write_the_shipped_banks_byte_for_byte(script, folder, tmp_path, monkeypatch):
  import runpy
  import sys

  path = os.path.join(os.path.dirname(__file__), "..", "docs", "results", script, "make_scenes.py")
  monkeypatch.setattr(sys, "argv", [path, str(tmp_path)])
  runpy.run_path(path, run_name="__main__")
  shipped = sorted(f for f in os.listdir(folder) if f.endswith(".json"))
  assert sorted(os.listdir(tmp_path)) == shipped
  for name in shipped:
    with open(os.path.join(folder, name), "rb") as a, open(tmp_path / name, "rb") as b:
      assert a.read() == b.read(), name


def test_laid_out_turns_the_layout_about_the_centre_and_refuses_overlaps():
  plank = sc.ScenarioObject(shape="plank", rgb=(0, 0, 1), pos=(0.05, 0.0, 0.0125), euler=(0, 0, 0))
  target = sc.ScenarioObject(shape="cube", rgb=(1, 0, 0), pos=(0.0, 0.0, 0.025), euler=(0, 0, 0), target=True)
  turned = sc.turned_about_z(plank, math.pi / 2)
  np.testing.assert_allclose(turned.pos, (0.0, 0.05, 0.0125), atol=1e-9)
  np.testing.assert_allclose(sc.euler_to_matrix(*turned.euler), sc.euler_to_matrix(0, 0, math.pi / 2), atol=1e-6)
  # A layout turned as a whole keeps the distances between its objects.
  far = dataclasses.replace(plank, pos=(0.0, 0.0626, 0.0125))
  scene = sc.laid_out("pair", [target, far], 0.7)
  np.testing.assert_allclose(np.hypot(*np.subtract(scene.objects[1].pos, scene.objects[0].pos)[:2]), 0.0626, atol=2e-5)
  assert scene.objects[0].target and scene.target_index == 0
  # 1.5 mm into the target: the loader would take it (2 mm allowed for rounding), a drawn layout may not.
  near = dataclasses.replace(plank, pos=(0.0, 0.0485, 0.0125))
  with pytest.raises(sc.ScenarioError, match=r"pair: objects\[0\] \(cube\) and objects\[1\] \(plank\) overlap by 1.5 mm "
                                          r"\(1 overlapping pair\(s\) in all, at most 1 mm allowed in a drawn layout\)"):
    sc.laid_out("pair", [target, near], 0.7)
  # Deeper than a loaded file may go: still the layout's message, naming the deepest of the pairs (the planks).
  deep = dataclasses.replace(plank, pos=(0.0, 0.04, 0.0125))
  with pytest.raises(sc.ScenarioError, match=r"objects\[1\] \(plank\) and objects\[2\] \(plank\) overlap by 12.5 mm \(3 "):
    sc.laid_out("pair", [target, near, deep], 0.7)
  with pytest.raises(sc.ScenarioError, match=r"pair: objects\[1\]: unknown shape 'brick'"):
    sc.laid_out("pair", [target, dataclasses.replace(plank, shape="brick")], 0.7)


def test_scenario_bank_errors_name_the_fix():
  train = sc.load_scenarios(TRAIN_CPU)
  with pytest.raises(ValueError, match=r"needs 1 'cylinder' \(pool has 0\) slots"):
    sc.scenario_bank(train, ("cube", "cube", "plank"), 0.448)
  with pytest.raises(sc.ScenarioError, match="is for a 0.448 m workspace but the world's is 0.3 m"):
    sc.scenario_bank(train, CPU_POOL, 0.3)
  wide = sc.Scenario(name="wide", workspace_size=0.448, objects=(
      sc.ScenarioObject("cube", (1, 0, 0), (-0.19, -0.19, 0.025), (0, 0, 0), True),
      sc.ScenarioObject("cube", (0, 0, 1), (0.19, 0.19, 0.025), (0, 0, 0))))
  with pytest.raises(sc.ScenarioError, match="'wide' reaches 0.304 m from its centre: turned, it would not fit"):
    sc.scenario_bank([wide], CPU_POOL, 0.448)
  with pytest.raises(sc.ScenarioError, match="empty"):
    sc.scenario_bank([], CPU_POOL, 0.448)


def test_sampled_scenes_are_the_file_turned_and_moved_as_a_whole():
  from mjx_grasp.push_grasp import scene

  train = sc.load_scenarios(TRAIN_CPU)
  bank = sc.scenario_bank(train, CPU_POOL, 0.448)
  sample = jax.jit(jax.vmap(lambda k: scene.sample_scenario_poses(k, bank, 0.448)))
  pos, quat, active, target = (np.asarray(x) for x in sample(jax.random.split(jax.random.PRNGKey(0), 64)))
  picked = {int(np.flatnonzero((bank.target_slot == t) & np.all(bank.active == a, 1))[0]) for t, a in
            zip(target, active)}
  assert len(picked) >= 2  # several scenes drawn (two targets' shapes among them)
  np.testing.assert_allclose(np.linalg.norm(quat, axis=-1), 1.0, atol=1e-5)
  seen_turns = []
  for i in range(64):
    # Find the scene: distances between object centres are those of one file (a rigid motion keeps them).
    dist = np.linalg.norm(pos[i][:, None, :2] - pos[i][None, :, :2], axis=-1)
    m = [j for j in range(len(train)) if np.allclose(
        np.linalg.norm(bank.pos[j][:, None, :2] - bank.pos[j][None, :, :2], axis=-1), dist, atol=1e-5)]
    assert len(m) == 1, i
    m = m[0]
    assert target[i] == bank.target_slot[m]
    np.testing.assert_allclose(pos[i][:, 2], bank.pos[m][:, 2], atol=1e-6)  # heights kept
    # Each object turned by the same angle as the scene: rotation matrices differ by one yaw.
    turn = [sc.matrix_to_euler(_matrix(quat[i][k]) @ _matrix(bank.quat[m][k]).T)[2] for k in range(4)]
    np.testing.assert_allclose(np.cos(np.subtract(turn, turn[0])), 1.0, atol=1e-5)
    rel, rel0 = pos[i][:, :2] - pos[i][0, :2], bank.pos[m][:, :2] - bank.pos[m][0, :2]
    c, s = np.cos(turn[0]), np.sin(turn[0])
    np.testing.assert_allclose(rel, rel0 @ np.array([[c, s], [-s, c]]), atol=1e-5)
    seen_turns.append(turn[0])
    # The whole scene stays over the workspace.
    for k in range(4):
      obj = sc.ScenarioObject(CPU_POOL[k], (1, 1, 1), tuple(pos[i][k]), sc.matrix_to_euler(_matrix(quat[i][k])))
      assert np.abs(sc.world_vertices(obj)[:, :2]).max() <= 0.224 + 1e-4
  # Turns and places vary over the whole circle and square.
  assert np.ptp(np.mod(seen_turns, 2 * np.pi)) > 5.0 and np.ptp(pos[:, 0, 0]) > 0.15


def _matrix(quat_wxyz):
  mat = np.zeros(9)
  mujoco.mju_quat2Mat(mat, np.asarray(quat_wxyz, np.float64))
  return mat.reshape(3, 3)
