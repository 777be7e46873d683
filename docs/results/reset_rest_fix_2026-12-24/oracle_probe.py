"""The grasp oracle (experiments.oracle.run_oracle, its defaults: 20 trials, seed 0, SceneConfig()) on a variant model.

  .venv/bin/python docs/results/reset_rest_fix_2026-12-24/oracle_probe.py --variant roll --shapes cylinder disc
"""
import argparse, contextlib, json, os, sys
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import jax
import variants as V
from experiments import oracle

p = argparse.ArgumentParser()
p.add_argument("--variant", default="base", choices=["base", "roll", "pair"])
p.add_argument("--shapes", nargs="*", default=["cylinder"])
p.add_argument("--trials", type=int, default=20)
p.add_argument("--rolling", type=float, default=0.002)
a = p.parse_args()
ctx = {"base": contextlib.nullcontext(), "roll": V.round_condim6(a.rolling), "pair": V.round_table_pairs(a.rolling)}[a.variant]
with ctx:  # make_trial builds its model inside run_oracle
  res = oracle.run_oracle(a.shapes, a.trials, 0)
print(a.variant, {s: r["grasp_success"] for s, r in res.items()}, flush=True)
out = os.path.join(os.path.dirname(os.path.abspath(__file__)), f"oracle_{a.variant}.json")
json.dump(dict(variant=a.variant, args=vars(a), jax=jax.__version__, shapes=res), open(out, "w"), indent=1)
