"""How many contacts touch at once in the push-grasp world: the figure a `SceneConfig.max_contacts` cap must exceed.

Drops ``--batch`` scenes of ``--objects`` objects (as the env's reset does), or lays out scenes of the scenario files
in ``--scenarios DIR`` (turned and moved at random, as the env's scenario resets), settles them, then runs ``--primitives``
rounds of pushes and grasps aimed at random objects (a random active slot's centre plus up to 1 cm, a random angle,
push or grasp with even odds), and counts the touching contacts (distance < 0) after every physics step. Prints the
distribution and writes it as JSON. Run: python docs/results/contact_cap_2026-12-22/touching_probe.py --json OUT.
"""

from __future__ import annotations

import argparse
import json
import time

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from experiments.benchmarks.env import dropped_scenes
from mjx_grasp.push_grasp import objects, primitives, scenarios, scene


def main() -> None:
  p = argparse.ArgumentParser()
  p.add_argument("--pool", default="cube,plank,pillar,cylinder,cube,plank,pillar")
  p.add_argument("--objects", type=int, default=7)
  p.add_argument("--batch", type=int, default=16)
  p.add_argument("--settle-steps", type=int, default=200)
  p.add_argument("--primitives", type=int, default=4)
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--scenarios", default=None, help="a folder of scenario files to lay out instead of drops")
  p.add_argument("--json", default=None)
  args = p.parse_args()
  cfg = scene.SceneConfig(object_pool=tuple(args.pool.split(",")))
  model, layout = scene.build_model(cfg)
  m = mjx.put_model(model)
  pcfg = primitives.PrimitiveConfig()
  half_height = jnp.asarray([objects.shape_extents(s)[2] / 2 for s in cfg.object_pool])
  t0 = time.time()

  def settle(d):
    def body(d, _):
      d = scene.limit_velocities(layout, mjx.step(m, d))
      return d, scene.touching_contacts(d)
    return jax.lax.scan(body, d, None, length=args.settle_steps)

  def act(d, key):
    k_slot, k_xy, k_angle, k_kind = jax.random.split(key, 4)
    active = scene.object_active(layout, d)
    slot = jax.random.categorical(k_slot, jnp.where(active, 0.0, -jnp.inf))
    pos, _ = scene.object_poses(layout, d)
    xy = pos[slot, :2] + jax.random.uniform(k_xy, (2,), minval=-0.01, maxval=0.01)
    point = jnp.concatenate([xy, pos[slot, 2:3] + half_height[slot]])
    kind = jax.random.bernoulli(k_kind).astype(jnp.int32)
    angle = jax.random.uniform(k_angle, (), maxval=2 * jnp.pi)
    d, outcome, trace = primitives.execute_recorded(m, layout, pcfg, d, kind, point, angle, None,
                                                    record=lambda d, _: scene.touching_contacts(d))
    return d, (trace, outcome.physics_ok)

  keys = jax.random.split(jax.random.PRNGKey(args.seed), args.batch)
  if args.scenarios is None:
    d = dropped_scenes(cfg, model, layout, args.objects, keys)
  else:
    bank = scenarios.scenario_bank(scenarios.load_scenarios(args.scenarios), cfg.object_pool, cfg.workspace_size)

    def lay_out(key):
      pos, quat, active, _ = scene.sample_scenario_poses(key, bank, cfg.workspace_size)
      return scene.set_object_poses(layout, scene.initial_data(model, layout), pos, quat, active)

    d = jax.jit(jax.vmap(lay_out))(keys)
  d, settle_touching = jax.jit(jax.vmap(settle))(d)
  settle_touching = np.asarray(settle_touching)  # (B, steps)
  act_b = jax.jit(jax.vmap(act))
  prim, ok = [], []
  for r in range(args.primitives):
    d, (trace, physics_ok) = act_b(d, jax.random.split(jax.random.PRNGKey(1000 + r), args.batch))
    prim.append(np.asarray(trace))
    ok.append(np.asarray(physics_ok))
    print(f"round {r + 1}/{args.primitives}: max touching {int(prim[-1].max())}", flush=True)
  prim = np.concatenate(prim, axis=1)  # (B, rounds x steps)
  candidates = int(d._impl.contact.dist.shape[-1])

  def summary(x):
    return {"max": int(x.max()), "p99": float(np.percentile(x, 99)), "p90": float(np.percentile(x, 90)),
            "mean": float(x.mean()), "max_per_scene": [int(v) for v in x.max(axis=1)]}

  out = {"pool": list(cfg.object_pool), "objects": args.objects, "scenarios": args.scenarios, "batch": args.batch, "candidate_contacts": candidates,
         "settle": summary(settle_touching[:, 20:]),  # after the first 40 ms of falling
         "settle_including_drop": summary(settle_touching), "primitives": summary(prim),
         "primitive_physics_ok": float(np.mean(ok)), "wall_s": time.time() - t0, "device": str(jax.devices()[0])}
  print(json.dumps({k: v for k, v in out.items()}, indent=1))
  if args.json:
    with open(args.json, "w") as f:
      json.dump(out, f, indent=1)


if __name__ == "__main__":
  main()
