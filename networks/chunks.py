"""Sequential chunks of a batch: bound the peak memory of a big batched computation.

A 256-scene acting step of the paper's Q-networks is 256 x 16 rotations x 2 ResNet-50s of 320 x 320 canvases, tens
of GB of activations at once; the learner's forward + backward over hundreds of samples is more. Running the batch
as sequential chunks (``lax.map`` / ``lax.scan``) keeps one chunk's activations alive at a time and, once a chunk
fills the device, costs nothing in speed.

Rows are dealt round-robin: row i goes to chunk i % num_chunks. When the leading axis is sharded over D devices in
contiguous blocks (as the trainer's scene axis is) and D divides the chunk, every chunk then takes chunk / D rows
from each device, so the chunks stay balanced and no rows move between devices. ``fn`` must treat rows
independently (GroupNorm does; BatchNorm in train mode would not).
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp


def num_chunks(rows: int, chunk: int) -> int:
  """Chunks of ``chunk`` rows covering ``rows`` rows (the last one padded)."""
  return -(-rows // chunk)


def split_rows(tree: Any, chunk: int) -> tuple[Any, jax.Array]:
  """Splits every leaf's leading axis (all of length n) into (num_chunks, chunk, ...), round-robin.

  The leading axis is padded to a multiple of ``chunk`` by repeating the last row (a real input, so padded rows
  compute finite values). Returns (chunked tree, valid) with ``valid`` (num_chunks, chunk) False on padding.
  """
  leaves = jax.tree.leaves(tree)
  n = leaves[0].shape[0]
  if any(x.shape[0] != n for x in leaves):
    raise ValueError(f"split_rows needs one leading length; got {sorted({x.shape[0] for x in leaves})}")
  k = num_chunks(n, chunk)
  pad = k * chunk - n

  def deal(x):  # (k * chunk, ...) -> (k, chunk, ...), row i to chunk i % k
    return x.reshape(chunk, k, *x.shape[1:]).swapaxes(0, 1)

  def split(x):
    if pad:
      x = jnp.concatenate([x, jnp.repeat(x[-1:], pad, axis=0)], axis=0)
    return deal(x)

  return jax.tree.map(split, tree), deal(jnp.arange(n + pad) < n)


def merge_rows(tree: Any, n: int) -> Any:
  """Inverse of ``split_rows``: (num_chunks, chunk, ...) leaves back to (n, ...), padding dropped."""

  def merge(x):
    k, chunk = x.shape[:2]
    return x.swapaxes(0, 1).reshape(k * chunk, *x.shape[2:])[:n]

  return jax.tree.map(merge, tree)


def map_rows(fn: Callable[..., Any], args: tuple, chunk: int) -> Any:
  """``fn(*args)`` over sequential chunks of ``chunk`` rows of every arg's leading axis; the same result as one
  call for a row-independent ``fn``. ``chunk`` <= 0 or >= n makes one call."""
  n = jax.tree.leaves(args)[0].shape[0]
  if chunk <= 0 or n <= chunk:
    return fn(*args)
  chunked, _ = split_rows(args, chunk)
  return merge_rows(jax.lax.map(lambda xs: fn(*xs), chunked), n)
