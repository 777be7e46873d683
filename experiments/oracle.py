"""Grasp oracle: can the physics hold every shape? ``python -m experiments.oracle``.

For each shape, alone on the table: ``--trials`` copies with their own random
pose perturbation (x, y offset and yaw) are settled by physics, then grasped by
the scripted grasp primitive at the shape's centre, jaw axis across its narrow
horizontal side, from the top surface. All trials of a shape run as one
``jit(vmap(...))``. Writes
``{"shapes": {name: {"grasp_success": float, "trials": n, ..., "per_trial": {key: [...]}}}, "overrides": [...],
"device": ...}``. A shape's trials are the same whichever ``--shapes`` subset asks for it.

``--set scene.KEY=VALUE`` / ``--set primitives.KEY=VALUE`` change the world's physics or the grasp (any field of
``SceneConfig`` / ``PrimitiveConfig``), e.g. ``--set scene.timestep=0.004 --set "primitives.grasp_steps=(55, 25, 55,
15)"``: the check a physics setting should pass before a trainer uses it.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from experiments.common import device_info, enable_compilation_cache, write_json_atomic
from mjx_grasp.push_grasp import objects, primitives, scene

# Every shape must pass; the README reports 20 of 20 for all eight, the disc included.
TARGET_SUCCESS = 0.95


def narrow_side_offset(shape: str) -> float:
  """Jaw angle relative to the shape's yaw: across its narrower of x / y.

  Ties go to y: the prism's, arch's and half-cylinder's faces normal to local
  y are vertical (their slopes and curves lie in the x-z plane).
  """
  ex, ey, _ = objects.shape_extents(shape)
  return 0.0 if ex < ey - 1e-9 else np.pi / 2


def _yaw_of(quat):
  w, x, y, z = quat[0], quat[1], quat[2], quat[3]
  return jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def make_trial(shape: str, cfg: scene.SceneConfig, pcfg: primitives.PrimitiveConfig,
               settle_steps: int, xy_range: float, yaw_range: float):
  """Returns (model, layout, jitted batched trial fn(rngs) -> outcome dict)."""
  model, layout = scene.build_model(cfg)
  mjx_model = mjx.put_model(model)
  execute = primitives.make_execute(layout, pcfg)
  extents = objects.shape_extents(shape)
  offset = narrow_side_offset(shape)

  def trial(rng):
    k_xy, k_yaw = jax.random.split(rng)
    xy = jax.random.uniform(k_xy, (2,), minval=-xy_range, maxval=xy_range)
    yaw = jax.random.uniform(k_yaw, (), minval=-yaw_range, maxval=yaw_range)
    # Dropped 3 mm above its resting height, then settled by physics.
    pos = jnp.concatenate([xy, jnp.array([extents[2] / 2 + 0.003])])
    data = scene.initial_data(model, layout)
    data = scene.set_object_poses(layout, data, pos[None],
                                  scene.yaw_quat(yaw)[None],
                                  jnp.array([True]))
    data = scene.settle(mjx_model, data, settle_steps, layout)
    p, q = scene.object_poses(layout, data)
    centre, quat = p[0], q[0]
    top = centre[2] + extents[2] / 2
    angle = _yaw_of(quat) + offset
    _, out = execute(mjx_model, data, primitives.GRASP,
                     jnp.stack([centre[0], centre[1], top]), angle)
    return {
        "grasp_success": out.grasp_success,
        "finger_gap": out.finger_gap,
        "rise": out.slot_rise[0],
        "tool_error": out.tool_error,
        "physics_ok": out.physics_ok & out.ik_ok,
    }

  return model, layout, jax.jit(jax.vmap(trial))


def trial_rngs(shape: str, trials: int, seed: int) -> jax.Array:
  """The trials' random keys: keyed by the shape's index in ``objects.SHAPES``, not by its place in the list asked
  for, so that ``--shapes cylinder`` repeats the cylinder trials of the full run."""
  return jax.random.split(jax.random.fold_in(jax.random.PRNGKey(seed), objects.SHAPES.index(shape)), trials)


def run_oracle(shapes, trials: int, seed: int, settle_steps: int = 60,
               xy_range: float = 0.05, yaw_range: float = np.pi / 4,
               cfg: scene.SceneConfig | None = None,
               pcfg: primitives.PrimitiveConfig | None = None,
               verbose: bool = True) -> dict:
  base_cfg = cfg or scene.SceneConfig()
  pcfg = pcfg or primitives.PrimitiveConfig()
  results = {}
  for shape in shapes:
    shape_cfg = dataclasses.replace(base_cfg, object_pool=(shape,))
    _, _, fn = make_trial(shape, shape_cfg, pcfg, settle_steps, xy_range,
                          yaw_range)
    rngs = trial_rngs(shape, trials, seed)
    t0 = time.perf_counter()
    out = jax.device_get(fn(rngs))
    elapsed = time.perf_counter() - t0
    success = np.asarray(out["grasp_success"], float)
    results[shape] = {
        "grasp_success": float(success.mean()),
        "trials": int(trials),
        "mean_finger_gap": float(np.mean(out["finger_gap"])),
        "mean_rise": float(np.mean(out["rise"])),
        "max_tool_error": float(np.max(out["tool_error"])),
        "physics_ok": float(np.mean(out["physics_ok"])),
        "seconds_incl_compile": elapsed,
        # Each trial's outcome, in trial order, for a probe that compares settings trial by trial.
        "per_trial": {k: np.asarray(v, float).tolist() for k, v in out.items()},
    }
    if verbose:
      r = results[shape]
      print(f"{shape:14s} success {r['grasp_success']:.2f} "
            f"gap {r['mean_finger_gap'] * 1e3:5.1f} mm "
            f"rise {r['mean_rise'] * 1e3:6.1f} mm "
            f"tool err {r['max_tool_error'] * 1e3:4.1f} mm "
            f"({elapsed:.1f} s)", flush=True)
  return results


def world_configs(overrides: list[str]) -> tuple[scene.SceneConfig, primitives.PrimitiveConfig]:
  """The oracle's SceneConfig and PrimitiveConfig with ``scene.*`` / ``primitives.*`` overrides applied; any other
  key, an unknown field or an invalid value raises a ValueError that names it."""
  from experiments import configs

  parsed = configs.parse_overrides(overrides)
  for key, _ in parsed:
    if key.split(".")[0] not in ("scene", "primitives"):
      raise ValueError(f"--set {key}: the oracle takes scene.FIELD or primitives.FIELD keys "
                       "(SceneConfig / PrimitiveConfig fields)")

  # Not EnvConfig: it also checks the heightmap's and the reward's settings against these (workspace size, push
  # length), which the oracle does not use, so it would refuse overrides that the oracle's world takes.
  @dataclasses.dataclass(frozen=True)
  class World:
    scene: scene.SceneConfig = scene.SceneConfig()
    primitives: primitives.PrimitiveConfig = primitives.PrimitiveConfig()

  world = configs.apply_overrides(World(), parsed)
  return world.scene, world.primitives


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(description=__doc__)
  parser.add_argument("--trials", type=int, default=20)
  parser.add_argument("--seed", type=int, default=0)
  parser.add_argument("--shapes", nargs="*", default=list(objects.SHAPES),
                      help=f"subset of {objects.SHAPES}")
  parser.add_argument("--json", default=None, help="write results here")
  parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                      help="scene.FIELD=VALUE or primitives.FIELD=VALUE (SceneConfig / PrimitiveConfig)")
  args = parser.parse_args(argv)
  if args.trials < 1:
    parser.error("--trials must be >= 1")
  for s in args.shapes:
    if s not in objects.SHAPES:
      parser.error(f"unknown shape {s!r}; choose from {objects.SHAPES}")
  try:
    cfg, pcfg = world_configs(args.overrides)
  except ValueError as e:
    parser.error(str(e))
  enable_compilation_cache()  # after the argument checks: a typo should not touch the user's cache settings
  shapes = run_oracle(args.shapes, args.trials, args.seed, cfg=cfg, pcfg=pcfg)
  passed = all(r["grasp_success"] >= TARGET_SUCCESS for r in shapes.values())
  payload = {"shapes": shapes, "target_success": TARGET_SUCCESS,
             "passed": passed, "overrides": list(args.overrides),
             "device": device_info()}
  print("PASS" if passed else "FAIL", f"(every shape's grasp success >= {TARGET_SUCCESS})")
  if args.json:
    write_json_atomic(args.json, payload)
  return 0 if passed else 1


if __name__ == "__main__":
  sys.exit(main())
