"""What a saved policy's best pushes and best grasp actually give, one action ahead, on the hard scenarios.

For each jittered reset of each scenario (as the evaluator jitters them): the best push of each of the 16 rotations
and the best grasp overall are executed by physics from the same state. Printed per scenario, averaged over resets:
the map's value of the action (predicted Q), its reward, its flags, and the one-step target r + gamma * max Q(s')
that the learner would regress the value on. A push map that undervalues pushes which pay shows as realised >
predicted; pushes that do not pay show as low rewards.

python lookahead.py RUN_DIR SCENARIO_DIR [TRIALS]
"""
import dataclasses
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np

from experiments import evaluate as ev
from mjx_grasp.agents import evaluate as eval_lib
from mjx_grasp.push_grasp.scene import jitter_object_poses  # was evaluate.jitter_poses
from mjx_grasp.push_grasp import env as env_lib
from mjx_grasp.push_grasp import scenarios as scen_lib
from networks.q_maps import make_q_network

run_dir, scen_dir = sys.argv[1], sys.argv[2]
trials = int(sys.argv[3]) if len(sys.argv) > 3 else 4
run = ev.load_run_config(run_dir)
cfg, gamma = run.train, run.hparams.gamma
variables, iteration = ev.load_policy(run_dir)
scenarios = scen_lib.load_scenarios(scen_dir)
pool = scen_lib.pool_for_scenarios(scenarios)
env = env_lib.PushGraspEnv(dataclasses.replace(cfg.env, scenario_dir="", num_objects=min(cfg.env.num_objects, len(pool)),
                                               scene=dataclasses.replace(cfg.env.scene, object_pool=pool)))
net = make_q_network(cfg.network, env.heightmap_size)
slots = eval_lib.stack_slots([scen_lib.scenario_to_slots(s, pool) for s in scenarios])
weights = env.default_reward_weights()
if run.hparams.reward_weights:
  weights = weights.replace(**dict(run.hparams.reward_weights))
FLAGS = ("push_touched_target", "margin_increased", "scene_changed", "grasp_success", "target_grasped",
         "grasp_on_target", "target_lost")


@jax.jit
def start(rng, pos, quat, rgb, act, tgt):
  rep = lambda x: jnp.repeat(jnp.asarray(x), trials, axis=0)
  pos, quat, rgb, act, tgt = map(rep, (pos, quat, rgb, act, tgt))
  keys = jax.random.split(rng, pos.shape[0])
  pos, quat = jax.vmap(lambda k, p, q, a: jitter_object_poses(k, p, q, a, eval_lib.EvalConfig().position_jitter, eval_lib.EvalConfig().yaw_jitter))(keys, pos, quat, act)
  return jax.vmap(env.reset_to)(keys, pos, quat, rgb, act, tgt)


@jax.jit
def maps(state):
  o = state.obs
  return net.apply(variables, o.colour, o.depth, o.target_mask)


@jax.jit
def act(state, primitive, rotation, row, col):
  n = row.shape[0]
  action = env_lib.Action(primitive=jnp.full((n,), primitive, jnp.int32), rotation=rotation.astype(jnp.int32),
                          row=row.astype(jnp.int32), col=col.astype(jnp.int32))
  nxt = jax.vmap(env.step, in_axes=(0, 0, None, None))(state, action, None, weights)
  qp, qg = net.apply(variables, nxt.obs.colour, nxt.obs.depth, nxt.obs.target_mask)
  best_next = jnp.maximum(qp.reshape(n, -1).max(-1), qg.reshape(n, -1).max(-1))
  target = nxt.reward + gamma * jnp.where(nxt.done, 0.0, best_next)
  return nxt.reward, target, {k: nxt.info[k] for k in FLAGS}


state = start(jax.random.PRNGKey(0), *slots)
qp, qg = (np.asarray(x) for x in maps(state))  # (B, R, H, W)
n, rotations, h, w = qp.shape
rows = []
for k in range(rotations):
  flat = qp[:, k].reshape(n, -1)
  pix = flat.argmax(-1)
  reward, target, flags = act(state, 0, jnp.full((n,), k), jnp.asarray(pix // w), jnp.asarray(pix % w))
  rows.append(dict(q=flat.max(-1), reward=np.asarray(reward), target=np.asarray(target),
                   **{f: np.asarray(v) for f, v in flags.items()}))
flat = qg.reshape(n, -1)
best = flat.argmax(-1)
rot, pix = best // (h * w), best % (h * w)
reward, target, flags = act(state, 1, jnp.asarray(rot), jnp.asarray(pix // w), jnp.asarray(pix % w))
grasp = dict(q=flat.max(-1), reward=np.asarray(reward), target=np.asarray(target),
             **{f: np.asarray(v) for f, v in flags.items()})

print(f"policy {run_dir} (iteration {iteration}), gamma {gamma}, {trials} jittered resets per scenario")
for i, s in enumerate(scenarios):
  sl = slice(i * trials, (i + 1) * trials)
  print(f"\n{s.name}")
  q = np.stack([r["q"][sl] for r in rows])          # (R, T)
  tgt = np.stack([r["target"][sl] for r in rows])
  rew = np.stack([r["reward"][sl] for r in rows])
  greedy_k = q.argmax(0)
  pick = lambda a: a[greedy_k, np.arange(a.shape[1])]
  print(f"  best push (the push map's choice):  predicted {pick(q).mean():.3f}  reward {pick(rew).mean():.3f}  "
        f"one-step target {pick(tgt).mean():.3f}  " + "  ".join(
            f"{f} {pick(np.stack([r[f][sl] for r in rows])).mean():.2f}" for f in FLAGS[:3]))
  print(f"  best push of each rotation (16 x {trials}): predicted {q.mean():.3f}  reward {rew.mean():.3f}  "
        f"one-step target {tgt.mean():.3f}  " + "  ".join(
            f"{f} {np.stack([r[f][sl] for r in rows]).mean():.2f}" for f in FLAGS[:3]))
  print(f"  the push that paid most, per reset: reward {rew.max(0).mean():.3f}  one-step target {tgt.max(0).mean():.3f}"
        f"  (its map value {q[tgt.argmax(0), np.arange(q.shape[1])].mean():.3f})")
  print(f"  best grasp:  predicted {grasp['q'][sl].mean():.3f}  reward {grasp['reward'][sl].mean():.3f}  "
        f"one-step target {grasp['target'][sl].mean():.3f}  " + "  ".join(
            f"{f} {grasp[f][sl].mean():.2f}" for f in FLAGS[3:]))
