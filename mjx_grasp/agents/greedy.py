"""The greedy choice over a batch of push and grasp Q maps, shared by the trainer (its exploit branch) and the
evaluator, so that a policy is evaluated exactly as it acts in training."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp


def _argmax(q_push: jax.Array, q_grasp: jax.Array, grasping_only: bool) -> tuple[jax.Array, jax.Array]:
  b = q_grasp.shape[0]
  flat_p, flat_g = q_push.reshape(b, -1), q_grasp.reshape(b, -1)
  if grasping_only:
    primitive = jnp.ones((b,), jnp.int32)
  else:
    primitive = (flat_g.max(-1) >= flat_p.max(-1)).astype(jnp.int32)
  index = jnp.where(primitive == 1, flat_g.argmax(-1), flat_p.argmax(-1)).astype(jnp.int32)
  return primitive, index


def greedy_indices(q_push: jax.Array, q_grasp: jax.Array, grasping_only: bool,
                   exclude: tuple[jax.Array, jax.Array] | None = None) -> tuple[jax.Array, jax.Array]:
  """(primitive (B,), flat index into (R, H, W) (B,)) of the best action of (B, R, H, W) Q maps.

  A tie between the primitives goes to the grasp; ``grasping_only`` never pushes. ``exclude``: optional (push,
  grasp) boolean masks like the maps (``repeats.exclusion_masks``), True where an action must not be chosen; a
  scene where every allowed action is excluded gets its unmasked best one rather than an arbitrary excluded one."""
  if exclude is None:
    return _argmax(q_push, q_grasp, grasping_only)
  push_mask, grasp_mask = exclude
  primitive, index = _argmax(jnp.where(push_mask, -jnp.inf, q_push), jnp.where(grasp_mask, -jnp.inf, q_grasp),
                             grasping_only)
  b = q_grasp.shape[0]
  at = lambda mask: jnp.take_along_axis(mask.reshape(b, -1), index[:, None], -1)[:, 0]  # noqa: E731
  nothing_left = jnp.where(primitive == 1, at(grasp_mask), at(push_mask))
  unmasked_primitive, unmasked_index = _argmax(q_push, q_grasp, grasping_only)
  return (jnp.where(nothing_left, unmasked_primitive, primitive),
          jnp.where(nothing_left, unmasked_index, index))


def actions_at(primitive: jax.Array, index: jax.Array, shape: tuple[int, int, int], action_cls: Any) -> Any:
  """The world's action (``action_cls(primitive, rotation, row, col)``) at flat indices into (R, H, W)."""
  rotation, row, col = jnp.unravel_index(index, shape)
  i32 = lambda x: jnp.asarray(x, jnp.int32)  # noqa: E731
  return action_cls(primitive=i32(primitive), rotation=i32(rotation), row=i32(row), col=i32(col))


def greedy_actions(q_push: jax.Array, q_grasp: jax.Array, grasping_only: bool, action_cls: Any,
                   exclude: tuple[jax.Array, jax.Array] | None = None) -> Any:
  """The argmax action over (primitive, rotation, pixel) of (B, R, H, W) Q maps (``exclude``: see
  ``greedy_indices``)."""
  primitive, index = greedy_indices(q_push, q_grasp, grasping_only, exclude)
  return actions_at(primitive, index, q_grasp.shape[1:], action_cls)
