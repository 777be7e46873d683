"""The no-repeat rule's masks: the library's (a float einsum over a stored (B, K, H, W) map of the tried
neighbourhoods) against a boolean reduction over the K remembered tries that XLA fuses without storing any map.
Prints the time per masked greedy choice and XLA's temporary-buffer size for the compiled choice at the paper's
shapes, and checks that both give the same choice.

  python docs/results/repeats_mask_2026-12-17/mask_bench.py
"""
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_grasp.agents import repeats

K = repeats.MEMORY


def fused_masks(recent, shape, radius_px):
  """The alternative: (B, K, R, H, W) built inside the reduction over K, never stored."""
  b, r, h, w = shape
  live = jnp.arange(K)[None, :] < recent.unchanged[:, None]
  rotations = jnp.arange(r)[None, None, :]
  same = rotations == recent.rotation[:, :, None]
  grasp_rotation = same | (rotations == (recent.rotation[:, :, None] + r // 2) % r)
  dy2 = (jnp.arange(h)[None, None, :] - recent.row[:, :, None]) ** 2
  dx2 = (jnp.arange(w)[None, None, :] - recent.col[:, :, None]) ** 2
  near = (dy2[:, :, None, :, None] + dx2[:, :, None, None, :]) <= radius_px ** 2

  def mask(primitive, match):
    weight = (live & (recent.primitive == primitive))[:, :, None] & match
    return jnp.any(weight[:, :, :, None, None] & near, axis=1)
  return mask(0, same), mask(1, grasp_rotation)


def greedy_choice(masks):
  def choose(q_push, q_grasp, recent):
    m_push, m_grasp = masks(recent, q_push.shape, 3.2)
    n = q_push.shape[0]
    p = jnp.where(m_push, -jnp.inf, q_push).reshape(n, -1)
    g = jnp.where(m_grasp, -jnp.inf, q_grasp).reshape(n, -1)
    return jnp.argmax(p, -1), jnp.argmax(g, -1)
  return jax.jit(choose)


def random_inputs(b, r, h):
  rng = np.random.default_rng(0)
  ints = lambda hi, shape: jnp.asarray(rng.integers(0, hi, shape), jnp.int32)
  recent = repeats.RecentActions(primitive=ints(2, (b, K)), rotation=ints(r, (b, K)), row=ints(h, (b, K)),
                                 col=ints(h, (b, K)), unchanged=ints(K + 1, (b,)))
  q_push = jnp.asarray(rng.normal(size=(b, r, h, h)), jnp.float32)
  return q_push, q_push[:, ::-1], recent


def ms_per_call(fn, args, n=20):
  jax.block_until_ready(fn(*args))
  start = time.perf_counter()
  for _ in range(n):
    jax.block_until_ready(fn(*args))
  return (time.perf_counter() - start) / n * 1e3


def temp_mib(fn, b, r, h):
  int_ = jax.ShapeDtypeStruct((b, K), jnp.int32)
  recent = repeats.RecentActions(primitive=int_, rotation=int_, row=int_, col=int_,
                                 unchanged=jax.ShapeDtypeStruct((b,), jnp.int32))
  q = jax.ShapeDtypeStruct((b, r, h, h), jnp.float32)
  return fn.lower(q, q, recent).compile().memory_analysis().temp_size_in_bytes / 2**20


if __name__ == "__main__":
  print("device:", jax.devices()[0].device_kind, "| jax", jax.__version__)
  old, new = greedy_choice(repeats.exclusion_masks), greedy_choice(fused_masks)
  for b, r, h in [(4, 16, 64), (16, 16, 224)]:
    args = random_inputs(b, r, h)
    same = all(bool(jnp.array_equal(x, y)) for x, y in zip(old(*args), new(*args)))
    print(f"B={b} R={r} {h}x{h}: einsum {ms_per_call(old, args):.1f} ms, fused {ms_per_call(new, args):.1f} ms "
          f"per choice; same choice: {same}")
  b, r, h = 256, 16, 224
  print(f"B={b} R={r} {h}x{h} (paper) XLA temporaries: einsum {temp_mib(old, b, r, h):.0f} MiB, "
        f"fused {temp_mib(new, b, r, h):.3f} MiB")
