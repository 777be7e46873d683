"""The physics bench (``python -m experiments.bench --suite physics``) with only some of its stages timed.

Same arguments, same settling and same timing (`experiments.benchmarks.physics.time_variant`, best of ``--repeats``
calls); ``--stages`` keeps the listed stages of its `_stage_functions` (the ``rollout``, the scene steps/s figure,
is always timed). On the 2-core CPU each stage of each variant costs a compile of about a minute, so timing all 8 for
4 variants twice (both orders) did not fit the probe's time; the solver and the rollout are the figures it needs.
Usage: physics_stages.py --stages solver --batch 16 --pool ... --variants 'default;iterations=3' --json OUT
"""

from __future__ import annotations

import argparse
import json
import sys

from experiments.benchmarks import physics
from experiments.common import device_info, write_json_atomic


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(description=__doc__)
  physics.add_arguments(parser)
  parser.add_argument("--stages", default="solver",
                      help=f"comma-separated subset of {physics.STAGES[:-1]} (rollout always runs)")
  parser.add_argument("--settle-default", action="store_true",
                      help="settle every variant's batch with the default SceneConfig's solver settings (the pool's "
                           "scene, iterations/ls_iterations at their defaults), so that all variants are timed on "
                           "the same states; the bench settles each with its own")
  parser.add_argument("--json", default=None)
  args = parser.parse_args(argv)
  keep = [s.strip() for s in args.stages.split(",") if s.strip()]
  unknown = set(keep) - set(physics.STAGES[:-1])
  if unknown:
    parser.error(f"--stages: unknown {sorted(unknown)}")
  all_stages = physics._stage_functions
  physics._stage_functions = lambda m: {k: v for k, v in all_stages(m).items() if k in keep}
  if args.settle_default:
    import types
    import dataclasses
    from mujoco import mjx
    from experiments.benchmarks.env import scene_config
    from mjx_grasp.push_grasp import scene
    base = scene_config(args)
    default_m = mjx.put_model(scene.build_model(base)[0])

    def settle(m, d, steps, layout):  # the bench's settle, with the default physics (same layout: solver opts only)
      del m
      return scene.settle(default_m, d, steps, layout)

    proxy = types.SimpleNamespace(**{k: getattr(scene, k) for k in dir(scene) if not k.startswith("__")})
    proxy.settle = settle
    physics.scene = proxy
    for text in args.variants.split(";"):
      cfg, _ = physics.parse_variant(text, base)
      changed = {f.name for f in dataclasses.fields(cfg) if getattr(cfg, f.name) != getattr(base, f.name)}
      if changed - {"iterations", "ls_iterations"}:
        parser.error(f"--settle-default: variant {text!r} changes {sorted(changed)}; only solver iterations may differ")
  result = {"suite": "physics", "settle_default": bool(args.settle_default), "stages_timed": keep + ["rollout"], "device": device_info(), **physics.run(args)}
  print(json.dumps(result, indent=2, default=str))
  if args.json:
    write_json_atomic(args.json, result)
  return 0


if __name__ == "__main__":
  sys.exit(main())
