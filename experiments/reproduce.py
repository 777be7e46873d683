"""Reproduce the paper's evaluation: baselines, ablations, tables and figures.

``python -m experiments.reproduce --out DIR [--preset paper|cpu|smoke] [--methods ...] [--seeds 3] [--trials 20]
[--time-limit-s S]``

For every method (a named trainer config, see ``METHODS``) all seeds train side
by side, vmapped (``experiments.common.train_runs``: one compiled program for
init and one for a chunk, a progress line per chunk, an optional time limit per
method); the trained parameters of every seed are then
evaluated greedily on each scenario set (hard, easy, and random generator
scenes) in one jitted batch per seed. Writes into DIR:

* ``results.json``: every number below, per method and seed, with the device;
* ``tables.md``: the paper's Table 2 (target-grasp success per hard scenario),
  Table 3 (mean actions per hard scenario), Table 4 (ablation), a Table 5-like
  training table, overall results per scenario set and how the trials ended,
  as mean +- std over seeds, with what each column means;
* ``training_curves.png``: the training curves of all methods (the paper's
  Fig. 5);
* ``policies/<method>/seed_<s>/``: each trained policy, saved before it is
  evaluated, as a run folder for ``experiments.evaluate --checkpoint``; a
  method of the same configuration as another (``same_as``) is a link to it.

``--preset`` scales every method down alike (``cpu``: the ``cpu`` config's
small network, 64 x 64 heightmaps and few iterations; ``smoke``: a few
iterations of a tiny net, for tests) so that the comparison stays fair.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from typing import Any, Callable

import numpy as np

from experiments import configs as configs_lib
from experiments.common import device_info, enable_compilation_cache, train_runs, write_json_atomic
from experiments.evaluate import check_workspace, ends_summary, save_policy, scenario_evaluator

# Method -> (base config name, what it is). The paper's Table 2 compares the
# first four; Table 4 ablates attention and the dense reward.
METHODS = {
    "grasping_only": ("grasping_only", "Grasping-only: grasp Q map only, never pushes"),
    "vpg_target": ("vpg_target", "VPG-Target: VPG's colour and depth trunks, target mask, VPG's sparse reward"),
    "git": ("git", "GIT-style: dense reward with GIT's grasp-on-target rule, no attention, one shared trunk"),
    "ours": ("ours", "Ours (paper): attention (CAM) + dense reward, two networks"),
    "ablation_dense_no_attention": ("ablation_dense_no_attention", "dense reward without attention"),
    "ablation_neither": ("ablation_neither", "neither attention nor dense reward"),
}
TABLE2_METHODS = ("grasping_only", "vpg_target", "git", "ours")
ABLATION_METHODS = ("ours", "ablation_dense_no_attention", "ablation_neither")

# What a preset keeps from its base config: network size, heightmap, batch and
# schedule (the trunk arch too). The method-defining fields (the reward's rules: all of its RewardConfig but the
# geometry; cam, shared trunk, head, streams, grasping_only) come from the method's own config.
METHOD_FIELDS_NETWORK = ("cam", "shared_trunk", "head", "streams")
REWARD_GEOMETRY_FIELDS = ("workspace_size", "num_rotations", "push_length")


def method_config(method: str, preset: str, overrides: list[str]) -> configs_lib.RunConfig:
  """The method's config at the preset's scale."""
  if method not in METHODS:
    raise ValueError(f"unknown method {method!r}; use one of {list(METHODS)}")
  cfg = configs_lib.get_config(METHODS[method][0])
  if preset != "paper":
    base = configs_lib.get_config(preset)
    net = dataclasses.replace(base.train.network, **{f: getattr(cfg.train.network, f)
                                                     for f in METHOD_FIELDS_NETWORK})
    # The method's reward rules, with the preset's geometry (workspace, rotations, push length must match its world).
    reward = dataclasses.replace(cfg.train.env.reward, **{f: getattr(base.train.env.reward, f)
                                                         for f in REWARD_GEOMETRY_FIELDS})
    env = dataclasses.replace(base.train.env, reward=reward)
    train = dataclasses.replace(base.train, network=net, env=env,
                                grasping_only=cfg.train.grasping_only)
    cfg = dataclasses.replace(base, name=cfg.name, train=train)
  cfg = configs_lib.apply_overrides(cfg, configs_lib.parse_overrides(overrides))
  configs_lib.validate(cfg)
  return cfg


def _random_scenarios(env_cfg: Any, count: int, num_objects: int, seed: int):
  """Random generator scenes, settled by physics, as slot arrays (S, ...)."""
  import jax

  from mjx_grasp.push_grasp import env as env_lib

  env = env_lib.PushGraspEnv(dataclasses.replace(env_cfg, num_objects=num_objects, scenario_dir=""))
  states = jax.jit(jax.vmap(env.reset, in_axes=(0, None)))(
      jax.random.split(jax.random.PRNGKey(seed), count), num_objects)
  from mjx_grasp.push_grasp import scene as scene_lib

  pos, quat = jax.vmap(lambda d: scene_lib.object_poses(env.layout, d))(states.data)
  return tuple(np.asarray(x) for x in (pos, quat, states.slot_rgb, states.active, states.target_slot))


def run_method(method: str, cfg: configs_lib.RunConfig, seeds: int, scenario_sets: dict,
               trials: int, max_actions: int, time_limit_s: float | None = None, policy_dir: str | None = None,
               log=print) -> dict:
  """Trains ``seeds`` seeds of one method side by side (vmapped) and evaluates each.

  ``time_limit_s`` bounds the training (compile included): it stops after the chunk that passes it, and the
  method is evaluated as trained so far (``training.iterations`` says how far). Given ``policy_dir``, each seed's
  trained policy is saved there as ``seed_<s>/``, before any evaluation, in the run-folder form that
  ``experiments.evaluate --checkpoint`` reads.
  """
  import jax
  import jax.numpy as jnp

  from mjx_grasp.agents import dqn
  from mjx_grasp.agents import evaluate as eval_lib

  trainer = dqn.make_train(cfg.train)
  hp = configs_lib.make_hparams(cfg, trainer.env)
  hparams = jax.tree.map(lambda x: jnp.stack([jnp.asarray(x)] * seeds), hp)
  rngs = jnp.stack([jax.random.PRNGKey(cfg.seed + s) for s in range(seeds)])
  t0 = time.time()
  states, metrics, run_info = train_runs(trainer, rngs, hparams, label=f"reproduce {method}",
                                         time_limit_s=time_limit_s, log=log)
  train_wall = time.time() - t0
  log(f"[reproduce] {method}: trained {seeds} seeds x {run_info['iterations']} iterations x "
      f"{cfg.train.num_scenes} scenes in {train_wall:.1f} s (incl. compile)")

  policy = lambda s: {"params": jax.tree.map(lambda x: x[s], states.params),  # noqa: E731
                      **jax.tree.map(lambda x: x[s], states.net_state)}
  if policy_dir is not None:  # hours of training should outlive a failed evaluation
    for s in range(seeds):
      # The config as trained; which of the vmapped seeds this is goes in the checkpoint's metadata.
      save_policy(os.path.join(policy_dir, f"seed_{s}"), cfg, policy(s), run_info["iterations"],
                  {"method": method, "seed_index": s, "prng_key_seed": cfg.seed + s})
    log(f"[reproduce] {method}: trained policies saved in {policy_dir}/seed_*")

  evaluation = {}
  for set_name, spec in scenario_sets.items():
    files = spec["kind"] == "files"
    evaluator, slots, ecfg = scenario_evaluator(cfg.train, spec["scenarios"] if files else None, max_actions,
                                                trainer.network.apply)
    if files:
      names = [s.name for s in spec["scenarios"]]
    else:
      slots = _random_scenarios(cfg.train.env, spec["count"], spec["num_objects"], spec["seed"])
      names = [f"random_{i:02d}" for i in range(spec["count"])]
    per_seed = []
    t1 = time.time()
    # The first seed's call compiles the evaluator for this set's world: minutes on a CPU, silent until it ends.
    log(f"[reproduce] {method}: evaluating on {set_name}: {len(names)} scenarios x {trials} trials x up to "
        f"{max_actions} actions, {seeds} seed(s); the first call compiles")
    for s in range(seeds):
      res = jax.device_get(evaluator(policy(s), jax.random.PRNGKey(1000 + s), *slots, trials))
      per_seed.append({
          "overall": eval_lib.summarise(res, ecfg),
          "scenarios": {n: eval_lib.summarise({k: v[i] for k, v in res.items()}, ecfg) for i, n in enumerate(names)},
      })
    evaluation[set_name] = per_seed
    o = [p["overall"]["success_rate"] for p in per_seed]
    log(f"[reproduce] {method} on {set_name}: success {100 * np.mean(o):.1f} +- {100 * np.std(o):.1f} % "
        f"({time.time() - t1:.1f} s)")

  grasps = np.asarray(metrics["num_grasps"])  # (seeds, T) grasps per iteration over the scene batch
  target = np.asarray(metrics["target_success"]) * grasps
  training = {
      "train_wall_s": train_wall,
      "iterations": run_info["iterations"],
      "iterations_planned": run_info["iterations_planned"],
      "actions_per_s_after_first_chunk": run_info["actions_per_s_after_first_chunk"],
      "failures": run_info["failures"],
      "curves": {k: np.asarray(metrics[k]).tolist() for k in ("target_success", "grasp_success", "loss")
                 if k in metrics},
      "target_grasps_total": np.sum(target, axis=1).tolist(),
      "iteration_to_80pct": [_iteration_to_fraction(np.asarray(metrics["target_success"][s]), 0.8)
                             for s in range(seeds)],
  }
  return {"config": configs_lib.to_dict(cfg), "description": METHODS[method][1], "seeds": seeds,
          "training": training, "evaluation": evaluation}


def _iteration_to_fraction(curve: np.ndarray, fraction: float, window: int = 50) -> int:
  """First iteration whose moving average reaches ``fraction`` of the final average."""
  w = max(1, min(window, len(curve) // 5))
  smooth = np.convolve(np.nan_to_num(curve), np.ones(w) / w, mode="valid")
  final = smooth[-1]
  if final <= 0:
    return int(len(curve))
  return int(np.argmax(smooth >= fraction * final) + w - 1)


def _mean_std(values: list[float | None], pct: bool = False) -> str:
  vals = [v for v in values if v is not None]
  if not vals:
    return "-"
  scale = 100.0 if pct else 1.0
  return f"{scale * np.mean(vals):.1f} +- {scale * np.std(vals):.1f}" if pct else \
      f"{np.mean(vals):.2f} +- {np.std(vals):.2f}"


def _per_set_table(results: dict, title: str, about: str | None, cell: Any) -> list[str]:
  """A markdown table, a row per method and a column per scenario set; ``cell(seeds)`` formats one cell from the
  set's per-seed overall results."""
  sets = results["scenario_sets"]
  lines = ["", f"## {title}", ""] + ([about, ""] if about else [])
  lines += ["| method | " + " | ".join(sets) + " |", "|---|" + "---|" * len(sets)]
  for m, r in results["methods"].items():
    lines.append(f"| {m} | " + " | ".join(cell([s["overall"] for s in r["evaluation"][k]]) for k in sets) + " |")
  return lines


def write_tables(results: dict, path: str) -> str:
  methods = results["methods"]
  lines = [f"# Reproduction ({results['preset']} preset, {results['seeds']} seeds, {results['trials']} trials "
           f"per scenario, up to {results['max_actions']} actions) on {results['device']['name']}", "",
           "Cells are mean +- std over seeds. Success = the target was grasped within the action limit; "
           "mean actions counts the actions of successful trials only (the paper's measure).", ""]
  for m, r in methods.items():
    if r.get("same_as"):
      lines += [f"{m} is the same configuration as {r['same_as']} here, so it was trained and evaluated once; its "
                f"rows repeat {r['same_as']}'s.", ""]
  hard = "hard"
  if all(hard in m["evaluation"] for m in methods.values()):
    names = list(next(iter(methods.values()))["evaluation"][hard][0]["scenarios"])
    present = [m for m in TABLE2_METHODS if m in methods]
    for title, key, pct in (("Table 2: target-grasp success (%) on the hard scenarios", "success_rate", True),
                            ("Table 3: mean number of actions (successful trials) on the hard scenarios",
                             "mean_actions", False)):
      lines += [f"## {title}", "", "| scenario | " + " | ".join(present) + " |",
                "|---|" + "---|" * len(present)]
      for n in names + ["overall"]:
        cells = []
        for m in present:
          seeds = methods[m]["evaluation"][hard]
          vals = [(s["overall"] if n == "overall" else s["scenarios"][n])[key] for s in seeds]
          cells.append(_mean_std(vals, pct))
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
      lines.append("")
  present = [m for m in ABLATION_METHODS if m in methods]
  if present:
    lines += ["## Table 4: ablation on the hard scenarios", "",
              "| variant | attention | dense reward | success % | mean actions |", "|---|---|---|---|---|"]
    for m in present:
      cfg = methods[m]["config"]["train"]
      seeds = methods[m]["evaluation"].get(hard, [])
      lines.append(f"| {m} | {cfg['network']['cam']} | {cfg['env']['reward']['variant'] == 'dense'} | "
                   f"{_mean_std([s['overall']['success_rate'] for s in seeds], True)} | "
                   f"{_mean_std([s['overall']['mean_actions'] for s in seeds])} |")
    lines.append("")
  lines += ["## Table 5-like: training", "",
            "Target grasps = successful target grasps summed over all training actions of all scenes; "
            "iteration to 80 % = first iteration whose moving-average target success reaches 80 % of its final "
            "value (the paper's Table 5 is one of these two; its OCR does not say which).", "",
            "| method | iterations trained | target grasps in training | iteration to 80 % | train wall time (s) "
            "| seeds with a failure |", "|---|---|---|---|---|---|"]
  for m, r in methods.items():
    t = r["training"]
    iterations = f"{t['iterations']} of {t['iterations_planned']}" if "iterations" in t else "-"
    failures = ", ".join(f"{seed}: {why}" for seed, why in t.get("failures", {}).items()) or "none"
    lines.append(f"| {m} | {iterations} | {_mean_std(t['target_grasps_total'])} | "
                 f"{_mean_std(t['iteration_to_80pct'])} | {t['train_wall_s']:.0f} | {failures} |")
  lines += _per_set_table(results, "Overall per scenario set", None,
                          lambda seeds: _mean_std([s["success_rate"] for s in seeds], True))

  def ends_cell(seeds):
    per_seed = [s.get("ends", {}) for s in seeds]
    return ends_summary({"ends": {name: float(np.mean([e.get(name, 0.0) for e in per_seed]))
                                  for name in set().union(*per_seed)}})

  lines += _per_set_table(
      results, "How trials ended (all seeds, each set's overall)",
      "Why each trial stopped: the target grasped, the evaluation's action limit, or one of the world's own "
      "episode ends (physics failure, target left the workspace, no change, episode limit).", ends_cell)
  lines += _per_set_table(
      results, "Pushes, and what the greedy choice compared (each set's overall)",
      "Pushes per trial; then the best grasp and the best push Q value on each trial's first observation, "
      "averaged: the greedy policy pushes first only where the push map's best exceeds the grasp map's "
      "(Grasping-only never compares them: its push map gets no training signal).",
      lambda seeds: (f"{_mean_std([s.get('pushes_per_trial') for s in seeds])} pushes; Q grasp "
                     f"{_mean_std([s.get('first_grasp_q') for s in seeds])} / push "
                     f"{_mean_std([s.get('first_push_q') for s in seeds])}"))
  text = "\n".join(lines) + "\n"
  with open(path, "w") as f:
    f.write(text)
  return text


def plot_curves(results: dict, path: str) -> None:
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  fig, ax = plt.subplots(figsize=(7, 4))
  for m, r in results["methods"].items():
    curves = np.asarray(r["training"]["curves"]["target_success"], float)  # (seeds, T)
    w = max(1, min(50, curves.shape[1] // 5))
    smooth = np.stack([np.convolve(np.nan_to_num(c), np.ones(w) / w, mode="valid") for c in curves])
    x = np.arange(smooth.shape[1]) + w - 1
    mean, std = smooth.mean(0), smooth.std(0)
    ax.plot(x, mean, label=m)
    ax.fill_between(x, mean - std, mean + std, alpha=0.2)
  ax.set_xlabel("training iteration (actions per scene)")
  ax.set_ylabel("target grasp success (moving average)")
  ax.set_ylim(0, 1)
  ax.legend(fontsize=8)
  ax.set_title("Training curves (mean +- std over seeds)")
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


def _run_key(args: argparse.Namespace, sets: dict, device_name: str) -> dict:
  """What makes two reproductions' rows comparable: their arguments, scenarios and machine."""
  scenarios = {k: ([s.name for s in v["scenarios"]] if v["kind"] == "files" else
                   {f: v[f] for f in ("count", "seed", "num_objects")}) for k, v in sets.items()}
  return {"preset": args.preset, "seeds": args.seeds, "trials": args.trials, "max_actions": args.max_actions,
          "time_limit_s": args.time_limit_s, "scenarios": scenarios, "device": device_name}


def _finished_methods(path: str, run_key: dict, config_of: Callable[[str], configs_lib.RunConfig]) -> dict:
  """The methods a reproduction in ``path`` (results.json) finished, for the same command to go on from.

  ``config_of(method)`` is a method's config under this call's preset and overrides. Returns {"methods": {name:
  result}, "wall_s": seconds they took}. Raises ValueError where that reproduction ran with other arguments or on
  another machine, or where any method it holds, asked for now or not, was trained with another config than this
  call would train it with (its rows would not compare with the new ones)."""
  if not os.path.exists(path):
    return {"methods": {}, "wall_s": 0.0}
  folder = os.path.dirname(path)
  try:
    with open(path) as f:
      stored = json.load(f)
  except json.JSONDecodeError as e:
    raise ValueError(f"{path} is not valid JSON ({e}); delete it to start over") from e
  if "run" not in stored:
    raise ValueError(f"{path} was written before reproductions recorded their arguments, so it cannot be gone on "
                     "from; use another --out, or delete it to start over")
  current_run = json.loads(json.dumps(run_key))
  if stored["run"] != current_run:
    changed = [k for k, _, _ in configs_lib.differences(stored["run"], current_run)]
    raise ValueError(f"{folder} holds a reproduction of other arguments (they differ at {', '.join(changed)}); use "
                     f"another --out, or delete {path} to start over")
  for m, r in stored.get("methods", {}).items():
    current = json.loads(json.dumps(configs_lib.to_dict(config_of(m))))
    diff = configs_lib.changed_since(r["config"], current)  # a setting added to the code since keeps the run
    if diff:
      raise ValueError(f"{folder} holds {m} trained with another config (it differs at "
                       f"{', '.join(k for k, _, _ in diff[:6])}); use that reproduction's --set overrides, another "
                       f"--out, or delete {path} to start over")
  return {"methods": stored.get("methods", {}), "wall_s": float(stored.get("wall_s", 0.0))}


def _config_key(cfg: configs_lib.RunConfig | dict) -> str:
  """What a method trains, without its name: two methods with one key are the same run. ``cfg``: a config, or
  its ``to_dict`` as stored in results.json."""
  tree = cfg if isinstance(cfg, dict) else json.loads(json.dumps(configs_lib.to_dict(cfg)))
  return json.dumps({**tree, "name": None}, sort_keys=True)


def _link_policies(policies: str, method: str, same: str) -> None:
  """``policies/<method>`` -> ``<same>`` (a relative link): the one trained policy answers to both names."""
  link = os.path.join(policies, method)
  if not os.path.isdir(os.path.join(policies, same)):
    return  # nothing of ``same``'s was saved here (e.g. results.json copied from elsewhere)
  if os.path.islink(link):
    os.remove(link)
  elif os.path.exists(link):
    print(f"[reproduce] {method}: {link} exists and is not a link; left as it is", flush=True)
    return
  os.symlink(same, link)


def main(argv: list[str] | None = None) -> int:
  parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("--out", required=True)
  parser.add_argument("--preset", default="paper", choices=("paper", "cpu", "smoke"))
  parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
  parser.add_argument("--seeds", type=int, default=3)
  parser.add_argument("--trials", type=int, default=20)
  parser.add_argument("--max-actions", type=int, default=20)
  parser.add_argument("--time-limit-s", type=float, default=None,
                      help="training budget per method (s, compile included; init and one chunk always run); the method "
                      "is evaluated as trained and the training table says how far it got")
  parser.add_argument("--random-scenes", type=int, default=8, help="random generator scenes (0: none)")
  parser.add_argument("--scenarios", default=os.path.join(os.path.dirname(__file__), "scenarios"),
                      help="a folder with a hard/ subfolder (Tables 2-4) and/or an easy/ one, each of scenario "
                      "files (default: the project's)")
  parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                      help="override applied to every method's config")
  args = parser.parse_args(argv)
  enable_compilation_cache()
  from mjx_grasp.push_grasp import scenarios as scen_lib

  try:
    if args.seeds < 1 or args.trials < 1:
      raise ValueError("--seeds and --trials must be >= 1")
    if args.time_limit_s is not None and args.time_limit_s <= 0:
      raise ValueError(f"--time-limit-s must be > 0, got {args.time_limit_s}")
    cfgs = {m: method_config(m, args.preset, args.overrides) for m in args.methods}  # validate all first
    sets = {}
    for name in ("hard", "easy"):
      d = os.path.join(args.scenarios, name)
      if os.path.isdir(d):
        sets[name] = {"kind": "files", "scenarios": scen_lib.load_scenarios(d)}
    if not sets:  # a plain folder of files would otherwise be skipped without a word
      raise ValueError(f"--scenarios {args.scenarios!r} has neither a hard/ nor an easy/ subfolder; put its scenario "
                       "files in DIR/hard (the paper's Tables 2-4) and/or DIR/easy")
    for cfg in cfgs.values():  # before any method trains, not after
      for spec in sets.values():
        check_workspace(cfg.train, spec["scenarios"])
    if args.random_scenes:
      sets["random"] = {"kind": "random", "count": args.random_scenes, "seed": 4321,
                        "num_objects": next(iter(cfgs.values())).train.phases[-1][1]}
  except (ValueError, FileNotFoundError) as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  device = device_info()
  results = {"preset": args.preset, "seeds": args.seeds, "trials": args.trials, "max_actions": args.max_actions,
             "scenario_sets": list(sets), "device": device, "methods": {}, "run": _run_key(args, sets, device["name"])}
  try:
    kept = _finished_methods(os.path.join(args.out, "results.json"), results["run"],
                             lambda m: cfgs[m] if m in cfgs else method_config(m, args.preset, args.overrides))
  except ValueError as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  results["methods"].update(kept["methods"])
  os.makedirs(args.out, exist_ok=True)
  t0 = time.time() - kept["wall_s"]
  # A config without its name -> the method that trained it (this call's or a kept one: not trained twice).
  trained = {_config_key(r["config"]): m for m, r in kept["methods"].items() if not r.get("same_as")}
  for m, cfg in cfgs.items():
    if m in kept["methods"]:
      print(f"[reproduce] {m}: already in {args.out}/results.json with this config; kept", flush=True)
      if kept["methods"][m].get("same_as"):
        _link_policies(os.path.join(args.out, "policies"), m, kept["methods"][m]["same_as"])
      continue
    same = trained.get(_config_key(cfg))
    if same is not None:  # two methods that differ only in their name: train and evaluate once
      print(f"[reproduce] {m}: the same configuration as {same}; its results are {same}'s", flush=True)
      results["methods"][m] = {**results["methods"][same], "description": METHODS[m][1],
                               "config": configs_lib.to_dict(cfg), "same_as": same}
      _link_policies(os.path.join(args.out, "policies"), m, same)
    else:
      policy_dir = os.path.join(args.out, "policies", m)
      if os.path.islink(policy_dir):  # left by an earlier same_as run: never train into the other method's folder
        os.remove(policy_dir)
      results["methods"][m] = run_method(m, cfg, args.seeds, sets, args.trials, args.max_actions,
                                         args.time_limit_s, policy_dir=policy_dir)
      trained[_config_key(cfg)] = m
    results["wall_s"] = time.time() - t0
    write_json_atomic(os.path.join(args.out, "results.json"), results)  # partial results survive a kill
  print(write_tables(results, os.path.join(args.out, "tables.md")))
  plot_curves(results, os.path.join(args.out, "training_curves.png"))
  print(f"[reproduce] done in {time.time() - t0:.0f} s -> {args.out}")
  return 0


if __name__ == "__main__":
  sys.exit(main())
