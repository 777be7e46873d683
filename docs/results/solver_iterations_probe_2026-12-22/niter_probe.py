"""Newton solver iterations per physics step of the push-grasp scenes (CPU probe).

MJX's JAX solver (``mujoco.mjx._src.solver.solve``) counts its iterations in its while_loop's context but does not
write the count to ``data._impl.solver_niter`` (it stays 0). This probe wraps ``solve`` to copy the final context's
``solver_niter`` into the returned Data (nothing else changes: the same while_loop, the same result), then records it
after every physics step:

  clutter   16 scenes of the physics bench's 7-object pool (`experiments.benchmarks.env.dropped_scenes`): the drop and
            settling (``--settle`` steps), a push (`primitives.execute_recorded`, PUSH: starts 6 cm from slot 0's
            object, moves through it), then a grasp of slot 1's object at its centre, jaw across its narrow side
  oracle    the grasp oracle's trials (seed 0, 20 per shape, the oracle's own seeding and poses): its 60 settling
            steps, then the grasp primitive (300 steps), as `experiments.oracle.make_trial` runs them

Reported per phase: the per-scene distribution (mean, histogram, fraction at the cap ``SceneConfig.iterations``) and,
per step, the batch maximum (under vmap the while_loop runs until every scene of the batch is done, so the batch
maximum is what a batched step pays).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx
from mujoco.mjx._src import solver as mjx_solver_src

from experiments import oracle
from experiments.benchmarks.env import dropped_scenes
from experiments.common import device_info, write_json_atomic
from mjx_grasp.push_grasp import objects, primitives, scene

POOL = ("cube", "plank", "pillar", "cylinder", "cube", "plank", "pillar")

_original_solve = mjx_solver_src.solve


def _counting_solve(m, d):
  """MJX's solve, unchanged, plus its while_loop's final ``solver_niter`` written into ``d._impl.solver_niter``."""
  captured = []
  real_jax = mjx_solver_src.jax

  class _Lax:
    def __getattr__(self, name):
      return getattr(real_jax.lax, name)

    @staticmethod
    def while_loop(cond, body, init):
      out = real_jax.lax.while_loop(cond, body, init)
      if isinstance(out, mjx_solver_src.Context):
        captured.append(out.solver_niter)
      return out

  class _Jax:
    lax = _Lax()

    def __getattr__(self, name):
      return getattr(real_jax, name)

  mjx_solver_src.jax = _Jax()
  try:
    d = _original_solve(m, d)
  finally:
    mjx_solver_src.jax = real_jax
  niter = captured[-1] if captured else jnp.int32(1)  # iterations == 1: one body call, no while_loop
  dtype = d._impl.solver_niter.dtype
  return d.tree_replace({"_impl.solver_niter": jax.lax.convert_element_type(niter, dtype)})


def install_counter():
  mjx_solver_src.solve = _counting_solve


def _niter(d):
  return d._impl.solver_niter


def settle_recorded(m, d, steps, layout):
  """`scene.settle`, one step at a time in a scan, recording solver_niter after each step."""
  def body(c, _):
    c = scene.settle(m, c, 1, layout)
    return c, _niter(c)
  return jax.lax.scan(body, d, None, length=steps)


def summarize(niter: np.ndarray, cap: int) -> dict:
  """niter: (scenes, steps) per-scene iteration counts of one phase."""
  niter = np.asarray(niter)
  batch_max = niter.max(axis=0)
  hist = {int(k): int(v) for k, v in zip(*np.unique(niter, return_counts=True))}
  return {"scene_steps": int(niter.size), "steps": int(niter.shape[1]), "scenes": int(niter.shape[0]),
          "mean": float(niter.mean()), "min": int(niter.min()), "max": int(niter.max()),
          "frac_at_cap": float((niter >= cap).mean()), "histogram": hist,
          "batch_max_mean": float(batch_max.mean()), "batch_max_frac_at_cap": float((batch_max >= cap).mean()),
          # mean over steps of the per-step mean, in windows of 10 steps: when in the phase the iterations go
          "mean_per_10_steps": [round(float(x), 3) for x in niter.reshape(niter.shape[0], -1, 10).mean(axis=(0, 2))]
          if niter.shape[1] % 10 == 0 else None}


def clutter(cfg, pcfg, batch, settle_steps, seed):
  model, layout = scene.build_model(cfg)
  m = mjx.put_model(model)
  keys = jax.random.split(jax.random.PRNGKey(seed), batch)
  data = dropped_scenes(cfg, model, layout, len(cfg.object_pool), keys)
  k_push = jax.random.split(jax.random.PRNGKey(seed + 1), batch)
  ext = {s: objects.shape_extents(s) for s in cfg.object_pool}
  grasp_slot, push_slot = 1, 0
  offset = oracle.narrow_side_offset(cfg.object_pool[grasp_slot])

  dof = np.asarray(layout.slot_dof_adr)[:, None] + np.arange(3)  # each slot's linear velocity

  def max_speed(d):  # fastest object (m/s): whether the scene is at rest
    return jnp.max(jnp.linalg.norm(d.qvel[dof], axis=-1))

  def run(d, key):
    d, n_settle = settle_recorded(m, d, settle_steps, layout)
    speed_settled = max_speed(d)
    p, _ = scene.object_poses(layout, d)
    angle = jax.random.uniform(key, (), minval=0.0, maxval=2 * jnp.pi)
    direction = jnp.stack([jnp.cos(angle), jnp.sin(angle)])
    start = jnp.concatenate([p[push_slot, :2] - 0.06 * direction, jnp.zeros(1)])  # table level
    d, push, n_push = primitives.execute_recorded(m, layout, pcfg, d, primitives.PUSH, start, angle, None,
                                                  record=lambda c, _: _niter(c))
    speed_pushed = max_speed(d)
    p, q = scene.object_poses(layout, d)
    centre = p[grasp_slot]
    top = centre[2] + ext[cfg.object_pool[grasp_slot]][2] / 2
    g_angle = oracle._yaw_of(q[grasp_slot]) + offset
    d, grasp, n_grasp = primitives.execute_recorded(m, layout, pcfg, d, primitives.GRASP,
                                                    jnp.stack([centre[0], centre[1], top]), g_angle, None,
                                                    record=lambda c, _: _niter(c))
    return {"settle": n_settle, "push": n_push, "grasp": n_grasp,
            "push_max_displacement": push.max_displacement,
            "speed_settled": speed_settled, "speed_pushed": speed_pushed, "grasp_success": grasp.grasp_success,
            "contacts_touching": scene.touching_contacts(d)}

  t0 = time.perf_counter()
  out = jax.device_get(jax.jit(jax.vmap(run))(data, k_push))
  return out, time.perf_counter() - t0


def oracle_shape(shape, index, cfg, pcfg, trials, seed, settle_steps=60):
  """The oracle's trial of ``shape`` (its poses, its seeding), recording solver_niter."""
  shape_cfg = dataclasses.replace(cfg, object_pool=(shape,))
  model, layout = scene.build_model(shape_cfg)
  m = mjx.put_model(model)
  extents = objects.shape_extents(shape)
  offset = oracle.narrow_side_offset(shape)

  def trial(rng):  # experiments.oracle.make_trial's trial, with settle and execute recorded
    k_xy, k_yaw = jax.random.split(rng)
    xy = jax.random.uniform(k_xy, (2,), minval=-0.05, maxval=0.05)
    yaw = jax.random.uniform(k_yaw, (), minval=-np.pi / 4, maxval=np.pi / 4)
    pos = jnp.concatenate([xy, jnp.array([extents[2] / 2 + 0.003])])
    d = scene.initial_data(model, layout)
    d = scene.set_object_poses(layout, d, pos[None], scene.yaw_quat(yaw)[None], jnp.array([True]))
    d, n_settle = settle_recorded(m, d, settle_steps, layout)
    p, q = scene.object_poses(layout, d)
    top = p[0, 2] + extents[2] / 2
    angle = oracle._yaw_of(q[0]) + offset
    _, out, n_grasp = primitives.execute_recorded(m, layout, pcfg, d, primitives.GRASP,
                                                  jnp.stack([p[0, 0], p[0, 1], top]), angle, None,
                                                  record=lambda c, _: _niter(c))
    return {"settle": n_settle, "grasp": n_grasp, "grasp_success": out.grasp_success}

  rngs = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(seed), index), trials)
  t0 = time.perf_counter()
  out = jax.device_get(jax.jit(jax.vmap(trial))(rngs))
  return out, time.perf_counter() - t0


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("--batch", type=int, default=16)
  parser.add_argument("--settle", type=int, default=200, help="clutter settling steps (the physics bench's 200)")
  parser.add_argument("--shapes", nargs="*", default=["arch", "half_cylinder", "cube"],
                      help="oracle shapes to record (each costs a compile)")
  parser.add_argument("--trials", type=int, default=20)
  parser.add_argument("--seed", type=int, default=0)
  parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                      help="scene.FIELD=VALUE / primitives.FIELD=VALUE, as the oracle's --set")
  parser.add_argument("--json", default=None)
  args = parser.parse_args(argv)
  cfg, pcfg = oracle.world_configs(args.overrides)
  install_counter()
  cap = cfg.iterations
  result = {"settle_steps": args.settle, "iterations": cfg.iterations, "ls_iterations": cfg.ls_iterations, "tolerance_model": None,
            "overrides": args.overrides, "device": device_info(), "clutter": {}, "oracle": {}}
  result["tolerance_model"] = float(scene.build_model(cfg)[0].opt.tolerance)
  print(f"[niter] cap iterations={cap}, ls_iterations={cfg.ls_iterations}, tolerance={result['tolerance_model']:g}",
        flush=True)

  def report(where, name, niter):
    s = summarize(niter, cap)
    where[name] = s
    print(f"  {name:<8} mean {s['mean']:.3f} min {s['min']} max {s['max']} at cap {s['frac_at_cap']:.3f} "
          f"hist {s['histogram']} | batch max: mean {s['batch_max_mean']:.3f}, at cap "
          f"{s['batch_max_frac_at_cap']:.3f}", flush=True)

  ccfg = dataclasses.replace(cfg, object_pool=POOL)
  out, secs = clutter(ccfg, pcfg, args.batch, args.settle, args.seed)
  print(f"[niter] clutter: {args.batch} scenes, {len(POOL)} objects ({secs:.0f} s incl. compile); "
        f"push max displacement mean {1e3 * np.mean(out['push_max_displacement']):.1f} mm, "
        f"grasp success {np.mean(out['grasp_success']):.3f}", flush=True)
  for phase in ("settle", "push", "grasp"):
    report(result["clutter"], phase, np.asarray(out[phase]).reshape(args.batch, -1))
  result["clutter"]["settle_first_20_steps"] = summarize(np.asarray(out["settle"])[:, :20], cap)
  result["clutter"]["settle_last_100_steps"] = summarize(np.asarray(out["settle"])[:, -100:], cap)
  result["clutter"]["push_max_displacement_mm"] = [round(1e3 * float(x), 2) for x in out["push_max_displacement"]]
  result["clutter"]["max_object_speed_after_settle_m_s"] = [round(float(x), 4) for x in out["speed_settled"]]
  result["clutter"]["max_object_speed_after_push_m_s"] = [round(float(x), 4) for x in out["speed_pushed"]]
  print(f"  fastest object after settling: median {np.median(out['speed_settled']):.4f} m/s, max "
        f"{np.max(out['speed_settled']):.4f} m/s; after the push: median {np.median(out['speed_pushed']):.4f}, "
        f"max {np.max(out['speed_pushed']):.4f} m/s", flush=True)
  result["clutter"]["grasp_success"] = [bool(x) for x in out["grasp_success"]]

  for shape in args.shapes:
    index = list(objects.SHAPES).index(shape)  # the oracle folds in the shape's index in its default shape list
    out, secs = oracle_shape(shape, index, cfg, pcfg, args.trials, args.seed)
    print(f"[niter] oracle {shape}: {args.trials} trials ({secs:.0f} s incl. compile), grasp success "
          f"{np.mean(out['grasp_success']):.3f}", flush=True)
    result["oracle"][shape] = {"grasp_success": float(np.mean(out["grasp_success"]))}
    for phase in ("settle", "grasp"):
      report(result["oracle"][shape], phase, np.asarray(out[phase]).reshape(args.trials, -1))
  print(json.dumps(result, indent=1))
  if args.json:
    write_json_atomic(args.json, result)
  return 0


if __name__ == "__main__":
  sys.exit(main())
