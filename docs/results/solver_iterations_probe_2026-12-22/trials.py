"""(Adapted from docs/results/timestep_probe_2026-12-22/arch_trials.py.) Per-trial outcomes of the grasp oracle for some shapes (default: arch), default vs fewer solver iterations.

Rebuilds exactly the oracle's trials (experiments.oracle.make_trial, same seeding: fold_in(PRNGKey(seed), shape
index), 60 settle steps) and prints each trial's success, finger gap, rise, tool error and physics_ok.
Usage (repo root): .venv/bin/python docs/results/solver_iterations_probe_2026-12-22/trials.py [--shape arch]
  [--seed 0] [--trials 20] [--variants base,it3] [--settle 60] [--json OUT]
"""
import argparse
import dataclasses
import json
import time

import jax
import numpy as np

from experiments import oracle
from experiments.common import enable_compilation_cache
from mjx_grasp.push_grasp import objects

VARIANTS = {
    "base": [],
    "it4": ["scene.iterations=4"],
    "it3": ["scene.iterations=3"],
    "it2": ["scene.iterations=2"],
    "it3_ls3": ["scene.iterations=3", "scene.ls_iterations=3"],
}

p = argparse.ArgumentParser()
p.add_argument("--shape", default="arch", help="one shape or a comma-separated list")
p.add_argument("--seed", type=int, default=0)
p.add_argument("--trials", type=int, default=20)
p.add_argument("--variants", default="base,it3")
p.add_argument("--settle", type=int, default=60, help="settle steps (the oracle: 60)")
p.add_argument("--json", default=None)
a = p.parse_args()
enable_compilation_cache()  # as the oracle: its compiled trials are reused
out = {}
for shape in a.shape.split(","):
  i = objects.SHAPES.index(shape)  # the oracle's index for its default (all-shape) run
  out[shape] = {}
  for name in a.variants.split(","):
    cfg, pcfg = oracle.world_configs(VARIANTS[name])
    cfg = dataclasses.replace(cfg, object_pool=(shape,))
    _, _, fn = oracle.make_trial(shape, cfg, pcfg, a.settle, 0.05, np.pi / 4)
    rngs = jax.random.split(jax.random.fold_in(jax.random.PRNGKey(a.seed), i), a.trials)
    t0 = time.perf_counter()
    r = {k: np.asarray(v).tolist() for k, v in jax.device_get(fn(rngs)).items()}
    r["seconds_incl_compile"] = time.perf_counter() - t0
    out[shape][name] = r
    s = np.asarray(r["grasp_success"])
    print(f"[{name}] {shape} seed {a.seed} settle {a.settle}: success {s.sum()}/{len(s)} = {s.mean():.4f}; physics_ok "
          f"{np.mean(r['physics_ok']):.4f}; tool err max {1e3 * max(r['tool_error']):.1f} mm; mean gap "
          f"{1e3 * np.mean(r['finger_gap']):.1f} mm; mean rise {1e3 * np.mean(r['rise']):.1f} mm "
          f"({r['seconds_incl_compile']:.1f} s incl compile)", flush=True)
    for t in range(a.trials):
      flag = "" if r["grasp_success"][t] else "   <-- FAIL"
      if a.trials <= 20 or not r["grasp_success"][t]:
        print(f"  trial {t:3d} success {int(r['grasp_success'][t])} gap {1e3 * r['finger_gap'][t]:6.1f} mm "
              f"rise {1e3 * r['rise'][t]:6.1f} mm tool err {1e3 * r['tool_error'][t]:4.1f} mm "
              f"ok {int(r['physics_ok'][t])}{flag}", flush=True)
if a.json:
  json.dump({"shapes": a.shape.split(","), "seed": a.seed, "settle_steps": a.settle, "trials": a.trials, "variants": VARIANTS, "results": out},
            open(a.json, "w"), indent=1)
