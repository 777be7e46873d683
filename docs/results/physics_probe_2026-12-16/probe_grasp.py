"""Grasp check on the cpu config's world: 16 perturbed isolated grasps each of cube, plank, cylinder, plus 16
empty-table grasps at random workspace points (stress for the finger drive). One vmapped batch of 64.

Usage: PYTHONPATH=. python docs/results/physics_probe_2026-12-16/probe_grasp.py [--set env.scene.robot.finger_kv=300 ...]
"""
import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

from experiments import configs
from mjx_grasp.push_grasp import env as env_lib
from mjx_grasp.push_grasp import primitives, scene


def main():
  ap = argparse.ArgumentParser()
  ap.add_argument("--set", nargs="*", default=[])
  ap.add_argument("--seed", type=int, default=0)
  a = ap.parse_args()
  cfg = configs.get_config("cpu", [f"train.{s}" for s in a.set])
  env = env_lib.PushGraspEnv(cfg.train.env)
  lay = env.layout
  n = lay.num_slots
  pool = cfg.train.env.scene.object_pool
  groups = [("cube", 0), ("plank", pool.index("plank")), ("cylinder", pool.index("cylinder")), ("empty", -1)]
  per = 16
  rng = np.random.default_rng(a.seed)
  slot_pos, slot_quat, active, position, angle = [], [], [], [], []
  for name, s in groups:
    for _ in range(per):
      xy = rng.uniform(-0.06, 0.06, 2)
      yaw = rng.uniform(0, 2 * np.pi)
      p = np.array(lay.park_pos, np.float32)
      q = np.array(lay.park_quat, np.float32)
      act = np.zeros(n, bool)
      if s >= 0:
        p[s] = [xy[0], xy[1], lay.slot_rest_z[s] + 0.002]
        q[s] = [np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]
        act[s] = True
        position.append([xy[0] + rng.normal(0, 0.003), xy[1] + rng.normal(0, 0.003), 2 * lay.slot_rest_z[s]])
        angle.append(yaw + np.pi / 2 + rng.normal(0, 0.1))
      else:
        ex = rng.uniform(-0.2, 0.2, 2)
        position.append([ex[0], ex[1], 0.0])
        angle.append(yaw)
      slot_pos.append(p); slot_quat.append(q); active.append(act)
  slot_pos, slot_quat = jnp.asarray(np.stack(slot_pos)), jnp.asarray(np.stack(slot_quat))
  active = jnp.asarray(np.stack(active))
  position, angle = jnp.asarray(np.array(position, np.float32)), jnp.asarray(np.array(angle, np.float32))
  prim = jnp.full((len(groups) * per,), primitives.GRASP, jnp.int32)

  def one(sp, sq, ac, pid, pos, ang):
    d = scene.set_object_poses(lay, env._data0, sp, sq, ac)
    d = scene.settle(env.mjx_model, d, 100, lay)
    return env._execute(env.mjx_model, d, pid, pos, ang)

  run = jax.jit(jax.vmap(one))
  t0 = time.time()
  _, out = run(slot_pos, slot_quat, active, prim, position, angle)
  jax.block_until_ready(out.grasp_success)
  print(f"compile+run {time.time() - t0:.1f}s")
  succ, ok = np.asarray(out.grasp_success), np.asarray(out.physics_ok)
  gap = np.asarray(out.finger_gap)
  for k, (name, _) in enumerate(groups):
    sl = slice(k * per, (k + 1) * per)
    print(f"GRASP {name:9s} success {int(succ[sl].sum())}/{per} physics_ok {int(ok[sl].sum())}/{per} "
          f"gap mean {np.nanmean(gap[sl]):.4f}")
  print("SETS", a.set)


if __name__ == "__main__":
  main()
