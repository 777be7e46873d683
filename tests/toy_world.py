"""A trivial heightmap world with the push-grasp env interface, for unit tests of the learner.

Scene: an H x W table with one target block (a 3 x 3 pixel square, red) and up
to ``num_objects - 1`` grey distractor squares. A grasp whose pixel lies on the
target succeeds (reward 1, episode done); a grasp on a distractor succeeds with
reward 0.5 and removes it; a push starting on the target moves it 2 pixels
along the push direction (reward 0.25). Episodes are cut short (truncated)
after ``max_actions``, or after ``max_no_change`` actions in a row that changed
nothing, as the MJX world's are. ``reset_to`` starts a given scene (a scenario
file's slots, as the evaluator passes them).
A random-pixel grasp succeeds on the target ~9 / (H * W) of the time, so a
learner that reads the target mask beats it by a wide margin.

This is not a stub of the MJX world: it is a separate, fully specified MDP with
the same ``reset / step / observe`` interface, so the DQN can be tested quickly.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct


@struct.dataclass
class Action:
  primitive: jax.Array
  rotation: jax.Array
  row: jax.Array
  col: jax.Array


@struct.dataclass
class Observation:
  colour: jax.Array
  depth: jax.Array
  target_mask: jax.Array


@struct.dataclass
class ToyState:
  centres: jax.Array  # (N, 2) int32 (row, col) of each block centre; block 0 is the target
  active: jax.Array  # (N,) bool
  obs: Observation
  reward: jax.Array
  done: jax.Array
  info: dict
  num_actions: jax.Array
  episode_return: jax.Array
  no_change_count: jax.Array  # actions in a row that changed nothing
  target_slot: jax.Array  # always 0: ``reset_to`` puts a scenario's target in block 0


@dataclasses.dataclass(frozen=True)
class ToyConfig:
  size: int = 16
  max_objects: int = 4
  max_actions: int = 5
  max_no_change: int = 10

  @property
  def heightmap_size(self) -> int:
    return self.size


class ToyWorld:
  """Heightmap world with the ``PushGraspEnv`` interface (see the module docstring)."""

  Action = Action

  def __init__(self, cfg: ToyConfig = ToyConfig()):
    self.cfg = cfg
    self.config = cfg  # the name the evaluator and ``repeats`` read the episode limits under, as the MJX world's
    self.heightmap_size = cfg.size
    self.pixel_size = 0.01  # metres per pixel (a 16 cm table at the default size)
    self.num_rotations = 16

  def default_reward_weights(self):
    # physics_fail_at: fault injection for tests (the action count at which the
    # physics reports a blow-up; -1 = never). Traced, so it needs no recompile.
    return {"target_grasp": 1.0, "other_grasp": 0.5, "push_target": 0.25, "physics_fail_at": -1.0}

  def _render(self, centres, active):
    n = self.cfg.size
    rr, cc = jnp.meshgrid(jnp.arange(n), jnp.arange(n), indexing="ij")
    inside = (jnp.abs(rr[None] - centres[:, 0, None, None]) <= 1) & (jnp.abs(cc[None] - centres[:, 1, None, None]) <= 1)
    inside = inside & active[:, None, None]
    mask = inside[0].astype(jnp.float32)
    occupied = jnp.any(inside, axis=0)
    depth = jnp.where(occupied, 0.05, 0.0)
    red = jnp.array([0.9, 0.1, 0.1])
    grey = jnp.array([0.5, 0.5, 0.5])
    table = jnp.array([0.2, 0.3, 0.2])
    colour = jnp.where(inside[0][..., None], red, jnp.where(occupied[..., None], grey, table))
    return Observation(colour=colour, depth=depth, target_mask=mask)

  def observe(self, state):
    return state.obs

  def _info(self, **kw):
    base = {k: jnp.float32(0.0) for k in ("grasp_success", "target_grasped", "push", "grasp", "scene_changed",
                                           "push_touched_target", "margin_increased", "truncated")}
    base.update(physics_ok=jnp.bool_(True), num_actions=jnp.int32(0), episode_return=jnp.float32(0.0))
    base.update(kw)
    return base

  def reset(self, rng, num_objects):
    n = self.cfg.max_objects
    centres = jax.random.randint(rng, (n, 2), 2, self.cfg.size - 2, dtype=jnp.int32)
    active = jnp.arange(n) < jnp.clip(num_objects, 1, n)
    return self._start(centres, active)

  def reset_to(self, rng, slot_pos, slot_quat, slot_rgb, active, target_slot, position_jitter=0.0, yaw_jitter=0.0):
    """The scene of ``scenarios.scenario_to_slots``-like arrays: block i's centre at pixel (row, col) = slot_pos[i,
    :2] / pixel_size (shifted by ``position_jitter`` metres of noise, then rounded), the target slot's block as the
    target. Blocks are axis-aligned squares of fixed colours, so quaternions, colours and yaw play no part."""
    del slot_quat, slot_rgb, yaw_jitter
    shift = position_jitter * jax.random.normal(rng, slot_pos[:, :2].shape)
    centres = jnp.clip(jnp.round((slot_pos[:, :2] + shift) / self.pixel_size), 2, self.cfg.size - 3).astype(jnp.int32)
    first = jnp.arange(centres.shape[0]).at[0].set(target_slot).at[target_slot].set(0)  # the target to block 0
    return self._start(centres[first], jnp.asarray(active, bool)[first])

  def _start(self, centres, active):
    return ToyState(
        centres=centres, active=active, obs=self._render(centres, active), reward=jnp.float32(0.0),
        done=jnp.bool_(False), info=self._info(), num_actions=jnp.int32(0), episode_return=jnp.float32(0.0),
        no_change_count=jnp.int32(0), target_slot=jnp.int32(0),
    )

  def step(self, state, action, rng, reward_weights):
    del rng
    on = (jnp.abs(action.row - state.centres[:, 0]) <= 1) & (jnp.abs(action.col - state.centres[:, 1]) <= 1)
    on = on & state.active
    is_grasp = action.primitive == 1
    hit_target = on[0]
    hit_other = jnp.any(on[1:])
    target_grasped = is_grasp & hit_target
    other_grasped = is_grasp & ~hit_target & hit_other
    theta = action.rotation.astype(jnp.float32) * (2 * jnp.pi / self.num_rotations)
    shift = jnp.round(2.0 * jnp.stack([jnp.sin(theta), jnp.cos(theta)])).astype(jnp.int32)
    pushed = (~is_grasp) & hit_target
    centres = state.centres.at[0].set(
        jnp.where(pushed, jnp.clip(state.centres[0] + shift, 2, self.cfg.size - 3), state.centres[0]))
    first_other = jnp.argmax(on.at[0].set(False))
    active = jnp.where(other_grasped, state.active.at[first_other].set(False), state.active)
    active = active.at[0].set(state.active[0] & ~target_grasped)
    reward = (target_grasped * reward_weights["target_grasp"] + other_grasped * reward_weights["other_grasp"]
              + pushed * reward_weights["push_target"]).astype(jnp.float32)
    num_actions = state.num_actions + 1
    ret = state.episode_return + reward
    changed = pushed | target_grasped | other_grasped
    no_change = jnp.where(changed, 0, state.no_change_count + 1)
    # Cut short by a limit, not ended.
    truncated = ~target_grasped & ((num_actions >= self.cfg.max_actions) | (no_change >= self.cfg.max_no_change))
    done = target_grasped | truncated
    info = self._info(
        grasp_success=(target_grasped | other_grasped).astype(jnp.float32),
        target_grasped=target_grasped.astype(jnp.float32),
        push=(~is_grasp).astype(jnp.float32), grasp=is_grasp.astype(jnp.float32),
        scene_changed=changed.astype(jnp.float32),
        push_touched_target=pushed.astype(jnp.float32), truncated=truncated.astype(jnp.float32),
        num_actions=num_actions, episode_return=ret,
        physics_ok=num_actions != jnp.asarray(reward_weights["physics_fail_at"]).astype(jnp.int32),
    )
    return ToyState(centres=centres, active=active, obs=self._render(centres, active), reward=reward, done=done,
                    info=info, num_actions=num_actions, episode_return=ret, no_change_count=no_change,
                    target_slot=state.target_slot)
