"""Atomic checkpoints of whole runner states with orbax.

Layout of a checkpoint directory::

  DIR/step_00000040/state/...      orbax PyTree checkpoint of the state
  DIR/step_00000040/metadata.json  small JSON (config name, overrides, ...)

Atomicity: everything for step N is first written into ``DIR/.tmp-step_N-<pid>``
(orbax itself also writes into a temporary folder and renames it when it has
finished), and only then is that folder renamed to ``step_N``. A POSIX rename
of a directory is atomic, so a process killed at any moment leaves either a
complete ``step_N`` or none; leftover ``.tmp-*`` folders are ignored by readers
and removed by the next save.

orbax is imported lazily: pure benchmarks (and the GPU machine, whose carried
tree is size-limited) never need it.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
from typing import Any

_STEP_RE = re.compile(r"^step_(\d+)$")
_STATE = "state"
_METADATA = "metadata.json"


def _orbax():
  try:
    import orbax.checkpoint as ocp
  except ImportError as e:  # pragma: no cover - depends on the install
    raise ImportError(
        "checkpointing needs orbax-checkpoint; install the 'run' extra: pip install -e '.[run]'"
    ) from e
  return ocp


def _is_empty(x: Any) -> bool:
  shape = getattr(x, "shape", None)
  return shape is not None and 0 in tuple(shape)


def _placeholder(x: Any):
  """orbax refuses zero-size arrays (mjx.Data has some): they are stored as one element and rebuilt from the
  restore target's shape."""
  import numpy as np

  return np.zeros((1,), dtype=x.dtype)


def _without_empty(tree: Any) -> Any:
  import jax

  return jax.tree.map(lambda x: _placeholder(x) if _is_empty(x) else x, tree)


def _step_dir(directory: str, step: int) -> str:
  return os.path.join(os.path.abspath(directory), f"step_{int(step):08d}")


def all_checkpoint_steps(directory: str) -> list[int]:
  """Sorted steps of the complete checkpoints in ``directory`` ([] if none or no directory)."""
  if not os.path.isdir(directory):
    return []
  steps = []
  for name in os.listdir(directory):
    m = _STEP_RE.match(name)
    if m and os.path.isdir(os.path.join(directory, name)):
      steps.append(int(m.group(1)))
  return sorted(steps)


def latest_checkpoint_step(directory: str) -> int | None:
  """The newest complete checkpoint's step, or None if there is none."""
  steps = all_checkpoint_steps(directory)
  return steps[-1] if steps else None


def save_checkpoint(
    directory: str, step: int, state: Any, metadata: dict | None = None, keep: int | None = None
) -> str:
  """Saves ``state`` (a pytree of arrays) as checkpoint ``step``, atomically.

  Args:
    directory: checkpoint folder (created if missing).
    step: non-negative int (e.g. the training iteration).
    state: pytree of jax/numpy arrays (flax.struct dataclasses are fine).
    metadata: JSON-serialisable dict stored beside the state.
    keep: if set, delete all but the newest ``keep`` checkpoints afterwards.

  Returns:
    The path of the written checkpoint.
  """
  if int(step) < 0:
    raise ValueError(f"checkpoint step must be >= 0, got {step}")
  if keep is not None and keep < 1:
    raise ValueError(f"keep must be >= 1 or None, got {keep}")
  ocp = _orbax()
  directory = os.path.abspath(directory)
  os.makedirs(directory, exist_ok=True)
  for name in os.listdir(directory):  # debris of killed saves
    if name.startswith(".tmp-step_"):
      shutil.rmtree(os.path.join(directory, name), ignore_errors=True)
  final = _step_dir(directory, step)
  tmp = os.path.join(directory, f".tmp-step_{int(step):08d}-{os.getpid()}")
  try:
    os.makedirs(tmp)
    checkpointer = ocp.StandardCheckpointer()
    checkpointer.save(os.path.join(tmp, _STATE), _without_empty(state))
    checkpointer.wait_until_finished()
    with open(os.path.join(tmp, _METADATA), "w") as f:
      json.dump({"step": int(step), **(metadata or {})}, f, indent=2, default=str)
      f.flush()
      os.fsync(f.fileno())
    if os.path.exists(final):  # re-saving a step: replace the old one
      shutil.rmtree(final)
    os.rename(tmp, final)
  except BaseException:
    shutil.rmtree(tmp, ignore_errors=True)
    raise
  if keep is not None:
    for old in all_checkpoint_steps(directory)[:-keep]:
      shutil.rmtree(_step_dir(directory, old), ignore_errors=True)
  return final


def read_metadata(directory: str, step: int | None = None) -> dict:
  """The metadata dict of checkpoint ``step`` (default: the latest)."""
  path = _resolve(directory, step)
  meta_path = os.path.join(path, _METADATA)
  try:
    with open(meta_path) as f:
      return json.load(f)
  except FileNotFoundError as e:
    raise ValueError(f"checkpoint {path} is corrupt: {_METADATA} is missing; delete the folder and resume from an older step") from e
  except json.JSONDecodeError as e:
    raise ValueError(f"checkpoint {path} is corrupt: {meta_path} is not valid JSON ({e}); delete the folder") from e


def _resolve(directory: str, step: int | None) -> str:
  if not os.path.isdir(directory):
    raise FileNotFoundError(f"no checkpoint directory at {os.path.abspath(directory)}; train first or fix the path")
  if step is None:
    step = latest_checkpoint_step(directory)
    if step is None:
      raise FileNotFoundError(
          f"no checkpoint (step_NNNNNNNN folder) in {os.path.abspath(directory)}; train first or fix the path"
      )
  path = _step_dir(directory, step)
  if not os.path.isdir(path):
    raise FileNotFoundError(
        f"no checkpoint for step {step} in {os.path.abspath(directory)}; available: {all_checkpoint_steps(directory)}"
    )
  return path


def _saved_tree(checkpointer: Any, state_path: str) -> dict | None:
  """The saved tree's layout as nested dicts of its keys (for dataclasses: field names), or None where unreadable."""
  try:
    return checkpointer.metadata(state_path).item_metadata.tree
  except Exception:  # noqa: BLE001 - an old or odd layout: the plain restore says what is wrong
    return None


def _has_path(tree: Any, path: str) -> bool:
  for key in path.split("."):
    if not isinstance(tree, dict) or key not in tree:
      return False
    tree = tree[key]
  return True


def _part(tree: Any, key: str) -> Any:
  return tree[key] if isinstance(tree, dict) else getattr(tree, key)


def _without(tree: Any, keys: list[str]) -> Any:
  """``tree`` without the part at ``keys`` (field names / dict keys); the dataclass that held it becomes a dict of
  its other fields (what orbax restores a saved dataclass into)."""
  head, *rest = keys
  if rest:
    inner = _without(_part(tree, head), rest)
    return {**tree, head: inner} if isinstance(tree, dict) else tree.replace(**{head: inner})
  if isinstance(tree, dict):
    return {k: v for k, v in tree.items() if k != head}
  return {f.name: getattr(tree, f.name) for f in dataclasses.fields(tree) if f.name != head}


def _with_part_of(restored: Any, target: Any, keys: list[str]) -> Any:
  """Inverse of ``_without``: ``restored`` with ``target``'s part at ``keys`` put back, in ``target``'s types."""
  head, *rest = keys
  value = _with_part_of(_part(restored, head), _part(target, head), rest) if rest else _part(target, head)
  if not isinstance(restored, dict):
    return restored.replace(**{head: value})
  if isinstance(target, dict):
    return {**restored, head: value}
  return target.replace(**{**restored, head: value})


def _restore_into(checkpointer: Any, state_path: str, target: Any) -> Any:
  import jax
  import jax.numpy as jnp

  ocp = _orbax()
  abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, _without_empty(target))
  state = checkpointer.restore(state_path, abstract)

  def rebuilt(restored, t):
    if not _is_empty(t):
      return restored
    # A zero-size leaf holds no data, but its sharding is part of a compiled program's key: a leaf rebuilt on
    # the default device would make a resumed run compile its chunk again instead of finding it in the cache.
    empty = jnp.zeros(t.shape, t.dtype)
    sharding = getattr(t, "sharding", None)
    return jax.device_put(empty, sharding) if sharding is not None else empty

  return jax.tree.map(rebuilt, state, target)


def restore_checkpoint(directory: str, target: Any = None, step: int | None = None,
                       added_fields: tuple[str, ...] = ()) -> tuple[Any, dict]:
  """Restores checkpoint ``step`` (default: the latest) from ``directory``.

  Args:
    directory: checkpoint folder given to ``save_checkpoint``.
    target: optional pytree with the structure, shapes, dtypes (and shardings)
      of the saved state; the result then has the same structure (needed to get
      flax.struct dataclasses back). Without it, nested dicts are returned.
    step: which checkpoint; None means the latest.
    added_fields: parts of ``target`` added to the state since older
      checkpoints were written, as dotted paths of field names and dict keys
      (``"recent"``, ``"env_state.info.truncated"``). A checkpoint without some
      of them is restored into the rest and keeps ``target``'s values for
      those; the metadata then lists them under ``"fields_not_in_checkpoint"``.

  Returns:
    (state, metadata).

  Raises:
    FileNotFoundError: no such directory / checkpoint.
    ValueError: the checkpoint is corrupt or does not match ``target``.
  """
  path = _resolve(directory, step)
  metadata = read_metadata(directory, step if step is not None else int(_STEP_RE.match(os.path.basename(path)).group(1)))
  state_path = os.path.join(path, _STATE)
  if not os.path.isdir(state_path):
    raise ValueError(f"checkpoint {path} is corrupt: its '{_STATE}' folder is missing; delete the folder")
  ocp = _orbax()
  checkpointer = ocp.StandardCheckpointer()
  try:
    if target is None:
      state = checkpointer.restore(state_path)
    else:
      saved = _saved_tree(checkpointer, state_path) if added_fields else None
      missing = [part for part in added_fields if saved is not None and not _has_path(saved, part)]
      if missing:
        # Restore everything the checkpoint has, then give back the target's values for the parts it lacks.
        older = target
        for part in missing:
          older = _without(older, part.split("."))
        state = _restore_into(checkpointer, state_path, older)
        for part in reversed(missing):
          state = _with_part_of(state, target, part.split("."))
        metadata = {**metadata, "fields_not_in_checkpoint": missing}
      else:
        state = _restore_into(checkpointer, state_path, target)
  except (FileNotFoundError, ValueError, KeyError, TypeError, OSError) as e:
    raise ValueError(
        f"checkpoint {path} could not be restored ({type(e).__name__}: {e}); it is corrupt or was written by a "
        "different config (structure/shape mismatch): use the config it was trained with, or delete it"
    ) from e
  return state, metadata
