"""Push vs grasp Q on the hard scenarios' first observations, for a saved policy (why greedy never pushes).

python qgap.py RUN_DIR SCENARIO_DIR [TRIALS]
"""
import os, sys
import jax, jax.numpy as jnp, numpy as np
from experiments import evaluate as ev
from mjx_grasp.agents import evaluate as eval_lib
from mjx_grasp.push_grasp.scene import jitter_object_poses  # was evaluate.jitter_poses
from mjx_grasp.push_grasp import env as env_lib, scenarios as scen_lib
from networks.q_maps import make_q_network
import dataclasses

run_dir, scen_dir = sys.argv[1], sys.argv[2]
trials = int(sys.argv[3]) if len(sys.argv) > 3 else 4
cfg = ev.load_run_config(run_dir).train
variables, it = ev.load_policy(run_dir)
files = sorted(os.path.join(scen_dir, f) for f in os.listdir(scen_dir))
scenarios = [scen_lib.load_scenario(f) for f in files]
pool = scen_lib.pool_for_scenarios(scenarios)
env_cfg = dataclasses.replace(cfg.env, scene=dataclasses.replace(cfg.env.scene, object_pool=pool),
                              num_objects=min(cfg.env.num_objects, len(pool)))
env = env_lib.PushGraspEnv(env_cfg)
net = make_q_network(cfg.network, env.heightmap_size)
slots = eval_lib.stack_slots([scen_lib.scenario_to_slots(s, pool) for s in scenarios])
ecfg = eval_lib.EvalConfig(max_actions=20)

@jax.jit
def first_q(variables, rng, pos, quat, rgb, act, tgt):
  rep = lambda x: jnp.repeat(jnp.asarray(x), trials, axis=0)
  pos, quat, rgb, act, tgt = map(rep, (pos, quat, rgb, act, tgt))
  keys = jax.random.split(rng, pos.shape[0])
  pos, quat = jax.vmap(lambda k, p, q, a: jitter_object_poses(k, p, q, a, ecfg.position_jitter, ecfg.yaw_jitter))(keys, pos, quat, act)
  state = jax.vmap(env.reset_to)(keys, pos, quat, rgb, act, tgt)
  o = state.obs
  qp, qg = net.apply(variables, o.colour, o.depth, o.target_mask)
  on_target = o.target_mask[:, None] > 0.5
  b = qp.shape[0]
  return dict(push_max=qp.reshape(b, -1).max(-1), grasp_max=qg.reshape(b, -1).max(-1),
              push_max_on_target=jnp.where(on_target, qp, -jnp.inf).reshape(b, -1).max(-1),
              grasp_max_on_target=jnp.where(on_target, qg, -jnp.inf).reshape(b, -1).max(-1),
              grasp_max_off_target=jnp.where(on_target, -jnp.inf, qg).reshape(b, -1).max(-1),
              push_p90=jnp.quantile(qp.reshape(b, -1), 0.9, axis=-1),
              grasp_p90=jnp.quantile(qg.reshape(b, -1), 0.9, axis=-1))

out = jax.device_get(first_q(variables, jax.random.PRNGKey(0), *slots))
print(f"policy {run_dir} (iteration {it}), {trials} jittered resets per scenario; Q on the first observation")
for i, s in enumerate(scenarios):
  sl = slice(i * trials, (i + 1) * trials)
  print(s.name, "  ".join(f"{k} {np.mean(v[sl]):.3f}" for k, v in out.items()))
