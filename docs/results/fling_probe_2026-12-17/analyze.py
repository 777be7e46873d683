"""Reads fling_trace_t*.npz (fling_probe.py) and prints, per flinging grasp, the step where an object's speed jumps."""
import sys, glob, dataclasses
import numpy as np
from experiments import evaluate as ev
from mjx_grasp.push_grasp import env as env_lib, scenarios as scen_lib

policy, scen_path = sys.argv[1], sys.argv[2]
outdir = "docs/results/fling_probe_2026-12-17"
cfg = ev.load_run_config(policy)
sc = scen_lib.load_scenario(scen_path); pool = scen_lib.pool_for_scenarios([sc])
env_cfg = dataclasses.replace(cfg.train.env, scene=dataclasses.replace(cfg.train.env.scene, object_pool=pool),
                              num_objects=min(cfg.train.env.num_objects, len(pool)))
env = env_lib.PushGraspEnv(env_cfg); lay, pc, m = env.layout, env_cfg.primitives, env.mj_model
G = np.load(f"{outdir}/contact_geom.npy")
owner = {}
for s, gs in enumerate(lay.slot_geom_ids):
  for gg in gs: owner[int(gg)] = f"slot{s}"
name = lambda gg: owner.get(int(gg), m.geom(int(gg)).name or f"g{int(gg)}")
pair = lambda c: f"{name(G[c,0])}-{name(G[c,1])}"
B = np.asarray(pc.boundaries(pc.grasp_steps)); SEG = ["descend", "close", "lift", "hold"]
seg = lambda s: SEG[int(np.clip(np.searchsorted(B, s, side="right") - 1, 0, 3))]
np.set_printoptions(precision=3, suppress=True, linewidth=250)
for f in sorted(glob.glob(f"{outdir}/fling_trace_t*.npz")):
  z = np.load(f); t = f.split("_t")[-1][:-4]
  for b in range(z["done"].shape[0]):
    if z["done"][b] or z["prim"][b] != 1: continue
    vr = z["v_raw"][b]  # (S, N)
    if vr.max() < 1.0: continue
    s0 = int(np.argmax((vr > 1.0).any(1))); o = int(np.argmax(vr[s0]))
    sl = [i for i, gs in enumerate(lay.slot_geom_ids)]
    print(f"\n=== t{t} trial{b} target slot{int(z['tgt'][b])} active {z['active'][b].astype(int)} rot {z['rot'][b]} at {z['pos_a'][b]}"
          f" | first v>1 m/s: step {s0} ({seg(s0)}) slot{o}; peak v {vr.max():.2f} at step {int(vr.max(1).argmax())} ({seg(int(vr.max(1).argmax()))})")
    print("  end speed (m/s):", np.linalg.norm(z["v"][b, -1], axis=1), "end z:", z["obj_pos"][b, -1, :, 2])
    # all slots that ever exceed 1 m/s: first step each
    for j in range(vr.shape[1]):
      if vr[:, j].max() > 1.0:
        sj = int(np.argmax(vr[:, j] > 1.0)); print(f"  slot{j}: first >1 m/s at step {sj} ({seg(sj)}), peak {vr[:, j].max():.2f} at {int(vr[:, j].argmax())}, max z {z['obj_pos'][b,:,j,2].max():.3f}")
    for s in list(range(max(s0 - 6, 0), min(s0 + 8, vr.shape[0]))) + [109, 159, 200, 269, 299]:
      d = z["dist"][b, s]; c = int(np.argmin(d))
      # deepest contact involving the fast slot
      inv = [k for k in range(len(d)) if owner.get(int(G[k, 0])) == f"slot{o}" or owner.get(int(G[k, 1])) == f"slot{o}"]
      ko = min(inv, key=lambda k: d[k]) if inv else c
      pen = [f"{pair(k)}={d[k]*1000:.1f}mm" for k in sorted(inv, key=lambda k: d[k])[:3] if d[k] < 0.002]
      print(f"  s{s:3d} {seg(s):7s} v {vr[s]} w {z['w_raw'][b, s]} z {z['obj_pos'][b, s, :, 2]} | tool z {z['tool'][b, s, 2]:.3f} cmd {z['cmd'][b, s, 2]:.3f}"
            f" pads z {z['pad_pos'][b, s, :, 2]} gap {z['fin'][b, s].sum()*1000:.1f}mm | min dist {pair(c)}={d[c]*1000:.1f}mm | slot{o}: {pen}")
