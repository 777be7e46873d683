"""Compare training runs: ``python -m experiments.compare RUN_DIR RUN_DIR [...] --out FIG.png``.

For an A/B of two settings (a reward rule, a learning rate) the questions are always the same: what differs between
the runs' configs, and how do their curves compare at the same iteration. This prints both, from each run folder's
``config.json`` and ``metrics.jsonl`` (what ``experiments.train`` writes), and saves the runs' learning curves in one
figure (``plots.compare_learning_curves``). With ``--eval LABEL=FILE.json`` (an ``experiments.evaluate`` result,
repeatable) the table gains those evaluations' target success, each at its checkpoint's iteration.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

import numpy as np

from experiments import configs as configs_lib
from experiments import plots
from experiments.evaluate import push_split

CONFIG = "config.json"
METRICS = "metrics.jsonl"


def load_run(folder: str) -> tuple[dict, list[dict]]:
  """A run folder's config and metric rows; a clear error where it is not a training run's folder."""
  for name in (CONFIG, METRICS):
    if not os.path.isfile(os.path.join(folder, name)):
      raise FileNotFoundError(f"{folder} has no {name}: pass the folder that `python -m experiments.train --out` "
                              "wrote (it holds config.json and metrics.jsonl)")
  with open(os.path.join(folder, CONFIG)) as f:
    config = json.load(f)
  rows = []
  with open(os.path.join(folder, METRICS)) as f:
    for n, line in enumerate(f, 1):
      if line.strip():
        try:
          rows.append(json.loads(line))
        except json.JSONDecodeError as e:
          raise ValueError(f"{folder}/{METRICS} line {n} is not JSON ({e.msg}); a run killed mid-write leaves a "
                           "torn last line: resume the run (it rewrites metrics from its checkpoint) or delete "
                           "the line") from None
  if not rows:
    raise ValueError(f"{folder}/{METRICS} is empty: train at least one chunk first")
  return config, rows


_ABSENT = "(absent: the run predates the setting)"
_GROUP = "(a group of settings)"  # where another run holds a plain value at the key


def _holds_group(tree: Any, dotted: str) -> bool:
  for key in dotted.split("."):
    if not isinstance(tree, dict) or key not in tree:
      return False
    tree = tree[key]
  return isinstance(tree, dict)


def _same_json(a: Any, b: Any) -> bool:
  """Values are the same where they print the same: 1 and 1.0, or true and 1, are two settings' values here."""
  return json.dumps(a) == json.dumps(b)


def config_differences(configs: list[dict]) -> dict[str, list[Any]]:
  """Dotted config keys whose values differ between the runs, each with every run's value.

  Each run is compared with the first (`configs.differences`, leaf by leaf); a key that differs anywhere lists
  every run's value (a run that agrees with the first at it has the first's). A setting added to the code after a
  run was written counts with the value the code had before it (`configs.BEFORE_ADDED`), else as ``(absent)``; a
  run that holds a group where another holds a plain value shows ``(a group of settings)`` there. The
  run's name is left out: it names the config, not a setting; so are the trees' ``_type`` tags."""
  trees = [configs_lib.as_before_added(c) for c in configs]
  against_first = [{k: (a, b) for k, a, b in configs_lib.differences(trees[0], t, leaves=True, same=_same_json)}
                   for t in trees[1:]]
  keys = sorted({k for d in against_first for k in d if k != "name" and k.rsplit(".", 1)[-1] != "_type"})
  out = {}
  for k in keys:
    first = next(d[k][0] for d in against_first if k in d)
    values = [first] + [d[k][1] if k in d else first for d in against_first]
    out[k] = [(_GROUP if _holds_group(tree, k) else _ABSENT) if v is configs_lib.MISSING else v
              for v, tree in zip(values, trees)]
  return out


def _window_mean(rows: list[dict], key: str, done: int, window: int, weight: str | None = None) -> float:
  """Mean of ``key`` over the last ``window`` of the first ``done`` iterations, weighted by ``weight``.

  Counts are 1-based, as a checkpoint's iteration (``done`` = 120: rows with ``iteration`` 95-119, 0-based)."""
  sel = [r for r in rows if done - window <= r["iteration"] < done]
  if not sel:
    return float("nan")
  values = np.array([r[key] for r in sel], float)
  weights = np.ones_like(values) if weight is None else np.array([r[weight] for r in sel], float)
  return float(np.sum(values * weights) / np.sum(weights)) if np.sum(weights) > 0 else float("nan")


def summary_table(labels: list[str], runs: list[list[dict]], window: int, at: int | None = None,
                  evaluations: dict[str, dict] | None = None) -> str:
  """Markdown table: each run's training rates over the last ``window`` of its first ``at`` iterations (default: as
  many as every run has done, so that the rows compare), then any evaluations. Iterations count from 1, as a
  checkpoint's."""
  at = min(int(r[-1]["iteration"]) + 1 for r in runs) if at is None else at
  lines = [f"Training metrics over iterations {max(1, at - window + 1)}-{at} (grasp rates weighted by grasps):", "",
           "| run | iterations | grasp success | target grasps per grasp | push ratio | predicted Q | loss |",
           "|---|---|---|---|---|---|---|"]
  for label, rows in zip(labels, runs):
    cells = [_window_mean(rows, "grasp_success", at, window, "num_grasps"),
             _window_mean(rows, "target_success", at, window, "num_grasps"),
             _window_mean(rows, "push_ratio", at, window), _window_mean(rows, "predicted_q", at, window),
             _window_mean(rows, "loss", at, window)]
    lines.append(f"| {label} | {int(rows[-1]['iteration']) + 1} | " + " | ".join(f"{c:.3f}" for c in cells) + " |")
  if evaluations:
    lines += ["", "| evaluation | checkpoint iteration | trials | target success | per scenario | mean actions "
              "| pushes / trial | success with / without a push |", "|---|---|---|---|---|---|---|---|"]
    # One scenario list for all: numbers in its order (named below the table); else each number named.
    names = [list(ev.get("scenarios", {})) for ev in evaluations.values()]
    shared = names[0] if names[0] and all(n == names[0] for n in names) else None
    for label, ev in evaluations.items():
      o, scenarios = ev["overall"], ev.get("scenarios", {})
      rates = [("-" if r.get("success_rate") is None else f"{100 * r['success_rate']:.0f} %", name)
               for name, r in scenarios.items()]
      per_scenario = (" / ".join(rate for rate, _ in rates) if shared else
                      ", ".join(f"{name} {rate}" for rate, name in rates)) or "-"
      mean = "-" if o.get("mean_actions") is None else f"{o['mean_actions']:.2f}"  # None: no trial succeeded
      lines.append(f"| {label} | {ev.get('iteration', '?')} | {len(scenarios)} scenario{'s' * (len(scenarios) != 1)}, "
                   f"{o['trials']} trials | {100 * o['success_rate']:.1f} % | {per_scenario} | {mean} "
                   f"| {o['pushes_per_trial']:.2f} | {push_split(o)} |")
    if shared:
      lines += ["", "Per scenario, in this order: " + ", ".join(shared) + "."]
  return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> dict:
  p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  p.add_argument("runs", nargs="+", help="run folders (each with config.json and metrics.jsonl)")
  p.add_argument("--labels", help="comma-separated labels, one per run (default: the folder names, or the paths "
                                   "where two share a name)")
  p.add_argument("--out", help="figure path (PNG); omitted: print only")
  p.add_argument("--window", type=int, default=25, help="moving-average window, iterations (default 25)")
  p.add_argument("--at", type=int, help="the table's last iteration, counted from 1 (default: the last one all runs reached)")
  p.add_argument("--eval", action="append", default=[], metavar="LABEL=FILE.json",
                 help="an experiments.evaluate result to list (repeatable)")
  args = p.parse_args(argv)
  if args.labels:
    labels = [label.strip() for label in args.labels.split(",")]
  else:  # the folder names, or the paths as given where two folders share a name
    names = [os.path.basename(os.path.normpath(r)) for r in args.runs]
    labels = names if len(set(names)) == len(names) else list(args.runs)
  if len(labels) != len(args.runs):
    p.error(f"--labels gives {len(labels)} labels for {len(args.runs)} runs: give one per run")
  if args.window < 1:
    p.error(f"--window must be >= 1, got {args.window}")
  if args.at is not None and args.at < 1:
    p.error(f"--at counts iterations from 1, got {args.at}")
  evaluations = {}
  for item in args.eval:
    label, sep, path = item.partition("=")
    if not sep or not path:
      p.error(f"--eval {item!r}: write LABEL=FILE.json")
    if label in evaluations:
      p.error(f"--eval label {label!r} is given twice: give each evaluation its own label")
    try:
      with open(path) as f:
        evaluations[label] = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
      p.error(f"--eval {label}: cannot read {path} ({e}); pass an experiments.evaluate result JSON")
  loaded = [load_run(r) for r in args.runs]
  if args.at is not None and args.at > min(int(m[-1]["iteration"]) + 1 for _, m in loaded):
    p.error(f"--at {args.at} is past the end of a run ({min(int(m[-1]['iteration']) + 1 for _, m in loaded)} "
            "iterations): the rows would not compare; pick at most that")
  configs, runs = [c for c, _ in loaded], [m for _, m in loaded]
  diff = config_differences(configs)
  print("Config differences:" if diff else "The configs are identical.")
  for key, values in diff.items():
    print(f"  {key}: " + "  |  ".join(f"{lab}: {v if v in (_ABSENT, _GROUP) else json.dumps(v)}"
                                     for lab, v in zip(labels, values)))
  table = summary_table(labels, runs, args.window, args.at, evaluations)
  print()
  print(table, end="")
  if args.out:
    plots.compare_learning_curves(dict(zip(labels, runs)), args.out, window=args.window)
    print(f"figure: {args.out}")
  return {"differences": diff, "table": table}


if __name__ == "__main__":
  main(sys.argv[1:])
