"""Trace greedy trials of a saved policy on one scenario: per action, what it did and where the target went.

  python trace.py POLICY_DIR SCENARIO.json TRIALS ACTIONS [SEED]   (SOLREF="0.004 1" probes stiffer contacts)
"""
import dataclasses
import os
import sys
import time

import numpy as np, jax, jax.numpy as jnp
from experiments import evaluate as ev
from mjx_grasp.agents import evaluate as eval_lib
from mjx_grasp.push_grasp.scene import jitter_object_poses  # was evaluate.jitter_poses
from mjx_grasp.push_grasp import env as env_lib, scenarios as scen_lib, scene as scene_lib
from networks.q_maps import make_q_network

policy, scen_path, trials, actions = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
cfg = ev.load_run_config(policy)
variables, _ = ev.load_policy(policy)
sc = scen_lib.load_scenario(scen_path)
pool = scen_lib.pool_for_scenarios([sc])
env_cfg = cfg.train.env
if os.environ.get("SOLREF"):  # probe: another contact time constant for objects, table and pads
  sr = os.environ["SOLREF"]
  env_cfg = dataclasses.replace(env_cfg, scene=dataclasses.replace(
      env_cfg.scene, solref=sr, robot=dataclasses.replace(env_cfg.scene.robot, solref=sr)))
  print("solref", sr)
env_cfg = dataclasses.replace(env_cfg, scene=dataclasses.replace(env_cfg.scene, object_pool=pool),
                              num_objects=min(env_cfg.num_objects, len(pool)), max_actions=max(env_cfg.max_actions, 20))
env = env_lib.PushGraspEnv(env_cfg)
lay = env.layout
net = make_q_network(cfg.train.network, env.heightmap_size).apply
slots = eval_lib.stack_slots([scen_lib.scenario_to_slots(sc, pool)])
pos, quat, rgb, act, tgt = [jnp.repeat(jnp.asarray(x), trials, axis=0) for x in slots]
keys = jax.random.split(jax.random.PRNGKey(int(sys.argv[5]) if len(sys.argv) > 5 else 0), trials)
ecfg = eval_lib.EvalConfig()
pos, quat = jax.vmap(lambda k, p, q, a: jitter_object_poses(k, p, q, a, ecfg.position_jitter, ecfg.yaw_jitter))(keys, pos, quat, act)
t0 = time.time()
state = jax.jit(jax.vmap(env.reset_to))(keys, pos, quat, rgb, act, tgt)
print(f"reset {time.time()-t0:.0f}s", flush=True)

@jax.jit
def policy_step(state):
  o = state.obs
  qp, qg = net(variables, o.colour, o.depth, o.target_mask)
  a = eval_lib.greedy_actions(qp, qg, bool(cfg.train.grasping_only), env.Action)
  pos_a = jax.vmap(env.action_position)(o, a)
  nxt = jax.vmap(env.step, in_axes=(0, 0, None, None))(state, a, None, env.default_reward_weights())
  angle = a.rotation.astype(jnp.float32) * (2 * jnp.pi / env.num_rotations)
  raw, outcome = jax.vmap(env._execute, in_axes=(None, 0, 0, 0, 0))(env.mjx_model, state.data, a.primitive, pos_a, angle)
  raw_pos = jax.vmap(lambda d: scene_lib.object_poses(lay, d)[0])(raw)
  raw_vel = jax.vmap(lambda d: d.qvel[jnp.asarray(lay.slot_dof_index())])(raw)
  return a, pos_a, nxt, raw_pos, raw_vel, outcome

ended = {}
fast = 0
for t in range(actions):
  t0 = time.time()
  a, pa, nxt, raw_pos, raw_vel, oc = policy_step(state)
  p0 = np.asarray(jax.vmap(lambda d: scene_lib.object_poses(lay, d)[0])(state.data))
  p1 = np.asarray(jax.vmap(lambda d: scene_lib.object_poses(lay, d)[0])(nxt.data))
  for b in range(trials):
    if bool(state.done[b]):
      continue
    ti = int(tgt[b]); i = nxt.info
    d = np.linalg.norm(p1[b] - p0[b], axis=1)
    print(f"t{t} trial{b}: {'grasp' if int(a.primitive[b]) else 'push '} rot {int(a.rotation[b])} px ({int(a.row[b])},{int(a.col[b])}) "
          f"at {np.round(np.asarray(pa[b]), 3)} | target {np.round(p0[b, ti], 3)} -> {np.round(p1[b, ti], 3)} "
          f"| grasp_ok {float(i['grasp_success'][b]):.0f} tgt_grasped {float(i['target_grasped'][b]):.0f} lost {float(i['target_lost'][b]):.0f} "
          f"phys {bool(i['physics_ok'][b])} | moved {np.round(d, 3)} active {np.asarray(nxt.active[b]).astype(int)}", flush=True)
    print(f"     raw target end {np.round(np.asarray(raw_pos[b, ti]), 3)} lifted_slot {int(oc.lifted_slot[b])} rise {np.round(np.asarray(oc.slot_rise[b]), 3)} gap {float(oc.finger_gap[b]):.3f} target speed {np.linalg.norm(np.asarray(raw_vel[b, ti, :3])):.2f} ang {np.linalg.norm(np.asarray(raw_vel[b, ti, 3:])):.1f}", flush=True)
  for b in range(trials):
    if not bool(state.done[b]):
      sp = np.linalg.norm(np.asarray(raw_vel[b, :, :3]), axis=1)
      fast += int(sp.max() > 1.0)
      if bool(nxt.done[b]):
        ended[b] = "grasped" if float(nxt.info["target_grasped"][b]) else ("lost" if float(nxt.info["target_lost"][b]) else "other")
  state = nxt
  print(f"-- step {t} {time.time()-t0:.0f}s", flush=True)
  if bool(jnp.all(state.done)):
    break
print(f"SUMMARY trials {trials}: ended {sorted(ended.items())}; grasped {sum(v == 'grasped' for v in ended.values())}, "
      f"lost {sum(v == 'lost' for v in ended.values())}; primitives leaving an object faster than 1 m/s: {fast}")
