"""The scenario evaluator's multi-action trials (``mjx_grasp.agents.evaluate``) on the toy world, where each
action's outcome is known: which action grasped the target, when a trial stops, and why.

The MJX world's evaluation (tests/test_evaluate.py) runs the same evaluator on scenario files of each format; it
takes one action per trial so that its compile stays short, and leaves the trial mechanics to this file.
"""

from __future__ import annotations

import os
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
from toy_world import ToyConfig, ToyWorld  # noqa: E402

from mjx_grasp.agents.evaluate import END_REASONS, EvalConfig, make_scenario_evaluator, summarise  # noqa: E402

# World limits below the evaluation's 6 actions, so that the world's own ends show.
WORLD = ToyWorld(ToyConfig(size=16, max_objects=3, max_actions=4, max_no_change=3))
TRIALS = 2


def scripted_q_maps(weights, colour, depth, target_mask):
  """A policy whose Q maps weigh what lies under each pixel: the target, another block or the bare table (grasps),
  the target (pushes). The same value at every rotation: the greedy choice takes rotation 0 (a push along +col)."""
  del colour
  target = target_mask > 0.5
  occupied = depth > 0.0
  q_grasp = (weights["target"] * target + weights["other"] * (occupied & ~target)
             + weights["table"] * ~occupied)
  q_push = weights["push"] * target
  return spread_over_rotations(q_push), spread_over_rotations(q_grasp)


def spread_over_rotations(q):
  """(B, H, W) -> (B, R, H, W), the same map at every rotation."""
  return jnp.broadcast_to(q[:, None].astype(jnp.float32), (q.shape[0], WORLD.num_rotations) + q.shape[1:])


def policy(target=1.0, other=0.0, table=0.0, push=0.0):
  return {k: jnp.float32(v) for k, v in dict(target=target, other=other, table=table, push=push).items()}


def slots():
  """Two scenarios of up to 3 blocks (centres in metres; the toy's pixels are 1 cm): the target with two others,
  and the target alone in slot 2 (the world moves a scenario's target to its block 0)."""
  pos = np.zeros((2, 3, 3), np.float32)
  pos[0, :, :2] = [[0.05, 0.05], [0.10, 0.05], [0.05, 0.11]]
  pos[1, 2, :2] = [0.08, 0.08]
  quat = np.tile(np.float32([1, 0, 0, 0]), (2, 3, 1))
  rgb = np.full((2, 3, 3), 0.5, np.float32)
  active = np.array([[1, 1, 1], [0, 0, 1]], bool)
  target_slot = np.array([0, 2], np.int32)
  return pos, quat, rgb, active, target_slot


@pytest.fixture(scope="module")
def evaluate():
  """``evaluate(weights, cfg) -> (S, TRIALS)`` numpy results, one compile per EvalConfig."""
  compiled = {}

  def run(weights, **cfg_kw):
    cfg = EvalConfig(position_jitter=0.0, yaw_jitter=0.0, **{"max_actions": 6, **cfg_kw})
    if cfg not in compiled:
      compiled[cfg] = jax.jit(make_scenario_evaluator(WORLD, scripted_q_maps, cfg), static_argnames="trials")
    out = compiled[cfg](weights, jax.random.PRNGKey(0), *slots(), trials=TRIALS)
    return {k: np.asarray(v) for k, v in out.items()}, cfg

  return run


def ends(results):
  return [[END_REASONS[int(code)] for code in row] for row in results["end_reason"]]


def test_a_trial_counts_every_action_up_to_the_one_that_grasps_the_target_and_then_stops(evaluate):
  # Grasp the other blocks first (each one removes it), then the target: 3 actions, then 1 where it is alone.
  results, cfg = evaluate(policy(target=1.0, other=2.0))
  np.testing.assert_array_equal(results["success"], 1.0)
  np.testing.assert_array_equal(results["success_action"], [[3, 3], [1, 1]])
  np.testing.assert_array_equal(results["num_actions"], [[3, 3], [1, 1]])  # frozen once grasped, 6 allowed
  np.testing.assert_array_equal(results["grasps"], results["num_actions"])
  np.testing.assert_array_equal(results["grasp_successes"], results["num_actions"])
  np.testing.assert_array_equal(results["pushes"], 0.0)
  assert ends(results) == [["target grasped"] * TRIALS] * 2
  # The maps' best values on the first observation only: a block other than the target (2) was there in scenario 0.
  np.testing.assert_array_equal(results["first_grasp_q"], [[2, 2], [1, 1]])
  np.testing.assert_array_equal(results["first_push_q"], 0.0)
  assert results["physics_ok"].all() and not results["contacts_saturated"].any()

  summary = summarise(results, cfg)
  assert summary["trials"] == 4 and summary["success_rate"] == 1.0
  assert summary["mean_actions"] == 2.0 and summary["std_actions"] == 1.0
  assert summary["success_within_5"] == 1.0
  assert summarise(results, EvalConfig(success_within=2))["success_within_2"] == 0.5
  assert summary["grasp_success_rate"] == 1.0 and summary["actions_per_trial"] == 2.0
  assert summary["trials_with_push"] == 0 and summary["success_rate_with_push"] is None
  assert summary["ends"]["target grasped"] == 1.0 and summary["first_grasp_q"] == 1.5


def test_a_policy_that_keeps_pushing_ends_at_the_worlds_limit_or_the_evaluations(evaluate):
  pusher = policy(target=1.0, other=2.0, push=3.0)
  results, cfg = evaluate(pusher)  # the world's 4 actions, before the evaluation's 6
  np.testing.assert_array_equal(results["num_actions"], 4.0)
  np.testing.assert_array_equal(results["pushes"], 4.0)
  np.testing.assert_array_equal(results["success"], 0.0)
  np.testing.assert_array_equal(results["success_action"], 0.0)
  np.testing.assert_array_equal(results["first_push_q"], 3.0)
  assert ends(results) == [["world's episode limit"] * TRIALS] * 2
  summary = summarise(results, cfg)
  assert summary["pushes_per_trial"] == 4.0 and summary["trials_with_push"] == 4
  assert summary["success_rate_with_push"] == 0.0 and summary["success_rate_without_push"] is None
  assert summary["mean_actions"] is None and summary["grasp_success_rate"] is None

  short, _ = evaluate(pusher, max_actions=2)  # the evaluation's 2 actions, before the world's 4
  np.testing.assert_array_equal(short["num_actions"], 2.0)
  assert ends(short) == [["action limit"] * TRIALS] * 2
  # Where the two limits fall on one action, the trial ran to the evaluation's own: its "action limit".
  level, _ = evaluate(pusher, max_actions=4)
  np.testing.assert_array_equal(level["num_actions"], 4.0)
  assert ends(level) == [["action limit"] * TRIALS] * 2

  # The Grasping-only baseline reads the same maps but never pushes: it clears the others and takes the target.
  grasping, _ = evaluate(pusher, grasping_only=True)
  np.testing.assert_array_equal(grasping["pushes"], 0.0)
  np.testing.assert_array_equal(grasping["success_action"], [[3, 3], [1, 1]])
  np.testing.assert_array_equal(grasping["first_push_q"], 3.0)  # still read, never acted on


def test_grasps_that_change_nothing_end_the_trial_at_the_worlds_no_change_limit(evaluate):
  # Grasping the bare table: each attempt fails and leaves the scene as it was, 3 times in a row.
  results, cfg = evaluate(policy(table=5.0))
  np.testing.assert_array_equal(results["num_actions"], 3.0)
  np.testing.assert_array_equal(results["grasps"], 3.0)
  np.testing.assert_array_equal(results["grasp_successes"], 0.0)
  assert ends(results) == [["no change"] * TRIALS] * 2
  assert summarise(results, cfg)["grasp_success_rate"] == 0.0


def test_each_trial_starts_from_its_own_jittered_scene():
  """``position_jitter`` moves every object by its own noise per trial. A grasp map that rises with the row shows
  where the target lay: at 1.5 pixels of std the trials of one scenario start from different rows, and the
  first grasp still finds the target in each."""
  def q_maps(weights, colour, depth, target_mask):
    rows = jnp.arange(target_mask.shape[1], dtype=jnp.float32)[None, :, None]
    q_push, _ = scripted_q_maps(weights, colour, depth, target_mask)
    return q_push, spread_over_rotations(target_mask * (1.0 + rows))

  cfg = EvalConfig(max_actions=1, position_jitter=0.015, yaw_jitter=0.0)
  evaluate = jax.jit(make_scenario_evaluator(WORLD, q_maps, cfg), static_argnames="trials")
  results = evaluate(policy(), jax.random.PRNGKey(0), *slots(), trials=8)
  first_rows = np.asarray(results["first_grasp_q"]) - 2.0  # the target's centre row (its lowest row + 1)
  assert all(len(set(row)) > 1 for row in first_rows), first_rows
  np.testing.assert_array_equal(np.asarray(results["success"]), 1.0)


class FailingToyWorld(ToyWorld):
  """The toy world whose physics fails at its second action and ends the episode there, as the MJX world's does."""

  def default_reward_weights(self):
    return {**super().default_reward_weights(), "physics_fail_at": 2.0}

  def step(self, state, action, rng, reward_weights):
    stepped = super().step(state, action, rng, reward_weights)
    return stepped.replace(done=stepped.done | ~stepped.info["physics_ok"])


def test_a_physics_failure_ends_the_trial_and_marks_it():
  world = FailingToyWorld(WORLD.cfg)
  cfg = EvalConfig(max_actions=6, position_jitter=0.0, yaw_jitter=0.0)
  evaluate = jax.jit(make_scenario_evaluator(world, scripted_q_maps, cfg), static_argnames="trials")
  results = {k: np.asarray(v) for k, v in evaluate(policy(push=3.0), jax.random.PRNGKey(0), *slots(),
                                                   trials=TRIALS).items()}
  np.testing.assert_array_equal(results["num_actions"], 2.0)  # stopped at the failing action, not run on
  assert not results["physics_ok"].any()
  assert ends(results) == [["physics failure"] * TRIALS] * 2
  assert summarise(results, cfg)["physics_ok"] is False
