"""The push-grasp world: batched, jittable ``reset`` / ``step`` / ``observe``.

One scene per call; batch with `jax.vmap` (every function is pure). Data flows
one way: scene -> heightmaps -> (agent) action -> primitive by physics -> next
scene -> heightmaps -> reward.

* ``reset(rng, num_objects)`` drops ``num_objects`` random slots of the object
  pool onto the table, lets physics settle them, picks one as the target (its
  own colour; distractors get the other colours of the palette) and renders.
  With ``EnvConfig.scenario_dir`` a share of resets instead starts from one of
  its scenes (colours as a drop's), turned and moved as a whole.
* ``reset_to(rng, slot_pos, slot_quat, slot_rgb, active, target_slot)`` starts
  from a given scene (scenario files), also settled by physics; its
  ``position_jitter`` / ``yaw_jitter`` make each start a different trial.
* ``step(state, action, rng, reward_weights)`` executes one push or grasp by
  physics (`primitives.execute`), parks objects that left the workspace
  (pushed off, or lifted out by a successful grasp), renders and rewards.

Episode logic (`EnvConfig`): ``done`` when the target was grasped, the target
left the workspace, the workspace is empty, after ``max_no_change`` actions in
a row that changed nothing (VPG: 10), after ``max_actions`` actions, or when the
physics went non-finite (``info["physics_ok"]`` false). The env never resets
itself: the agent selects ``where(done, reset_state, state)`` (PureJaxRL).
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from mjx_grasp.push_grasp import heightmap as heightmap_lib
from mjx_grasp.push_grasp import primitives as primitives_lib
from mjx_grasp.push_grasp import rewards as rewards_lib
from mjx_grasp.push_grasp import scenarios as scenarios_lib
from mjx_grasp.push_grasp import scene as scene_lib

# The observation *is* the set of heightmaps (colour, depth, target mask).
Observation = heightmap_lib.Heightmaps

# VPG's block colours (tableau palette), RGB in [0, 1]. The target gets one of
# them, the distractors the others, so the target's colour is its own.
PALETTE = np.array([
    [78, 121, 167], [89, 161, 79], [156, 117, 95], [242, 142, 43],
    [237, 201, 72], [186, 176, 172], [255, 87, 89], [176, 122, 161],
    [118, 183, 178], [255, 157, 167]], np.float32) / 255.0

INFO_FLAGS = ("grasp_success", "target_grasped", "push", "grasp",
              "scene_changed", "push_touched_target", "margin_increased",
              "grasp_on_target", "non_target_grasped", "target_lost", "truncated",
              # every contact slot touched at some physics step: `scene.SceneConfig.max_contacts` is too low
              "contacts_saturated")


@flax.struct.dataclass
class Action:
  """One action: int32 scalars (batch them by stacking)."""

  primitive: jax.Array  # 0 = push, 1 = grasp
  rotation: jax.Array  # k in [0, num_rotations)
  row: jax.Array  # heightmap pixel
  col: jax.Array


@dataclasses.dataclass(frozen=True)
class EnvConfig:
  """Static settings of the push-grasp world.

  Attributes:
    scene: model settings (workspace, object pool, physics).
    heightmap: resolution and workspace of the observations.
    primitives: heights, strokes and durations of push / grasp.
    reward: reward variant and detection thresholds.
    num_rotations: K; rotation k means angle k * 2 pi / K.
    max_actions: actions per episode before it ends.
    max_no_change: consecutive actions that change nothing before a reset
      (VPG: 10).
    settle_steps: fixed physics steps that let dropped objects fall into a pile.
    rest_steps: after those, at most this many more steps, in blocks of
      ``rest_block_steps``, while an object over the workspace moves faster
      than ``rest_speed`` (m/s) or ``rest_angular_speed`` (rad/s)
      (`scene.settle_until_rest`; 0, the default: off). The 7-object drop
      piles were at rest in 4 of 32 scenes after the 300 fixed steps, in 31
      of 32 with 600 (docs/results/reset_rest_fix_2026-12-24). Vmapped, the
      batch runs to its slowest scene: a large batch's reset costs
      settle_steps + rest_steps physics steps. Off by default for that cost
      (the `cpu` trainer at 0.81x with ``drop_stack="overlapping"``): 3 seeds
      of the `cpu` config learnt no worse with both on
      (docs/results/rest_seeds_2026-12-24; one earlier run's worse figure,
      docs/results/make_train_rest_2026-12-24, was within the seeds' spread).
    num_objects: objects of a default reset (training phases override it).
    push_surface_margin: pushes start above the highest point within this
      distance (m) of the chosen pixel (about the closed fingers' half width),
      so the fingers do not land on an object's edge.
    scenario_dir: a folder of scenario files (any format
      `scenarios.load_scenarios` reads); when set, a share ``scenario_fraction``
      of resets starts from one of its scenes, turned and moved at random as a
      whole (`scene.sample_scenario_poses`), instead of a random drop. Its
      scenes must fit ``scene.object_pool`` and keep their own object counts
      (training phases change the drops only). "" (default): drops only.
    scenario_fraction: in [0, 1], the share of resets drawn from
      ``scenario_dir``.
  """

  scene: scene_lib.SceneConfig = scene_lib.SceneConfig()
  heightmap: heightmap_lib.HeightmapConfig = heightmap_lib.HeightmapConfig()
  primitives: primitives_lib.PrimitiveConfig = primitives_lib.PrimitiveConfig()
  reward: rewards_lib.RewardConfig = rewards_lib.RewardConfig()
  num_rotations: int = 16
  max_actions: int = 30
  max_no_change: int = 10
  settle_steps: int = 300
  rest_steps: int = 0
  rest_block_steps: int = 50
  rest_speed: float = 0.05
  rest_angular_speed: float = 1.0
  num_objects: int = 7
  push_surface_margin: float = 0.01
  scenario_dir: str = ""
  scenario_fraction: float = 0.5

  def __post_init__(self):
    sizes = {"scene.workspace_size": self.scene.workspace_size,
             "heightmap.workspace_size": self.heightmap.workspace_size,
             "reward.workspace_size": self.reward.workspace_size}
    if len(set(sizes.values())) != 1:
      raise ValueError(
          f"EnvConfig: the workspace sizes differ ({sizes}); set all three to "
          "the same value (or use EnvConfig.with_workspace(size))")
    if self.reward.num_rotations != self.num_rotations:
      raise ValueError(
          f"EnvConfig: reward.num_rotations={self.reward.num_rotations} differs "
          f"from num_rotations={self.num_rotations}; set both to the same value")
    if self.reward.push_length != self.primitives.push_length:
      raise ValueError(
          f"EnvConfig: reward.push_length={self.reward.push_length} differs from "
          f"primitives.push_length={self.primitives.push_length}")
    for name in ("num_rotations", "max_actions", "max_no_change"):
      if int(getattr(self, name)) < 1:
        raise ValueError(f"EnvConfig.{name} must be >= 1, got {getattr(self, name)}")
    if self.push_surface_margin < 0:
      raise ValueError(f"EnvConfig.push_surface_margin must be >= 0 m, got {self.push_surface_margin}")
    if not 0.0 <= self.scenario_fraction <= 1.0:
      raise ValueError(f"EnvConfig.scenario_fraction must be in [0, 1] (the share of resets drawn from "
                       f"scenario_dir), got {self.scenario_fraction!r}")
    if self.settle_steps < 0:
      raise ValueError(f"EnvConfig.settle_steps must be >= 0, got {self.settle_steps}")
    if self.rest_steps < 0 or self.rest_block_steps < 1:
      raise ValueError(f"EnvConfig.rest_steps must be >= 0 and rest_block_steps >= 1, got {self.rest_steps} "
                       f"and {self.rest_block_steps}")
    if self.rest_steps and self.settle_steps % self.rest_block_steps:
      raise ValueError(f"EnvConfig.settle_steps={self.settle_steps} must be a multiple of rest_block_steps="
                       f"{self.rest_block_steps} while rest_steps > 0 (both run in one loop of blocks); change one, "
                       "or set rest_steps=0")
    if not (self.rest_speed > 0 and self.rest_angular_speed > 0):
      raise ValueError(f"EnvConfig.rest_speed and rest_angular_speed must be > 0, got {self.rest_speed} and "
                       f"{self.rest_angular_speed}")
    if not 1 <= self.num_objects <= len(self.scene.object_pool):
      raise ValueError(
          f"EnvConfig.num_objects={self.num_objects} must be in [1, "
          f"{len(self.scene.object_pool)}] (the size of scene.object_pool)")

  def with_workspace(self, size: float) -> "EnvConfig":
    """The same settings on a workspace of side ``size`` (m), kept consistent."""
    return dataclasses.replace(
        self,
        scene=dataclasses.replace(self.scene, workspace_size=size),
        heightmap=dataclasses.replace(self.heightmap, workspace_size=size),
        reward=dataclasses.replace(self.reward, workspace_size=size))

  @property
  def heightmap_size(self) -> int:
    return int(self.heightmap.resolution)


@flax.struct.dataclass
class EnvState:
  """One scene (a pytree; batch by vmap).

  Attributes:
    data: MJX physics state.
    obs: heightmaps of the current scene.
    active: (N,) bool, slots in the workspace.
    target_slot: int32 slot of the target.
    slot_rgb: (N, 3) colour per slot.
    reward: reward of the last action.
    done: the episode is over (the agent resets the scene).
    num_actions: actions taken in this episode.
    no_change_count: consecutive actions that changed nothing.
    episode_return: sum of rewards in this episode.
    info: per-step flags (float32 0/1) and measures, see `INFO_FLAGS`.
  """

  data: mjx.Data
  obs: Observation
  active: jax.Array
  target_slot: jax.Array
  slot_rgb: jax.Array
  reward: jax.Array
  done: jax.Array
  num_actions: jax.Array
  no_change_count: jax.Array
  episode_return: jax.Array
  info: dict[str, Any]


class PushGraspEnv:
  """The MJX push-grasp world (see the module docstring)."""

  Action = Action

  def __init__(self, config: EnvConfig = EnvConfig()):
    self.config = config
    self.mj_model, self.layout = scene_lib.build_model(config.scene)
    self.mjx_model = mjx.put_model(self.mj_model)
    self._data0 = scene_lib.initial_data(self.mj_model, self.layout)
    self._render = heightmap_lib.make_renderer(config.scene.object_pool,
                                               config.heightmap)
    self._execute = primitives_lib.make_execute(self.layout, config.primitives)
    self._pad_samples = _pad_footprint_samples(config)
    self.heightmap_size = config.heightmap_size
    self.pixel_size = float(config.heightmap.pixel_size)  # metres per heightmap pixel
    self.num_rotations = int(config.num_rotations)
    self.num_slots = self.layout.num_slots
    self.scenario_bank = None
    if config.scenario_dir:
      self.scenario_bank = scenarios_lib.scenario_bank(
          scenarios_lib.load_scenarios(config.scenario_dir), config.scene.object_pool,
          config.scene.workspace_size)

  @staticmethod
  def default_config() -> EnvConfig:
    return EnvConfig()

  def default_reward_weights(self) -> rewards_lib.RewardWeights:
    return rewards_lib.RewardWeights()

  # -- observation ---------------------------------------------------------

  def observe(self, state: EnvState) -> Observation:
    return state.obs

  def render(self, data: mjx.Data, slot_rgb, active, target_slot) -> Observation:
    pos, quat = scene_lib.object_poses(self.layout, data)
    return self._render(pos, quat, slot_rgb, active, target_slot)

  # -- reset ---------------------------------------------------------------

  def reset(self, rng: jax.Array, num_objects: Any = None) -> EnvState:
    """A new random scene of ``num_objects`` (may be traced) settled objects, or one of the scenario bank's."""
    if num_objects is None:
      num_objects = self.config.num_objects
    k_drop, k_target, k_colour = jax.random.split(rng, 3)
    pos, quat, active = scene_lib.sample_drop_poses(k_drop, self.config.scene,
                                                    num_objects)
    # Target: a uniformly random active slot (Gumbel-max over the active ones).
    gumbel = jax.random.gumbel(k_target, (self.num_slots,))
    target = jnp.argmax(jnp.where(active, gumbel, -jnp.inf)).astype(jnp.int32)
    if self.scenario_bank is not None:
      # Keys apart from the drop's, so a world without a bank draws the same drops.
      k_source, k_scene = jax.random.split(jax.random.fold_in(rng, 1))
      from_bank = jax.random.uniform(k_source) < self.config.scenario_fraction
      bank_scene = scene_lib.sample_scenario_poses(k_scene, self.scenario_bank, self.config.scene.workspace_size)
      pos, quat, active, target = (jnp.where(from_bank, b, d) for b, d in
                                   zip(bank_scene, (pos, quat, active, target)))
    slot_rgb = self._colours(k_colour, target)
    return self._start(pos, quat, slot_rgb, active, target)

  def reset_to(self, rng: jax.Array, slot_pos, slot_quat, slot_rgb, active,
               target_slot, position_jitter: float = 0.0, yaw_jitter: float = 0.0) -> EnvState:
    """Starts from a given scene (e.g. `scenarios.scenario_to_slots`).

    ``position_jitter`` (m) and ``yaw_jitter`` (rad), the stds of a random shift and turn of every object drawn
    from ``rng`` (`scene.jitter_object_poses`), make one scene many trials; with both 0 (default) ``rng`` is
    unused, the physics being deterministic. They are static floats (not traced): they decide whether the
    jitter is part of the program.
    """
    slot_pos, slot_quat = jnp.asarray(slot_pos), jnp.asarray(slot_quat)
    if position_jitter or yaw_jitter:
      slot_pos, slot_quat = scene_lib.jitter_object_poses(rng, slot_pos, slot_quat, jnp.asarray(active, bool),
                                                          position_jitter, yaw_jitter)
    return self._start(slot_pos, slot_quat,
                       jnp.asarray(slot_rgb, jnp.float32),
                       jnp.asarray(active, bool),
                       jnp.asarray(target_slot, jnp.int32))

  def _colours(self, rng, target):
    perm = jax.random.permutation(rng, len(PALETTE))
    others = jnp.asarray(PALETTE)[perm[1:]]
    slots = jnp.arange(self.num_slots)
    # Distractor i takes the i-th other colour (cycling when the pool is large).
    distractor = others[jnp.mod(slots, len(PALETTE) - 1)]
    return jnp.where((slots == target)[:, None], jnp.asarray(PALETTE)[perm[0]],
                     distractor)

  def _start(self, pos, quat, slot_rgb, active, target) -> EnvState:
    data = scene_lib.set_object_poses(self.layout, self._data0, pos, quat, active)
    cfg = self.config
    if cfg.rest_steps:  # the fixed steps and the ones until rest in one loop: one physics step to compile
      data, _ = scene_lib.settle_until_rest(self.mjx_model, data, self.layout, active,
                                            cfg.settle_steps + cfg.rest_steps, cfg.rest_block_steps,
                                            cfg.rest_speed, cfg.rest_angular_speed, min_steps=cfg.settle_steps)
    else:
      data = scene_lib.settle(self.mjx_model, data, cfg.settle_steps, self.layout)
    data, active = self._park_outside(data, active)
    obs = self.render(data, slot_rgb, active, target)
    ok = _finite(data)
    # A scene whose settling blew up is marked done (the agent draws another);
    # its observation is blanked so no NaN reaches a network or a replay.
    obs = jax.tree.map(lambda x: jnp.where(ok, x, 0.0), obs)
    zero = jnp.float32(0.0)
    info = {k: zero for k in INFO_FLAGS}
    info.update(physics_ok=ok, num_actions=jnp.int32(0),
                contacts_saturated=jnp.asarray(scene_lib.contacts_saturated(data), jnp.float32),
                episode_return=zero, no_change_count=jnp.int32(0))
    return EnvState(
        data=data, obs=obs, active=active, target_slot=target,
        slot_rgb=slot_rgb, reward=zero,
        done=~active[target] | ~info["physics_ok"],
        num_actions=jnp.int32(0), no_change_count=jnp.int32(0),
        episode_return=zero, info=info)

  def _park_outside(self, data, active):
    """Deactivates and parks slots that are no longer over the workspace."""
    still = active & scene_lib.object_active(self.layout, data)
    leaving = active & ~still
    pos, quat = scene_lib.object_poses(self.layout, data)
    park_pos = jnp.asarray(self.layout.park_pos, data.qpos.dtype)
    park_quat = jnp.asarray(self.layout.park_quat, data.qpos.dtype)
    pos = jnp.where(leaving[:, None], park_pos, pos)
    quat = jnp.where(leaving[:, None], park_quat, quat)
    qpos = data.qpos.at[self.layout.slot_pos_index()].set(pos)
    qpos = qpos.at[self.layout.slot_quat_index()].set(quat)
    dof = self.layout.slot_dof_index()
    qvel = data.qvel.at[dof].set(jnp.where(leaving[:, None], 0.0, data.qvel[dof]))
    return data.replace(qpos=qpos, qvel=qvel), still

  # -- step ----------------------------------------------------------------

  def _action_pixel(self, action: Action):
    """(row, col) of an action's pixel, clipped to the map, and its world x, y."""
    res = self.heightmap_size
    row = jnp.clip(jnp.asarray(action.row, jnp.int32), 0, res - 1)
    col = jnp.clip(jnp.asarray(action.col, jnp.int32), 0, res - 1)
    x, y = heightmap_lib.pixel_to_world(row, col, self.config.heightmap)
    return row, col, x, y

  def action_angle(self, action: Action) -> jax.Array:
    """Push direction / jaw closing axis of an action's rotation (rad)."""
    return (jnp.asarray(action.rotation, jnp.float32)
            * (2 * jnp.pi / self.num_rotations))

  def action_position(self, obs: Observation, action: Action) -> jax.Array:
    """World [x, y, local surface z] of an action's pixel."""
    row, col, x, y = self._action_pixel(action)
    grasp_z = obs.depth[row, col]
    r = int(np.ceil(_margin_pixels(self.config)))
    padded = jnp.pad(obs.depth, r)
    patch = jax.lax.dynamic_slice(padded, (row, col), (2 * r + 1, 2 * r + 1))
    push_z = patch.max()
    z = jnp.where(jnp.asarray(action.primitive) == primitives_lib.GRASP,
                  grasp_z, push_z)
    return jnp.stack([x, y, z]).astype(jnp.float32)

  def pad_floor(self, obs: Observation, action: Action) -> jax.Array:
    """Highest heightmap surface under a grasp's two open pads (world z).

    The grasp stops its pads above it (`PrimitiveConfig.pad_clearance`), so a
    grasp whose jaws would land on a neighbour closes above it (and usually
    misses) instead of pressing the neighbour into the table.
    """
    res = self.heightmap_size
    _, _, x, y = self._action_pixel(action)
    angle = self.action_angle(action)
    c, s = jnp.cos(angle), jnp.sin(angle)
    u, v = self._pad_samples  # along the jaw axis / across it (tool frame)
    px, py = x + u * c + v * s, y + u * s - v * c
    prow, pcol = heightmap_lib.world_to_pixel(px, py, self.config.heightmap)
    inside = (prow >= 0) & (prow < res) & (pcol >= 0) & (pcol < res)
    surface = obs.depth[jnp.clip(prow, 0, res - 1), jnp.clip(pcol, 0, res - 1)]
    return jnp.max(jnp.where(inside, surface, 0.0))

  def step(self, state: EnvState, action: Action, rng: jax.Array = None,
           reward_weights: rewards_lib.RewardWeights | None = None) -> EnvState:
    """Executes one primitive by physics and returns the next state."""
    del rng  # the physics is deterministic; kept for a uniform agent API
    if reward_weights is None:
      reward_weights = self.default_reward_weights()
    cfg = self.config
    position = self.action_position(state.obs, action)
    data, outcome = self._execute(self.mjx_model, state.data, action.primitive,
                                  position, self.action_angle(action),
                                  self.pad_floor(state.obs, action))
    data, active = self._park_outside(data, state.active)
    target_grasped = outcome.grasp_success & (outcome.lifted_slot
                                              == state.target_slot)
    obs = self.render(data, state.slot_rgb, active, state.target_slot)
    reward, flags = rewards_lib.compute_reward(
        state.obs, obs, action, outcome.grasp_success, target_grasped,
        reward_weights, cfg.reward)

    changed = flags["scene_changed"] | outcome.grasp_success
    no_change = jnp.where(changed, 0, state.no_change_count + 1)
    num_actions = state.num_actions + 1
    physics_ok = outcome.physics_ok & _finite(data)
    target_lost = ~active[state.target_slot] & ~target_grasped & physics_ok
    ended = target_grasped | target_lost | ~jnp.any(active) | ~physics_ok
    # Cut short by a limit, not ended: the next state still has a value (a learner bootstraps through it).
    truncated = ~ended & ((no_change >= cfg.max_no_change) | (num_actions >= cfg.max_actions))
    done = ended | truncated
    # A primitive whose physics went non-finite is undone: the scene keeps its
    # pre-action state (so no NaN reaches observations, replay or rewards), the
    # reward is 0 and the episode ends, so the agent resets the scene. The
    # agent sees it as info["physics_ok"] = False and decides what to do.
    keep = lambda new, old: jax.tree.map(  # noqa: E731
        lambda a, b: jnp.where(physics_ok, a, b), new, old)
    data, obs, active = keep((data, obs, active), (state.data, state.obs, state.active))
    reward = jnp.where(physics_ok, reward, 0.0)
    target_grasped = target_grasped & physics_ok
    flags = {k: (v & physics_ok) if v.dtype == jnp.bool_ else v for k, v in flags.items()}
    episode_return = state.episode_return + reward

    info = {k: jnp.asarray(flags[k], jnp.float32)
            for k in INFO_FLAGS if k in flags}
    info.update(
        grasp_success=jnp.asarray(outcome.grasp_success & physics_ok, jnp.float32),
        target_lost=jnp.asarray(target_lost, jnp.float32),
        truncated=jnp.asarray(truncated, jnp.float32),
        contacts_saturated=jnp.asarray(outcome.contacts_saturated, jnp.float32),
        physics_ok=physics_ok, num_actions=num_actions,
        episode_return=episode_return, no_change_count=no_change)
    return EnvState(
        data=data, obs=obs, active=active, target_slot=state.target_slot,
        slot_rgb=state.slot_rgb, reward=reward, done=done,
        num_actions=num_actions, no_change_count=no_change,
        episode_return=episode_return, info=info)


def _margin_pixels(config: EnvConfig) -> float:
  """`push_surface_margin` in heightmap pixels."""
  return config.push_surface_margin / config.heightmap.pixel_size


def _pad_footprint_samples(config: EnvConfig) -> tuple[np.ndarray, np.ndarray]:
  """Tool-frame (u, v) points over both open pads (u along the jaw axis, v
  across it), at most a heightmap pixel apart.

  A point reads the pixel containing it, whose centre (where the heightmap
  was cast) can be half a pixel diagonal, px / sqrt(2), away; so the points
  keep that far inside the pad, and every pixel read has its centre on the
  pad. Without the inset, at 64 x 64 (7 mm pixels) grasps whose pads clear
  the target by a few mm read the target's top and closed above it. The cost
  is the other way round: an obstacle under less than that of the pad's edge
  is missed, and the press limit (`PrimitiveConfig.max_press_depth`) is what
  acts there.
  """
  g = config.scene.robot.gripper
  px = config.heightmap.pixel_size
  inset = px / np.sqrt(2.0)
  def axis(lo, hi):
    lo, hi = lo + inset, hi - inset
    if hi <= lo:  # pad thinner than two insets: its centre line
      return np.array([(lo + hi) / 2])
    return np.linspace(lo, hi, max(2, int(np.ceil((hi - lo) / px)) + 1))
  u = axis(g.max_half_opening, g.max_half_opening + 2 * g.pad_half_thickness)
  u = np.concatenate([u, -u])
  v = axis(-g.pad_half_width, g.pad_half_width)
  uu, vv = np.meshgrid(u, v, indexing="ij")
  return (uu.ravel().astype(np.float32), vv.ravel().astype(np.float32))


def _finite(data: mjx.Data) -> jax.Array:
  return jnp.all(jnp.isfinite(data.qpos)) & jnp.all(jnp.isfinite(data.qvel))


@functools.cache
def cached_env(config: EnvConfig) -> PushGraspEnv:
  """One env per config per process (building + put_model costs seconds)."""
  return PushGraspEnv(config)
