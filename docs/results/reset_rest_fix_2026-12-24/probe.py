"""Reset at rest? One variant per run: base | roll | settle | both.

  .venv/bin/python docs/results/reset_rest_fix_2026-12-24/probe.py --variant roll --scenes 32

jit(vmap(reset)) over `--scenes` keys split from PRNGKey(0) (paper world, 7-slot pool, 32x32 heightmaps);
compile and run timed apart; then speeds at reset, and the scenes stepped +100..+500 more (scene.settle, capped).
Writes probe_<tag>.json next to this file.
"""
import argparse, json, os, sys, time
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import jax, jax.numpy as jnp, numpy as np
import variants as V
from mjx_grasp.push_grasp import scene as scene_lib

p = argparse.ArgumentParser()
p.add_argument("--variant", default="base", choices=["base", "roll", "settle", "both", "pair", "pair_settle"])
p.add_argument("--scenes", type=int, default=32)
p.add_argument("--rolling", type=float, default=0.002)
p.add_argument("--torsional", type=float, default=0.005)
p.add_argument("--block", type=int, default=50)
p.add_argument("--max_extra", type=int, default=600)
p.add_argument("--lin", type=float, default=0.05)
p.add_argument("--ang", type=float, default=1.0)
p.add_argument("--more", type=int, default=500)
p.add_argument("--repeats", type=int, default=1)
p.add_argument("--pool", default="cube,plank,pillar,cylinder,cube,plank,pillar")
p.add_argument("--num_objects", type=int, default=7)
p.add_argument("--tag", default=None)
a = p.parse_args()
tag = a.tag or a.variant
LIN, ANG = 0.05, 1.0  # the at-rest criterion of the report (independent of the loop's thresholds)

cfg = V.paper_cfg(pool=tuple(a.pool.split(",")), num_objects=a.num_objects)
t = time.perf_counter()
world = V.make_world(a.variant, cfg, a.rolling, a.torsional,
                     dict(block=a.block, max_extra=a.max_extra, lin_thr=a.lin, ang_thr=a.ang))
t_build = time.perf_counter() - t
lay = world.layout
print(f"variant {a.variant} tag {tag} jax {jax.__version__} devices {jax.devices()} build {t_build:.1f}s", flush=True)
keys = jax.random.split(jax.random.PRNGKey(0), a.scenes)
t = time.perf_counter()
reset = jax.jit(jax.vmap(world.reset)).lower(keys).compile()
t_compile = time.perf_counter() - t
print(f"reset compile {t_compile:.1f}s", flush=True)
runs = []
for r in range(a.repeats):
  t = time.perf_counter(); st = jax.block_until_ready(reset(keys)); runs.append(time.perf_counter() - t)
  print(f"reset run {r}: {runs[-1]:.1f}s ({a.scenes} scenes)", flush=True)

dof, posi = lay.slot_dof_index(), lay.slot_pos_index()
shapes = list(lay.slot_shapes)
half = lay.workspace_size / 2 + 0.05

def speeds(d, act):
  qv = np.asarray(d.qvel)[:, dof]
  lin = np.where(act, np.linalg.norm(qv[..., :3], axis=-1), 0.0)
  ang = np.where(act, np.linalg.norm(qv[..., 3:], axis=-1), 0.0)
  return lin, ang

act = np.asarray(st.active)
lin, ang = speeds(st.data, act)
at_rest = (lin.max(1) < LIN) & (ang.max(1) < ANG)
dropped = a.num_objects - act.sum(1)  # objects parked at reset (left the workspace while settling)
ok = np.asarray(st.info["physics_ok"])
res = dict(variant=a.variant, tag=tag, args=vars(a), jax=jax.__version__, build_s=t_build, compile_s=t_compile,
           run_s=runs, scenes=a.scenes, at_rest=int(at_rest.sum()), physics_ok=int(ok.sum()),
           max_lin=lin.max(1).round(4).tolist(), max_ang=ang.max(1).round(3).tolist(),
           fastest=[shapes[int(i)] for i in lin.argmax(1)], parked_at_reset=dropped.tolist(),
           saturated=int(np.asarray(st.info["contacts_saturated"]).sum()))
if "extra_settle_steps" in st.info:
  ex = np.asarray(st.info["extra_settle_steps"])
  res["extra_settle_steps"] = ex.tolist()
  print("extra settle steps per scene:", ex.tolist(), "max", ex.max(), flush=True)
print(f"AT REST {at_rest.sum()}/{a.scenes}  physics_ok {ok.sum()}  parked at reset {dropped.sum()} objects"
      f" in {(dropped > 0).sum()} scenes", flush=True)
print("max lin per scene", np.round(lin.max(1), 3).tolist(), flush=True)
print("max ang per scene", np.round(ang.max(1), 2).tolist(), flush=True)
print("fastest", res["fastest"], flush=True)

more = jax.jit(jax.vmap(lambda d: scene_lib.settle(world.mjx_model, d, 100, lay)))
d = st.data
trace = []
left_any = np.zeros(a.scenes, bool)
below_any = np.zeros(a.scenes, bool)
t_more = []
for k in range(1, a.more // 100 + 1):
  t = time.perf_counter(); d = jax.block_until_ready(more(d)); t_more.append(time.perf_counter() - t)
  l, w = speeds(d, act)
  pos = np.asarray(d.qpos)[:, posi]
  left = act & np.any(np.abs(pos[..., :2]) > half, -1)
  below = act & (pos[..., 2] < -0.005)
  left_any |= left.any(1); below_any |= below.any(1)
  rest_k = (l.max(1) < LIN) & (w.max(1) < ANG)
  trace.append(dict(steps=100 * k, at_rest=int(rest_k.sum()), max_lin=l.max(1).round(4).tolist(),
                    left=left.any(1).tolist(), below=below.any(1).tolist()))
  print(f"+{100*k}: at rest {rest_k.sum()}/{a.scenes}, left workspace {left.any(1).sum()}, below table "
        f"{below.any(1).sum()}, max lin {l.max():.3f}, scenes > 0.05 m/s: {np.nonzero(l.max(1) > LIN)[0].tolist()}"
        f"  ({t_more[-1]:.1f}s)", flush=True)
res.update(more=trace, left_workspace_within_more=int(left_any.sum()), below_table_within_more=int(below_any.sum()),
           more_100_steps_s=t_more)
# which scenes not at rest, and what moved
bad = np.nonzero(~at_rest)[0]
for b in bad:
  i = int(lin[b].argmax()); z = float(np.asarray(st.data.qpos)[b, posi[i, 2]])
  print(f"  scene {b}: {shapes[i]} v={lin[b,i]:.3f} w={ang[b].max():.2f} z={z:.3f}", flush=True)
out = os.path.join(os.path.dirname(os.path.abspath(__file__)), f"probe_{tag}.json")
json.dump(res, open(out, "w"), indent=1)
print("wrote", out)
