"""Train the push-grasp DQN: ``python -m experiments.train --config NAME --out DIR [--set key=value ...]``.

Re-running the same command resumes from the newest checkpoint in ``DIR/checkpoints``.
The run folder gets ``config.json``, ``metrics.jsonl`` (one line per iteration),
checkpoints, learning-curve and Q-map figures, and ``summary.json`` (final
greedy grasp success next to a random-pixel policy's, both measured on the same
fresh scenes). A non-finite loss or a physics blow-up stops the run with the
iteration and the offending scene saved to ``DIR/failure_scene.npz``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Any, Callable

import numpy as np

from experiments import common
from experiments import configs as configs_lib
from experiments.common import (CACHE_ENV, device_info, enable_compilation_cache, next_chunk_would_overrun,
                                progress_line, write_json_atomic)

CHECKPOINTS = "checkpoints"
METRICS = "metrics.jsonl"


class TrainingFailure(RuntimeError):
  """Raised when the loop saw a non-finite loss or a physics blow-up."""


class RunFolderError(ValueError):
  """The run folder holds what this command cannot resume: another config's run or a corrupt checkpoint."""


def _truncate_metrics(path: str, iteration: int) -> None:
  """Drops metric lines of iterations >= ``iteration`` (written after the checkpoint we resume from)."""
  if not os.path.exists(path):
    return
  keep = []
  with open(path) as f:
    for line in f:
      line = line.strip()
      if not line:
        continue
      try:
        row = json.loads(line)
      except json.JSONDecodeError:
        break  # a half-written last line of a killed run
      if row.get("iteration", iteration) < iteration:
        keep.append(line)
  tmp = path + ".tmp"
  with open(tmp, "w") as f:
    f.write("".join(k + "\n" for k in keep))
  os.replace(tmp, path)


def _load_metrics(path: str) -> list[dict]:
  rows = []
  if os.path.exists(path):
    with open(path) as f:
      rows = [json.loads(line) for line in f if line.strip()]
  return rows


def run(
    cfg: configs_lib.RunConfig,
    out: str,
    env: Any = None,
    network: Any = None,
    log: Callable[[str], None] = print,
    on_chunk: Callable[[int], None] | None = None,
    time_limit_s: float | None = None,
) -> dict:
  """Trains (or resumes) ``cfg`` into the run folder ``out``; returns the summary dict.

  Args:
    cfg: a validated ``RunConfig``.
    out: run folder (created; resumed from if it holds checkpoints).
    env, network: optional world / Q-network objects (default: built from cfg).
    log: where progress lines go.
    on_chunk: called with the iteration after every chunk (after its checkpoint).
    time_limit_s: wall-clock budget of this call in seconds, setup, compile and restore included (what a job
      slot or a device lease allows): the run stops before a chunk that, at the last chunk's pace and with the
      last checkpoint write's time, would end past it (at least one chunk runs), checkpoints and writes its
      summary as if finished (``summary["stopped_early"]``); the same command resumes.
  """
  t_call = time.time()  # the time limit's origin: setup and compile count
  import jax

  from mjx_grasp import checkpoint as ckpt
  from mjx_grasp.agents import dqn

  os.makedirs(out, exist_ok=True)
  config_path = os.path.join(out, "config.json")
  config_dict = configs_lib.to_dict(cfg)
  ckpt_dir = os.path.join(out, CHECKPOINTS)
  resume_step = ckpt.latest_checkpoint_step(ckpt_dir)
  if resume_step is not None and os.path.exists(config_path):
    with open(config_path) as f:
      stored = json.load(f)
    current = json.loads(json.dumps(config_dict))
    added = configs_lib.added_since(stored, current)
    changed = [f"{key} (stored {old!r}, now {new!r})"
               for key, old, new in configs_lib.changed_since(stored, current)]
    if changed:
      raise RunFolderError(
          f"{out} holds a run of a different config, which differs at {'; '.join(changed[:6])}"
          f"{f' and {len(changed) - 6} more' if len(changed) > 6 else ''}; use another --out or the same "
          "config/overrides")
    if added:  # the run is the user's work: go on with it, and say what is new
      log(f"[train] warning: {out} was written before the settings {', '.join(added)} existed: resuming with "
          "this code's values for them")
  write_json_atomic(config_path, config_dict)

  trainer = dqn.make_train(cfg.train, env, network)
  hparams = configs_lib.make_hparams(cfg, trainer.env)
  t_compile = time.time()
  state = trainer.init(jax.random.PRNGKey(cfg.seed), hparams)
  metrics_path = os.path.join(out, METRICS)
  if resume_step is not None:
    try:
      state, meta = ckpt.restore_checkpoint(ckpt_dir, target=state, step=resume_step,
                                            added_fields=dqn.ADDED_FIELDS)
    except (ValueError, FileNotFoundError) as e:
      raise RunFolderError(f"{out} cannot be resumed: {e}") from e
    if meta.get("fields_not_in_checkpoint"):
      log(f"[train] warning: {ckpt_dir} was written before the runner state had "
          f"{', '.join(meta['fields_not_in_checkpoint'])}: resuming with fresh values for them")
    _truncate_metrics(metrics_path, int(state.iteration))
    log(f"[train] resumed {cfg.name} from {ckpt_dir} at iteration {int(state.iteration)}")
  elif os.path.exists(metrics_path):
    os.remove(metrics_path)  # a run killed before its first checkpoint starts over

  total = cfg.train.num_iterations
  scenes = cfg.train.num_scenes
  start_iteration = int(state.iteration)
  t_start = time.time()
  first_chunk_s = None
  save_s = 0.0  # the last checkpoint write's seconds (a paper-size replay takes tens of them)
  with open(metrics_path, "a") as mf:
    while int(state.iteration) < total:
      t0 = time.time()
      state, metrics = trainer.run_chunk(state, hparams)
      metrics = jax.device_get(metrics)
      iteration = int(state.iteration)
      dt = time.time() - t0
      first = first_chunk_s is None
      if first:
        first_chunk_s = dt  # includes the compile
      n = cfg.train.iterations_per_chunk
      for i in range(n):
        row = {"iteration": iteration - n + i, **{k: float(np.asarray(v)[i]) for k, v in metrics.items()}}
        mf.write(json.dumps(row) + "\n")
      mf.flush()
      failure = jax.device_get(state.failure)
      tolerated = int(failure.reason) == 2 and not cfg.train.stop_on_physics_failure
      path = os.path.join(out, "failure_scene.npz")
      if bool(failure.failed) and tolerated:
        if not os.path.exists(path):
          np.savez(path, **dqn.scene_snapshot(failure))
          log(f"[train] warning: physics blow-up at iteration {int(failure.iteration)}, scene "
              f"{int(failure.scene)}: primitive undone, episode reset, no learning from it (scene saved in {path}; "
              "set train.stop_on_physics_failure=True to stop instead)")
      elif bool(failure.failed):
        np.savez(path, **dqn.scene_snapshot(failure))
        reason = dqn.FAILURE_REASONS.get(int(failure.reason), "unknown")
        raise TrainingFailure(
            f"training stopped: {reason} at iteration {int(failure.iteration)}, scene {int(failure.scene)} "
            f"(-1 = a replayed sample); the scene state and action are saved in {path}"
        )
      rate = n * scenes / max(dt, 1e-9)
      eta = (total - iteration) * scenes / max(rate, 1e-9)
      log(progress_line("train", iteration, total, rate, eta, metrics, includes_compile=first))
      # Stop before a chunk that would end (with the checkpoint written after it) past the budget.
      out_of_time = iteration < total and next_chunk_would_overrun(time_limit_s, t_call, None if first else dt,
                                                                   after_s=save_s)
      if iteration % cfg.checkpoint_every == 0 or iteration == total or out_of_time:
        t_save = time.time()
        ckpt.save_checkpoint(ckpt_dir, iteration, state,
                             {"config": cfg.name, "iteration": iteration}, keep=cfg.keep_checkpoints)
        save_s = time.time() - t_save
      if on_chunk is not None:
        on_chunk(iteration)
      if out_of_time:
        log(f"[train] time limit of {time_limit_s:.0f} s: another chunk would pass it; stopped at iteration "
            f"{iteration}/{total}, checkpointed; run the same command again to continue")
        break
  wall = time.time() - t_start
  done_iterations = int(state.iteration)
  steady_iterations = done_iterations - start_iteration - cfg.train.iterations_per_chunk  # after the compile

  summary: dict[str, Any] = {
      "config": cfg.name,
      "iterations": done_iterations,
      "iterations_planned": total,
      "stopped_early": done_iterations < total,
      "scenes": scenes,
      "actions": done_iterations * scenes,
      "actions_per_s_after_first_chunk": (steady_iterations * scenes / max(wall - first_chunk_s, 1e-9)
                                          if steady_iterations > 0 else None),
      "wall_s_this_process": wall,
      "first_chunk_s_incl_compile": first_chunk_s,
      "setup_s": t_start - t_compile,
      "device": device_info(),
  }
  rows = _load_metrics(metrics_path)
  if rows:
    tail = rows[-max(1, len(rows) // 10):]
    summary["train_last10pct"] = {
        k: float(np.mean([r[k] for r in tail])) for k in ("grasp_success", "target_success", "push_ratio", "loss")
    }
  if cfg.eval_iterations > 0:
    t_eval = time.time()
    summary.update(evaluate_policies(trainer, state, hparams, cfg.eval_iterations))
    summary["wall_s_evaluation"] = time.time() - t_eval
  try:
    from experiments import plots

    figures = [plots.learning_curves(rows, os.path.join(out, "learning_curves.png"), title=cfg.name)]
    if cfg.q_map_figures > 0:
      figures.append(plots.q_maps(trainer, state, os.path.join(out, "q_maps.png"), cfg.q_map_figures))
    summary["figures"] = figures
  except ImportError as e:  # matplotlib missing: the run itself is still complete
    summary["figures_error"] = str(e)
  write_json_atomic(os.path.join(out, "summary.json"), summary)
  log(f"[train] done: {json.dumps({k: v for k, v in summary.items() if k.startswith('eval') or k == 'grasp_success_vs_random'})}")
  return summary


def evaluate_policies(trainer, state, hparams, iterations: int) -> dict:
  """Greedy policy vs random primitive-and-pixel for one run (`common.evaluate_policies`), as floats."""
  import jax

  out = common.evaluate_policies(trainer.run_chunk, state, hparams, iterations, trainer.config.iterations_per_chunk,
                                 trainer.config.num_scenes)
  return jax.tree.map(lambda x: x.item(), out)


def main(argv: list[str] | None = None) -> int:
  parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("--config", required=True, choices=sorted(configs_lib.CONFIGS))
  parser.add_argument("--out", required=True, help="run folder (resumed if it holds checkpoints)")
  parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                      help="override a config field (dotted path or alias), repeatable")
  parser.add_argument("--time-limit-s", type=float, default=None,
                      help="wall budget of the command in seconds, compile included: stops (checkpointed, summarised) before "
                           "a chunk that would end past it; rerunning resumes")
  args = parser.parse_args(argv)
  cache = enable_compilation_cache()
  if cache:
    print(f"[train] compilation cache: {cache} ({CACHE_ENV}=off turns it off)", flush=True)
  try:
    if args.time_limit_s is not None and args.time_limit_s <= 0:
      raise ValueError(f"--time-limit-s must be > 0 seconds, got {args.time_limit_s}")
    cfg = configs_lib.get_config(args.config, args.overrides)
  except ValueError as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  try:
    run(cfg, args.out, time_limit_s=args.time_limit_s)
  except RunFolderError as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  except TrainingFailure as e:
    print(f"error: {e}", file=sys.stderr)
    return 3
  return 0


if __name__ == "__main__":
  sys.exit(main())
