"""Compile time of the no-repeat masks and the greedy choice alone, the history a compile-time constant (as in the
trainer's init before 33bae3a) or an argument: python mask_fold_probe.py B H (results: README.md here)."""
import sys, time
import jax, jax.numpy as jnp
from mjx_grasp.agents import greedy, repeats

B, R, H = int(sys.argv[1]), 16, int(sys.argv[2])
radius = 1.5
shape = (B, R, H, H)
q = jax.ShapeDtypeStruct(shape, jnp.float32)

def const_recent(qp, qg):
  recent = repeats.init(B)
  return greedy.greedy_indices(qp, qg, False, repeats.exclusion_masks(recent, shape, radius))

def arg_recent(qp, qg, recent):
  return greedy.greedy_indices(qp, qg, False, repeats.exclusion_masks(recent, shape, radius))

def no_mask(qp, qg):
  return greedy.greedy_indices(qp, qg, False, None)

rec = jax.tree.map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), repeats.init(B))
for name, fn, args in (("no_mask", no_mask, (q, q)), ("recent as argument", arg_recent, (q, q, rec)),
                       ("recent constant (init)", const_recent, (q, q))):
  t = time.perf_counter(); jax.jit(fn).lower(*args).compile(); print(f"B={B} H={H} {name}: compile {time.perf_counter() - t:.1f} s", flush=True)
