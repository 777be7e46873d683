"""Where a push-grasp physics step's time goes: ``python -m experiments.bench --suite physics``.

On an H100 (2026-12-22, README) a batched physics step of the 7-object scene cost 24 ms at 32 scenes and 183 ms at
256 with MJX's own cone Hessian (~1,300-1,400 scene steps/s whatever the batch, the speed of the 2-core CPU), and
4.8 ms at 256 with the library's (53k steps/s; 112k at 4,096 scenes, still 9x short of the goal). This suite
splits one step into MJX's stages and times each on its own, for each of several physics settings
(``--variants``), so that one device call says which stage scales with the batch and whether another solver,
cone or cone Hessian (``cone=elliptic,cone_hessian=dense``: MJX's own for elliptic cones, see `mjx_grasp.mjx_solver`;
pyramidal cones, the default since 2026-12-24, always run MJX's own) or contact cap
(``max_contacts=64``: MJX keeps the deepest 64 contacts, the constraint and solver stages shrink;
``max_geom_pairs``: its broad phase) changes it:

  smooth      kinematics, centres of mass, composite inertia, mass-matrix factorisation
  collision   every candidate geom pair's contacts (MJX computes all of them, near or not)
  constraint  the contact and limit constraint rows (Jacobians, impedances)
  dynamics    velocity terms, actuation, smooth acceleration
  solver      the constraint solver (Newton: an nv x nv Cholesky per iteration)
  integrate   the integrator (implicitfast: another Cholesky)
  step        the whole ``mjx.step``, for comparison with the stages' sum
  rollout     ``--reps`` steps in one ``lax.scan``, as `scene.settle` and the primitives run them (per step)

Each stage is one jitted, vmapped call on the same settled scene batch, and the best of ``--repeats`` calls is
reported (``--stages`` picks some: each compiles a program of its own, so ``--stages rollout`` compares variants
in a fraction of the time). (Not a scan of the stage: a stage whose output does not feed its own input is
loop-invariant, and XLA hoists it out of the loop.) The stages are MJX's own functions (``mujoco.mjx._src``,
private API: this is a diagnostic, pinned to the mujoco version it prints).
"""

from __future__ import annotations

import argparse
import dataclasses
import typing

import jax
import mujoco
import numpy as np
from mujoco import mjx

from experiments.benchmarks.env import _best_time, dropped_scenes, scene_config
from mjx_grasp import mjx_solver
from mjx_grasp.push_grasp import scene

STAGES = ("smooth", "collision", "constraint", "dynamics", "solver", "integrate", "step", "rollout")


def add_arguments(parser: argparse.ArgumentParser) -> None:
  parser.add_argument("--batch", type=int, default=16, help="scenes in a batch")
  parser.add_argument("--objects", type=int, default=7, help="objects per scene (the rest of the pool parked)")
  parser.add_argument("--pool", default=None,
                      help="comma-separated object pool (default: one slot per shape of the block set)")
  parser.add_argument("--variants", default="default",
                      help="';'-separated physics settings, each 'default' or comma-separated SceneConfig "
                           "key=value overrides, e.g. 'default;solver=CG;cone=elliptic;iterations=2'")
  parser.add_argument("--settle-steps", type=int, default=200, help="physics steps before timing (contacts form)")
  parser.add_argument("--reps", type=int, default=20, help="physics steps of the timed rollout (one lax.scan)")
  parser.add_argument("--repeats", type=int, default=5, help="timed calls per figure (the best is reported)")
  parser.add_argument("--stages", default=",".join(STAGES),
                      help="comma-separated stages to time (default all); each compiles a program of its own, so "
                           "'rollout' alone compares variants in a fraction of the time")
  parser.add_argument("--seed", type=int, default=0)


HESSIANS = ("blocked", "dense")


def _field_kinds() -> dict[str, tuple[type, bool]]:
  """SceneConfig field -> (its value type, whether it may be None), from the annotations (``int | None``: int)."""
  kinds = {}
  for name, hint in typing.get_type_hints(scene.SceneConfig).items():
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    optional = type(None) in typing.get_args(hint)
    kinds[name] = (args[0] if optional and len(args) == 1 else hint, optional)
  return kinds


def parse_variant(text: str, base: scene.SceneConfig) -> tuple[scene.SceneConfig, str]:
  """'default' or 'key=value,key=value' applied to ``base``: SceneConfig fields of type int, float or str (``none``
  for one that may be None, e.g. max_contacts=none), and
  ``cone_hessian`` (blocked, the library's, or dense, MJX's own; `mjx_grasp.mjx_solver`). Returns (config, hessian)."""
  text = text.strip()
  if text in ("", "default"):
    return base, "blocked"
  kinds = _field_kinds()
  changes, hessian = {}, "blocked"
  for item in text.split(","):
    key, sep, value = (part.strip() for part in item.partition("="))
    if sep and key == "cone_hessian":
      if value not in HESSIANS:
        raise ValueError(f"--variants: cone_hessian={value!r}; choose {' or '.join(HESSIANS)}")
      hessian = value
      continue
    if not sep or key not in kinds:
      raise ValueError(f"--variants: {item!r} is not KEY=VALUE with KEY a SceneConfig field or cone_hessian "
                       f"(e.g. solver=CG, cone=elliptic, iterations=2, cone_hessian=dense)")
    kind, optional = kinds[key]
    if kind not in (int, float, str):
      raise ValueError(f"--variants: {key} is not a number or a string setting; set it in a config instead")
    if optional and value.lower() == "none":
      changes[key] = None
      continue
    try:
      changes[key] = kind(value)
    except ValueError:
      raise ValueError(f"--variants: {key} must be {'an integer' if kind is int else 'a number'}, "
                       f"got {value!r}") from None
  return dataclasses.replace(base, **changes), hessian  # SceneConfig checks the values


def _stage_functions(m: mjx.Model) -> dict:
  from mujoco.mjx._src import collision_driver, constraint, forward, smooth, solver

  def smooth_part(d):
    for fn in (smooth.kinematics, smooth.com_pos, smooth.camlight, smooth.tendon, smooth.crb,
               smooth.tendon_armature, smooth.factor_m):
      d = fn(m, d)
    return d

  def dynamics(d):
    d = forward.fwd_velocity(m, d)
    d = forward.fwd_actuation(m, d)
    return forward.fwd_acceleration(m, d)

  integrators = {mujoco.mjtIntegrator.mjINT_EULER: forward.euler,
                 mujoco.mjtIntegrator.mjINT_IMPLICITFAST: forward.implicit}
  integrate = integrators[int(m.opt.integrator)]
  return {
      "smooth": smooth_part,
      "collision": lambda d: collision_driver.collision(m, d),
      "constraint": lambda d: smooth.transmission(m, constraint.make_constraint(m, d)),
      "dynamics": dynamics,
      "solver": lambda d: solver.solve(m, d),
      "integrate": lambda d: integrate(m, d),
      "step": lambda d: mjx.step(m, d),
  }


def parse_stages(text: str) -> tuple[str, ...]:
  stages = tuple(s.strip() for s in text.split(",") if s.strip())
  unknown = [s for s in stages if s not in STAGES]
  if unknown or not stages:
    raise ValueError(f"--stages {text!r}: {', '.join(unknown) or 'none given'} not among {', '.join(STAGES)}")
  return stages


def time_variant(cfg: scene.SceneConfig, hessian: str, args) -> dict:
  """Settles a batch with the process's default cone Hessian, then times each stage traced with ``hessian``'s."""
  model, layout = scene.build_model(cfg)
  m = mjx.put_model(model)
  b = args.batch
  settle = jax.jit(jax.vmap(lambda d: mjx.forward(m, scene.settle(m, d, args.settle_steps, layout))))
  keys = jax.random.split(jax.random.PRNGKey(args.seed), b)
  data = jax.block_until_ready(settle(dropped_scenes(cfg, model, layout, args.objects, keys)))
  mjx_solver.install(hessian == "blocked")
  impl = data._impl
  touching = np.asarray(scene.touching_contacts(data))  # (b,)
  out = {"cone_hessian": "blocked" if mjx_solver.installed() else "dense", "ncon": int(impl.contact.dist.shape[-1]),
         "nefc": int(impl.efc_J.shape[-2]), "nv": int(model.nv), "contacts_touching_mean": float(np.mean(touching)),
         "contacts_touching_max": int(touching.max(initial=0)),
         # scenes whose contact slots all touch (scene.contacts_saturated): a max_contacts cap too low for them
         "saturated_scenes": int(np.asarray(jax.vmap(scene.contacts_saturated)(data)).sum()),
         "ms_per_batched_step": {}}
  stages = _stage_functions(m)
  stages["rollout"] = lambda d: jax.lax.scan(lambda c, _: (mjx.step(m, c), None), d, None, length=args.reps)[0]
  for name in parse_stages(args.stages):
    fn = stages[name]
    seconds = _best_time(jax.jit(jax.vmap(fn)), data, repeats=args.repeats) / (args.reps if name == "rollout" else 1)
    out["ms_per_batched_step"][name] = 1e3 * seconds
    print(f"  {name:<10} {1e3 * seconds:9.3f} ms per batched step ({b} scenes)", flush=True)
  timed = out["ms_per_batched_step"]
  parts = [k for k in STAGES if k not in ("step", "rollout")]
  # The sum of MJX's stages, for comparison with a whole step: only meaningful when every stage was timed.
  out["stages_sum_ms"] = sum(timed[k] for k in parts) if all(k in timed for k in parts) else None
  out["scene_steps_per_s"] = b / (timed["rollout"] / 1e3) if "rollout" in timed else None
  return out


def run(args) -> dict:
  base = scene_config(args)
  if args.reps < 1 or args.repeats < 1:
    raise ValueError("--reps and --repeats must be >= 1")
  parse_stages(args.stages)
  variants = [v.strip() or "default" for v in args.variants.split(";")]
  parsed = [parse_variant(v, base) for v in variants]  # every variant checked before anything compiles
  result = {"batch": args.batch, "objects": args.objects, "pool": list(base.object_pool),
            "mujoco_version": mujoco.__version__, "reps": args.reps, "variants": {}}
  for text, (cfg, hessian) in zip(variants, parsed):
    print(f"[physics] {text}: batch {args.batch}, {args.objects} objects", flush=True)
    try:
      r = time_variant(cfg, hessian, args)
    finally:  # the default back
      mjx_solver.install_default()
    rate = f"{r['scene_steps_per_s']:,.0f} scene steps/s" if r["scene_steps_per_s"] else "rollout not timed"
    print(f"[physics] {text}: {rate}; ncon {r['ncon']} "
          f"({r['contacts_touching_mean']:.1f} touching, at most {r['contacts_touching_max']}), nefc {r['nefc']}"
          + (f"; every contact slot touching in {r['saturated_scenes']} scenes: raise max_contacts"
             if r["saturated_scenes"] else ""), flush=True)
    result["variants"][text] = r
  return result
