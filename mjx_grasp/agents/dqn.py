"""One compiled DQN trainer for target-oriented push-grasping (VPG-style).

Everything of an iteration runs inside one ``lax.scan`` for a batch of B scenes:

  act on heightmaps s_t (epsilon-greedy over primitive, rotation, pixel)
  -> env.step by physics (vmapped) -> reward r_t, s_t+1, done
  -> auto-reset: ``where(done, reset_state, stepped_state)`` per scene
  -> Q maps of both nets, all rotations, on the next acting heightmaps
     (these give the next action AND max_a Q(s_t+1, a) for the new targets)
  -> store (s_t, a_t, r_t, s_t+1, done) in the device-resident replay
  -> one SGD step of the Huber loss on the executed pixel of the B new
     transitions plus ``replay_batch`` sampled ones (targets recomputed with the
     current/target network on their s_t+1).

Choices (documented because they differ between references):

* Target ``y = r + gamma * max Q(s')`` with the max over both maps and all
  rotations; ``y = r`` when the env says ``done`` (terminal: no bootstrap).
* Only the executed pixel/rotation gets gradient; a grasp also trains rotation
  ``k + R/2`` with the same label (a parallel-jaw grasp is symmetric, as VPG).
* Random actions are uniform over primitive, rotation and pixel (VPG draws a
  random primitive but keeps the greedy pixel; uniform pixels explore more).
  ``explore_radius`` > 0 draws the pixel near an object instead: on a sparse
  table most uniform pixels are bare, and a push there teaches nothing.
  ``explore_pushes_inward`` starts each exploratory push on bare table just
  outside an object and runs it into the object: the pushes that change a
  tight pile (a push started on top of blocks skims over them).
* Actions for s_t+1 are chosen with the parameters before this iteration's
  update (as VPG, which forwards the new state and then trains on the last one).
* Epsilon ``max(eps_start * eps_decay^t, eps_end)``, t = actions per scene.

The scene batch is sharded over all local devices (1-D mesh, axis "scenes");
parameters are replicated. Hyper-parameters that are values (lr, gamma, ...)
are a pytree (``HParams``), so ``jax.vmap(trainer.train)`` over seeds and
hyper-parameters is one compiled call.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np
import optax
from flax import struct
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mjx_grasp.agents import replay as replay_lib
from mjx_grasp.agents import greedy
from mjx_grasp.agents import repeats
from networks import chunks
from networks import rotation

TARGET_NETWORK_KINDS = ("none", "polyak", "periodic")
SCENE_AXIS = "scenes"


@dataclasses.dataclass(frozen=True)
class TrainConfig:
  """Static settings of a training run (shapes, loop counts, switches).

  Attributes:
    env: the world's ``EnvConfig`` (frozen; heightmap size, reward variant ...).
    network: the Q-networks' ``QNetConfig`` (frozen).
    num_scenes: B, scenes simulated in parallel (sharded over devices).
    num_iterations: iterations (= actions per scene) of the whole run.
    iterations_per_chunk: iterations per compiled ``run_chunk`` call; Python logs
      and checkpoints between chunks.
    replay: replay buffer settings (capacity, uniform / prioritised).
    replay_batch: transitions sampled from the replay per update, in addition
      to the B new ones.
    target_network: ``"none"`` (bootstrap with the online net), ``"polyak"``
      (target <- (1 - tau) target + tau online, every iteration) or
      ``"periodic"`` (copy every ``target_update_period`` iterations).
    target_update_period: period of the ``"periodic"`` copy.
    phases: ((first_iteration, num_objects), ...) for new scenes; the paper
      trains with 3 objects, then 7.
    stop_on_physics_failure: True stops the run at the first physics blow-up
      (``info["physics_ok"]`` false). False keeps training: the world undoes a
      blown-up primitive and ends that episode, the transition gets no weight
      in the loss and is not stored in the replay, ``physics_failures`` counts
      them per iteration and the first offending scene is still recorded
      (``experiments.train`` saves it).
    grasping_only: never push (the Grasping-only baseline).
    bootstrap_unchanged: True (default): every target is r + gamma * max Q(s') unless the episode ended there.
      False is VPG's rule (``get_label_value``): an action that changed nothing and grasped nothing gets r alone,
      so a push into empty table or a grasp that closes on air is worth its reward and no more, where with the
      bootstrap it is worth gamma times the value of the scene it left unchanged. Episodes cut short by the
      world's limits (``max_actions``, ``max_no_change``) are bootstrapped either way: the limit is not part of
      the state the network sees.
    symmetric_grasp_label: also train grasp rotation k + R/2 (VPG).
    avoid_repeats: the greedy choice skips actions that changed nothing on the scene since they were taken
      (``mjx_grasp.agents.repeats``): the same primitive and rotation within ``repeat_radius`` metres of a tried
      pixel. It matters most for a frozen policy (evaluation), which would otherwise repeat a failed grasp until
      the world's ``max_no_change`` ends the episode; it applies in training too, so that train and evaluation
      choose the same way. Exploratory (random) actions and the bootstrap targets are unaffected.
    repeat_radius: radius (m) of an excluded neighbourhood (0: only the tried pixel).
    reset_fraction: in (0, 1]; K = reset_fraction * B (rounded up to a multiple of the device count) fresh
      scenes are dropped and settled per round of the auto-reset. A reset (drop + settle) costs about as much
      physics as a primitive, and only the scenes whose episode ended need one: the i-th done scene takes the
      i-th fresh scene, in ceil(n_done / K) rounds of one compiled K-scene reset (none when no episode ended).
      Smaller K wastes less physics; larger K needs fewer sequential rounds (on a GPU a round of a small batch
      costs nearly as much as one of a large batch). 1.0 = one round of B whenever any episode ended.
    explore_radius: 0 (default): exploratory pixels are uniform over the heightmap. > 0 (m): each is drawn
      uniformly from the square of this half-side around a random pixel of an object (``exploration_pixels``), so
      that random pushes and grasps start where they can touch something (the `cpu` config's four blocks cover
      about 5 % of its workspace: most uniform pixels are bare table). Rotation and primitive stay uniform;
      greedy actions are unaffected.
    explore_pushes_inward: False (default): an exploratory push starts at its ``explore_radius`` pixel like an
      exploratory grasp. True (needs ``explore_radius`` > 0): it starts on bare table just outside an object and
      runs into it (``inward_push_pixels``): from a random object pixel it walks back against the push's (uniform)
      direction, at most ``explore_radius``, to the first pixel with no object within ``explore_push_clearance``.
      Where the blocks press together, a push started among them starts on top of them (``EnvConfig.
      push_surface_margin``) and skims over; the pushes that change such a pile start outside it and run in.
    explore_push_clearance: how far (m, a square's half-side) an inward exploratory push starts from every object
      pixel; keep it above ``EnvConfig.push_surface_margin`` (1 cm) so that the push starts at table height.
    explore_target_pushes: the share (0-1) of exploratory pushes aimed through the target: from a random target
      pixel, walked back against the push's random direction to the first bare-table pixel (no object within
      ``explore_push_clearance``) at most ``explore_target_push_reach`` behind it (``target_push_pixels``), so
      that the push drives whatever stands behind the target into it and the target along. 0 (default): none;
      the others stay as set above. Why: uniform exploratory pixels seldom put a push through the target (the
      seven blocks of the paper's world cover about 11 % of its workspace, the target a seventh of that), and the
      scripted oracle shows that where no centre grasp takes the target, one push through it made a grasp work
      (`experiments.scenario_oracle`, README). Exploratory grasps, the greedy choice and the targets are
      unaffected.
    explore_target_push_reach: how far (m) behind its target pixel an aimed push may start; keep it under the
      world's push stroke (0.1 m), so that the push reaches the pixel (``make_train`` checks it against a world
      that has ``config.primitives.push_length``).
    learner_microbatch: the update's forward + backward runs over its B + replay_batch samples in sequential
      microbatches of this many, gradients accumulated (0 = all at once). The same update (GroupNorm: no
      statistics shared between samples), with the peak memory of one microbatch: at the paper's sizes all
      320 samples x 2 rotations x 2 ResNet-50s at once would not fit one GPU.
  """

  env: Any = None
  network: Any = None
  num_scenes: int = 2
  num_iterations: int = 2500
  iterations_per_chunk: int = 25
  replay: replay_lib.ReplayConfig = replay_lib.ReplayConfig()
  replay_batch: int = 2
  target_network: str = "none"
  target_update_period: int = 100
  phases: tuple[tuple[int, int], ...] = ((0, 3), (1250, 7))
  grasping_only: bool = False
  bootstrap_unchanged: bool = True
  symmetric_grasp_label: bool = True
  avoid_repeats: bool = True
  repeat_radius: float = 0.01
  stop_on_physics_failure: bool = True
  reset_fraction: float = 1.0
  learner_microbatch: int = 0
  explore_radius: float = 0.0
  explore_pushes_inward: bool = False
  explore_push_clearance: float = 0.015
  explore_target_pushes: float = 0.0
  explore_target_push_reach: float = 0.08

  @property
  def num_chunks(self) -> int:
    return self.num_iterations // self.iterations_per_chunk


# A heightmap pixel higher than this (m) is on an object (``exploration_pixels``).
OBJECT_MIN_HEIGHT = 0.005


def _random_object_pixels(rng: jax.Array, occupied: jax.Array) -> jax.Array:
  """Flat index of a uniformly drawn True pixel of each flattened mask (n, H * W) (0 where none is)."""
  return jnp.argmax(jnp.where(occupied, jax.random.gumbel(rng, occupied.shape), -jnp.inf), -1)


def exploration_pixels(rng: jax.Array, depth: jax.Array, radius_px: int) -> jax.Array:
  """Flat indices into (H, W) of one exploratory pixel per heightmap of ``depth`` (n, H, W).

  Each is uniform over the (2 r + 1)^2 square around a pixel drawn uniformly from the heightmap's object pixels
  (higher than ``OBJECT_MIN_HEIGHT``), clipped to the map; uniform over the map where no object is left.
  """
  n, h, w = depth.shape
  k_uniform, k_anchor, k_offset = jax.random.split(rng, 3)
  uniform = jax.random.randint(k_uniform, (n,), 0, h * w, dtype=jnp.int32)
  occupied = depth.reshape(n, -1) > OBJECT_MIN_HEIGHT
  anchor = _random_object_pixels(k_anchor, occupied)
  offset = jax.random.randint(k_offset, (n, 2), -radius_px, radius_px + 1, dtype=jnp.int32)
  row = jnp.clip(anchor // w + offset[:, 0], 0, h - 1)
  col = jnp.clip(anchor % w + offset[:, 1], 0, w - 1)
  return jnp.where(occupied.any(-1), row * w + col, uniform).astype(jnp.int32)


def push_direction_pixels(rotation: jax.Array, num_rotations: int) -> tuple[jax.Array, jax.Array]:
  """Unit (d_row, d_col) on the heightmap of a push of ``rotation``.

  The worlds' action convention: rotation k moves along the angle 2 pi k / R measured from +x towards +y, and
  heightmap columns run along +x, rows along +y (``PushGraspEnv.action_angle``, ``heightmap.pixel_to_world``).
  """
  angle = jnp.asarray(rotation, jnp.float32) * (2 * jnp.pi / num_rotations)
  return jnp.sin(angle), jnp.cos(angle)


def inward_push_pixels(rng: jax.Array, depth: jax.Array, rotation: jax.Array, num_rotations: int,
                       max_walk_px: int, clearance_px: int) -> jax.Array:
  """Flat start pixels (n,) of exploratory pushes of ``rotation`` (n,) that run into an object of ``depth``.

  From a pixel drawn uniformly from each heightmap's object pixels it walks back against the push direction, one
  pixel at a time for up to ``max_walk_px``, to the first pixel of the map with no object pixel within the
  (2 c + 1)^2 square around it (c = ``clearance_px``); a push started there begins on bare table and reaches the
  object within the walk. Where no pixel of the walk is clear (the object is wider than the walk) it starts at
  the walk's end, clipped to the map; where no object is left, anywhere (uniform).
  """
  n, h, w = depth.shape
  k_uniform, k_anchor = jax.random.split(rng)
  uniform = jax.random.randint(k_uniform, (n,), 0, h * w, dtype=jnp.int32)
  occupied = depth > OBJECT_MIN_HEIGHT
  anchor = _random_object_pixels(k_anchor, occupied.reshape(n, -1))
  start = clear_push_starts(anchor, depth, rotation, num_rotations, max_walk_px, clearance_px)
  return jnp.where(occupied.reshape(n, -1).any(-1), start, uniform).astype(jnp.int32)


def clear_push_starts(anchor: jax.Array, depth: jax.Array, rotation: jax.Array, num_rotations: int,
                      max_walk_px: int, clearance_px: int) -> jax.Array:
  """Flat start pixels (n,) of pushes of ``rotation`` (n,) that run over the flat pixels ``anchor`` (n,) of
  ``depth`` (n, H, W): from each anchor, walking back against the push direction one pixel at a time for up to
  ``max_walk_px``, the first pixel with no object pixel within the (2 c + 1)^2 square around it (c =
  ``clearance_px``), so that the push starts on bare table; where none of the walk is clear, its end, clipped to
  the map. (`inward_push_pixels` draws the anchors; `target_push_pixels` and `experiments.scenario_oracle` put
  them on the target.)"""
  n, h, w = depth.shape
  occupied = depth > OBJECT_MIN_HEIGHT
  side = 2 * clearance_px + 1
  near_object = jax.lax.reduce_window(occupied.astype(jnp.float32), 0.0, jax.lax.max, (1, side, side),
                                      (1, 1, 1), "SAME") > 0
  d_row, d_col = push_direction_pixels(rotation, num_rotations)
  steps = jnp.arange(max_walk_px + 1, dtype=jnp.float32)
  rows = jnp.round(anchor[:, None] // w - steps * d_row[:, None]).astype(jnp.int32)  # (n, max_walk_px + 1)
  cols = jnp.round(anchor[:, None] % w - steps * d_col[:, None]).astype(jnp.int32)
  inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
  rows, cols = jnp.clip(rows, 0, h - 1), jnp.clip(cols, 0, w - 1)
  clear = inside & ~near_object[jnp.arange(n)[:, None], rows, cols]
  first = jnp.where(clear.any(-1), jnp.argmax(clear, -1), max_walk_px)
  return jnp.take_along_axis(rows * w + cols, first[:, None], -1)[:, 0]


def target_push_pixels(rng: jax.Array, target_mask: jax.Array, depth: jax.Array, rotation: jax.Array,
                       num_rotations: int, max_walk_px: int, clearance_px: int) -> tuple[jax.Array, jax.Array]:
  """Flat start pixels (n,) of pushes of ``rotation`` (n,) through a random target pixel of each ``target_mask``
  (n, H, W), each on the first bare-table pixel behind it within ``max_walk_px`` (`clear_push_starts`), and
  whether each map shows any target pixel (where none does, the start is meaningless)."""
  n = depth.shape[0]
  on_target = target_mask.reshape(n, -1) > 0.5
  anchor = _random_object_pixels(rng, on_target)
  start = clear_push_starts(anchor, depth, rotation, num_rotations, max_walk_px, clearance_px)
  return start.astype(jnp.int32), on_target.any(-1)


def explore_radius_pixels(explore_radius: float, pixel_size: float) -> int:
  """``explore_radius`` (m) in heightmap pixels (0: uniform exploratory pixels); a radius > 0 that would round to 0
  pixels, silently turning near-object exploration off, is an error."""
  radius_px = int(round(explore_radius / pixel_size))
  if explore_radius > 0 and radius_px == 0:
    raise ValueError(
        f"explore_radius={explore_radius!r} m is under half of this world's pixel ({pixel_size:.4f} m), so it "
        f"would round to 0 pixels and turn near-object exploration off; set it to at least {pixel_size:.4f} "
        "(one pixel) or to 0 for uniform exploratory pixels")
  return radius_px


def validate_config(config: TrainConfig, device_count: int | None = None) -> None:
  """Raises ValueError naming the field of an impossible ``TrainConfig`` (before any compile)."""
  if device_count is None:
    device_count = jax.device_count()
  for name in ("num_scenes", "num_iterations", "iterations_per_chunk", "target_update_period"):
    value = getattr(config, name)
    if not isinstance(value, (int, np.integer)) or value < 1:
      raise ValueError(f"{name} must be a positive int, got {value!r}")
  if config.replay.capacity < config.num_scenes:
    raise ValueError(f"replay.capacity={config.replay.capacity} is smaller than num_scenes={config.num_scenes}: "
                     "each iteration stores up to one transition per scene; give the replay at least num_scenes "
                     "slots")
  if not config.repeat_radius >= 0:
    raise ValueError(f"repeat_radius must be >= 0 metres, got {config.repeat_radius!r}")
  if not config.explore_radius >= 0:
    raise ValueError(f"explore_radius must be >= 0 metres (0: uniform exploratory pixels), got "
                     f"{config.explore_radius!r}")
  if not 0.0 <= config.explore_target_pushes <= 1.0:
    raise ValueError(f"explore_target_pushes is the share of exploratory pushes aimed through the target: it must "
                     f"be in [0, 1], got {config.explore_target_pushes!r}")
  if not config.explore_target_push_reach > 0:
    raise ValueError(f"explore_target_push_reach must be > 0 metres (how far behind the target an aimed push may "
                     f"start), got {config.explore_target_push_reach!r}")
  if config.explore_pushes_inward and not config.explore_radius > 0:
    raise ValueError("explore_pushes_inward needs explore_radius > 0 (the farthest, in metres, an inward push may "
                     f"start from its object), got explore_radius={config.explore_radius!r}; e.g. set "
                     "train.explore_radius=0.05")
  if not config.explore_push_clearance >= 0:
    raise ValueError(f"explore_push_clearance must be >= 0 metres, got {config.explore_push_clearance!r}")
  if config.replay_batch < 0:
    raise ValueError(f"replay_batch must be >= 0, got {config.replay_batch}")
  if config.num_scenes % device_count:
    raise ValueError(
        f"num_scenes={config.num_scenes} is not divisible by the {device_count} local devices the scenes are "
        f"sharded over; set num_scenes to a multiple of {device_count}"
    )
  if not isinstance(config.learner_microbatch, (int, np.integer)) or config.learner_microbatch < 0:
    raise ValueError(f"learner_microbatch must be an int >= 0 (0 = the whole update batch at once), got "
                     f"{config.learner_microbatch!r}")
  if config.learner_microbatch and getattr(config.network, "norm", None) == "batch":
    raise ValueError("learner_microbatch > 0 with network.norm='batch': BatchNorm's statistics would be those of "
                     "each microbatch; use norm='group' or learner_microbatch=0")
  if not 0.0 < config.reset_fraction <= 1.0:
    raise ValueError(f"reset_fraction={config.reset_fraction!r} must be in (0, 1] (the share of B reset per round)")
  if config.num_iterations % config.iterations_per_chunk:
    raise ValueError(
        f"num_iterations={config.num_iterations} is not a multiple of iterations_per_chunk="
        f"{config.iterations_per_chunk}; change one of them"
    )
  if config.target_network not in TARGET_NETWORK_KINDS:
    raise ValueError(f"target_network={config.target_network!r} unknown; use one of {TARGET_NETWORK_KINDS}")
  phases = tuple(config.phases)
  if not phases or phases[0][0] != 0:
    raise ValueError(f"phases={phases!r} must start at iteration 0, e.g. ((0, 3), (1250, 7))")
  starts = [int(s) for s, _ in phases]
  if starts != sorted(starts) or len(set(starts)) != len(starts):
    raise ValueError(f"phases={phases!r}: first iterations must increase strictly")
  if any(int(n) < 1 for _, n in phases):
    raise ValueError(f"phases={phases!r}: every phase needs >= 1 object")


@struct.dataclass
class HParams:
  """Traced hyper-parameters (vmappable for sweeps). See ``default_hparams``."""

  learning_rate: jax.Array
  momentum: jax.Array
  weight_decay: jax.Array
  gamma: jax.Array
  epsilon_start: jax.Array
  epsilon_end: jax.Array
  epsilon_decay: jax.Array
  huber_delta: jax.Array
  target_tau: jax.Array
  reward_weights: Any


def default_hparams(reward_weights: Any, **overrides: float) -> HParams:
  """The paper's / VPG's values: SGD lr 1e-4, momentum 0.9, weight decay 2e-5, gamma 0.5,
  epsilon max(0.5 * 0.9998^t, 0.1), Huber delta 1, polyak tau 0.005 (if a target net is on)."""
  values = dict(
      learning_rate=1e-4,
      momentum=0.9,
      weight_decay=2e-5,
      gamma=0.5,
      epsilon_start=0.5,
      epsilon_end=0.1,
      epsilon_decay=0.9998,
      huber_delta=1.0,
      target_tau=0.005,
  )
  unknown = set(overrides) - set(values)
  if unknown:
    raise ValueError(f"unknown hyper-parameter(s) {sorted(unknown)}; known: {sorted(values)}")
  values.update(overrides)
  return HParams(
      reward_weights=jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), reward_weights),
      **{k: jnp.asarray(v, jnp.float32) for k, v in values.items()},
  )


def validate_hparams(hparams: HParams) -> None:
  """Raises ValueError naming an impossible hyper-parameter value (concrete values only)."""

  def check(name, ok, rule):
    v = np.asarray(getattr(hparams, name))
    if not np.all(np.isfinite(v)) or not np.all(ok(v)):
      raise ValueError(f"hyper-parameter {name}={v.tolist()} is invalid: it must be {rule}")

  check("learning_rate", lambda v: v > 0, "> 0")
  check("momentum", lambda v: (v >= 0) & (v < 1), "in [0, 1)")
  check("weight_decay", lambda v: v >= 0, ">= 0")
  check("gamma", lambda v: (v >= 0) & (v < 1), "in [0, 1)")
  for name in ("epsilon_start", "epsilon_end", "epsilon_decay"):
    check(name, lambda v: (v >= 0) & (v <= 1), "in [0, 1]")
  check("huber_delta", lambda v: v > 0, "> 0")
  check("target_tau", lambda v: (v > 0) & (v <= 1), "in (0, 1]")


@struct.dataclass
class Failure:
  """First failure seen in the loop (for a clear stop with the scene saved).

  Attributes:
    failed: bool.
    iteration: int32 iteration of the failure.
    scene: int32 scene index (-1 if it came from a replayed sample).
    reason: int32, 1 = non-finite loss, 2 = physics not ok.
    env_state: the offending scene's state before the step.
    action: the action that was executed on it.
  """

  failed: jax.Array
  iteration: jax.Array
  scene: jax.Array
  reason: jax.Array
  env_state: Any
  action: Any


FAILURE_REASONS = {1: "non-finite loss", 2: "physics blow-up (env info physics_ok false)"}


@struct.dataclass
class RunnerState:
  """Everything a run needs to continue (checkpointed as a whole)."""

  params: Any
  net_state: Any
  opt_state: Any
  target_params: Any
  env_state: Any
  replay: replay_lib.ReplayState
  action: Any  # the env's Action, batched: chosen for env_state.obs
  action_value: jax.Array  # (B,) Q of that action when it was chosen
  recent: repeats.RecentActions  # the last actions per scene, for ``avoid_repeats``
  rng: jax.Array
  iteration: jax.Array
  failure: Failure


# Parts of RunnerState newer than some checkpoints users may hold (``checkpoint.restore_checkpoint``'s dotted
# paths); a resumed older run starts them from ``init``'s values (for ``recent``: nothing tried yet, exactly what a
# fresh episode has; for the world's ``truncated`` flag: 0, as after a reset). Transitions such a run stored keep
# the old meaning of ``done`` (1 at a limit too) until the replay has turned over.
ADDED_FIELDS = ("recent", "env_state.info.truncated", "failure.env_state.info.truncated")


def make_optimizer(hparams: HParams) -> optax.GradientTransformation:
  """SGD with momentum and L2 weight decay added to the gradient (PyTorch's SGD weight_decay, as VPG)."""
  return optax.chain(
      optax.add_decayed_weights(hparams.weight_decay),
      optax.sgd(learning_rate=hparams.learning_rate, momentum=hparams.momentum),
  )


def frozen_policy_hparams(hparams: HParams, epsilon: float) -> HParams:
  """Hyper-parameters that turn the training chunk into an evaluation: a fixed epsilon (0 = greedy, 1 = random
  primitive and pixel) and no parameter change (zero step size and decay), so evaluating reuses the chunk's
  compiled program instead of compiling the world once more. Discard the state the chunk returns."""
  eps = jnp.full_like(jnp.asarray(hparams.epsilon_start, jnp.float32), epsilon)
  zero = jnp.zeros_like(jnp.asarray(hparams.learning_rate, jnp.float32))
  return hparams.replace(learning_rate=zero, weight_decay=zero, epsilon_start=eps, epsilon_end=eps)


def epsilon_at(hparams: HParams, t: jax.Array) -> jax.Array:
  """VPG's schedule max(eps_start * eps_decay^t, eps_end)."""
  return jnp.maximum(hparams.epsilon_start * hparams.epsilon_decay ** t.astype(jnp.float32), hparams.epsilon_end)


def huber(x: jax.Array, delta: jax.Array) -> jax.Array:
  """Huber loss of a residual: quadratic within +-delta, linear outside."""
  a = jnp.abs(x)
  q = jnp.minimum(a, delta)
  return 0.5 * q**2 + delta * (a - q)


def num_objects_at(phases: tuple[tuple[int, int], ...], t: jax.Array) -> jax.Array:
  """Objects in a scene created at iteration t (traced), from the static phase table."""
  n = jnp.asarray(phases[0][1], jnp.int32)
  for start, count in phases[1:]:
    n = jnp.where(t >= start, jnp.int32(count), n)
  return n


def scene_mesh() -> Mesh:
  """A 1-D mesh over all local devices; the scene batch axis is split over it."""
  return Mesh(np.asarray(jax.devices()), (SCENE_AXIS,))


def _constrain_scenes(tree: Any, mesh: Mesh) -> Any:
  sharding = NamedSharding(mesh, PartitionSpec(SCENE_AXIS))
  return jax.tree.map(lambda x: jax.lax.with_sharding_constraint(x, sharding), tree)


def _constrain_replicated(tree: Any, mesh: Mesh) -> Any:
  sharding = NamedSharding(mesh, PartitionSpec())
  return jax.tree.map(lambda x: jax.lax.with_sharding_constraint(x, sharding), tree)


def _constrain_runner_state(rs: "RunnerState", mesh: Mesh) -> "RunnerState":
  """Pins a runner state's layout: the per-scene fields split over the scenes, the networks' and the optimiser's
  replicated. A chunk's output then has its input's shardings; left to XLA, a parameter whose length happens to
  equal the scene count came back split over the scenes, and the next call compiled the chunk again."""
  replicated = functools.partial(_constrain_replicated, mesh=mesh)
  scenes = functools.partial(_constrain_scenes, mesh=mesh)
  return rs.replace(params=replicated(rs.params), net_state=replicated(rs.net_state),
                    opt_state=replicated(rs.opt_state), target_params=replicated(rs.target_params),
                    env_state=scenes(rs.env_state), action=scenes(rs.action), action_value=scenes(rs.action_value),
                    recent=scenes(rs.recent))


def _select(tree_true: Any, tree_false: Any, cond: jax.Array) -> Any:
  """Per-scene where over a batched pytree (cond has shape (B,))."""

  def sel(a, b):
    c = cond.reshape(cond.shape + (1,) * (a.ndim - cond.ndim))
    return jnp.where(c, a, b)

  return jax.tree.map(sel, tree_true, tree_false)


def fresh_scenes_per_round(config: TrainConfig, device_count: int) -> int:
  """K of the auto-reset: reset_fraction * B rounded up to a multiple of the device count (B is one)."""
  per_device = config.num_scenes // device_count
  return device_count * max(1, min(per_device, math.ceil(config.reset_fraction * per_device)))


def auto_reset(reset_fn: Callable[[jax.Array], Any], stepped: Any, done: jax.Array, rng: jax.Array,
               num_fresh: int, constrain: Callable[[Any], Any] = lambda tree: tree) -> Any:
  """Scenes whose episode ended restart from fresh ones; the others keep their stepped state.

  Resetting every scene and selecting would pay a drop + settle (about a primitive's physics) per scene per
  action, though only a fraction of episodes end in an iteration. Here fresh scenes come in rounds of
  ``num_fresh`` = K from ``reset_fn(rng) -> batched state (K,)``: in round j the done scenes ranked jK .. jK + K - 1
  (in scene order) take them. ceil(n_done / K) rounds of the one compiled reset run, none when no episode ended.
  Under ``vmap`` (a sweep) the loop runs the largest count of the batch.

  Args:
    stepped: batched state (B, ...) after the step. done: (B,) bool.
    constrain: re-applies the scene sharding to the merged state.
  """
  rank = jnp.cumsum(done.astype(jnp.int32)) - 1
  n_done = jnp.sum(done.astype(jnp.int32))

  def body(carry):
    j, state = carry
    fresh = reset_fn(jax.random.fold_in(rng, j))
    slot = rank - j * num_fresh
    mine = done & (slot >= 0) & (slot < num_fresh)
    picked = jax.tree.map(lambda x: x[jnp.clip(slot, 0, num_fresh - 1)], fresh)
    return j + 1, constrain(_select(picked, state, mine))

  _, state = jax.lax.while_loop(lambda c: c[0] * num_fresh < n_done, body, (jnp.int32(0), stepped))
  return state


def _default_action_cls(env: Any):
  cls = getattr(env, "Action", None)
  if cls is None:
    from mjx_grasp.push_grasp.env import Action as cls  # noqa: N813
  return cls


@dataclasses.dataclass(frozen=True)
class Trainer:
  """What ``make_train`` returns.

  Attributes:
    config: the ``TrainConfig``.
    env, network: the world and the Q-networks used.
    init: jitted ``init(rng, hparams) -> RunnerState``.
    run_chunk: jitted ``run_chunk(state, hparams) -> (state, metrics)``; metrics
      are dicts of (iterations_per_chunk,) arrays, one value per iteration.
    train: pure ``train(rng, hparams) -> (state, metrics)`` (= init + scan of
      chunks); metrics are (num_iterations,) per key. jit/vmap it yourself.
    (To evaluate a policy without learning, run ``run_chunk`` with
    ``frozen_policy_hparams``: the same compiled program.)
    learner_chunk, env_chunk: jitted variants of ``run_chunk`` doing only the
      network part (no physics) or only the physics (random actions, no
      network), for timing splits in the benchmark.
  """

  config: TrainConfig
  env: Any
  network: Any
  init: Callable
  run_chunk: Callable
  train: Callable
  learner_chunk: Callable
  env_chunk: Callable
  q_maps: Callable

  def __call__(self, rng, hparams):
    return self.train(rng, hparams)


def make_train(config: TrainConfig, env: Any = None, network: Any = None) -> Trainer:
  """Builds the trainer (see the module docstring).

  Args:
    config: static settings; validated here before anything compiles.
    env: optional world object with ``reset / step / observe``,
      ``heightmap_size``, ``num_rotations``; default ``PushGraspEnv(config.env)``.
    network: optional Q-network object with ``init / apply / apply_rotations``;
      default ``networks.q_maps.make_q_network(config.network, heightmap_size)``.
  """
  validate_config(config)
  if env is None:
    from mjx_grasp.push_grasp.env import PushGraspEnv

    env = PushGraspEnv(config.env)
  if network is None:
    from networks.q_maps import make_q_network

    network = make_q_network(config.network, env.heightmap_size)
  action_cls = _default_action_cls(env)
  repeat_radius_px = config.repeat_radius / float(env.pixel_size)  # avoid_repeats' radius in heightmap pixels
  explore_radius_px = explore_radius_pixels(config.explore_radius, float(env.pixel_size))
  clearance_px = int(math.ceil(config.explore_push_clearance / float(env.pixel_size) - 1e-6))
  stroke = getattr(getattr(getattr(env, "config", None), "primitives", None), "push_length", None)
  if config.explore_target_pushes > 0 and stroke is not None and config.explore_target_push_reach > stroke:
    raise ValueError(f"explore_target_push_reach={config.explore_target_push_reach!r} m is longer than the world's "
                     f"push stroke ({stroke} m): a push started that far behind the target would stop short of it; "
                     f"set train.explore_target_push_reach below {stroke}")
  target_reach_px = max(1, int(config.explore_target_push_reach / float(env.pixel_size)))
  mesh = scene_mesh()
  B = config.num_scenes
  M = config.replay_batch
  H = W = int(env.heightmap_size)
  R = int(env.num_rotations)
  rcfg = config.replay
  phases = tuple((int(s), int(n)) for s, n in config.phases)

  def variables(params, net_state):
    return {"params": params, **net_state}

  def q_maps(params, net_state, colour, depth, mask):
    """Both maps, all rotations: (q_push, q_grasp) each (N, R, H, W)."""
    return network.apply(variables(params, net_state), colour, depth, mask)

  def choose(q_push, q_grasp, rng, epsilon, recent, depth, target_mask):
    """Epsilon-greedy over (primitive, rotation, pixel); returns (action, value, max_q).

    The greedy choice skips repeats (``avoid_repeats``) of ``recent``'s actions (None: nothing tried yet);
    ``value`` and ``max_q`` are the unmasked maps'. ``depth``, ``target_mask`` (n, H, W): the heightmaps the maps
    were computed on (``explore_radius`` draws exploratory pixels near their objects, ``explore_target_pushes``
    aims exploratory pushes through the target)."""
    n = q_push.shape[0]
    flat_p = q_push.reshape(n, -1)
    flat_g = q_grasp.reshape(n, -1)
    max_q = jnp.max(flat_g, -1) if config.grasping_only else jnp.maximum(jnp.max(flat_p, -1), jnp.max(flat_g, -1))
    exclude = (repeats.exclusion_masks(recent, q_grasp.shape, repeat_radius_px)
               if config.avoid_repeats and recent is not None else None)
    greedy_prim, greedy_idx = greedy.greedy_indices(q_push, q_grasp, config.grasping_only, exclude)
    k_e, k_p, k_i = jax.random.split(rng, 3)
    if config.grasping_only:
      rand_prim = jnp.ones((n,), jnp.int32)
    else:
      rand_prim = jax.random.randint(k_p, (n,), 0, 2, dtype=jnp.int32)
    if explore_radius_px:
      rand_rotation = jax.random.randint(k_i, (n,), 0, R, dtype=jnp.int32)
      rand_pixel = exploration_pixels(jax.random.fold_in(k_i, 1), depth, explore_radius_px)
      if config.explore_pushes_inward:
        inward = inward_push_pixels(jax.random.fold_in(k_i, 2), depth, rand_rotation, R, explore_radius_px,
                                    clearance_px)
        rand_pixel = jnp.where(rand_prim == 0, inward, rand_pixel)
      rand_idx = rand_rotation * (H * W) + rand_pixel
    else:
      rand_idx = jax.random.randint(k_i, (n,), 0, R * H * W, dtype=jnp.int32)
    if config.explore_target_pushes > 0 and not config.grasping_only:
      rand_rotation = rand_idx // (H * W)
      through_target, has_target = target_push_pixels(jax.random.fold_in(k_i, 3), target_mask, depth,
                                                      rand_rotation, R, target_reach_px, clearance_px)
      aimed = ((rand_prim == 0) & has_target
               & (jax.random.uniform(jax.random.fold_in(k_i, 4), (n,)) < config.explore_target_pushes))
      rand_idx = jnp.where(aimed, rand_rotation * (H * W) + through_target, rand_idx)
    explore = jax.random.uniform(k_e, (n,)) < epsilon
    prim = jnp.where(explore, rand_prim, greedy_prim)
    idx = jnp.where(explore, rand_idx, greedy_idx)
    value = jnp.where(
        prim == 1,
        jnp.take_along_axis(flat_g, idx[:, None], -1)[:, 0],
        jnp.take_along_axis(flat_p, idx[:, None], -1)[:, 0],
    )
    action = greedy.actions_at(prim, idx, (R, H, W), action_cls)
    return action, value, max_q

  def random_actions(rng, n, grasp_only):
    k_p, k_r, k_y, k_x = jax.random.split(rng, 4)
    prim = jnp.ones((n,), jnp.int32) if grasp_only else jax.random.randint(k_p, (n,), 0, 2, dtype=jnp.int32)
    return action_cls(
        primitive=prim,
        rotation=jax.random.randint(k_r, (n,), 0, R, dtype=jnp.int32),
        row=jax.random.randint(k_y, (n,), 0, H, dtype=jnp.int32),
        col=jax.random.randint(k_x, (n,), 0, W, dtype=jnp.int32),
    )

  def obs_arrays(obs):
    return obs.colour, obs.depth, obs.target_mask

  def reset_batch(rng, t, n=B):
    state = jax.vmap(env.reset, in_axes=(0, None))(jax.random.split(rng, n), num_objects_at(phases, t))
    return _constrain_scenes(state, mesh)

  K = fresh_scenes_per_round(config, mesh.size)

  def auto_reset_batch(stepped, done, rng, t):
    return auto_reset(lambda k: reset_batch(k, t, K), stepped, done, rng, K,
                      constrain=lambda tree: _constrain_scenes(tree, mesh))

  def step_batch(state, action, rng, hparams):
    stepped = jax.vmap(env.step, in_axes=(0, 0, 0, None))(state, action, jax.random.split(rng, B), hparams.reward_weights)
    return _constrain_scenes(stepped, mesh)

  def label_weights(prim, weight):
    """(N, 2) weights of the executed rotation's label and, for grasps, the opposite one's (VPG)."""
    # With an odd number of rotations no rotation is half a turn from another: no twin label.
    second = (prim == 1) & (config.symmetric_grasp_label and R % 2 == 0)
    return jnp.stack([jnp.ones_like(weight), second.astype(jnp.float32)], axis=1) * weight[:, None]

  def loss_fn(params, net_state, colour, depth, mask, prim, rot, row, col, y, weight, delta, normaliser):
    """Huber loss on the executed pixel(s), summed over the batch and divided by ``normaliser`` (the whole update
    batch's label weight, so microbatches add up to the full batch's mean)."""
    n = prim.shape[0]
    rotations = jnp.stack([rot, rotation.half_turn(rot, R)], axis=1)
    (qp, qg), new_vars = network.apply_rotations(variables(params, net_state), colour, depth, mask, rotations, True)
    q = jnp.where((prim == 1)[:, None, None, None], qg, qp)  # (N, 2, H, W)
    q_exec = q[jnp.arange(n), :, row, col]  # (N, 2)
    per = huber(q_exec - y[:, None], delta)
    loss = jnp.sum(label_weights(prim, weight) * per) / normaliser
    new_state = {k: v for k, v in dict(new_vars).items() if k != "params"}
    return loss, (q_exec[:, 0], new_state, jnp.all(jnp.isfinite(per), axis=1))

  def loss_and_grads(params, net_state, batch, delta):
    """Loss and gradients of the update batch, in sequential microbatches of ``config.learner_microbatch``
    samples (gradients accumulated; the same update up to float summation order) or all at once (0)."""
    prim, weight = batch[3], batch[-1]
    normaliser = jnp.maximum(jnp.sum(label_weights(prim, weight)), 1.0)
    grad_fn = jax.value_and_grad(loss_fn, has_aux=True)
    n = prim.shape[0]
    mb = config.learner_microbatch
    if mb <= 0 or n <= mb:
      return grad_fn(params, net_state, *batch, delta, normaliser)
    micro, valid = chunks.split_rows(batch, mb)
    # Padding rows (repeats of the last sample) get no weight.
    micro = (*micro[:-1], micro[-1] * valid)

    def body(acc, mbatch):
      (loss, (q_exec, _, finite)), grads = grad_fn(params, net_state, *mbatch, delta, normaliser)
      return jax.tree.map(jnp.add, acc, (loss, grads)), (q_exec, finite)

    zero = (jnp.zeros((), jnp.float32), jax.tree.map(jnp.zeros_like, params))
    (loss, grads), (q_exec, finite) = jax.lax.scan(body, zero, micro)
    q_exec, finite = chunks.merge_rows((q_exec, finite), n)
    return (loss, (q_exec, net_state, finite)), grads

  def init(rng, hparams):
    k_net, k_reset, k_act, rng = jax.random.split(rng, 4)
    net_vars = dict(network.init(k_net))
    params = net_vars.pop("params")
    net_state = net_vars
    opt_state = make_optimizer(hparams).init(params)
    env_state = reset_batch(k_reset, jnp.int32(0))
    colour, depth, mask = obs_arrays(env_state.obs)
    qp, qg = q_maps(params, net_state, colour, depth, mask)
    recent = repeats.init(B, repeats.memory_for(env))
    # Nothing has been tried on fresh scenes, so the first choice needs no exclusion masks.
    action, value, _ = choose(qp, qg, k_act, epsilon_at(hparams, jnp.int32(0)), None, depth, mask)
    one_obs = replay_lib.compress_obs(colour[0], depth[0], mask[0])
    example = replay_lib.Transition(
        obs_tm1=one_obs, primitive=jnp.int32(0), rotation=jnp.int32(0), row=jnp.int32(0), col=jnp.int32(0),
        reward=jnp.float32(0), done=jnp.float32(0), obs_t=one_obs,
    )
    failure = Failure(
        failed=jnp.bool_(False), iteration=jnp.int32(-1), scene=jnp.int32(-1), reason=jnp.int32(0),
        env_state=jax.tree.map(lambda x: x[0], env_state), action=jax.tree.map(lambda x: x[0], action),
    )
    return _constrain_runner_state(RunnerState(
        params=params, net_state=net_state, opt_state=opt_state, target_params=params, env_state=env_state,
        replay=replay_lib.init(example, rcfg), action=action, action_value=value, recent=recent, rng=rng,
        iteration=jnp.int32(0), failure=failure,
    ), mesh)

  def make_iteration(hparams, simulate=True, learn=True):
    def iteration(rs: RunnerState, _):
      t = rs.iteration
      rng, k_step, k_reset, k_act, k_sample = jax.random.split(rs.rng, 5)
      state = rs.env_state
      action = rs.action
      if not learn:  # physics only: random actions, no network
        action = random_actions(k_act, B, config.grasping_only)
      if simulate:
        stepped = step_batch(state, action, k_step, hparams)
        done = stepped.done.astype(bool)
        next_state = auto_reset_batch(stepped, done, k_reset, t + 1)
        reward = stepped.reward.astype(jnp.float32)
        info = stepped.info
        obs_t = stepped.obs
      else:  # network only: the scene does not change
        stepped = next_state = state
        done = jnp.zeros((B,), bool)
        reward = jnp.zeros((B,), jnp.float32)
        info = state.info
        obs_t = state.obs
      eps = epsilon_at(hparams, t + 1)
      # Network only: no action ran, so there is nothing to remember.
      recent = _constrain_scenes(repeats.remember(rs.recent, action, info, done), mesh) if simulate else rs.recent
      physics_ok = jnp.asarray(info["physics_ok"]).astype(bool)
      metrics = {
          "epsilon": eps,
          "reward": jnp.mean(reward),
          "predicted_q": jnp.mean(rs.action_value),
          "num_objects": num_objects_at(phases, t + 1).astype(jnp.float32),
          "physics_ok": jnp.all(physics_ok).astype(jnp.float32),
          "physics_failures": jnp.sum((~physics_ok).astype(jnp.float32)),
          # Scenes whose primitive ran out of contact slots (a world without the flag reports 0).
          "contacts_saturated": jnp.sum(jnp.asarray(info.get("contacts_saturated", 0.0), jnp.float32)),
      }
      grasp = jnp.asarray(info["grasp"], jnp.float32)
      push = jnp.asarray(info["push"], jnp.float32)
      n_grasp = jnp.sum(grasp)
      metrics.update(
          grasp_success=jnp.sum(jnp.asarray(info["grasp_success"], jnp.float32) * grasp) / jnp.maximum(n_grasp, 1.0),
          target_success=jnp.sum(jnp.asarray(info["target_grasped"], jnp.float32) * grasp) / jnp.maximum(n_grasp, 1.0),
          num_grasps=n_grasp,
          push_ratio=jnp.mean(push),
          # Shares of the iteration's pushes that the world flagged as touching the target (under the default
          # touch_needs_change: crossing it and changing the scene) and as freeing margin around it (a world
          # without the flags reports 0).
          pushes_touching_target=jnp.sum(jnp.asarray(info.get("push_touched_target", 0.0), jnp.float32) * push)
          / jnp.maximum(jnp.sum(push), 1.0),
          pushes_freeing_margin=jnp.sum(jnp.asarray(info.get("margin_increased", 0.0), jnp.float32) * push)
          / jnp.maximum(jnp.sum(push), 1.0),
          episodes_done=jnp.sum(done.astype(jnp.float32)),
          episode_return=jnp.sum(jnp.where(done, jnp.asarray(info["episode_return"], jnp.float32), 0.0))
          / jnp.maximum(jnp.sum(done.astype(jnp.float32)), 1.0),
      )
      if not learn:
        rs = rs.replace(env_state=next_state, recent=recent, rng=rng, iteration=t + 1)
        metrics.update(loss=jnp.float32(0.0), td_abs=jnp.float32(0.0), label=jnp.float32(0.0))
        return rs, metrics

      # Q maps of the next acting heightmaps: next action + bootstrap for the new transitions.
      colour_n, depth_n, mask_n = obs_arrays(next_state.obs)
      qp, qg = q_maps(rs.params, rs.net_state, colour_n, depth_n, mask_n)
      next_action, next_value, max_q = choose(qp, qg, k_act, eps, recent, depth_n, mask_n)
      if config.target_network != "none":
        tqp, tqg = q_maps(rs.target_params, rs.net_state, colour_n, depth_n, mask_n)
        max_q = jnp.max(tqg.reshape(B, -1), -1)
        if not config.grasping_only:
          max_q = jnp.maximum(max_q, jnp.max(tqp.reshape(B, -1), -1))
      # Which targets bootstrap: not where the episode ended (a limit only truncates it), and, under VPG's rule
      # (bootstrap_unchanged=False), not after an action that changed nothing.
      truncated = jnp.asarray(info["truncated"]).astype(bool)
      no_bootstrap = done & ~truncated
      if not config.bootstrap_unchanged:
        no_bootstrap = no_bootstrap | ~repeats.scene_changed(info)
      # The new transitions' next values come from the acting maps of the next scenes, which for a done scene is
      # the fresh one: a truncated transition cannot be bootstrapped here, so it learns only when replayed (from its
      # own stored next heightmaps); its first priority is the surprise against r alone.
      bootstrap_new = 1.0 - (done | no_bootstrap).astype(jnp.float32)
      y_new = reward + hparams.gamma * bootstrap_new * jax.lax.stop_gradient(max_q)

      colour_tm1, depth_tm1, mask_tm1 = obs_arrays(state.obs)
      colour_t, depth_t, mask_t = obs_arrays(obs_t)
      new = replay_lib.Transition(
          obs_tm1=replay_lib.compress_obs(colour_tm1, depth_tm1, mask_tm1),
          primitive=action.primitive, rotation=action.rotation, row=action.row, col=action.col,
          reward=reward, done=no_bootstrap.astype(jnp.float32),
          obs_t=replay_lib.compress_obs(colour_t, depth_t, mask_t),
      )
      # A blown-up (undone) primitive teaches nothing, nor an action on a scene that was over before it (a fresh
      # scene whose settling lost the target or blew up): neither is stored nor learnt from.
      useful = physics_ok & ~state.done.astype(bool)
      replay, new_idx = replay_lib.add(rs.replay, new, rcfg, keep=useful)
      # Learn on the new transitions in float32 as the agent saw them, plus replayed ones.
      prim, rot, row, col = action.primitive, action.rotation, action.row, action.col
      y, weight = y_new, (useful & ~truncated).astype(jnp.float32)
      colour_b, depth_b, mask_b = colour_tm1, depth_tm1, mask_tm1
      if M > 0:
        idx_s, sampled, valid = replay_lib.sample(replay, k_sample, M, rcfg)
        sc_t, sd_t, sm_t = replay_lib.decompress_obs(sampled.obs_t)
        bp = rs.target_params if config.target_network != "none" else rs.params
        sqp, sqg = q_maps(bp, rs.net_state, sc_t, sd_t, sm_t)
        smax = jnp.max(sqg.reshape(M, -1), -1)
        if not config.grasping_only:
          smax = jnp.maximum(smax, jnp.max(sqp.reshape(M, -1), -1))
        y_s = sampled.reward + hparams.gamma * (1.0 - sampled.done) * jax.lax.stop_gradient(smax)
        sc, sd, sm = replay_lib.decompress_obs(sampled.obs_tm1)
        cat = lambda a, b: jnp.concatenate([a, b.astype(a.dtype)], axis=0)  # noqa: E731
        colour_b, depth_b, mask_b = cat(colour_b, sc), cat(depth_b, sd), cat(mask_b, sm)
        prim, rot, row, col = cat(prim, sampled.primitive), cat(rot, sampled.rotation), cat(row, sampled.row), cat(
            col, sampled.col
        )
        y, weight = cat(y, y_s), cat(weight, valid)
      (loss, (q_exec, net_state, finite)), grads = loss_and_grads(
          rs.params, rs.net_state, (colour_b, depth_b, mask_b, prim, rot, row, col, y, weight), hparams.huber_delta
      )
      tx = make_optimizer(hparams)
      updates, opt_state = tx.update(grads, rs.opt_state, rs.params)
      params = _constrain_replicated(optax.apply_updates(rs.params, updates), mesh)
      surprise = jnp.abs(jax.lax.stop_gradient(q_exec) - y)
      replay = replay_lib.update_priorities(replay, new_idx, surprise[:B])
      if M > 0:
        replay = replay_lib.update_priorities(replay, idx_s, surprise[B:])
      if config.target_network == "polyak":
        target_params = jax.tree.map(
            lambda tp, p: (1.0 - hparams.target_tau) * tp + hparams.target_tau * p, rs.target_params, params
        )
      elif config.target_network == "periodic":
        copy = (t + 1) % config.target_update_period == 0
        target_params = jax.tree.map(lambda tp, p: jnp.where(copy, p, tp), rs.target_params, params)
      else:
        target_params = rs.target_params

      # First failure: remember the offending scene (state before the step, and the action).
      bad_scene = (~physics_ok) | (~finite[:B])
      loss_ok = jnp.isfinite(loss)
      any_bad = jnp.any(bad_scene) | ~loss_ok
      scene = jnp.where(jnp.any(bad_scene), jnp.argmax(bad_scene), -1).astype(jnp.int32)
      pick = jnp.maximum(scene, 0)
      # A non-finite loss (reason 1) is always fatal, so it overrides a physics blow-up (reason 2) recorded
      # earlier, which a run may tolerate (stop_on_physics_failure=False).
      numeric_bad = ~loss_ok | jnp.any(~finite[:B])
      record = (any_bad & ~rs.failure.failed) | (numeric_bad & (rs.failure.reason != 1))
      new_failure = Failure(
          failed=jnp.bool_(True), iteration=t, scene=scene,
          reason=jnp.where(numeric_bad, 1, 2).astype(jnp.int32),
          env_state=jax.tree.map(lambda x: x[pick], state), action=jax.tree.map(lambda x: x[pick], action),
      )
      failure = jax.tree.map(lambda a, b: jnp.where(record, a, b), new_failure, rs.failure)

      metrics.update(loss=loss, td_abs=jnp.mean(surprise[:B]), label=jnp.mean(y_new))
      rs = RunnerState(
          params=params, net_state=net_state, opt_state=opt_state, target_params=target_params,
          env_state=next_state, replay=replay, action=next_action, action_value=next_value, recent=recent, rng=rng,
          iteration=t + 1, failure=failure,
      )
      return rs, metrics

    return iteration

  def chunk_impl(rs, hparams, simulate=True, learn=True):
    rs, metrics = jax.lax.scan(make_iteration(hparams, simulate, learn), rs, None,
                               length=config.iterations_per_chunk)
    return _constrain_runner_state(rs, mesh), metrics

  def train(rng, hparams):
    rs = init(rng, hparams)
    rs, metrics = jax.lax.scan(lambda s, _: chunk_impl(s, hparams), rs, None, length=config.num_chunks)
    return rs, jax.tree.map(lambda m: m.reshape((-1,) + m.shape[2:]), metrics)

  return Trainer(
      config=config, env=env, network=network,
      init=jax.jit(init),
      run_chunk=jax.jit(chunk_impl),
      train=train,
      learner_chunk=jax.jit(functools.partial(chunk_impl, simulate=False, learn=True)),
      env_chunk=jax.jit(functools.partial(chunk_impl, simulate=True, learn=False)),
      q_maps=jax.jit(q_maps),
  )


def scene_snapshot(failure: Failure) -> dict[str, np.ndarray]:
  """Flattens a recorded failure into named numpy arrays (for ``np.savez``)."""
  flat = {}
  for path, leaf in jax.tree_util.tree_flatten_with_path(
      {"env_state": failure.env_state, "action": failure.action}
  )[0]:
    flat[jax.tree_util.keystr(path)] = np.asarray(leaf)
  flat["iteration"] = np.asarray(failure.iteration)
  flat["scene"] = np.asarray(failure.scene)
  flat["reason"] = np.asarray(failure.reason)
  return flat
