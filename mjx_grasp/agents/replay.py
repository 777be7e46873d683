"""Device-resident replay buffer for the push-grasp DQN.

The buffer is a ring of fixed capacity that lives on the accelerator as one
pytree, so storing and sampling happen inside the trainer's compiled loop.
Heightmaps are stored compactly (uint8 colour and mask, float16 depth): at
224 x 224 a transition (s and s') takes ~0.6 MB instead of ~2 MB in float32.

Two sampling schemes:

* ``"uniform"``: every stored transition equally likely.
* ``"prioritised"``: VPG's prioritised-by-surprise replay. Each transition keeps
  a surprise value |Q(s, a) - y| (refreshed whenever it is trained on); the
  stored transitions are ranked by surprise and a rank is drawn from a power
  law, ``rank = round(x * (n - 1))`` with ``x ~ Power(a)`` (pdf ``a x^(a-1)``
  on [0, 1], VPG uses ``a = 2``), so the most surprising transitions are
  drawn most often but every one keeps a chance. VPG additionally restricts the
  candidates to those of the same primitive with the opposite reward of the
  current step (a class-balancing heuristic of one-scene training); with a batch
  of scenes every iteration already mixes primitives and outcomes, so we rank
  the whole buffer instead.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

REPLAY_KINDS = ("uniform", "prioritised")


@struct.dataclass
class CompactObs:
  """A heightmap observation in storage dtypes.

  Attributes:
    colour: (..., H, W, 3) uint8, colour * 255 rounded.
    depth: (..., H, W) float16, height above the table in metres.
    target_mask: (..., H, W) uint8 in {0, 1}.
  """

  colour: jax.Array
  depth: jax.Array
  target_mask: jax.Array


def compress_obs(colour: jax.Array, depth: jax.Array, target_mask: jax.Array) -> CompactObs:
  """Converts float heightmaps to storage dtypes (see ``CompactObs``)."""
  return CompactObs(
      colour=jnp.round(jnp.clip(colour, 0.0, 1.0) * 255.0).astype(jnp.uint8),
      depth=depth.astype(jnp.float16),
      target_mask=(target_mask > 0.5).astype(jnp.uint8),
  )


def decompress_obs(obs: CompactObs) -> tuple[jax.Array, jax.Array, jax.Array]:
  """Inverse of ``compress_obs``: float32 (colour, depth, target_mask)."""
  return (
      obs.colour.astype(jnp.float32) / 255.0,
      obs.depth.astype(jnp.float32),
      obs.target_mask.astype(jnp.float32),
  )


@struct.dataclass
class Transition:
  """One stored step (s_tm1, a_tm1, r_t, s_t, done_t).

  Attributes:
    obs_tm1: heightmaps the action was chosen on.
    primitive, rotation, row, col: the executed action (int32).
    reward: r_t (float32).
    done: 1.0 where the target gets no bootstrap from s_t (the episode really ended there: not at a time limit,
      whose s_t is bootstrapped as any other; or, with the trainer's ``bootstrap_unchanged=False``, the action
      changed nothing), else 0.0 (float32).
    obs_t: heightmaps after the action.
  """

  obs_tm1: CompactObs
  primitive: jax.Array
  rotation: jax.Array
  row: jax.Array
  col: jax.Array
  reward: jax.Array
  done: jax.Array
  obs_t: CompactObs


@struct.dataclass
class ReplayState:
  """The ring buffer.

  Attributes:
    storage: ``Transition`` with a leading capacity axis.
    priority: (capacity,) float32 surprise |Q - y| of each slot.
    position: int32 index of the next slot to write.
    size: int32 number of filled slots (<= capacity).
  """

  storage: Transition
  priority: jax.Array
  position: jax.Array
  size: jax.Array


@dataclasses.dataclass(frozen=True)
class ReplayConfig:
  """Static replay settings.

  Attributes:
    capacity: number of transitions kept (oldest overwritten first).
    kind: ``"uniform"`` or ``"prioritised"`` (VPG's surprise ranking).
    priority_exponent: ``a`` of the power-law rank draw (VPG: 2). Larger values
      favour the most surprising transitions more strongly.
  """

  capacity: int = 1024
  kind: str = "prioritised"
  priority_exponent: float = 2.0

  def __post_init__(self):
    if self.capacity < 1:
      raise ValueError(f"replay capacity must be >= 1, got {self.capacity}; set replay_capacity to a positive int")
    if self.kind not in REPLAY_KINDS:
      raise ValueError(f"replay kind {self.kind!r} unknown; use one of {REPLAY_KINDS}")
    if not self.priority_exponent > 0:
      raise ValueError(f"priority_exponent must be > 0, got {self.priority_exponent}")


def init(example: Transition, cfg: ReplayConfig) -> ReplayState:
  """An empty buffer whose slots have the shapes/dtypes of ``example`` (one transition)."""
  storage = jax.tree.map(lambda x: jnp.zeros((cfg.capacity,) + jnp.shape(x), jnp.asarray(x).dtype), example)
  return ReplayState(
      storage=storage,
      priority=jnp.zeros((cfg.capacity,), jnp.float32),
      position=jnp.zeros((), jnp.int32),
      size=jnp.zeros((), jnp.int32),
  )


def add(state: ReplayState, batch: Transition, cfg: ReplayConfig, keep: jax.Array | None = None
        ) -> tuple[ReplayState, jax.Array]:
  """Writes a batch of N transitions (leading axis N) into the ring.

  ``keep`` (N,) bool: only these are written, into consecutive slots (None: all). A transition that must teach
  nothing (a primitive whose physics blew up and was undone) is left out rather than stored with a weight, so it is
  never replayed either.

  Returns:
    The new state and the (N,) slot indices written (for priority updates); a transition left out gets index
    ``capacity``, which ``update_priorities`` ignores. Keep at most ``capacity`` per call (the trainer checks
    ``num_scenes <= capacity``): more would write one slot twice, and which write wins is not defined.
  """
  n = jax.tree.leaves(batch)[0].shape[0]
  keep = jnp.ones((n,), bool) if keep is None else jnp.asarray(keep, bool)
  offsets = jnp.cumsum(keep.astype(jnp.int32)) - 1
  indices = jnp.where(keep, (state.position + offsets) % cfg.capacity, cfg.capacity).astype(jnp.int32)
  storage = jax.tree.map(lambda buf, x: buf.at[indices].set(x.astype(buf.dtype), mode="drop"), state.storage, batch)
  kept = jnp.sum(keep.astype(jnp.int32))
  return (
      ReplayState(
          storage=storage,
          priority=state.priority,
          position=(state.position + kept) % cfg.capacity,
          size=jnp.minimum(state.size + kept, cfg.capacity),
      ),
      indices,
  )


def sample(state: ReplayState, rng: jax.Array, num: int, cfg: ReplayConfig) -> tuple[jax.Array, Transition, jax.Array]:
  """Draws ``num`` slots (with replacement).

  Returns:
    (indices (num,), transitions with leading axis num, valid (num,) float32).
    ``valid`` is 0 only while the buffer is empty; such samples must get no
    weight in the loss.
  """
  capacity = cfg.capacity
  size = state.size
  if cfg.kind == "uniform":
    indices = jax.random.randint(rng, (num,), 0, jnp.maximum(size, 1), dtype=jnp.int32)
  else:
    filled = jnp.arange(capacity) < size
    # Empty slots sort first (ascending), so the filled ones occupy the top
    # `size` ranks, ordered from least to most surprising.
    order = jnp.argsort(jnp.where(filled, state.priority, -jnp.inf))
    x = jax.random.uniform(rng, (num,)) ** (1.0 / cfg.priority_exponent)
    rank = jnp.round(x * (jnp.maximum(size, 1) - 1)).astype(jnp.int32)
    indices = order[capacity - jnp.maximum(size, 1) + rank].astype(jnp.int32)
  batch = jax.tree.map(lambda buf: buf[indices], state.storage)
  valid = jnp.broadcast_to((size > 0).astype(jnp.float32), (num,))
  return indices, batch, valid


def update_priorities(state: ReplayState, indices: jax.Array, priorities: jax.Array) -> ReplayState:
  """Sets the surprise of the given slots (indices >= capacity, `add`'s left-out transitions, are ignored; a slot
  given twice gets one of its values, which one is not defined)."""
  priorities = jnp.where(jnp.isfinite(priorities), priorities, 0.0).astype(jnp.float32)
  return state.replace(priority=state.priority.at[indices].set(priorities, mode="drop"))


def nbytes(state: Any) -> int:
  """Bytes held by a pytree of arrays (to report replay memory)."""
  return int(sum(x.size * x.dtype.itemsize for x in jax.tree.leaves(state)))
