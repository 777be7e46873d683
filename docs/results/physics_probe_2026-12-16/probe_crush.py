"""Crush stress: a grasp aimed at the table beside an object, so one open pad descends onto the object's top and
the arm presses it into the table (mode B of the blow-ups). 16 jittered copies each for cube, plank, cylinder.
Reports physics_ok, max object |omega| and lowest object-origin height reached (penetration) over the primitive.

Usage: PYTHONPATH=. python docs/results/physics_probe_2026-12-16/probe_crush.py [--set ...]
"""
import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from experiments import configs
from mjx_grasp.push_grasp import env as env_lib
from mjx_grasp.push_grasp import primitives, scene
import probe_debug


def main():
  ap = argparse.ArgumentParser()
  ap.add_argument("--set", nargs="*", default=[])
  a = ap.parse_args()
  cfg = configs.get_config("cpu", [f"train.{s}" for s in a.set])
  env = env_lib.PushGraspEnv(cfg.train.env)
  lay, pc = env.layout, cfg.train.env.primitives
  n = lay.num_slots
  pool = cfg.train.env.scene.object_pool
  groups = [("cube", 0, 0.025), ("plank", pool.index("plank"), 0.05), ("cylinder", pool.index("cylinder"), 0.0225)]
  per = 16
  rng = np.random.default_rng(1)
  rows = []
  for name, s, half_x in groups:
    for _ in range(per):
      yaw = rng.normal(0, 0.15)
      p = np.array(lay.park_pos, np.float32); q = np.array(lay.park_quat, np.float32)
      act = np.zeros(n, bool)
      p[s] = [0.0, 0.0, lay.slot_rest_z[s] + 0.002]; q[s] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]; act[s] = True
      # left pad inner face at c - 0.05, pad centre at c - 0.055: put it over the object's +x end.
      c = half_x + 0.055 - 0.008 + rng.uniform(-0.004, 0.004)
      rows.append((p, q, act, [c, rng.uniform(-0.01, 0.01), 0.0], rng.normal(0, 0.1)))
  sp, sq, ac, pos, ang = (jnp.asarray(np.array([r[i] for r in rows], np.float32)) for i in range(5))
  ac = ac.astype(bool)

  def one(sp, sq, ac, pos, ang):
    d = scene.set_object_poses(lay, env._data0, sp, sq, ac)
    d = scene.settle(env.mjx_model, d, 100, lay)
    tr = probe_debug.execute_debug(env.mjx_model, lay, pc, d, primitives.GRASP, pos, ang)
    qv = tr["qvel"][:, jnp.asarray(lay.slot_dof_index())]
    w = jnp.linalg.norm(qv[..., 3:], axis=-1).max(-1)  # (T,)
    z = tr["qpos"][:, jnp.asarray(lay.slot_pos_index())][..., 2]
    zmin = jnp.where(ac, jnp.nanmin(z, 0) - jnp.asarray(lay.slot_rest_z), 0.0).min()
    ok = jnp.isfinite(tr["qvel"][-1]).all() & jnp.isfinite(tr["qpos"][-1]).all()
    return ok, jnp.nanmax(w), zmin

  run = jax.jit(jax.vmap(one))
  t0 = time.time()
  ok, w, zmin = jax.device_get(run(sp, sq, ac, pos, ang))
  print(f"compile+run {time.time() - t0:.1f}s")
  for k, (name, _, _) in enumerate(groups):
    sl = slice(k * per, (k + 1) * per)
    print(f"CRUSH {name:9s} physics_ok {int(ok[sl].sum())}/{per}  max|w| median {np.median(w[sl]):.3g} max {np.max(w[sl]):.3g}"
          f"  sink below rest (mm) median {1000 * np.median(zmin[sl]):.1f} worst {1000 * np.min(zmin[sl]):.1f}")
  print("SETS", a.set)


if __name__ == "__main__":
  main()
