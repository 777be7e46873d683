"""After env.reset: how fast do the settled objects still move? (7-slot pool, 7 objects, 8 scenes)"""
import time, jax, jax.numpy as jnp, numpy as np
import mjx_grasp
from mjx_grasp.push_grasp import env as env_lib
from experiments import configs
cfg = configs._paper_env()
import dataclasses
cfg = configs._set_path(cfg, ("scene","object_pool"), ("cube","plank","pillar","cylinder","cube","plank","pillar"), "x")
cfg = configs._set_path(cfg, ("num_objects",), 7, "x")
cfg = configs._set_path(cfg, ("heightmap","resolution"), 32, "x")
world = env_lib.PushGraspEnv(cfg)
print("settle_steps", cfg.settle_steps, flush=True)
t=time.time()
st = jax.jit(jax.vmap(world.reset))(jax.random.split(jax.random.PRNGKey(0), 8))
jax.block_until_ready(st); print("reset", time.time()-t, flush=True)
idx = world.layout.slot_dof_index()
qv = np.asarray(st.data.qvel)[:, np.asarray(idx)]  # (B, N, 6)
lin = np.linalg.norm(qv[..., :3], axis=-1); ang = np.linalg.norm(qv[..., 3:], axis=-1)
act = np.asarray(st.active)
lin = np.where(act, lin, 0); ang=np.where(act, ang, 0)
print("max linear speed per scene (m/s):", np.round(lin.max(1), 3))
print("max angular speed per scene (rad/s):", np.round(ang.max(1), 2))
print("active per scene:", act.sum(1))
from mjx_grasp.push_grasp import scene as scene_lib
lay = world.layout
pos = np.asarray(st.data.qpos)[:, np.asarray(lay.slot_qpos_adr)[:, None] + np.arange(3)]
shapes = list(cfg.scene.object_pool)
for b in range(8):
  i = int(lin[b].argmax())
  print(f"scene {b}: fastest slot {i} ({shapes[i]}) v={lin[b,i]:.3f} m/s w={ang[b,i]:.1f} rad/s z={pos[b,i,2]:.3f}")
more = jax.jit(jax.vmap(lambda d: scene_lib.settle(world.mjx_model, d, 100, lay)))
d = st.data
for k in range(1, 6):
  d = more(d)
  qv = np.asarray(d.qvel)[:, np.asarray(idx)]
  l = np.where(act, np.linalg.norm(qv[..., :3], axis=-1), 0)
  print(f"+{100*k} steps: max linear speed per scene", np.round(l.max(1), 3), flush=True)
