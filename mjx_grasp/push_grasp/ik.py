"""Closed-form UR5 kinematics in JAX: forward kinematics and all-solution IK.

Frames follow the standard UR5 DH convention (`robot.py` builds the MJCF from
the same table, so both agree by construction; tests check it against MuJoCo).
All poses here are in the *base* frame; `world_to_base` converts. The tool
frame is the flange frame translated by ``tool_length`` along the flange z
axis (the approach axis); tool x is the jaw closing axis.

The inverse follows Hawkins, "Analytic Inverse Kinematics for the Universal
Robots UR-5/UR-10 Arms" (2013) / Kelsey's ur_kinematics: two shoulder
solutions x two wrist-2 solutions x two elbow solutions = 8 candidates. Every
candidate is computed branch-free (arguments of acos are clipped and a
validity mask records which were real), so the functions vmap and jit.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mjx_grasp.push_grasp.robot import DH_A, DH_ALPHA, DH_D, JOINT_RANGES

_D1, _, _, _D4, _D5, _D6 = DH_D
_A2, _A3 = DH_A[1], DH_A[2]
# acos arguments this far outside [-1, 1] still count as reachable (round-off).
_ACOS_SLACK = 1e-6


def _dh_transform(theta, d, a, alpha):
  ct, st = jnp.cos(theta), jnp.sin(theta)
  ca, sa = np.cos(alpha), np.sin(alpha)
  zero, one = jnp.zeros_like(theta), jnp.ones_like(theta)
  return jnp.stack([
      jnp.stack([ct, -st * ca, st * sa, a * ct]),
      jnp.stack([st, ct * ca, -ct * sa, a * st]),
      jnp.stack([zero, sa * one, ca * one, d * one]),
      jnp.stack([zero, zero, zero, one]),
  ])


def forward_kinematics(q: jax.Array, tool_length: float = 0.0) -> jax.Array:
  """Tool pose in the base frame.

  Args:
    q: (6,) joint angles (rad).
    tool_length: offset of the tool point along the flange z axis (m).

  Returns:
    (4, 4) homogeneous transform base -> tool.
  """
  q = jnp.asarray(q)
  if q.shape[-1:] != (6,):
    raise ValueError(f"forward_kinematics expects (6,) joint angles, got shape "
                     f"{q.shape}; vmap over batches")
  t = jnp.eye(4, dtype=q.dtype)
  for i in range(6):
    t = t @ _dh_transform(q[i], DH_D[i], DH_A[i], DH_ALPHA[i])
  tool = jnp.eye(4, dtype=q.dtype).at[2, 3].set(tool_length)
  return t @ tool


def _safe_acos(x):
  return jnp.arccos(jnp.clip(x, -1.0, 1.0))


def inverse_kinematics_all(pose: jax.Array,
                           tool_length: float = 0.0
                           ) -> tuple[jax.Array, jax.Array]:
  """All 8 closed-form IK candidates of the UR5.

  Args:
    pose: (4, 4) base -> tool transform.
    tool_length: tool offset along the flange z axis (m).

  Returns:
    (solutions (8, 6) in [-pi, pi], valid (8,) bool). Invalid rows (target out
    of reach for that branch) hold finite but meaningless numbers.
  """
  pose = jnp.asarray(pose)
  if pose.shape != (4, 4):
    raise ValueError(f"inverse_kinematics_all expects a (4, 4) pose, got "
                     f"{pose.shape}; vmap over batches")
  # Flange pose: step back from the tool point along the approach axis.
  r = pose[:3, :3]
  p = pose[:3, 3] - tool_length * r[:, 2]
  t = jnp.eye(4, dtype=pose.dtype).at[:3, :3].set(r).at[:3, 3].set(p)

  # Shoulder pan (2 solutions): wrist-centre position p05 = p06 - d6 * z6.
  a_ = _D6 * t[1, 2] - t[1, 3]
  b_ = _D6 * t[0, 2] - t[0, 3]
  rr = a_ * a_ + b_ * b_
  ratio1 = _D4 / jnp.sqrt(jnp.maximum(rr, 1e-18))
  ok1 = ratio1 <= 1.0 + _ACOS_SLACK
  acos1 = _safe_acos(ratio1)
  atan1 = jnp.arctan2(-b_, a_)
  q1 = jnp.stack([atan1 + acos1, atan1 - acos1])  # (2,)

  # Wrist 2 (2 per shoulder).
  s1, c1 = jnp.sin(q1), jnp.cos(q1)
  numer = t[0, 3] * s1 - t[1, 3] * c1 - _D4
  ratio5 = numer / _D6
  ok5 = jnp.abs(ratio5) <= 1.0 + _ACOS_SLACK
  acos5 = _safe_acos(ratio5)
  q5 = jnp.stack([acos5, -acos5], axis=1)  # (2 shoulder, 2 wrist)

  q1b = jnp.broadcast_to(q1[:, None], (2, 2))
  s1b, c1b = jnp.sin(q1b), jnp.cos(q1b)
  s5, c5 = jnp.sin(q5), jnp.cos(q5)
  # Wrist 3: undefined at the wrist singularity (s5 = 0); any value works
  # there, so a guarded division keeps the result finite.
  s5_safe = jnp.where(jnp.abs(s5) < 1e-9, 1e-9, s5)
  q6 = jnp.arctan2(-(t[0, 1] * s1b - t[1, 1] * c1b) / s5_safe,
                   (t[0, 0] * s1b - t[1, 0] * c1b) / s5_safe)
  s6, c6 = jnp.sin(q6), jnp.cos(q6)

  # Planar 3R chain (shoulder lift, elbow, wrist 1).
  x04x = (-s5 * (t[0, 2] * c1b + t[1, 2] * s1b)
          - c5 * (s6 * (t[0, 1] * c1b + t[1, 1] * s1b)
                  - c6 * (t[0, 0] * c1b + t[1, 0] * s1b)))
  x04y = c5 * (t[2, 0] * c6 - t[2, 1] * s6) - t[2, 2] * s5
  p13x = (_D5 * (s6 * (t[0, 0] * c1b + t[1, 0] * s1b)
                 + c6 * (t[0, 1] * c1b + t[1, 1] * s1b))
          - _D6 * (t[0, 2] * c1b + t[1, 2] * s1b)
          + t[0, 3] * c1b + t[1, 3] * s1b)
  p13y = t[2, 3] - _D1 - _D6 * t[2, 2] + _D5 * (t[2, 1] * c6 + t[2, 0] * s6)
  c3 = (p13x**2 + p13y**2 - _A2**2 - _A3**2) / (2.0 * _A2 * _A3)
  ok3 = jnp.abs(c3) <= 1.0 + _ACOS_SLACK
  acos3 = _safe_acos(c3)
  q3 = jnp.stack([acos3, -acos3], axis=-1)  # (2, 2, 2)

  expand = lambda x: jnp.broadcast_to(x[..., None], (2, 2, 2))
  p13x, p13y, x04x, x04y = map(expand, (p13x, p13y, x04x, x04y))
  s3, c3e = jnp.sin(q3), jnp.cos(q3)
  aa = _A2 + _A3 * c3e
  bb = _A3 * s3
  q2 = jnp.arctan2(aa * p13y - bb * p13x, aa * p13x + bb * p13y)
  q23 = q2 + q3
  c23, s23 = jnp.cos(q23), jnp.sin(q23)
  q4 = jnp.arctan2(c23 * x04y - s23 * x04x, x04x * c23 + x04y * s23)

  sols = jnp.stack([
      expand(q1b), q2, q3, q4, expand(q5), expand(q6)
  ], axis=-1).reshape(8, 6)
  sols = _wrap(sols)
  valid = ok1 & ok5[:, None, None] & ok3[..., None]
  valid = jnp.broadcast_to(valid, (2, 2, 2)).reshape(8)
  return sols, valid


def _wrap(angle):
  """Wraps to [-pi, pi)."""
  return (angle + jnp.pi) % (2 * jnp.pi) - jnp.pi


_LOWER = np.array([lo for lo, _ in JOINT_RANGES])
_UPPER = np.array([hi for _, hi in JOINT_RANGES])


def inverse_kinematics(pose: jax.Array, q_reference: jax.Array,
                       tool_length: float = 0.0
                       ) -> tuple[jax.Array, jax.Array]:
  """The IK solution nearest to ``q_reference`` (e.g. the current joints).

  Each candidate is first shifted by multiples of 2 pi towards the reference
  (joints turn +-2 pi, so the nearest equivalent angle is the one the arm
  reaches without unwinding), kept within the joint limits, and the closest
  valid one (Euclidean in joint space) is returned.

  Args:
    pose: (4, 4) base -> tool transform.
    q_reference: (6,) joint angles to stay near.
    tool_length: tool offset along the flange z axis (m).

  Returns:
    (q (6,), ok ()): ok is False when no candidate reaches the pose; q is then
    ``q_reference``.
  """
  sols, valid = inverse_kinematics_all(pose, tool_length)
  q_reference = jnp.asarray(q_reference, sols.dtype)
  near = q_reference + _wrap(sols - q_reference)
  # If the nearest equivalent leaves the joint range, take the other one.
  near = jnp.where(near > _UPPER, near - 2 * jnp.pi, near)
  near = jnp.where(near < _LOWER, near + 2 * jnp.pi, near)
  in_range = jnp.all((near >= _LOWER - 1e-9) & (near <= _UPPER + 1e-9), axis=1)
  valid = valid & in_range & jnp.all(jnp.isfinite(near), axis=1)
  dist = jnp.sum((near - q_reference)**2, axis=1)
  dist = jnp.where(valid, dist, jnp.inf)
  best = jnp.argmin(dist)
  ok = jnp.any(valid)
  return jnp.where(ok, near[best], q_reference), ok


def top_down_pose(position: jax.Array, angle: jax.Array) -> jax.Array:
  """A tool pose pointing straight down with the jaw axis along ``angle``.

  Args:
    position: (3,) tool point (base or world frame; only a translation apart).
    angle: jaw closing axis direction in the x-y plane (rad, from +x to +y).

  Returns:
    (4, 4) transform with x = (cos, sin, 0), z = (0, 0, -1), y = z cross x.
  """
  c, s = jnp.cos(angle), jnp.sin(angle)
  zero = jnp.zeros_like(c)
  rot = jnp.array([[c, s, zero], [s, -c, zero], [zero, zero, -1.0 + zero]])
  position = jnp.asarray(position, rot.dtype)
  return jnp.eye(4, dtype=rot.dtype).at[:3, :3].set(rot).at[:3, 3].set(position)


def world_to_base(pose_world: jax.Array, base_pos) -> jax.Array:
  """Expresses a world pose in the (unrotated) UR5 base frame."""
  return pose_world.at[:3, 3].add(-jnp.asarray(base_pos, pose_world.dtype))
