"""mjx_grasp: batched JAX/MJX worlds and trainers for push-grasping in clutter and ball catching."""

from mjx_grasp import mjx_solver as _mjx_solver

# MJX's Newton Hessian for elliptic cones without its dense nefc x nefc matrix (same numbers up to rounding,
# 2-3x faster physics steps for the push-grasp scene): see mjx_grasp/mjx_solver.py.
_mjx_solver.install_default()
