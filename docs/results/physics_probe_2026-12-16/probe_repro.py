"""Reproducer: physics blow-ups of the `cpu` config's env under random actions.

Usage: PYTHONPATH=. python docs/results/physics_probe_2026-12-16/probe_repro.py [--batch 16] [--rounds 4] [--actions 5]
          [--seed 0] [--tag base] [--set train.env.scene.timestep=0.001 ...]

Each round: vmap-reset B scenes (3 or 4 objects, as the cpu config's phases), then `--actions` random actions
(dqn.random_actions' distribution: uniform primitive, rotation, pixel) stepped with vmap(env.step). Scenes that end
(done) keep being stepped (their state is kept by the env when physics fails). Same seed => same resets/actions
(as long as the scene outcome is identical; the actions themselves depend only on the seed).
Failures (info.physics_ok False) are saved with the pre-step state for replay by probe_debug.py.
"""
import argparse
import pickle
import time

import jax
import jax.numpy as jnp
import numpy as np

from experiments import configs
from mjx_grasp.push_grasp import env as env_lib


def main():
  ap = argparse.ArgumentParser()
  ap.add_argument("--batch", type=int, default=16)
  ap.add_argument("--rounds", type=int, default=4)
  ap.add_argument("--actions", type=int, default=5)
  ap.add_argument("--seed", type=int, default=0)
  ap.add_argument("--tag", default="base")
  ap.add_argument("--set", nargs="*", default=[])
  ap.add_argument("--save", type=int, default=1)
  a = ap.parse_args()
  cfg = configs.get_config("cpu", [f"train.{s}" if not s.startswith("train.") else s for s in a.set])
  ecfg = cfg.train.env
  print("scene:", ecfg.scene.timestep, ecfg.scene.iterations, ecfg.scene.ls_iterations, ecfg.scene.solimp,
        "robot:", ecfg.scene.robot.finger_kv, ecfg.scene.robot.finger_armature, flush=True)
  env = env_lib.PushGraspEnv(ecfg)
  B, H, R = a.batch, env.heightmap_size, env.num_rotations
  pool = ecfg.scene.object_pool

  reset = jax.jit(jax.vmap(env.reset))
  step = jax.jit(jax.vmap(env.step))

  def actions(rng):
    k_p, k_r, k_y, k_x = jax.random.split(rng, 4)
    return env_lib.Action(
        primitive=jax.random.randint(k_p, (B,), 0, 2, dtype=jnp.int32),
        rotation=jax.random.randint(k_r, (B,), 0, R, dtype=jnp.int32),
        row=jax.random.randint(k_y, (B,), 0, H, dtype=jnp.int32),
        col=jax.random.randint(k_x, (B,), 0, H, dtype=jnp.int32))

  rng = jax.random.PRNGKey(a.seed)
  fails, n_prims, n_grasp, n_gsucc, n_reset_fail = [], 0, 0, 0, 0
  per_kind = {0: [0, 0], 1: [0, 0]}
  t_step, n_step_calls = 0.0, 0
  t0 = time.time()
  for r in range(a.rounds):
    rr = jax.random.fold_in(rng, r)
    k_reset, k_n, k_act = jax.random.split(rr, 3)
    nobj = jax.random.randint(k_n, (B,), 3, 5)
    tc = time.time()
    state = reset(jax.random.split(k_reset, B), nobj)
    jax.block_until_ready(state.done)
    if r == 0:
      print(f"reset compile+run {time.time() - tc:.1f}s", flush=True)
    rok = np.asarray(state.info["physics_ok"])
    n_reset_fail += int((~rok).sum())
    for j in range(a.actions):
      act = actions(jax.random.fold_in(k_act, j))
      prev = state
      tc = time.time()
      state = step(state, act)
      jax.block_until_ready(state.done)
      dt = time.time() - tc
      if r == 0 and j == 0:
        print(f"step compile+run {dt:.1f}s", flush=True)
      else:
        t_step += dt
        n_step_calls += 1
      ok = np.asarray(state.info["physics_ok"])
      prim = np.asarray(act.primitive)
      gs = np.asarray(state.info["grasp_success"])
      n_prims += B
      n_grasp += int((prim == 1).sum())
      n_gsucc += int(gs.sum())
      for k in (0, 1):
        per_kind[k][0] += int((prim == k).sum())
        per_kind[k][1] += int(((prim == k) & ~ok).sum())
      for i in np.nonzero(~ok)[0]:
        active = np.asarray(prev.active[i])
        objs = [pool[s] for s in range(len(pool)) if active[s]]
        rec = dict(round=r, action=j, scene=int(i), prim=int(prim[i]),
                   rot=int(act.rotation[i]), row=int(act.row[i]), col=int(act.col[i]), objects=objs)
        print("FAIL", rec, flush=True)
        if a.save:
          rec["state"] = jax.tree.map(lambda x: np.asarray(x[i]), prev)
          rec["act"] = jax.tree.map(lambda x: np.asarray(x[i]), act)
        fails.append(rec)
    print(f"round {r}: prims {n_prims} fails {len(fails)} reset_fails {n_reset_fail} "
          f"elapsed {time.time() - t0:.0f}s", flush=True)
  sps = n_step_calls * B * ecfg.primitives.num_steps / max(t_step, 1e-9)
  print(f"RESULT tag={a.tag} prims={n_prims} fails={len(fails)} (push {per_kind[0][1]}/{per_kind[0][0]}, "
        f"grasp {per_kind[1][1]}/{per_kind[1][0]}) reset_fails={n_reset_fail}/{a.rounds * B} "
        f"grasp_success={n_gsucc}/{n_grasp} step_call={t_step / max(n_step_calls, 1):.2f}s "
        f"physics_steps/s={sps:.0f}", flush=True)
  if a.save:
    with open(f"fails_{a.tag}.pkl", "wb") as f:
      pickle.dump(dict(fails=fails, set=a.set), f)


if __name__ == "__main__":
  main()
