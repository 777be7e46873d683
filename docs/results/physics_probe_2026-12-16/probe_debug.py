"""Replays saved failures (fails_<tag>.pkl from probe_repro.py) with a per-step diagnostic copy of
primitives.execute: first non-finite step, which dofs blow up first, max |qvel| trace, ctrl, contacts.

Usage: PYTHONPATH=. python docs/results/physics_probe_2026-12-16/probe_debug.py --tag base [--set ...] [--max 10]
"""
import argparse
import pickle

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from experiments import configs
from mjx_grasp.push_grasp import env as env_lib
from mjx_grasp.push_grasp import ik, scene
from mjx_grasp.push_grasp import primitives as P


def execute_debug(mjx_model, layout, cfg, data, primitive_id, position, angle):
  """primitives.execute's physics part, returning per-step diagnostics."""
  position = jnp.asarray(position, jnp.float32)
  angle = jnp.asarray(angle, jnp.float32)
  is_grasp = jnp.asarray(primitive_id) == P.GRASP
  dtype = data.qpos.dtype
  g_pt, p_pt = P._action_points(layout, cfg, position)
  up = jnp.array([0.0, 0.0, 1.0])
  g_way = jnp.stack([g_pt + cfg.approach_height * up, g_pt, g_pt, g_pt + cfg.lift_height * up,
                     g_pt + cfg.lift_height * up])
  direction = jnp.stack([jnp.cos(angle), jnp.sin(angle), 0.0])
  p_end = p_pt + cfg.push_length * direction
  p_way = jnp.stack([p_pt + cfg.approach_height * up, p_pt, p_end, p_end + cfg.push_lift * up,
                     p_end + cfg.push_lift * up])
  way = jnp.where(is_grasp, g_way, p_way)
  bounds = jnp.where(is_grasp, jnp.asarray(cfg.boundaries(cfg.grasp_steps)),
                     jnp.asarray(cfg.boundaries(cfg.push_steps)))
  open_cmd = layout.max_half_opening
  close_cmd = -cfg.close_overdrive
  fingers = jnp.where(is_grasp, jnp.array([open_cmd, close_cmd, close_cmd, close_cmd]), jnp.full((4,), close_cmd))
  base = jnp.asarray(layout.base_pos, jnp.float32)
  home = jnp.asarray(layout.home_qpos, jnp.float32)

  def solve(point, q_ref):
    pose = ik.world_to_base(ik.top_down_pose(point, angle), base)
    return ik.inverse_kinematics(pose, q_ref, layout.tool_length)

  def target(t):
    k = jnp.clip(jnp.searchsorted(bounds, t, side="right") - 1, 0, 3)
    t0, t1 = bounds[k], bounds[k + 1]
    s = P._smooth((t - t0) / jnp.maximum(t1 - t0, 1))
    return way[k] + s * (way[k + 1] - way[k]), fingers[k]

  q_start, ok_start = solve(way[0], home)
  f_start = jnp.clip(fingers[0], 0.0, open_cmd)
  arm_q, fin_q = np.asarray(layout.arm_qpos_adr), np.asarray(layout.finger_qpos_adr)
  dofs = np.asarray(layout.arm_dof_adr + layout.finger_dof_adr)
  arm_u, fin_u = np.asarray(layout.arm_actuators), np.asarray(layout.finger_actuators)
  data = data.replace(
      qpos=data.qpos.at[arm_q].set(q_start.astype(dtype)).at[fin_q].set(f_start),
      qvel=data.qvel.at[dofs].set(0.0),
      ctrl=data.ctrl.at[arm_u].set(q_start.astype(dtype)).at[fin_u].set(fingers[0]))
  kp = mjx_model.actuator_gainprm[jnp.asarray(arm_u), 0]
  kv = -mjx_model.actuator_biasprm[jnp.asarray(arm_u), 2]
  lead = kv / kp
  dt = mjx_model.opt.timestep

  def body(carry, t):
    d, q_prev, ok_all = carry
    point, finger_cmd = target(t + 1.0)
    q_des, ok = solve(point, q_prev)
    qd_des = (q_des - q_prev) / dt
    ctrl = d.ctrl.at[arm_u].set((q_des + lead * qd_des).astype(dtype))
    ctrl = ctrl.at[fin_u].set(finger_cmd)
    d = mjx.step(mjx_model, d.replace(ctrl=ctrl))
    d = scene.limit_object_velocities(layout, d)
    out = dict(qvel=d.qvel, qpos=d.qpos, ctrl=ctrl, act_force=d.actuator_force, ok=ok,
               dist=d._impl.contact.dist, geom=d._impl.contact.geom, efc_force=d._impl.efc_force, qacc=d.qacc, qfrc_c=d.qfrc_constraint, tool=d.site_xpos[layout.tool_site_id], xquat=d.xquat)
    return (d, q_des, ok_all & ok), out

  steps = jnp.arange(cfg.num_steps, dtype=jnp.float32)
  _, trace = jax.lax.scan(body, (data, q_start, ok_start), steps)
  return trace


def main():
  ap = argparse.ArgumentParser()
  ap.add_argument("--tag", default="base")
  ap.add_argument("--set", nargs="*", default=None)
  ap.add_argument("--max", type=int, default=20)
  a = ap.parse_args()
  saved = pickle.load(open(f"fails_{a.tag}.pkl", "rb"))
  sets = saved["set"] if a.set is None else a.set
  cfg = configs.get_config("cpu", [f"train.{s}" if not s.startswith("train.") else s for s in sets])
  env = env_lib.PushGraspEnv(cfg.train.env)
  lay, pc = env.layout, cfg.train.env.primitives
  m = env.mj_model

  @jax.jit
  def run(state, act):
    angle = jnp.asarray(act.rotation, jnp.float32) * (2 * jnp.pi / env.num_rotations)
    position = env.action_position(state.obs, act)
    tr = execute_debug(env.mjx_model, lay, pc, state.data, act.primitive, position, angle)
    return tr, position

  names = {}
  for j in range(m.njnt):
    for k in range({0: 6, 1: 3, 2: 1, 3: 1}[m.jnt_type[j]]):
      names[m.jnt_dofadr[j] + k] = f"{m.joint(j).name}[{k}]"
  # contact geom pairs (static in MJX)
  gname = lambda g: m.geom(int(g)).name
  bounds_g, bounds_p = pc.boundaries(pc.grasp_steps), pc.boundaries(pc.push_steps)
  for rec in saved["fails"][:a.max]:
    tr, position = run(rec["state"], rec["act"])
    tr = jax.tree.map(np.asarray, tr)
    g1, g2 = tr["geom"][0, :, 0], tr["geom"][0, :, 1]
    fin = np.isfinite(tr["qvel"]).all(1) & np.isfinite(tr["qpos"]).all(1)
    first_bad = int(np.argmin(fin)) if not fin.all() else -1
    seg = None
    b = bounds_g if rec["prim"] == 1 else bounds_p
    if first_bad >= 0:
      seg = int(np.searchsorted(b, first_bad, side="right") - 1)
    print(f"\n=== {rec['objects']} prim={'grasp' if rec['prim'] else 'push'} rot={rec['rot']} px=({rec['row']},{rec['col']}) "
          f"pos={np.round(np.asarray(position), 4)} first_nonfinite_step={first_bad} segment={seg} (bounds {b})")
    if first_bad < 0:
      print("replay stayed finite (nondeterminism?)")
      continue
    qv = np.abs(tr["qvel"])
    lo = max(first_bad - 12, 0)
    for s in range(lo, first_bad + 1):
      row = qv[s]
      top = np.argsort(-np.nan_to_num(row, nan=1e30))[:3]
      dist = tr["dist"][s]
      pen = np.nan_to_num(dist, nan=-9)
      worst = np.argsort(pen)[:2]
      print(f"  step {s:3d} max|qvel|={np.nanmax(row) if np.isfinite(row).any() else np.nan:10.3g} top="
            + ", ".join(f"{names[int(t)]}={tr['qvel'][s, t]:.3g}" for t in top)
            + " | min dist: " + ", ".join(f"{gname(g1[c])}-{gname(g2[c])}={dist[c]:.4f}" for c in worst)
            + f" | max|efc_f|={np.nanmax(np.abs(tr['efc_force'][s])) if np.isfinite(tr['efc_force'][s]).any() else np.nan:.3g}"
            + f" ik_ok={bool(tr['ok'][s])}")
    # earliest dof to exceed a sanity bound
    big = (qv > 50) | ~np.isfinite(qv)
    if big.any():
      s0 = int(np.argmax(big.any(1)))
      print(f"  first |qvel|>50 at step {s0}: dofs {[names[int(t)] for t in np.nonzero(big[s0])[0]]}")
    fq = np.asarray(lay.finger_qpos_adr)
    print(f"  finger q at first-10: {tr['qpos'][max(first_bad - 10, 0), fq]}, ctrl max {np.nanmax(np.abs(tr['ctrl'][:first_bad + 1])):.3g}")


if __name__ == "__main__":
  main()


def inspect(tag="base", idxs=(5, 6), windows=((20, 40), (80, 100))):
  """Object poses / velocities around the onset of the spin (mode B)."""
  saved = pickle.load(open(f"fails_{tag}.pkl", "rb"))
  cfg = configs.get_config("cpu", [f"train.{s}" for s in saved["set"]])
  env = env_lib.PushGraspEnv(cfg.train.env)
  lay, pc = env.layout, cfg.train.env.primitives

  @jax.jit
  def run(state, act):
    angle = jnp.asarray(act.rotation, jnp.float32) * (2 * jnp.pi / env.num_rotations)
    position = env.action_position(state.obs, act)
    return execute_debug(env.mjx_model, lay, pc, state.data, act.primitive, position, angle)

  np.set_printoptions(precision=4, suppress=True, linewidth=200)
  for i, (lo, hi) in zip(idxs, windows):
    rec = saved["fails"][i]
    d0 = rec["state"].data
    print(f"\n### fail {i} {rec['objects']} active={rec['state'].active}")
    print(" initial slot pos:\n", np.asarray(d0.qpos)[lay.slot_pos_index()])
    print(" initial slot qvel max per slot:", np.abs(np.asarray(d0.qvel)[lay.slot_dof_index()]).max(1))
    tr = jax.tree.map(np.asarray, run(rec["state"], rec["act"]))
    for s in range(lo, hi, 2):
      pos = tr["qpos"][s][lay.slot_pos_index()]
      qv = tr["qvel"][s][lay.slot_dof_index()]
      print(f" step {s}: z={pos[:, 2]} |w|={np.linalg.norm(qv[:, 3:], axis=1)} |v|={np.linalg.norm(qv[:, :3], axis=1)}"
            f" ncon<0={int((tr['dist'][s] < 0).sum())}")


def inspect_efc(tag="base", i=1, lo=130, hi=150):
  saved = pickle.load(open(f"fails_{tag}.pkl", "rb"))
  cfg = configs.get_config("cpu", [f"train.{s}" for s in saved["set"]])
  env = env_lib.PushGraspEnv(cfg.train.env)
  lay, pc = env.layout, cfg.train.env.primitives
  m = env.mj_model
  rec = saved["fails"][i]
  angle = rec["act"].rotation * (2 * np.pi / env.num_rotations)
  position = env.action_position(rec["state"].obs, rec["act"])
  orig = mjx.step
  outs = []

  def step_rec(mm, d):
    d2 = orig(mm, d)
    outs.append(None)
    return d2
  # re-run with efc diagnostics
  import mjx_grasp.push_grasp.primitives as P2
  def body_scan(mm, d, n):
    def b(dd, _):
      dd2 = mjx.step(mm, dd)
      return dd2, (dd2._impl.efc_type, dd2._impl.efc_id, dd2._impl.efc_force, dd2.qpos, dd2.qvel, dd2.actuator_force)
    return jax.lax.scan(b, d, None, length=n)
  tr = jax.jit(lambda st, act, pos: execute_debug(env.mjx_model, lay, pc, st.data, act.primitive, pos, angle))(
      rec["state"], rec["act"], position)
  tr = jax.tree.map(np.asarray, tr)
  np.set_printoptions(precision=4, suppress=True, linewidth=220)
  print("arm q at", lo, tr["qpos"][lo][np.asarray(lay.arm_qpos_adr)], "fingers", tr["qpos"][lo][np.asarray(lay.finger_qpos_adr)])
  print("ctrl", tr["ctrl"][lo]); print("act_force", tr["act_force"][lo])
  for s in range(lo, hi):
    print(s, "fing q", tr["qpos"][s][np.asarray(lay.finger_qpos_adr)], "fing v", tr["qvel"][s][np.asarray(lay.finger_dof_adr)],
          "act_f", tr["act_force"][s][6:], "wrist v", tr["qvel"][s][np.asarray(lay.arm_dof_adr)][3:])
