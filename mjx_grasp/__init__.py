"""mjx_grasp: batched JAX/MJX worlds and trainers for push-grasping in clutter and ball catching."""

from mjx_grasp import mjx_solver as _mjx_solver

# MJX's Newton Hessian for elliptic cones without its dense nefc x nefc matrix: the same numbers up to rounding;
# for the push-grasp scene with elliptic cones (`SceneConfig(cone="elliptic")`, the default until 2026-12-24) 1.8x
# the physics steps/s on the 2-core CPU, 38x on an H100 at 256 scenes (README). Pyramidal cones, the default now,
# keep MJX's own Hessian (no dense cone matrix to avoid there).
_mjx_solver.install_default()
