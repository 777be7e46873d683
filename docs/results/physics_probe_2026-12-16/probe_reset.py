"""Finds the reset (drop + settle) blow-ups of probe_repro's seeds and traces the settle of one."""
import sys
import jax, jax.numpy as jnp, numpy as np
from mujoco import mjx
from experiments import configs
from mjx_grasp.push_grasp import env as env_lib, scene
B, rounds, seed = 16, int(sys.argv[1]) if len(sys.argv) > 1 else 4, 0
sets = sys.argv[2:]
cfg = configs.get_config("cpu", [f"train.{s}" for s in sets])
ecfg = cfg.train.env
env = env_lib.PushGraspEnv(ecfg)
lay, pool = env.layout, ecfg.scene.object_pool
def settle_trace(k, nobj):
  pos, quat, active = scene.sample_drop_poses(k, ecfg.scene, nobj)
  d = scene.set_object_poses(lay, env._data0, pos, quat, active)
  def body(d, _):
    d = scene.limit_object_velocities(lay, mjx.step(env.mjx_model, d))
    qv = d.qvel[jnp.asarray(lay.slot_dof_index())]
    return d, (jnp.linalg.norm(qv[:, 3:], axis=1), d.qpos[jnp.asarray(lay.slot_pos_index())][:, 2])
  d, tr = jax.lax.scan(body, d, None, length=ecfg.settle_steps)
  return active, pos, tr, jnp.isfinite(d.qpos).all() & jnp.isfinite(d.qvel).all()
run = jax.jit(jax.vmap(settle_trace))
rng = jax.random.PRNGKey(seed)
np.set_printoptions(precision=3, suppress=True, linewidth=200)
nbad = 0
for r in range(rounds):
  rr = jax.random.fold_in(rng, r)
  k_reset, k_n, k_act = jax.random.split(rr, 3)
  nobj = jax.random.randint(k_n, (B,), 3, 5)
  keys = jax.random.split(k_reset, B)
  k_drop = jax.vmap(lambda k: jax.random.split(k, 3)[0])(keys)
  active, pos, (w, z), ok = jax.device_get(run(k_drop, nobj))
  for i in np.nonzero(~ok)[0]:
    nbad += 1
    t = np.argmax(~np.isfinite(w[i]).all(1))
    print(f"round {r} scene {i}: objects {[pool[s] for s in range(len(pool)) if active[i, s]]} first nonfinite step {t}")
    print(" drop pos", pos[i][active[i]])
    for s in range(max(t - 8, 0), t + 1):
      print(f"  step {s} |w|={w[i, s]} z={z[i, s]}")
  hot = np.nonzero(np.nanmax(w[:, -1], 1) > 5)[0]
  print(" scenes with |w|>5 rad/s at end of settle:", [(int(i), float(np.nanmax(w[i, -1]))) for i in hot])
  print(f"round {r}: reset fails so far {nbad}/{(r + 1) * B}; max|w| at end per scene (median) {np.median(np.nanmax(w[:, -1], 1)):.3g}")
