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
  # Scene 0 tries a grasp at rotation 3, pixel (5, 5), which changes nothing; scene 1's push moves something.
  recent = repeats.remember(recent, _action([1, 0], [3, 3], [5, 5], [5, 5]), _info([0.0, 1.0]), jnp.array([0, 0]))
  np.testing.assert_array_equal(recent.unchanged, [1, 0])
  push, grasp = (np.asarray(m) for m in repeats.exclusion_masks(recent, (B, R, H, W), radius_px=1.5))
  assert not push.any() and not grasp[1].any()  # scene 1 changed: nothing is excluded
  assert grasp[0, 3, 5, 5] and grasp[0, 3, 6, 6] and not grasp[0, 3, 7, 5]  # the pixels within 1.5 px
  assert grasp[0, 3 + R // 2, 5, 5]  # the same grasp half a turn away (parallel jaws are symmetric)
  assert not grasp[0, 4].any() and grasp[0].sum() == 2 * 9
  # A push is directional: only its own rotation is excluded.
  recent = repeats.remember(recent, _action([0, 0], [2, 2], [1, 1], [1, 1]), _info([0.0, 0.0]), jnp.array([0, 0]))
  np.testing.assert_array_equal(recent.unchanged, [2, 1])
  push, grasp = (np.asarray(m) for m in repeats.exclusion_masks(recent, (B, R, H, W), radius_px=0.0))
  np.testing.assert_array_equal(np.argwhere(push[0]), [[2, 1, 1]])
  np.testing.assert_array_equal(np.argwhere(grasp[0]), [[3, 5, 5], [3 + R // 2, 5, 5]])  # both tries still excluded
  np.testing.assert_array_equal(np.argwhere(push[1]), [[2, 1, 1]])  # scene 1: only the try since its change
  # An episode end forgets everything; so does a successful grasp (it changed the scene).
  done = repeats.remember(recent, _action([1, 1], [0, 0], [0, 0], [0, 0]), _info([0.0, 0.0], [0.0, 1.0]),
                          jnp.array([1, 0]))
  np.testing.assert_array_equal(done.unchanged, [0, 0])
  # The count saturates at the memory: older tries have been pushed out.
  for _ in range(repeats.MEMORY + 3):
    recent = repeats.remember(recent, _action([1, 1], [0, 0], [0, 0], [0, 0]), _info([0.0, 0.0]), jnp.array([0, 0]))
  np.testing.assert_array_equal(recent.unchanged, [repeats.MEMORY] * 2)


def test_the_greedy_choice_moves_to_the_best_untried_action():
  q_push = jnp.zeros((B, R, H, W))
  q_grasp = q_push.at[:, 3, 5, 5].set(2.0).at[:, 3, 5, 6].set(1.9).at[:, 7, 9, 2].set(1.5)
  recent = repeats.init(B)
  first = greedy_actions(q_push, q_grasp, False, Action)
  np.testing.assert_array_equal([first.rotation, first.row, first.col], [[3, 3], [5, 5], [5, 5]])
  # Scene 0's grasp changed nothing, scene 1's did: only scene 0 moves on, past the tried pixel's neighbour too.
  recent = repeats.remember(recent, first, _info([0.0, 1.0]), jnp.array([0, 0]))
  second = greedy_actions(*repeats.masked_for_choice(q_push, q_grasp, recent, radius_px=1.0), False, Action)
  np.testing.assert_array_equal([second.primitive, second.rotation, second.row, second.col],
                                [[1, 1], [7, 3], [9, 5], [2, 5]])
