"""Rewards: every case from a constructed situation (hand-made heightmaps)."""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_grasp.push_grasp import rewards as rw
from mjx_grasp.push_grasp.heightmap import Heightmaps

RES = 224
PUSH, GRASP = 0, 1


class Action(NamedTuple):
  primitive: int
  rotation: int
  row: int
  col: int


def _maps(blocks, target=None, res=RES):
  """Heightmaps with rectangular blocks (r0, r1, c0, c1, height)."""
  depth = np.zeros((res, res), np.float32)
  for r0, r1, c0, c1, h in blocks:
    depth[r0:r1, c0:c1] = h
  mask = np.zeros((res, res), np.float32)
  if target is not None:
    r0, r1, c0, c1 = target
    mask[r0:r1, c0:c1] = 1.0
  return Heightmaps(depth=jnp.asarray(depth), colour=jnp.zeros((res, res, 3)),
                    target_mask=jnp.asarray(mask))


@functools.lru_cache(maxsize=None)
def _jitted(cfg):
  return jax.jit(functools.partial(rw.compute_reward, cfg=cfg))


def _reward(before, after, action, success=False, target=False,
            cfg=rw.RewardConfig(), weights=rw.RewardWeights()):
  r, flags = _jitted(cfg)(before, after, action, success, target, weights)
  return float(r), {k: np.asarray(v) for k, v in flags.items()}


TARGET = (100, 125, 100, 125)  # a 5 cm target block, 25 x 25 pixels
SCENE = [(100, 125, 100, 125, 0.05)]


def test_scene_change_detection_thresholds():
  cfg = rw.RewardConfig()
  before = jnp.zeros((RES, RES))
  def changed(depth):
    return [np.asarray(v) for v in rw.scene_changed(before, jnp.asarray(depth), cfg)]
  d = np.zeros((RES, RES))
  d[:20, :20] = 0.05  # 400 px > 300
  assert changed(d) == [True, 400]
  d[:] = 0
  d[:15, :20] = 0.05  # 300 px: not more than 300
  assert not changed(d)[0]
  d[:] = 0
  d[:20, :20] = 0.005  # below the 1 cm noise floor
  assert not changed(d)[0]
  d[:20, :20] = 0.4  # above 0.3 m: not a real change (VPG)
  assert not changed(d)[0]
  # At 4 mm / pixel the same 12 cm^2 area is 75 pixels.
  half = jnp.zeros((112, 112))
  d = np.zeros((112, 112))
  d[:10, :8] = 0.05  # 80 px > 75
  assert bool(rw.scene_changed(half, jnp.asarray(d), cfg)[0])
  d[:, :] = 0
  d[:10, :7] = 0.05  # 70 px
  assert not bool(rw.scene_changed(half, jnp.asarray(d), cfg)[0])


def test_push_touching_target_dense():
  before = _maps(SCENE, TARGET)
  moved = _maps([(100, 125, 110, 135, 0.05)], (100, 125, 110, 135))
  # Along +col (rotation 0) through the target's middle: 25 px on the target.
  r, f = _reward(before, moved, Action(PUSH, 0, 112, 80))
  assert f["push_touched_target"] and int(f["push_target_pixels"]) == 25
  assert r == pytest.approx(0.25)
  # Rotation 4 points along +row: from above the target, down through it.
  r, f = _reward(before, moved, Action(PUSH, 4, 60, 112))
  assert f["push_touched_target"] and r == pytest.approx(0.25)
  # Rotation 8 (-col) from left of the target moves away from it.
  r, f = _reward(before, moved, Action(PUSH, 8, 112, 80))
  assert not f["push_touched_target"] and r == 0.0
  # A push whose line ends 3 px into the target: a graze, not a touch.
  r, f = _reward(before, moved, Action(PUSH, 0, 112, 52))
  assert int(f["push_target_pixels"]) == 3 and r == 0.0
  # Diagonal (rotation 2, 45 deg) through the block.
  r, f = _reward(before, moved, Action(PUSH, 2, 90, 90))
  assert f["push_touched_target"]


def test_push_touch_needing_a_change():
  """touch_needs_change: a push along a line through the target earns push_touch only when the scene changed, so
  that running into the target and moving nothing is not worth repeating."""
  before = _maps(SCENE, TARGET)
  moved = _maps([(100, 125, 110, 135, 0.05)], (100, 125, 110, 135))
  through = Action(PUSH, 0, 112, 80)
  needs = rw.RewardConfig()  # the default
  assert needs.touch_needs_change
  r, f = _reward(before, before, through, cfg=needs)  # nothing moved
  assert f["push_target_pixels"] > 5 and not f["scene_changed"]
  assert not f["push_touched_target"] and r == 0.0
  r, f = _reward(before, moved, through, cfg=needs)
  assert f["scene_changed"] and f["push_touched_target"] and r == pytest.approx(0.25)
  # GIT's rule pays the line alone.
  r, f = _reward(before, before, through, cfg=rw.RewardConfig(touch_needs_change=False))
  assert f["push_touched_target"] and r == pytest.approx(0.25)
  with pytest.raises(ValueError, match="touch_needs_change"):
    rw.RewardConfig(touch_needs_change=1)


def test_margin_increase_dense():
  walls = [(100, 125, 126, 140, 0.05), (100, 125, 86, 99, 0.05)]  # both sides
  before = _maps(SCENE + walls, TARGET)
  cleared = _maps(SCENE + [(100, 125, 150, 164, 0.05), (100, 125, 86, 99, 0.05)], TARGET)
  occ_b, valid = rw.margin_occupancy(before, rw.RewardConfig())
  occ_a, _ = rw.margin_occupancy(cleared, rw.RewardConfig())
  assert bool(valid) and float(occ_b) - float(occ_a) > 0.1
  # A push that moved a wall away without touching the target: 0.5.
  r, f = _reward(before, cleared, Action(PUSH, 0, 160, 130))
  assert f["margin_increased"] and not f["push_touched_target"]
  assert r == pytest.approx(0.5)
  # Moving the wall only a little (still inside the ring): no reward.
  nudged = _maps(SCENE + [(100, 125, 128, 142, 0.05), (100, 125, 86, 99, 0.05)], TARGET)
  r, f = _reward(before, nudged, Action(PUSH, 0, 160, 130))
  assert not f["margin_increased"] and r == 0.0
  # Touch and margin together: the larger value, not the sum.
  r, f = _reward(before, cleared, Action(PUSH, 0, 112, 60))
  assert f["margin_increased"] and f["push_touched_target"]
  assert r == pytest.approx(0.5)
  # No target visible afterwards (covered): the margin is undefined, no reward.
  r, f = _reward(before, _maps(SCENE), Action(PUSH, 0, 160, 130))
  assert not f["margin_increased"]


def test_grasp_cases_and_partial_variants():
  before = _maps(SCENE + [(150, 175, 150, 175, 0.05)], TARGET)
  after_target = _maps([(150, 175, 150, 175, 0.05)])
  after_other = _maps(SCENE, TARGET)
  on_target = Action(GRASP, 3, 112, 112)
  on_other = Action(GRASP, 3, 162, 162)
  r, f = _reward(before, after_target, on_target, success=True, target=True)
  assert r == 1.0 and f["target_grasped"]
  # The default rule: a successful grasp of a non-target object earns 0.5, a failed grasp on the target nothing
  # (repeating one would otherwise be worth as much as the target itself; see the rewards module).
  r, f = _reward(before, after_other, on_other, success=True)
  assert r == 0.5 and f["non_target_grasped"]
  r, f = _reward(before, before, on_target)
  assert r == 0.0 and f["grasp_on_target"] and not f["target_grasped"]
  r, _ = _reward(before, before, on_other)  # failed, off target
  assert r == 0.0
  # GIT's rule: the failed grasp whose jaws centre on the target earns 0.5, a neighbour grasped nothing.
  git = rw.RewardConfig(partial_grasp="lands_on_target")
  r, f = _reward(before, before, on_target, cfg=git)
  assert r == 0.5 and f["grasp_on_target"] and not f["target_grasped"]
  assert _reward(before, after_other, on_other, success=True, cfg=git)[0] == 0.0
  assert _reward(before, before, on_other, cfg=git)[0] == 0.0
  either = rw.RewardConfig(partial_grasp="either")
  assert _reward(before, after_other, on_other, success=True, cfg=either)[0] == 0.5
  assert _reward(before, before, on_target, cfg=either)[0] == 0.5
  # "target grasped" without a grasp success is not a grasp: 0.
  r, f = _reward(before, before, on_other, success=False, target=True)
  assert r == 0.0 and not f["target_grasped"]
  # A push never earns grasp rewards even if flags say so.
  r, f = _reward(before, before, Action(PUSH, 0, 40, 40), success=True, target=True)
  assert r == 0.0 and not f["target_grasped"]


def test_sparse_vpg_target():
  sparse = rw.RewardConfig(variant="sparse")
  before = _maps(SCENE + [(150, 175, 150, 175, 0.05)], TARGET)
  moved = _maps(SCENE + [(150, 175, 170, 195, 0.05)], TARGET)
  r, f = _reward(before, moved, Action(PUSH, 0, 162, 130), cfg=sparse)
  assert f["scene_changed"] and r == 0.5
  r, f = _reward(before, before, Action(PUSH, 0, 112, 80), cfg=sparse)
  assert not f["scene_changed"] and r == 0.0  # touching but nothing moved
  r, _ = _reward(before, _maps([(150, 175, 150, 175, 0.05)]),
                 Action(GRASP, 0, 112, 112), success=True, target=True, cfg=sparse)
  assert r == 1.0
  r, _ = _reward(before, before, Action(GRASP, 0, 112, 112), cfg=sparse)
  assert r == 0.0  # no partial credit in VPG-Target
  r, _ = _reward(before, _maps(SCENE, TARGET), Action(GRASP, 0, 162, 162),
                 success=True, cfg=sparse)
  assert r == 0.0


def test_weights_are_traced_and_vmappable():
  before = _maps(SCENE, TARGET)
  after = _maps([])
  weights = rw.RewardWeights(target_grasp=jnp.array([1.0, 2.0, 3.0]),
                             partial_grasp=jnp.zeros(3), push_touch=jnp.zeros(3),
                             push_margin=jnp.zeros(3), push_change=jnp.zeros(3))
  fn = jax.jit(jax.vmap(
      lambda w: rw.compute_reward(before, after, Action(GRASP, 0, 112, 112),
                                  True, True, w, rw.RewardConfig())[0]))
  np.testing.assert_allclose(fn(weights), [1.0, 2.0, 3.0])
  # And a batch of scenes under vmap equals single calls.
  actions = Action(jnp.array([PUSH, GRASP]), jnp.array([0, 0]),
                   jnp.array([112, 112]), jnp.array([80, 112]))
  stack = jax.tree_util.tree_map(lambda *x: jnp.stack(x), before, before)
  r, _ = jax.vmap(rw.compute_reward, in_axes=(0, 0, 0, 0, 0, None, None))(
      stack, stack, actions, jnp.array([False, False]), jnp.array([False, False]),
      rw.RewardWeights(), rw.RewardConfig(partial_grasp="lands_on_target", touch_needs_change=False))
  np.testing.assert_allclose(r, [0.25, 0.5])


def test_bad_settings_raise():
  with pytest.raises(ValueError, match="unknown reward variant 'vpg'"):
    rw.RewardConfig(variant="vpg")
  with pytest.raises(ValueError, match="partial_grasp rule"):
    rw.RewardConfig(partial_grasp="any")
  with pytest.raises(ValueError, match="vmap the reward"):
    batch = _maps([])
    batch = jax.tree_util.tree_map(lambda x: x[None], batch)
    rw.compute_reward(batch, batch, Action(PUSH, 0, 0, 0), False, False,
                      rw.RewardWeights(), rw.RewardConfig())
