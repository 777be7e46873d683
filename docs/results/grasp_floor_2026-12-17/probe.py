"""Per-physics-step look inside every greedy primitive of a saved policy's trials (uses primitives.execute_recorded).

  PYTHONPATH=. python docs/results/grasp_floor_2026-12-17/probe.py POLICY_DIR SCENARIO.json TRIALS ACTIONS [SEED]
  env PRESS=<m> / CLEAR=<m> override PrimitiveConfig.max_press_depth / pad_clearance; NOFLOOR=1 passes no pad floor (the code before the fix).
The rollout is env.step's (as trace.py); the recorded replay of each action runs in the same program, so it can
round differently (knife-edge contacts): the replay's numbers are printed next to env.step's outcome.
"""
import dataclasses, os, sys, time
import numpy as np, jax, jax.numpy as jnp
from experiments import evaluate as ev
from mjx_grasp.agents import evaluate as eval_lib
from mjx_grasp.push_grasp.scene import jitter_object_poses  # was evaluate.jitter_poses
from mjx_grasp.push_grasp import env as env_lib, primitives as P, scenarios as scen_lib, scene as scene_lib
from networks.q_maps import make_q_network

policy, scen_path, trials, actions = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
seed = int(sys.argv[5]) if len(sys.argv) > 5 else 0
cfg = ev.load_run_config(policy)
variables, _ = ev.load_policy(policy)
sc = scen_lib.load_scenario(scen_path)
pool = scen_lib.pool_for_scenarios([sc])
env_cfg = cfg.train.env
prims = env_cfg.primitives
if os.environ.get("PRESS"):
  prims = dataclasses.replace(prims, max_press_depth=float(os.environ["PRESS"]))
if os.environ.get("CLEAR"):
  prims = dataclasses.replace(prims, pad_clearance=float(os.environ["CLEAR"]))
env_cfg = dataclasses.replace(env_cfg, primitives=prims, scene=dataclasses.replace(env_cfg.scene, object_pool=pool),
                              num_objects=min(env_cfg.num_objects, len(pool)), max_actions=max(env_cfg.max_actions, 20))
env = env_lib.PushGraspEnv(env_cfg)
lay = env.layout
no_floor = bool(os.environ.get("NOFLOOR"))
print(f"max_press_depth {prims.max_press_depth} pad_clearance {prims.pad_clearance} pad floor {'off' if no_floor else 'on'}", flush=True)
net = make_q_network(cfg.train.network, env.heightmap_size).apply
slots = eval_lib.stack_slots([scen_lib.scenario_to_slots(sc, pool)])
pos, quat, rgb, act, tgt = [jnp.repeat(jnp.asarray(x), trials, axis=0) for x in slots]
keys = jax.random.split(jax.random.PRNGKey(seed), trials)
ecfg = eval_lib.EvalConfig()
pos, quat = jax.vmap(lambda k, p, q, a: jitter_object_poses(k, p, q, a, ecfg.position_jitter, ecfg.yaw_jitter))(keys, pos, quat, act)
state = jax.jit(jax.vmap(env.reset_to))(keys, pos, quat, rgb, act, tgt)
idx = np.asarray(lay.slot_dof_index())
pads = np.asarray(lay.pad_geom_ids)


def record(d, command):
  p, _ = scene_lib.object_poses(lay, d)
  return dict(v=jnp.linalg.norm(d.qvel[idx][:, :3], axis=1), z=p[:, 2], tool_z=d.site_xpos[lay.tool_site_id, 2],
              cmd_z=command[2], pad_z=d.geom_xpos[pads, 2].min(), gap=d.qpos[lay.finger_qpos_adr[0]] + d.qpos[lay.finger_qpos_adr[1]])


@jax.jit
def policy_step(state):
  o = state.obs
  qp, qg = net(variables, o.colour, o.depth, o.target_mask)
  a = eval_lib.greedy_actions(qp, qg, bool(cfg.train.grasping_only), env.Action)
  position = jax.vmap(env.action_position)(o, a)
  floor = jax.vmap(env.pad_floor)(o, a)
  angle = jax.vmap(env.action_angle)(a)
  replay = lambda d, k, p, r, f: P.execute_recorded(env.mjx_model, lay, prims, d, k, p, r, None if no_floor else f, record)
  _, outcome, tr = jax.vmap(replay)(state.data, a.primitive, position, angle, floor)
  nxt = jax.vmap(env.step, in_axes=(0, 0, None, None))(state, a, None, env.default_reward_weights())
  return a, position, floor, outcome, tr, nxt


fast = 0
for t in range(actions):
  t0 = time.time()
  a, position, floor, oc, tr, nxt = jax.device_get(policy_step(state))
  for b in range(trials):
    if bool(state.done[b]):
      continue
    v = tr["v"][b]
    step, slot = np.unravel_index(np.argmax(v), v.shape)
    fast += int(v.max() > 1.0)
    print(f"t{t} trial{b} {'grasp' if a.primitive[b] else 'push '} rot {int(a.rotation[b]):2d} at {np.round(position[b], 3)} "
          f"pad floor {floor[b]:.3f} | replay: min pad z {tr['pad_z'][b].min():.3f} tool z end-of-close {tr['tool_z'][b, 159]:.3f} "
          f"(cmd {tr['cmd_z'][b, 159]:.3f}) max v {v.max():.2f} (slot {slot}, step {step}) min z {tr['z'][b].min():.3f} "
          f"success {bool(oc.grasp_success[b])} | env.step: lost {float(nxt.info['target_lost'][b]):.0f} "
          f"grasped {float(nxt.info['target_grasped'][b]):.0f} active {np.asarray(nxt.active[b]).astype(int)}", flush=True)
  state = nxt
  print(f"-- action {t} {time.time()-t0:.0f}s", flush=True)
  if bool(np.all(state.done)):
    break
print(f"SUMMARY replayed primitives leaving an object faster than 1 m/s: {fast}")
