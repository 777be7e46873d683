"""Does a lower drop settle sooner? SceneConfig.drop_stack "all" (one tower) vs "overlapping" (stack only where
footprints overlap), each followed by the library's rest settling.

  .venv/bin/python docs/results/drop_stack_2026-12-24/probe.py --scenes 32

The paper world (experiments.configs._paper_env: 128 deepest contacts, settle_steps 300), the 7-slot pool
cube, plank, pillar, cylinder, cube, plank, pillar, 7 objects; keys split from PRNGKey(0); per scene: the drop's
highest top, whether it is at rest after the 300 fixed steps and after scene.settle_until_rest (blocks of 50, at
most 600 more), the loop's steps, then +100 .. +500 more capped steps. Writes probe_<stack>.json next to this file.
"""
import argparse, dataclasses, json, os, time

import jax, jax.numpy as jnp, numpy as np

from experiments import configs
from mjx_grasp.push_grasp import env as env_lib, objects, scene as scene_lib
from mjx_grasp.push_grasp.heightmap import HeightmapConfig

p = argparse.ArgumentParser()
p.add_argument("--stack", default="overlapping", choices=["overlapping", "all"])
p.add_argument("--scenes", type=int, default=32)
a = p.parse_args()
LIN, ANG = 0.05, 1.0
pool = ("cube", "plank", "pillar", "cylinder", "cube", "plank", "pillar")
base = configs._paper_env()
cfg = dataclasses.replace(base, heightmap=HeightmapConfig(resolution=32, workspace_size=base.heightmap.workspace_size),
                          scene=dataclasses.replace(base.scene, object_pool=pool, drop_stack=a.stack), num_objects=7)
env = env_lib.PushGraspEnv(cfg)
lay, model = env.layout, env.mjx_model
heights = np.array([objects.shape_extents(s)[2] for s in pool])


def one(key):
  pos, quat, active = scene_lib.sample_drop_poses(key, cfg.scene, 7)
  data = scene_lib.set_object_poses(lay, env._data0, pos, quat, active)
  data = scene_lib.settle(model, data, cfg.settle_steps, lay)
  fixed = scene_lib.objects_moving(lay, data, active, LIN, ANG)
  data, steps = scene_lib.settle_until_rest(model, data, lay, active, cfg.rest_steps, cfg.rest_block_steps,
                                            cfg.rest_speed, cfg.rest_angular_speed)
  return data, active, pos, fixed, steps, scene_lib.objects_moving(lay, data, active, LIN, ANG)


keys = jax.random.split(jax.random.PRNGKey(0), a.scenes)
t = time.perf_counter()
fn = jax.jit(jax.vmap(one)).lower(keys).compile()
compile_s = time.perf_counter() - t
t = time.perf_counter()
data, active, pos, moving_fixed, steps, moving = jax.block_until_ready(fn(keys))
run_s = time.perf_counter() - t
active, pos = np.asarray(active), np.asarray(pos)
drop_top = np.where(active, pos[..., 2] + heights / 2, 0).max(1)
steps = np.asarray(steps)
res = dict(stack=a.stack, scenes=a.scenes, jax=jax.__version__, compile_s=compile_s, run_s=run_s,
           drop_top_m=dict(mean=float(drop_top.mean()), max=float(drop_top.max())),
           at_rest_after_fixed=int((~np.asarray(moving_fixed)).sum()), at_rest_after_loop=int((~np.asarray(moving)).sum()),
           loop_steps=steps.tolist(), loop_steps_median=float(np.median(steps)), loop_steps_max=int(steps.max()),
           scenes_at_cap=int((steps >= cfg.rest_steps).sum()))
print(json.dumps({k: v for k, v in res.items() if k != "loop_steps"}), flush=True)
more = jax.jit(jax.vmap(lambda d: scene_lib.settle(model, d, 100, lay)))
half = lay.workspace_size / 2 + 0.05
left_any = np.zeros(a.scenes, bool)
trace = []
d = data
for k in range(1, 6):
  d = jax.block_until_ready(more(d))
  mv = np.asarray(jax.vmap(lambda x, act: scene_lib.objects_moving(lay, x, act, LIN, ANG))(d, active))
  xy = np.asarray(d.qpos)[:, lay.slot_pos_index()][..., :2]
  left_any |= (active & np.any(np.abs(xy) > half, -1)).any(1)
  trace.append(dict(steps=100 * k, at_rest=int((~mv).sum())))
  print(f"+{100 * k}: at rest {(~mv).sum()}/{a.scenes}", flush=True)
res.update(more=trace, scenes_losing_an_object_within_500=int(left_any.sum()))
print("loop steps per scene", steps.tolist())
print("scenes losing an object within +500:", int(left_any.sum()))
json.dump(res, open(os.path.join(os.path.dirname(os.path.abspath(__file__)), f"probe_{a.stack}.json"), "w"), indent=1)
