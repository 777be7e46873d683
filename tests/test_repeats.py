"""The greedy choice skips actions that changed nothing (mjx_grasp.agents.repeats); the trainer's use of it is
tested in test_dqn.py, on its compiled toy trainer."""

from __future__ import annotations

import os
import sys

import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from toy_world import Action  # noqa: E402

from mjx_grasp.agents import repeats  # noqa: E402
from mjx_grasp.agents.greedy import greedy_actions  # noqa: E402

B, R, H, W = 2, 16, 12, 12


def _action(prim, rot, row, col):
  i32 = lambda v: jnp.asarray(v, jnp.int32)  # noqa: E731
  return Action(primitive=i32(prim), rotation=i32(rot), row=i32(row), col=i32(col))


def _info(changed, grasp_success=(0.0, 0.0)):
  return {"scene_changed": jnp.asarray(changed, jnp.float32), "grasp_success": jnp.asarray(grasp_success)}


def test_masks_cover_the_tried_neighbourhood_only_while_the_scene_is_unchanged():
  recent = repeats.init(B)
  # Scene 0 tries a grasp at rotation 3, pixel (row 5, col 2), which changes nothing; scene 1's push moves something.
  recent = repeats.remember(recent, _action([1, 0], [3, 3], [5, 5], [2, 2]), _info([0.0, 1.0]), jnp.array([0, 0]))
  np.testing.assert_array_equal(recent.unchanged, [1, 0])
  push, grasp = (np.asarray(m) for m in repeats.exclusion_masks(recent, (B, R, H, W), radius_px=1.5))
  assert not push.any() and not grasp[1].any()  # scene 1 changed: nothing is excluded
  assert grasp[0, 3, 5, 2] and grasp[0, 3, 6, 3] and grasp[0, 3, 4, 1]  # the pixels within 1.5 px ...
  assert not grasp[0, 3, 7, 2] and not grasp[0, 3, 5, 4] and not grasp[0, 3, 2, 5]  # ... only (rows are rows)
  assert grasp[0, 3 + R // 2, 5, 2]  # the same grasp half a turn away (parallel jaws are symmetric)
  assert not grasp[0, 4].any() and grasp[0].sum() == 2 * 9
  # A push is directional: only its own rotation is excluded.
  recent = repeats.remember(recent, _action([0, 0], [2, 2], [1, 1], [1, 1]), _info([0.0, 0.0]), jnp.array([0, 0]))
  np.testing.assert_array_equal(recent.unchanged, [2, 1])
  push, grasp = (np.asarray(m) for m in repeats.exclusion_masks(recent, (B, R, H, W), radius_px=0.0))
  np.testing.assert_array_equal(np.argwhere(push[0]), [[2, 1, 1]])
  np.testing.assert_array_equal(np.argwhere(grasp[0]), [[3, 5, 2], [3 + R // 2, 5, 2]])  # both tries still excluded
  np.testing.assert_array_equal(np.argwhere(push[1]), [[2, 1, 1]])  # scene 1: only the try since its change
  # An episode end forgets everything; so does a successful grasp (it changed the scene).
  done = repeats.remember(recent, _action([1, 1], [0, 0], [0, 0], [0, 0]), _info([0.0, 0.0], [0.0, 1.0]),
                          jnp.array([1, 0]))
  np.testing.assert_array_equal(done.unchanged, [0, 0])
  # The count saturates at the memory: older tries have been pushed out.
  for _ in range(repeats.MEMORY + 3):
    recent = repeats.remember(recent, _action([1, 1], [0, 0], [0, 0], [0, 0]), _info([0.0, 0.0]), jnp.array([0, 0]))
  np.testing.assert_array_equal(recent.unchanged, [repeats.MEMORY] * 2)


def test_an_odd_number_of_rotations_has_no_half_turn_twin():
  recent = repeats.remember(repeats.init(1), _action([1], [2], [3], [4]), _info([0.0], [0.0]), jnp.array([0]))
  _, grasp = repeats.exclusion_masks(recent, (1, 5, 8, 8), radius_px=0.0)
  np.testing.assert_array_equal(np.argwhere(np.asarray(grasp)[0]), [[2, 3, 4]])


def _excluding(recent, radius_px):
  return repeats.exclusion_masks(recent, (B, R, H, W), radius_px)


def test_the_greedy_choice_moves_to_the_best_untried_action():
  # Negative Q values: an excluded action must lose to every other one, not just to the positive ones.
  q_push = jnp.full((B, R, H, W), -1.0)
  q_grasp = q_push.at[:, 3, 5, 5].set(-0.1).at[:, 3, 5, 6].set(-0.2).at[:, 7, 9, 2].set(-0.5)
  recent = repeats.init(B)
  first = greedy_actions(q_push, q_grasp, False, Action)
  np.testing.assert_array_equal([first.rotation, first.row, first.col], [[3, 3], [5, 5], [5, 5]])
  # Scene 0's grasp changed nothing, scene 1's did: only scene 0 moves on, past the tried pixel's neighbour too.
  recent = repeats.remember(recent, first, _info([0.0, 1.0]), jnp.array([0, 0]))
  second = greedy_actions(q_push, q_grasp, False, Action, _excluding(recent, radius_px=1.0))
  np.testing.assert_array_equal([second.primitive, second.rotation, second.row, second.col],
                                [[1, 1], [7, 3], [9, 5], [2, 5]])


def test_with_every_grasp_tried_the_choice_pushes_and_with_nothing_left_it_takes_the_unmasked_best():
  q_push = jnp.zeros((B, R, H, W)).at[:, 4, 1, 2].set(0.3)
  q_grasp = jnp.zeros((B, R, H, W)).at[:, 6, 7, 8].set(0.9)
  recent = repeats.init(B)
  for rotation in range(R // 2):  # every grasp rotation (with its twin), over the whole map
    recent = repeats.remember(recent, _action([1, 1], [rotation] * 2, [0, 0], [0, 0]), _info([0.0, 0.0]),
                              jnp.array([0, 0]))
  whole_map = float(H + W)
  action = greedy_actions(q_push, q_grasp, False, Action, _excluding(recent, whole_map))
  np.testing.assert_array_equal([action.primitive, action.rotation, action.row, action.col],
                                [[0, 0], [4, 4], [1, 1], [2, 2]])  # the best push, though a grasp scores higher
  # A grasping-only policy, or one that has tried everything, has nothing left: the unmasked best, not index 0.
  action = greedy_actions(q_push, q_grasp, True, Action, _excluding(recent, whole_map))
  np.testing.assert_array_equal([action.primitive, action.rotation, action.row, action.col],
                                [[1, 1], [6, 6], [7, 7], [8, 8]])
  everything = jnp.ones((B, R, H, W), bool)
  action = greedy_actions(q_push, q_grasp, False, Action, (everything, everything))
  np.testing.assert_array_equal([action.primitive, action.rotation, action.row], [[1, 1], [6, 6], [7, 7]])
