"""Can the push primitive free a walled-in target? Scripted pushes through the target of each hard scenario.

For each scenario (settled from its file, no jitter) and each of the 16 push directions, a push aimed through the
target's centre starts D before it (D = 3, 6, 9 cm; the push is 10 cm long). Printed per scenario and start
distance, over the 16 directions: how often the scene changed, the target's free margin widened, the push line
crossed the target mask, and how far the target moved. A push that starts between tightly packed blocks starts
5 mm above the highest point within 1 cm of its pixel, that is on top of them; one that starts outside the
cluster starts at table height.

python push_probe.py SCENARIO_DIR [CONFIG NAME, default cpu] [key=value overrides, e.g. train.env.push_surface_margin=0]
"""
import dataclasses
import sys

import jax
import jax.numpy as jnp
import numpy as np

from experiments import configs
from mjx_grasp.agents import evaluate as eval_lib
from mjx_grasp.push_grasp import env as env_lib
from mjx_grasp.push_grasp import heightmap as hm
from mjx_grasp.push_grasp import scenarios as scen_lib
from mjx_grasp.push_grasp import scene as scene_lib

scen_dir = sys.argv[1]
cfg = configs.get_config(sys.argv[2] if len(sys.argv) > 2 else "cpu", sys.argv[3:]).train.env
print("config", sys.argv[2:] or ["cpu"], "push_surface_margin", cfg.push_surface_margin)
scenarios = scen_lib.load_scenarios(scen_dir)
pool = scen_lib.pool_for_scenarios(scenarios)
env = env_lib.PushGraspEnv(dataclasses.replace(cfg, scenario_dir="", num_objects=min(cfg.num_objects, len(pool)),
                                               scene=dataclasses.replace(cfg.scene, object_pool=pool)))
slots = eval_lib.stack_slots([scen_lib.scenario_to_slots(s, pool) for s in scenarios])
R, DISTANCES = env.num_rotations, (0.03, 0.06, 0.09)
start = jax.jit(jax.vmap(env.reset_to))(jax.random.split(jax.random.PRNGKey(0), len(scenarios)), *slots)
poses = jax.jit(jax.vmap(lambda d: scene_lib.object_poses(env.layout, d)[0]))


@jax.jit
def push_all(state, row, col, rotation):
  action = env_lib.Action(primitive=jnp.zeros_like(row), rotation=rotation, row=row, col=col)
  return jax.vmap(env.step, in_axes=(0, 0, None, None))(state, action, None, env.default_reward_weights())


# One batch: every scenario x distance x direction from the settled start.
n_s, n_d = len(scenarios), len(DISTANCES)
index = np.array([(s, d, k) for s in range(n_s) for d in range(n_d) for k in range(R)])
state = jax.tree.map(lambda x: x[index[:, 0]], start)
target = np.asarray(start.target_slot)[index[:, 0]]
centre = np.asarray(poses(start.data))[index[:, 0], target, :2]
angle = index[:, 2] * 2 * np.pi / R
from_xy = centre - np.asarray(DISTANCES)[index[:, 1], None] * np.stack([np.cos(angle), np.sin(angle)], -1)
row, col = hm.world_to_pixel(from_xy[:, 0], from_xy[:, 1], env.config.heightmap)
after = push_all(state, jnp.asarray(row, jnp.int32), jnp.asarray(col, jnp.int32), jnp.asarray(index[:, 2], jnp.int32))
moved = np.linalg.norm(np.asarray(poses(after.data))[np.arange(len(index)), target, :2] - centre, axis=-1)
lost = ~np.asarray(after.active)[np.arange(len(index)), target]
info = {k: np.asarray(after.info[k]) for k in ("scene_changed", "margin_increased", "push_touched_target")}
print(f"scripted pushes through the target, {R} directions each, settled scenario starts (no jitter)")
for s, scenario in enumerate(scenarios):
  for d, dist in enumerate(DISTANCES):
    m = (index[:, 0] == s) & (index[:, 1] == d)
    print(f"{scenario.name:28s} start {dist * 100:.0f} cm before the target: scene changed "
          f"{info['scene_changed'][m].mean():.2f}  margin widened {info['margin_increased'][m].mean():.2f}  "
          f"crossed the target mask {info['push_touched_target'][m].mean():.2f}  target moved "
          f"{np.median(moved[m & ~lost]) * 100 if np.any(m & ~lost) else float('nan'):.1f} cm (median), "
          f"> 1 cm in {np.mean(moved[m] > 0.01):.2f}, lost {lost[m].mean():.2f}")
