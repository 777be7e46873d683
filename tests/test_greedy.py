"""The greedy choice shared by the trainer and the evaluator (mjx_grasp.agents.greedy)."""

from __future__ import annotations

import os
import sys

import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from toy_world import Action  # noqa: E402

from mjx_grasp.agents.greedy import greedy_actions  # noqa: E402


def test_the_greedy_action_is_the_best_primitive_rotation_and_pixel_and_a_tie_goes_to_the_grasp():
  q_push = np.zeros((3, 4, 5, 6), np.float32)
  q_grasp = np.zeros((3, 4, 5, 6), np.float32)
  q_push[0, 2, 3, 4] = 2.0  # scene 0: the push wins
  q_grasp[0, 1, 1, 1] = 1.0
  q_grasp[1, 3, 4, 5] = 1.0  # scene 1: the grasp wins
  q_push[2, 1, 2, 3] = 0.5  # scene 2: a tie at 0.5 goes to the grasp
  q_grasp[2, 0, 0, 2] = 0.5
  action = greedy_actions(jnp.asarray(q_push), jnp.asarray(q_grasp), False, Action)
  got = np.stack([np.asarray(x) for x in (action.primitive, action.rotation, action.row, action.col)], 1)
  np.testing.assert_array_equal(got, [[0, 2, 3, 4], [1, 3, 4, 5], [1, 0, 0, 2]])
  assert all(np.asarray(x).dtype == np.int32 for x in (action.primitive, action.rotation, action.row, action.col))

  grasp_only = greedy_actions(jnp.asarray(q_push), jnp.asarray(q_grasp), True, Action)
  np.testing.assert_array_equal(np.asarray(grasp_only.primitive), [1, 1, 1])
  np.testing.assert_array_equal(np.asarray(grasp_only.rotation)[0], 1)  # scene 0's best grasp, not its push
