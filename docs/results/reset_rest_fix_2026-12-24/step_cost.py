"""Per-physics-step cost of condim 6 on the round shapes: base vs roll model, same process, same batch.

Each model's own jit(vmap(reset)) (32 scenes, PRNGKey(0)) gives settled states; then a jit(vmap(scene.settle 100
steps)) is timed `--reps` times per model, interleaved. Also reports the contact / constraint-row counts and the
solver's iterations in the last step.
"""
import argparse, json, os, sys, time
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import jax, numpy as np
import variants as V
from mjx_grasp.push_grasp import scene as scene_lib

p = argparse.ArgumentParser()
p.add_argument("--scenes", type=int, default=32)
p.add_argument("--steps", type=int, default=100)
p.add_argument("--reps", type=int, default=3)
p.add_argument("--rolling", type=float, default=0.002)
p.add_argument("--variants", default="base,roll")
p.add_argument("--out", default="step_cost.json")
a = p.parse_args()
cfg = V.paper_cfg()
keys = jax.random.split(jax.random.PRNGKey(0), a.scenes)
models = {}
for name in a.variants.split(","):
  w = V.make_world(name, cfg, rolling=a.rolling)
  st = jax.block_until_ready(jax.jit(jax.vmap(w.reset))(keys))
  f = jax.jit(jax.vmap(lambda d, w=w: scene_lib.settle(w.mjx_model, d, a.steps, w.layout)))
  t = time.perf_counter(); fc = f.lower(st.data).compile(); tc = time.perf_counter() - t
  d1 = jax.block_until_ready(fc(st.data))
  impl = d1._impl
  from mujoco.mjx._src import collision_driver
  dim = np.asarray(collision_driver.make_condim(w.mjx_model))
  info = dict(ncon=int(dim.size), ncon_by_dim={int(k): int((dim == k).sum()) for k in np.unique(dim)},
              nefc=int(np.asarray(impl.efc_D).shape[-1]), solver_niter_mean=float(np.mean(impl.solver_niter)),
              solver_niter_max=int(np.max(impl.solver_niter)),
              touching_mean=float(np.mean(scene_lib.touching_contacts(d1))), compile_s=tc)
  models[name] = (fc, st.data, info)
  print(name, info, flush=True)
times = {n: [] for n in models}
for r in range(a.reps):
  for n, (fc, d, _) in models.items():
    t = time.perf_counter(); jax.block_until_ready(fc(d)); times[n].append(time.perf_counter() - t)
    print(f"rep {r} {n}: {times[n][-1]:.2f}s for {a.steps} steps x {a.scenes} scenes", flush=True)
res = {}
for n in models:
  best = min(times[n])
  res[n] = dict(models[n][2], times_s=times[n], ms_per_batch_step=1e3 * best / a.steps,
                scene_steps_per_s=a.scenes * a.steps / best)
  print(n, f"{1e3 * best / a.steps:.1f} ms per batch step, {a.scenes * a.steps / best:.0f} scene-steps/s", flush=True)
for n in res:
  print(f"{n} / base:", res[n]["ms_per_batch_step"] / res["base"]["ms_per_batch_step"])
json.dump(dict(res, args=vars(a), jax=jax.__version__), open(os.path.join(os.path.dirname(os.path.abspath(__file__)),
          a.out), "w"), indent=1)
