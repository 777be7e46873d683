"""`env` suite: physics steps/s, primitives/s and heightmaps/s of the push-grasp
world, batched with `vmap` on one device.

``python -m experiments.bench --suite env --batch B --json OUT``

Scenes: the default pool (one slot per shape), ``--objects`` of them dropped
at random and settled by physics. Every figure is timed with
`block_until_ready` after a warm-up call that compiles.
"""

from __future__ import annotations

import argparse
import importlib
import time

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from mjx_grasp.push_grasp import primitives, scene


def add_arguments(parser: argparse.ArgumentParser) -> None:
  parser.add_argument("--batch", type=int, default=16, help="scenes in a batch")
  parser.add_argument("--objects", type=int, default=7,
                      help="objects per scene (the rest of the pool parked)")
  parser.add_argument("--settle-steps", type=int, default=250,
                      help="physics steps to settle the dropped objects")
  parser.add_argument("--steps", type=int, default=100,
                      help="physics steps per timed physics call")
  parser.add_argument("--repeats", type=int, default=2,
                      help="timed calls per figure (the best is reported)")
  parser.add_argument("--skip-primitives", action="store_true")
  parser.add_argument("--seed", type=int, default=0)
  parser.add_argument("--pool", default=None,
                      help="comma-separated object pool (default: one slot per shape of the block set)")
  parser.add_argument("--max-contacts", type=int, default=None,
                      help="keep the N deepest contacts per step (SceneConfig.max_contacts; default: all; the paper "
                           "configs keep 128)")


def _best_time(fn, *args, repeats: int) -> float:
  jax.block_until_ready(fn(*args))  # compile + warm up
  best = float("inf")
  for _ in range(repeats):
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    best = min(best, time.perf_counter() - t0)
  return best


def scene_config(args) -> scene.SceneConfig:
  """The scene of ``--pool``, after checking ``--batch`` and ``--objects`` (this suite's and the physics suite's)."""
  if args.batch < 1:
    raise ValueError(f"--batch must be >= 1, got {args.batch}")
  pool = {} if args.pool is None else {"object_pool": tuple(args.pool.split(","))}
  cfg = scene.SceneConfig(**pool, max_contacts=getattr(args, "max_contacts", None))  # SceneConfig checks the cap
  if not 0 <= args.objects <= len(cfg.object_pool):
    raise ValueError(f"--objects must be in [0, {len(cfg.object_pool)}] (the "
                     f"pool size), got {args.objects}")
  return cfg


def dropped_scenes(cfg, model, layout, num_objects: int, keys: jax.Array) -> mjx.Data:
  """One scene per key: ``num_objects`` objects dropped above the table (`scene.sample_drop_poses`), not settled."""
  def drop(key):
    pos, quat, active = scene.sample_drop_poses(key, cfg, num_objects)
    return scene.set_object_poses(layout, scene.initial_data(model, layout), pos, quat, active)
  return jax.jit(jax.vmap(drop))(keys)


def run(args) -> dict:
  cfg = scene_config(args)
  model, layout = scene.build_model(cfg)
  mjx_model = mjx.put_model(model)
  b = args.batch
  rng = jax.random.PRNGKey(args.seed)
  k_drop, k_act = jax.random.split(rng)

  # One compiled physics call (``args.steps`` steps) serves both the settling
  # and the timing: every distinct scan length would compile MJX again.
  steps = jax.jit(jax.vmap(lambda d: scene.settle(mjx_model, d, args.steps, layout)))

  t0 = time.perf_counter()
  data = dropped_scenes(cfg, model, layout, args.objects, jax.random.split(k_drop, b))
  for _ in range(max(1, -(-args.settle_steps // args.steps))):
    data = steps(data)
  data = jax.block_until_ready(data)
  result = {"batch": b, "objects": args.objects,
            "pool": list(cfg.object_pool), "max_contacts": cfg.max_contacts,
            "settle_seconds_incl_compile": time.perf_counter() - t0}
  print(f"settled {b} scenes in {result['settle_seconds_incl_compile']:.1f} s "
        "(incl. compile)", flush=True)

  t = _best_time(steps, data, repeats=args.repeats)
  result["physics_steps_per_s"] = b * args.steps / t
  result["physics_ms_per_batched_step"] = 1e3 * t / args.steps
  print(f"physics: {result['physics_steps_per_s']:,.0f} steps/s "
        f"(batch {b}, {args.objects} objects)", flush=True)

  if not args.skip_primitives:
    pcfg = primitives.PrimitiveConfig()
    execute = jax.jit(jax.vmap(primitives.make_execute(layout, pcfg),
                               in_axes=(None, 0, 0, 0, 0)))
    k_p, k_xy, k_rot = jax.random.split(k_act, 3)
    prim = jax.random.bernoulli(k_p, 0.5, (b,)).astype(jnp.int32)
    half = cfg.workspace_size / 2 - 0.05
    xy = jax.random.uniform(k_xy, (b, 2), minval=-half, maxval=half)
    position = jnp.concatenate([xy, jnp.full((b, 1), 0.03)], axis=1)
    angle = jax.random.randint(k_rot, (b,), 0, 16) * (2 * np.pi / 16)
    t = _best_time(lambda d: execute(mjx_model, d, prim, position, angle),
                   data, repeats=args.repeats)
    result["primitives_per_s"] = b / t
    result["physics_steps_per_primitive"] = pcfg.num_steps
    result["primitive_physics_steps_per_s"] = b * pcfg.num_steps / t
    print(f"primitives: {result['primitives_per_s']:,.1f} /s "
          f"({pcfg.num_steps} physics steps each)", flush=True)

  result.update(_heightmaps(cfg, layout, data, args))
  return result


def _heightmaps(cfg, layout, data, args) -> dict:
  try:
    heightmap = importlib.import_module("mjx_grasp.push_grasp.heightmap")
    make_renderer = heightmap.make_renderer
  except (ImportError, AttributeError) as e:
    note = f"heightmaps skipped: mjx_grasp.push_grasp.heightmap.make_renderer missing ({e})"
    print(note)
    return {"heightmaps_note": note}
  hcfg = heightmap.HeightmapConfig()
  render = make_renderer(tuple(cfg.object_pool), hcfg)
  pos, quat = jax.vmap(lambda d: scene.object_poses(layout, d))(data)
  active = jax.vmap(lambda d: scene.object_active(layout, d))(data)
  b, n = active.shape
  rgb = jnp.broadcast_to(jnp.linspace(0.2, 0.9, 3 * n).reshape(n, 3), (b, n, 3))
  target = jnp.argmax(active, axis=1).astype(jnp.int32)
  fn = jax.jit(jax.vmap(render))
  t = _best_time(fn, pos, quat, rgb, active, target, repeats=args.repeats)
  out = {"heightmaps_per_s": b / t,
         "heightmap_resolution": getattr(hcfg, "resolution", None)}
  print(f"heightmaps: {out['heightmaps_per_s']:,.0f} /s", flush=True)
  return out
