"""Greedy action choice that does not repeat an action which changed nothing.

A frozen greedy Q policy is deterministic: when its best grasp fails without moving anything, the next heightmap
is the one it just saw, so it picks the same grasp again, until the world ends the episode after
``max_no_change`` unchanged actions (VPG: 10). During training the online update lowers the failed pixel's Q value and
exploration breaks the loop; a policy that no longer learns (evaluation) has neither. (VPG's released code, as
we remember it and did not re-check, keeps back-propagating during its test runs, which also breaks the loop.)
Here the agent instead remembers its last ``K`` actions and, while
the scene has not changed since them, excludes their neighbourhoods from the argmax: the next choice is the best
action not yet tried on this unchanged scene. It counts the unchanged actions itself, from the world's
``info["scene_changed"]``; once an action changes the scene, or the episode ends, nothing is excluded.

An excluded neighbourhood is the same primitive, the same rotation (for a grasp also the rotation half a turn
away: a parallel-jaw grasp is symmetric) and the pixels within ``radius_px`` of the tried one. Only the choice
is masked; values and bootstrap targets stay those of the unmasked Q maps.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from networks.rotation import half_turn


# Actions remembered per scene in a world without a ``max_no_change`` (see ``memory_for``): VPG's, and our world's
# default.
MEMORY = 10


@struct.dataclass
class RecentActions:
  """The last K actions of each of B scenes, newest first ((B, K) int32 each; primitive -1 = none yet),
  and ``unchanged`` (B,): how many of the newest ones left the scene as it was (all of them since the last
  change)."""

  primitive: jax.Array
  rotation: jax.Array
  row: jax.Array
  col: jax.Array
  unchanged: jax.Array


def memory_for(env: Any) -> int:
  """Actions to remember in ``env``: its ``max_no_change`` (a scene unchanged for longer is reset by the world,
  and a memory shorter than it would let a frozen policy cycle), else ``MEMORY``."""
  return int(getattr(getattr(env, "config", None), "max_no_change", MEMORY))


def init(batch: int, memory: int = MEMORY) -> RecentActions:
  """No action remembered yet."""
  none = jnp.full((batch, memory), -1, jnp.int32)
  return RecentActions(primitive=none, rotation=none, row=none, col=none, unchanged=jnp.zeros((batch,), jnp.int32))


def scene_changed(info: dict) -> jax.Array:
  """(B,) bool: the step changed the scene, by the world's ``info``: ``scene_changed`` or a successful grasp (which
  changes the scene even where the heightmaps barely show it)."""
  return (jnp.asarray(info["scene_changed"]) > 0.5) | (jnp.asarray(info["grasp_success"]) > 0.5)


def remember(recent: RecentActions, action: Any, info: dict, episode_done: jax.Array) -> RecentActions:
  """Records a batch of executed actions (fields primitive, rotation, row, col, each (B,)) as the newest.

  ``info`` is the world's step info (`scene_changed`); ``episode_done`` (B,) marks scenes whose next state is a
  fresh episode, on which nothing has been tried."""
  def push(history, value):
    return jnp.concatenate([jnp.asarray(value, jnp.int32)[:, None], history[:, :-1]], axis=1)

  fresh = scene_changed(info) | jnp.asarray(episode_done).astype(bool)
  unchanged = jnp.where(fresh, 0, jnp.minimum(recent.unchanged + 1, recent.primitive.shape[1]))
  return RecentActions(primitive=push(recent.primitive, action.primitive),
                       rotation=push(recent.rotation, action.rotation),
                       row=push(recent.row, action.row), col=push(recent.col, action.col),
                       unchanged=unchanged)


def exclusion_masks(recent: RecentActions, shape: tuple[int, int, int, int], radius_px: float
                    ) -> tuple[jax.Array, jax.Array]:
  """(push, grasp) boolean masks of shape ``shape`` = (B, R, H, W): True where a choice would repeat one of the
  newest ``recent.unchanged`` actions, those tried on the scene as it is now."""
  _, r, h, w = shape
  k = recent.primitive.shape[1]
  # Entries past ``unchanged`` (older tries, or the -1 of an empty slot) exclude nothing.
  live = jnp.arange(k)[None, :] < recent.unchanged[:, None]  # (B, K)
  rotations = jnp.arange(r)[None, None, :]
  same_rotation = rotations == recent.rotation[:, :, None]  # (B, K, R)
  grasp_rotation = same_rotation
  if r % 2 == 0:  # parallel jaws: the grasp at k + R/2 is the same grasp
    grasp_rotation = grasp_rotation | (rotations == half_turn(recent.rotation, r)[:, :, None])
  ys = jnp.arange(h)[None, None, :, None]
  xs = jnp.arange(w)[None, None, None, :]
  near = ((ys - recent.row[:, :, None, None]) ** 2 + (xs - recent.col[:, :, None, None]) ** 2) \
      <= radius_px ** 2  # (B, K, H, W)
  near = near.astype(jnp.float32)

  def mask(primitive, rotation_match):
    weight = (live & (recent.primitive == primitive))[:, :, None] & rotation_match  # (B, K, R)
    return jnp.einsum("bkr,bkhw->brhw", weight.astype(jnp.float32), near) > 0

  return mask(0, same_rotation), mask(1, grasp_rotation)
