# One-off check (2026-12-22, 2-core CPU, before ed05bc6 was committed): MJX's dense cone Hessian against the
# blocked one on 16 settling scenes (200 steps after the drop) of the 7-slot pool: solver and 20-step rollout
# times, the solver's outputs, and how far 20 steps carry the rounding, against a 1e-6 relative change of qvel.
# Output in rounding_check.txt. Run from the repository root: .venv/bin/python docs/results/cone_hessian_2026-12-22/rounding_check.py
import time, jax, jax.numpy as jnp, numpy as np
from mujoco import mjx
from mujoco.mjx._src import solver
from mjx_grasp import mjx_solver
from mjx_grasp.push_grasp import scene
cfg = scene.SceneConfig(object_pool=tuple("cube,plank,pillar,cylinder,cube,plank,pillar".split(",")))
model, layout = scene.build_model(cfg)
m = mjx.put_model(model)
B=16
def drop(key):
  pos, quat, active = scene.sample_drop_poses(key, cfg, 7)
  return scene.set_object_poses(layout, scene.initial_data(model, layout), pos, quat, active)
d = jax.jit(jax.vmap(lambda d: mjx.forward(m, scene.settle(m, d, 200, layout))))(jax.jit(jax.vmap(drop))(jax.random.split(jax.random.PRNGKey(0), B)))
res = {}
for mode in (False, True):
  mjx_solver.install(mode)
  f = jax.jit(jax.vmap(lambda d: solver.solve(m, d)))
  out = jax.block_until_ready(f(d))
  ts=[]
  for _ in range(5):
    t0=time.perf_counter(); jax.block_until_ready(f(d)); ts.append(time.perf_counter()-t0)
  g = jax.jit(jax.vmap(lambda d: jax.lax.scan(lambda c,_: (mjx.step(m,c),None), d, None, length=20)[0]))
  r = jax.block_until_ready(g(d)); t0=time.perf_counter(); r=jax.block_until_ready(g(d)); tr=(time.perf_counter()-t0)/20
  res[mode]=(out, r)
  print("blocked" if mode else "dense", "solver ms", 1e3*min(ts), "rollout ms/step", 1e3*tr, "installed", mjx_solver.installed())
(a, ra), (b, rb) = res[False], res[True]
for k in ("qacc", "qfrc_constraint"):
  x, y = np.asarray(getattr(a,k)), np.asarray(getattr(b,k))
  print(k, "max abs diff", np.abs(x-y).max(), "scale", np.abs(x).max())
x,y=np.asarray(ra.qpos), np.asarray(rb.qpos); print("qpos after 20 steps max diff", np.abs(x-y).max())
mjx_solver.install(False)
g = jax.jit(jax.vmap(lambda d: jax.lax.scan(lambda c,_: (mjx.step(m,c),None), d, None, length=20)[0]))
d2 = d.replace(qvel=d.qvel * (1 + 1e-6))
rc = jax.block_until_ready(g(d2))
x,z=np.asarray(ra.qpos), np.asarray(rc.qpos); print("dense vs dense with qvel*(1+1e-6): qpos max diff", np.abs(x-z).max())
diff = np.abs(np.asarray(ra.qpos)-np.asarray(rb.qpos)); i = np.unravel_index(diff.argmax(), diff.shape); print("argmax", i, "per-scene max", diff.max(axis=1).round(4))
diffc = np.abs(x-z); print("control per-scene max", diffc.max(axis=1).round(4))
