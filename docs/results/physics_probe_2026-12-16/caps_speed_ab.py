"""A/B in one process: physics steps/s and primitives/s with the velocity caps on vs off (same model, same batch)."""
import dataclasses, time, jax, jax.numpy as jnp, numpy as np
from mujoco import mjx
from mjx_grasp.push_grasp import scene, primitives
B, STEPS, REPEATS = 16, 300, 3
cfg_on = scene.SceneConfig(object_pool=("cube", "cube", "plank", "cylinder"))
cfg_off = dataclasses.replace(cfg_on, max_object_speed=None, max_object_angular_speed=None, max_finger_speed=None)
model, lay_on = scene.build_model(cfg_on)
_, lay_off = scene.build_model(cfg_off)
m = mjx.put_model(model)
def drop(key):
  pos, quat, active = scene.sample_drop_poses(key, cfg_on, 4)
  return scene.set_object_poses(lay_on, scene.initial_data(model, lay_on), pos, quat, active)
data = jax.jit(jax.vmap(drop))(jax.random.split(jax.random.PRNGKey(0), B))
res = {}
for name, lay in (("on", lay_on), ("off", lay_off)):
  f = jax.jit(jax.vmap(lambda d: scene.settle(m, d, STEPS, lay)))
  d = f(data); jax.block_until_ready(d.qpos)
  best = min((lambda t0: (jax.block_until_ready(f(d).qpos), time.perf_counter() - t0)[1])(time.perf_counter()) for _ in range(REPEATS))
  ex = jax.jit(jax.vmap(lambda dd, p: primitives.make_execute(lay)(m, dd, primitives.GRASP, p, 0.0)[0]))
  pos = jnp.tile(jnp.array([[0.0, 0.0, 0.03]]), (B, 1))
  jax.block_until_ready(ex(d, pos).qpos)
  best_p = min((lambda t0: (jax.block_until_ready(ex(d, pos).qpos), time.perf_counter() - t0)[1])(time.perf_counter()) for _ in range(REPEATS))
  res[name] = (B * STEPS / best, B / best_p)
  print(f"caps {name}: {res[name][0]:,.0f} physics steps/s (settle), {res[name][1]:.2f} primitives/s (grasp), batch {B}", flush=True)
print(f"on/off: steps {res['on'][0]/res['off'][0]:.3f}, primitives {res['on'][1]/res['off'][1]:.3f}")
