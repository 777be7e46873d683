"""Rotating heightmaps into the action frame of rotation k and Q maps back, as bilinear resampling in JAX.

Convention (docs/design.md): rotation k has angle theta_k = k * 2 pi / R in the world x-y plane from +x towards +y;
arrays are [row, col] with cols along +x and rows along +y, so in pixel space we work with (x, y) = (col, row) and
the usual rotation matrix R(theta) = [[cos, -sin], [sin, cos]].

- `rotate_and_pad`: the input is rotated by -theta_k, so that the action direction (cos theta_k, sin theta_k) lands
  on the +col axis, into a P x P canvas, P = the heightmap diagonal rounded up to the network stride, so no content
  is cut. Padding and rotation are one gather: rotated pixel q shows the input at R(theta_k) (q - c_P) + c_in,
  with c_P the heightmap centre placed at an integer offset in the canvas (`canvas_centre`).
- `unrotate_crop_upsample`: Q-map cell (i, j) of a stride-s trunk is centred on canvas pixel (s i, s j) (the trunk
  pads symmetrically, see `networks/resnet.py`). Rotating back by +theta_k, cropping the heightmap region and
  upsampling to (H, W) are again one bilinear gather: heightmap pixel p reads the Q map at
  (R(-theta_k) (p - c_in) + c_P) / s. One interpolation instead of three keeps it both exact and cheap.

Both are vectorised over a (B, K) array of angles; nothing loops over rotations in Python.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

PADDING_MODES = ("zeros", "edge")


def rotation_angles(rotations: jax.Array, num_rotations: int) -> jax.Array:
  """Angles (radians) of integer rotation indices; indices are effectively taken modulo `num_rotations`."""
  return jnp.asarray(rotations, jnp.float32) * (2.0 * math.pi / num_rotations)


def half_turn(rotations: jax.Array, num_rotations: int) -> jax.Array:
  """The rotation index half a turn from each of `rotations`: a parallel-jaw grasp there is the same grasp with its
  jaws swapped. Exact only for an even `num_rotations` (callers check `num_rotations % 2 == 0`); with an odd one it
  is the index (R - 1) / 2 steps on, short of half a turn."""
  return (rotations + num_rotations // 2) % num_rotations


def padded_size(size: int, stride: int) -> int:
  """Side of the canvas that holds a `size` x `size` image at any rotation, rounded up to a multiple of `stride`."""
  # The small epsilon keeps exact multiples (e.g. a diagonal of exactly 320) from rounding up a whole stride.
  return int(math.ceil(size * math.sqrt(2.0) / stride - 1e-9)) * stride


def bilinear_sample(images: jax.Array, y: jax.Array, x: jax.Array, mode: str) -> jax.Array:
  """Bilinear lookup of per-batch images at fractional pixel coordinates.

  Args:
    images: (B, H, W, C).
    y, x: (B, ...) row / column coordinates (pixel centres at integers).
    mode: "zeros" (outside the image reads 0, blended at the border) or "edge" (coordinates clamped: the border
      pixels extend outwards).

  Returns:
    (B, ..., C) samples, in the dtype of `images`.
  """
  if mode not in PADDING_MODES:
    raise ValueError(f"padding mode {mode!r} is unknown; use one of {PADDING_MODES}")
  h, w = images.shape[1], images.shape[2]
  if mode == "edge":
    y = jnp.clip(y, 0.0, h - 1.0)
    x = jnp.clip(x, 0.0, w - 1.0)
  y0 = jnp.floor(y)
  x0 = jnp.floor(x)
  wy1 = (y - y0)[..., None]
  wx1 = (x - x0)[..., None]
  y0i = y0.astype(jnp.int32)
  x0i = x0.astype(jnp.int32)

  def gather(img: jax.Array, yi: jax.Array, xi: jax.Array) -> jax.Array:
    return img[yi, xi]

  out = jnp.zeros(y.shape + (images.shape[-1],), jnp.float32)
  for dy, wy in ((0, 1.0 - wy1), (1, wy1)):
    for dx, wx in ((0, 1.0 - wx1), (1, wx1)):
      yi = y0i + dy
      xi = x0i + dx
      weight = wy * wx
      if mode == "zeros":
        inside = (yi >= 0) & (yi < h) & (xi >= 0) & (xi < w)
        weight = weight * inside[..., None]
      # Clamped indices are always valid; outside taps carry zero weight (zeros) or repeat the border (edge).
      vals = jax.vmap(gather)(images, jnp.clip(yi, 0, h - 1), jnp.clip(xi, 0, w - 1))
      out = out + weight * vals.astype(jnp.float32)
  return out.astype(images.dtype)


def canvas_centre(size: int, padded: int) -> float:
  """Canvas coordinate of the heightmap centre: the heightmap sits at the integer offset (P - N) // 2, so that
  rotation 0 (and every multiple of 90 degrees) is an exact pixel copy even when P - N is odd."""
  return (padded - size) // 2 + (size - 1) / 2.0


def _grid(rows: int, cols: int) -> tuple[jax.Array, jax.Array]:
  r = jnp.arange(rows, dtype=jnp.float32)[:, None]
  c = jnp.arange(cols, dtype=jnp.float32)[None, :]
  return jnp.broadcast_to(r, (rows, cols)), jnp.broadcast_to(c, (rows, cols))


def rotate_and_pad(images: jax.Array, angles: jax.Array, padded: int, mode: str = "zeros") -> jax.Array:
  """Rotates each image by -angle about its centre into a `padded` x `padded` canvas.

  Args:
    images: (B, H, W, C).
    angles: (B, K) action angles theta (radians).
    padded: canvas side P (>= the image diagonal so nothing is cut).
    mode: what the canvas shows outside the image ("zeros" or "edge").

  Returns:
    (B, K, P, P, C): canvas k of scene b has the direction angles[b, k] along +col.
  """
  h, w = images.shape[1], images.shape[2]
  rows, cols = _grid(padded, padded)
  vx = cols - canvas_centre(w, padded)
  vy = rows - canvas_centre(h, padded)
  cos = jnp.cos(angles)[..., None, None]
  sin = jnp.sin(angles)[..., None, None]
  src_x = cos * vx - sin * vy + (w - 1) / 2.0
  src_y = sin * vx + cos * vy + (h - 1) / 2.0
  return bilinear_sample(images, src_y, src_x, mode)


def unrotate_crop_upsample(maps: jax.Array, angles: jax.Array, out_shape: tuple[int, int], padded: int,
                           stride: int) -> jax.Array:
  """Rotates stride-`stride` maps of the rotated canvases back by +angle, crops and upsamples to `out_shape`.

  Args:
    maps: (B, K, h, w) trunk-resolution maps, h = w = padded / stride.
    angles: (B, K) the angles used by `rotate_and_pad`.
    out_shape: (H, W) of the heightmap.
    padded: canvas side P used by `rotate_and_pad`.
    stride: network stride s (cell (i, j) centred on canvas pixel (s i, s j)).

  Returns:
    (B, K, H, W) maps in heightmap pixels, same dtype as `maps`.
  """
  b, k, h, w = maps.shape
  out_h, out_w = out_shape
  rows, cols = _grid(out_h, out_w)
  vx = cols - (out_w - 1) / 2.0
  vy = rows - (out_h - 1) / 2.0
  cos = jnp.cos(angles)[..., None, None]
  sin = jnp.sin(angles)[..., None, None]
  canvas_x = cos * vx + sin * vy + canvas_centre(out_w, padded)
  canvas_y = -sin * vx + cos * vy + canvas_centre(out_h, padded)
  # Every (scene, rotation) pair samples its own map: fold K into the batch axis of the sampler.
  flat = maps.reshape(b * k, h, w, 1)
  fy = (canvas_y / stride).reshape(b * k, out_h, out_w)
  fx = (canvas_x / stride).reshape(b * k, out_h, out_w)
  # "edge": the last cells' centres sit up to s - 1 canvas pixels inside the canvas edge; only the 45-degree
  # corners of the heightmap reach past them and then read the border cell instead of extrapolating.
  out = bilinear_sample(flat, fy, fx, "edge")
  return out.reshape(b, k, out_h, out_w)
