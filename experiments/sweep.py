"""Hyper-parameter sweep: all runs vmapped side by side, sharing one compiled program.

``python -m experiments.sweep --config NAME --out DIR --seeds N --lr a b ... [--gamma g ...] [--set k=v ...]``

Every (seed, lr, gamma) combination is a run; all runs go through the
trainer's init and chunk vmapped (``experiments.common.train_runs``), so they
share one compile and one device program, with a progress line per chunk.
Per-run metrics go to ``DIR/run_XXX/metrics.jsonl``; a table of the runs
(last 10 % of training, and, as ``experiments.train`` reports it, each trained
greedy policy against random pixels for the config's ``eval_iterations``
through the same compiled chunk; ``--set eval_iterations=0`` skips it) to
``DIR/summary.md`` and ``DIR/summary.json``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import sys
import time
from typing import Any

import numpy as np

from experiments import configs as configs_lib
from experiments.common import device_info, enable_compilation_cache, train_runs, write_json_atomic


def sweep(cfg: configs_lib.RunConfig, out: str, seeds: int, lrs: list[float], gammas: list[float] | None = None,
          env: Any = None, network: Any = None, log=print) -> dict:
  """Runs the grid; returns the summary dict (also written to ``out``)."""
  import dataclasses

  import jax

  from mjx_grasp.agents import dqn

  if seeds < 1:
    raise ValueError(f"--seeds must be >= 1, got {seeds}")
  gammas = list(gammas) if gammas else [cfg.hparams.gamma]
  if not lrs:
    raise ValueError("--lr needs at least one learning rate")
  grid = list(itertools.product(range(seeds), lrs, gammas))
  for _, lr, gamma in grid:  # validate every setting before compiling
    configs_lib.validate(dataclasses.replace(cfg, hparams=dataclasses.replace(cfg.hparams, learning_rate=lr,
                                                                               gamma=gamma)))
  trainer = dqn.make_train(cfg.train, env, network)
  per_run = [configs_lib.make_hparams(
      dataclasses.replace(cfg, hparams=dataclasses.replace(cfg.hparams, learning_rate=lr, gamma=gamma)), trainer.env)
      for _, lr, gamma in grid]
  hparams = jax.tree.map(lambda *xs: jax.numpy.stack(xs), *per_run)
  rngs = jax.numpy.stack([jax.random.PRNGKey(cfg.seed + s) for s, _, _ in grid])
  t0 = time.time()
  states, metrics, run_info = train_runs(trainer, rngs, hparams, label="sweep", eval_iterations=cfg.eval_iterations,
                                         log=log)
  wall = time.time() - t0 - run_info.get("wall_s_evaluation", 0.0)  # training, compile included
  os.makedirs(out, exist_ok=True)
  rows = []
  for i, (seed, lr, gamma) in enumerate(grid):
    run_dir = os.path.join(out, f"run_{i:03d}")
    os.makedirs(run_dir, exist_ok=True)
    with open(os.path.join(run_dir, "metrics.jsonl"), "w") as f:
      for t in range(cfg.train.num_iterations):
        f.write(json.dumps({"iteration": t, **{k: float(v[i, t]) for k, v in metrics.items()}}) + "\n")
    tail = slice(cfg.train.num_iterations - max(1, cfg.train.num_iterations // 10), None)
    grasps = metrics["num_grasps"][i, tail]
    rows.append({
        "run": i, "seed": cfg.seed + seed, "learning_rate": lr, "gamma": gamma,
        "grasp_success": float(np.sum(metrics["grasp_success"][i, tail] * grasps) / max(np.sum(grasps), 1.0)),
        "target_success": float(np.sum(metrics["target_success"][i, tail] * grasps) / max(np.sum(grasps), 1.0)),
        "loss": float(np.mean(metrics["loss"][i, tail])),
        "final_loss": float(metrics["loss"][i, -1]),
        "finite": bool(np.all(np.isfinite(metrics["loss"][i]))),
    })
    if "evaluation" in run_info:  # the trained greedy policy against random pixels, as experiments.train reports
      ev = run_info["evaluation"]
      rows[-1].update({f"eval_{p}": {k: v[i] for k, v in ev[f"eval_{p}"].items()} for p in ("greedy", "random_pixel")})
      rows[-1]["grasp_success_vs_random"] = ev["grasp_success_vs_random"][i]
  summary = {"config": cfg.name, "runs": rows, "wall_s_incl_compile": wall, "eval_iterations": cfg.eval_iterations,
             "wall_s_evaluation": run_info.get("wall_s_evaluation"),
             "actions_per_s_after_first_chunk": run_info["actions_per_s_after_first_chunk"],
             "device": device_info()}
  write_json_atomic(os.path.join(out, "summary.json"), summary)
  evaluated = "eval_greedy" in rows[0]
  lines = ["| run | seed | lr | gamma | grasp success | target success | loss (last 10 %) |"
           + (" greedy grasp success | random-pixel grasp success | greedy push ratio |" if evaluated else ""),
           "|---|---|---|---|---|---|---|" + ("---|---|---|" if evaluated else "")]
  lines += [f"| {r['run']} | {r['seed']} | {r['learning_rate']:g} | {r['gamma']:g} | {r['grasp_success']:.3f} | "
            f"{r['target_success']:.3f} | {r['loss']:.4f} |"
            + (f" {r['eval_greedy']['grasp_success']:.3f} | {r['eval_random_pixel']['grasp_success']:.3f} | "
               f"{r['eval_greedy']['push_ratio']:.2f} |" if evaluated else "") for r in rows]
  with open(os.path.join(out, "summary.md"), "w") as f:
    f.write(f"Sweep of config `{cfg.name}`: {len(grid)} runs vmapped side by side, {wall:.1f} s incl. compile "
            f"on {summary['device']['name']}. Grasp and target success: training's last 10 % of iterations"
            + (f"; greedy and random-pixel: {cfg.eval_iterations} iterations of each policy after training, no "
               "learning" if evaluated else "") + "\n\n" + "\n".join(lines) + "\n")
  log("\n".join(lines))
  return summary


def main(argv: list[str] | None = None) -> int:
  parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("--config", required=True, choices=sorted(configs_lib.CONFIGS))
  parser.add_argument("--out", required=True)
  parser.add_argument("--seeds", type=int, default=1)
  parser.add_argument("--lr", type=float, nargs="+", required=True)
  parser.add_argument("--gamma", type=float, nargs="+", default=None)
  parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
  args = parser.parse_args(argv)
  enable_compilation_cache()
  try:
    cfg = configs_lib.get_config(args.config, args.overrides)
    sweep(cfg, args.out, args.seeds, args.lr, args.gamma)
  except ValueError as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  return 0


if __name__ == "__main__":
  sys.exit(main())
