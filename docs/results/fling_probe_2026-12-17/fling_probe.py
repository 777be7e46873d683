"""Per-physics-step probe of greedy grasps that fling objects (reproduces trace.py's trials).

  PYTHONPATH=. python docs/results/fling_probe_2026-12-17/fling_probe.py POLICY_DIR SCENARIO TRIALS ACTIONS SEED
Replays trace.py's rollout; at each action t < ACTIONS runs a per-step copy of primitives.execute (same
control law, same limit_velocities) on every live trial and saves the trace to fling_trace_t{t}.npz.
"""
import sys, dataclasses, time
import numpy as np, jax, jax.numpy as jnp
from mujoco import mjx
from experiments import evaluate as ev
from mjx_grasp.agents import evaluate as eval_lib
from mjx_grasp.push_grasp.scene import jitter_object_poses  # was evaluate.jitter_poses
from mjx_grasp.push_grasp import env as env_lib, scenarios as scen_lib, scene as scene_lib, ik
from mjx_grasp.push_grasp import primitives as P
from networks.q_maps import make_q_network

policy, scen_path, trials, actions = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
seed = int(sys.argv[5]) if len(sys.argv) > 5 else 0
outdir = "docs/results/fling_probe_2026-12-17"
cfg = ev.load_run_config(policy)
variables, _ = ev.load_policy(policy)
sc = scen_lib.load_scenario(scen_path)
pool = scen_lib.pool_for_scenarios([sc])
env_cfg = cfg.train.env
env_cfg = dataclasses.replace(env_cfg, scene=dataclasses.replace(env_cfg.scene, object_pool=pool),
                              num_objects=min(env_cfg.num_objects, len(pool)), max_actions=max(env_cfg.max_actions, 20))
env = env_lib.PushGraspEnv(env_cfg)
lay, pc, m = env.layout, env_cfg.primitives, env.mj_model
net = make_q_network(cfg.train.network, env.heightmap_size).apply
slots = eval_lib.stack_slots([scen_lib.scenario_to_slots(sc, pool)])
pos, quat, rgb, act, tgt = [jnp.repeat(jnp.asarray(x), trials, axis=0) for x in slots]
keys = jax.random.split(jax.random.PRNGKey(seed), trials)
ecfg = eval_lib.EvalConfig()
pos, quat = jax.vmap(lambda k, p, q, a: jitter_object_poses(k, p, q, a, ecfg.position_jitter, ecfg.yaw_jitter))(keys, pos, quat, act)
state = jax.jit(jax.vmap(env.reset_to))(keys, pos, quat, rgb, act, tgt)
print("caps", lay.max_object_speed, lay.max_object_angular_speed, lay.max_finger_speed, "timestep", m.opt.timestep, flush=True)


def execute_probe(data, primitive_id, position, angle):
  position = jnp.asarray(position, jnp.float32); angle = jnp.asarray(angle, jnp.float32)
  is_grasp = jnp.asarray(primitive_id) == P.GRASP
  dtype = data.qpos.dtype
  g_pt, p_pt = P._action_points(lay, pc, position)
  up = jnp.array([0.0, 0.0, 1.0])
  g_way = jnp.stack([g_pt + pc.approach_height * up, g_pt, g_pt, g_pt + pc.lift_height * up, g_pt + pc.lift_height * up])
  direction = jnp.stack([jnp.cos(angle), jnp.sin(angle), 0.0])
  p_end = p_pt + pc.push_length * direction
  p_way = jnp.stack([p_pt + pc.approach_height * up, p_pt, p_end, p_end + pc.push_lift * up, p_end + pc.push_lift * up])
  way = jnp.where(is_grasp, g_way, p_way)
  bounds = jnp.where(is_grasp, jnp.asarray(pc.boundaries(pc.grasp_steps)), jnp.asarray(pc.boundaries(pc.push_steps)))
  open_cmd = lay.max_half_opening; close_cmd = -pc.close_overdrive
  fingers = jnp.where(is_grasp, jnp.array([open_cmd, close_cmd, close_cmd, close_cmd]), jnp.full((4,), close_cmd))
  base = jnp.asarray(lay.base_pos, jnp.float32); home = jnp.asarray(lay.home_qpos, jnp.float32)
  solve = lambda point, q_ref: ik.inverse_kinematics(ik.world_to_base(ik.top_down_pose(point, angle), base), q_ref, lay.tool_length)

  def target(t):
    k = jnp.clip(jnp.searchsorted(bounds, t, side="right") - 1, 0, 3)
    t0, t1 = bounds[k], bounds[k + 1]
    s = P._smooth((t - t0) / jnp.maximum(t1 - t0, 1))
    return way[k] + s * (way[k + 1] - way[k]), fingers[k]

  q_start, _ = solve(way[0], home)
  f_start = jnp.clip(fingers[0], 0.0, open_cmd)
  arm_q, fin_q = np.asarray(lay.arm_qpos_adr), np.asarray(lay.finger_qpos_adr)
  dofs = np.asarray(lay.arm_dof_adr + lay.finger_dof_adr)
  arm_u, fin_u = np.asarray(lay.arm_actuators), np.asarray(lay.finger_actuators)
  data = data.replace(qpos=data.qpos.at[arm_q].set(q_start.astype(dtype)).at[fin_q].set(f_start),
                      qvel=data.qvel.at[dofs].set(0.0),
                      ctrl=data.ctrl.at[arm_u].set(q_start.astype(dtype)).at[fin_u].set(fingers[0]))
  kp = mjx_model.actuator_gainprm[jnp.asarray(arm_u), 0]; kv = -mjx_model.actuator_biasprm[jnp.asarray(arm_u), 2]
  lead = kv / kp; dt = mjx_model.opt.timestep
  idx = lay.slot_dof_index()
  pads = np.asarray(lay.pad_geom_ids)

  def body(carry, t):
    d, q_prev = carry
    point, finger_cmd = target(t + 1.0)
    q_des, ok = solve(point, q_prev)
    ctrl = d.ctrl.at[arm_u].set((q_des + lead * (q_des - q_prev) / dt).astype(dtype)).at[fin_u].set(finger_cmd)
    d = mjx.step(mjx_model, d.replace(ctrl=ctrl))
    v_raw = d.qvel[idx]
    d = scene_lib.limit_velocities(lay, d)
    op, _ = scene_lib.object_poses(lay, d)
    v = d.qvel[idx]
    out = dict(obj_pos=op, v_raw=jnp.linalg.norm(v_raw[:, :3], axis=1), w_raw=jnp.linalg.norm(v_raw[:, 3:], axis=1),
               v=v[:, :3], w=jnp.linalg.norm(v[:, 3:], axis=1), tool=d.site_xpos[lay.tool_site_id], cmd=point,
               pad_pos=d.geom_xpos[pads], fin=d.qpos[fin_q], fin_v=d.qvel[np.asarray(lay.finger_dof_adr)],
               dist=d._impl.contact.dist, efc_f=d._impl.efc_force, ik_ok=ok)
    return (d, q_des), out

  _, tr = jax.lax.scan(body, (data, q_start), jnp.arange(pc.num_steps, dtype=jnp.float32))
  return tr

mjx_model = env.mjx_model

@jax.jit
def policy_step(state):
  o = state.obs
  qp, qg = net(variables, o.colour, o.depth, o.target_mask)
  a = eval_lib.greedy_actions(qp, qg, bool(cfg.train.grasping_only), env.Action)
  pos_a = jax.vmap(env.action_position)(o, a)
  angle = a.rotation.astype(jnp.float32) * (2 * jnp.pi / env.num_rotations)
  tr = jax.vmap(execute_probe)(state.data, a.primitive, pos_a, angle)
  nxt = jax.vmap(env.step, in_axes=(0, 0, None, None))(state, a, None, env.default_reward_weights())
  return a, pos_a, tr, nxt

# static contact geom pairs: run one mjx forward to get them
g = np.asarray(jax.jit(mjx.forward)(mjx_model, jax.tree.map(lambda x: x[0], state.data))._impl.contact.geom)
np.save(f"{outdir}/contact_geom.npy", g)
for t in range(actions):
  t0 = time.time()
  a, pa, tr, nxt = policy_step(state)
  tr = jax.tree.map(np.asarray, tr)
  np.savez(f"{outdir}/fling_trace_t{t}.npz", done=np.asarray(state.done), prim=np.asarray(a.primitive), rot=np.asarray(a.rotation),
           row=np.asarray(a.row), col=np.asarray(a.col), pos_a=np.asarray(pa), tgt=np.asarray(tgt), active=np.asarray(state.active), **tr)
  for b in range(trials):
    print(f"t{t} trial{b} done {bool(state.done[b])} prim {int(a.primitive[b])} rot {int(a.rotation[b])} at {np.round(np.asarray(pa[b]),3)} "
          f"max v {tr['v_raw'][b].max():.2f} end z {np.round(tr['obj_pos'][b, -1, :, 2], 3)}", flush=True)
  state = nxt
  print(f"-- t{t} {time.time()-t0:.0f}s", flush=True)
