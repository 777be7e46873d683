"""Commanded vs actual tool height around the end of an isolated grasp descent (servo overshoot)."""
import numpy as np, jax, jax.numpy as jnp
from mujoco import mjx
from mjx_grasp.push_grasp import primitives as P, scene
cfg = scene.SceneConfig(object_pool=("cube",))
model, lay = scene.build_model(cfg); mm = mjx.put_model(model)
pads = np.asarray(lay.pad_geom_ids)
def rec(d, cmd):
  return dict(tool=d.site_xpos[lay.tool_site_id, 2], cmd=cmd[2], pad=d.geom_xpos[pads, 2], qd=d.qvel[np.asarray(lay.arm_dof_adr)])
@jax.jit
def run():
  d = scene.initial_data(model, lay)
  d = scene.set_object_poses(lay, d, jnp.array([[0.3, 0.3, 0.025]]), scene.yaw_quat(jnp.array([0.0])), jnp.array([False]))
  return P.execute_recorded(mm, lay, P.PrimitiveConfig(), d, P.GRASP, jnp.array([0.05, 0.03, 0.05]), jnp.float32(1.87), None, rec)
_, oc, tr = jax.device_get(run())
for s in list(range(95, 135, 3)) + [159, 200]:
  print(s, f"cmd {tr['cmd'][s]:.4f} tool {tr['tool'][s]:.4f} pads {tr['pad'][s].round(4)}")
