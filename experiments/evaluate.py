"""Evaluate a trained push-grasp policy on scenario files.

``python -m experiments.evaluate --checkpoint RUN_DIR --scenarios DIR --trials N --out FILE.json [--max-actions M]``

RUN_DIR is a run folder (``experiments.train --out``, or a
``policies/<method>/seed_<s>`` of ``experiments.reproduce``): its
``config.json`` rebuilds the world and the networks, its newest checkpoint gives
the parameters. DIR holds native ``*.json`` scenes and/or VPG / GIT ``*.txt``
test cases. Every trial of every scenario runs in one jitted batch with a
greedy policy. Writes FILE.json (``{"overall", "scenarios", "checkpoint",
"device", ...}``), a markdown table FILE.md and a bar chart FILE.png beside it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from typing import Any

import numpy as np

from experiments import configs as configs_lib
from experiments.common import device_info, enable_compilation_cache, write_json_atomic

CHECKPOINTS = "checkpoints"


def _from_dict(template: Any, data: Any) -> Any:
  """Rebuilds a frozen-dataclass config tree from ``configs.to_dict`` output; a field the data lacks keeps the
  template's value."""
  if dataclasses.is_dataclass(template) and isinstance(data, dict):
    kwargs = {}
    for f in dataclasses.fields(template):
      if f.name in data:
        kwargs[f.name] = _from_dict(getattr(template, f.name), data[f.name])
    return dataclasses.replace(template, **kwargs)
  if isinstance(template, tuple) or isinstance(data, list):
    items = list(data) if isinstance(data, (list, tuple)) else [data]
    inner = template[0] if isinstance(template, tuple) and template else None
    return tuple(_from_dict(inner, v) if inner is not None else _listify(v)
                 for v in items)
  return data


def _listify(v: Any) -> Any:
  return tuple(_listify(x) for x in v) if isinstance(v, list) else v


def load_run_config(run_dir: str, log=print) -> configs_lib.RunConfig:
  """The ``RunConfig`` a run folder was trained with.

  Settings the saved config predates take this code's defaults of its named config, and ``log`` says which: an
  older policy is then evaluated in today's world (e.g. with the world's velocity caps).
  """
  path = os.path.join(run_dir, "config.json")
  if not os.path.exists(path):
    raise FileNotFoundError(
        f"{path} not found: --checkpoint must be a run folder holding config.json and checkpoints/ "
        "(the --out of experiments.train, or a policies/<method>/seed_<s> of experiments.reproduce)")
  with open(path) as f:
    data = json.load(f)
  name = data.get("name", "custom")
  template = configs_lib.CONFIGS[name]() if name in configs_lib.CONFIGS else configs_lib.RunConfig()
  cfg = _from_dict(template, configs_lib.as_before_added(data))  # e.g. an old vpg_target: one joint trunk per net
  missing = configs_lib.added_since(data, configs_lib.to_dict(cfg))
  if missing:
    log(f"[evaluate] warning: {path} predates the settings {', '.join(missing)}: they take this code's defaults "
        f"for config {name!r}")
  return cfg


def load_policy(run_dir: str, step: int | None = None) -> tuple[Any, int]:
  """(network variables, iteration) of a run's newest (or given) checkpoint."""
  from mjx_grasp import checkpoint as ckpt

  state, meta = ckpt.restore_checkpoint(os.path.join(run_dir, CHECKPOINTS), step=step)
  variables = {"params": state["params"], **(state.get("net_state") or {})}
  return variables, int(meta.get("step", meta.get("iteration", -1)))


def save_policy(run_dir: str, cfg: configs_lib.RunConfig, variables: dict, iteration: int,
                metadata: dict | None = None) -> str:
  """Writes a policy as a run folder that ``evaluate`` (and ``load_policy``) reads: ``config.json`` and a
  checkpoint of the network variables alone (no optimiser, replay or scenes), each file written atomically.

  For policies trained outside ``experiments.train``, e.g. each method and seed of ``experiments.reproduce``.
  The folder holds this one policy: an older one's checkpoints there are removed first (``load_policy`` takes the
  newest step, which could otherwise be the old policy's, under the new config). Returns the checkpoint's path.
  """
  import shutil

  from mjx_grasp import checkpoint as ckpt

  shutil.rmtree(os.path.join(run_dir, CHECKPOINTS), ignore_errors=True)
  os.makedirs(run_dir, exist_ok=True)
  write_json_atomic(os.path.join(run_dir, "config.json"), configs_lib.to_dict(cfg))
  state = {"params": variables["params"], "net_state": {k: v for k, v in variables.items() if k != "params"}}
  return ckpt.save_checkpoint(os.path.join(run_dir, CHECKPOINTS), int(iteration), state,
                              {"config": cfg.name, "iteration": int(iteration), **(metadata or {})})


def check_workspace(train_cfg: Any, scenarios: list) -> None:
  """Raises ValueError naming the first scenario laid out for another workspace than the config's world."""
  size = train_cfg.env.scene.workspace_size
  for s in scenarios:
    if abs(s.workspace_size - size) > 1e-9:
      raise ValueError(
          f"scenario {s.name!r} is for a {s.workspace_size} m workspace but the config's world "
          f"(the one the run trained in) is {size} m; use scenarios of that workspace")


def scenario_world(train_cfg: Any, scenarios: list | None) -> tuple[Any, tuple | None]:
  """(env config, stacked slots): the world in which tools play ``scenarios`` for ``train_cfg``'s world.

  It exists so that the greedy evaluator (`scenario_evaluator`) and the scripted ``experiments.scenario_oracle``
  play the scenarios in one and the same world: the training world without its scenario bank (episodes start from
  the given scenes, or the generator's), with the scenarios' shapes as its object pool (it compiles their mesh pairs
  only) and no more object slots than the pool has. A scenario of another workspace raises ValueError
  (`check_workspace`). ``scenarios=None`` keeps the training pool and gives no slots (generator scenes). The episode
  length (``max_actions``) stays the training world's: the caller sets its own.
  """
  from mjx_grasp.agents import evaluate as eval_lib
  from mjx_grasp.push_grasp import scenarios as scen_lib

  env_cfg = dataclasses.replace(train_cfg.env, scenario_dir="")
  if scenarios is None:
    return env_cfg, None
  check_workspace(train_cfg, scenarios)
  pool = scen_lib.pool_for_scenarios(scenarios)
  env_cfg = dataclasses.replace(env_cfg, scene=dataclasses.replace(env_cfg.scene, object_pool=pool),
                                num_objects=min(env_cfg.num_objects, len(pool)))
  return env_cfg, eval_lib.stack_slots([scen_lib.scenario_to_slots(s, pool) for s in scenarios])


def scenario_evaluator(train_cfg: Any, scenarios: list | None, max_actions: int, network_apply: Any = None):
  """The jitted greedy evaluator of a policy trained with ``train_cfg``.

  The world is `scenario_world`'s (given ``scenarios``, their shapes as its object pool; ``scenarios=None`` keeps
  the training pool, for generator scenes) with room for ``max_actions``. The network is the config's unless
  ``network_apply`` is given.

  Returns:
    (evaluate, slots, eval_config): ``evaluate(variables, rng, *slots, trials)`` runs every trial of every scenario
    in one batch and returns per-scenario arrays (``mjx_grasp.agents.evaluate.summarise`` reads them); ``slots``
    are the scenarios' (None without scenarios).
  """
  import jax

  from mjx_grasp.agents import evaluate as eval_lib
  from mjx_grasp.push_grasp import env as env_lib
  from networks.q_maps import make_q_network

  env_cfg, slots = scenario_world(train_cfg, scenarios)
  env = env_lib.PushGraspEnv(dataclasses.replace(env_cfg, max_actions=max(env_cfg.max_actions, max_actions)))
  if network_apply is None:
    network_apply = make_q_network(train_cfg.network, env.heightmap_size).apply
  ecfg = eval_lib.EvalConfig(max_actions=max_actions, grasping_only=bool(train_cfg.grasping_only),
                             avoid_repeats=bool(train_cfg.avoid_repeats), repeat_radius=float(train_cfg.repeat_radius))
  evaluate = jax.jit(eval_lib.make_scenario_evaluator(env, network_apply, ecfg), static_argnums=(7,))
  return evaluate, slots, ecfg


def evaluate_run(run_dir: str, scenario_dir: str, trials: int, max_actions: int = 20,
                 seed: int = 0, step: int | None = None, log=print) -> dict:
  """Evaluates a run folder on a scenario folder; returns the result dict."""
  import jax

  from mjx_grasp.agents import evaluate as eval_lib
  from mjx_grasp.push_grasp import scenarios as scen_lib

  if trials < 1:
    raise ValueError(f"--trials must be >= 1, got {trials}")
  cfg = load_run_config(run_dir)
  scenarios = scen_lib.load_scenarios(scenario_dir)
  evaluate, slots, ecfg = scenario_evaluator(cfg.train, scenarios, max_actions)
  variables, iteration = load_policy(run_dir, step)
  log(f"[evaluate] {len(scenarios)} scenarios x {trials} trials, up to {max_actions} "
      f"actions, checkpoint iteration {iteration}")
  t0 = time.time()
  results = evaluate(variables, jax.random.PRNGKey(seed), *slots, trials)
  results = jax.device_get(results)
  wall = time.time() - t0
  per_scenario = {}
  for i, s in enumerate(scenarios):
    per_scenario[s.name] = eval_lib.summarise({k: v[i] for k, v in results.items()}, ecfg)
  overall = eval_lib.summarise(results, ecfg)
  out = {
      "overall": overall,
      "scenarios": per_scenario,
      "checkpoint": os.path.abspath(run_dir),
      "iteration": iteration,
      "config": cfg.name,
      "scenario_dir": os.path.abspath(scenario_dir),
      "max_actions": max_actions,
      "wall_time_s": wall,
      "device": device_info(),
  }
  return out


def ends_summary(r: dict) -> str:
  """'target grasped 40 %, physics failure 10 %, ...': the reasons that ended trials, most frequent first."""
  ends = sorted(((v, k) for k, v in r.get("ends", {}).items() if v > 0), reverse=True)
  return ", ".join(f"{k} {100 * v:.0f} %" for v, k in ends) or "-"


def push_split(r: dict) -> str:
  """'k of n / m of N': successful trials among those that pushed, and among those that did not ('-' for results
  written before `summarise` split them)."""
  pushed = r.get("trials_with_push")
  if pushed is None:
    return "-"

  def successes(side: str, trials: int) -> int:
    rate = r.get(f"success_rate_{side}_push")
    return 0 if rate is None else round(rate * trials)

  rest = r["trials"] - pushed
  return f"{successes('with', pushed)} of {pushed} / {successes('without', rest)} of {rest}"


def markdown_table(result: dict) -> str:
  lines = [f"Checkpoint `{result['checkpoint']}` (config `{result['config']}`, iteration "
           f"{result['iteration']}), {result['device']['name']}, up to {result['max_actions']} actions.",
           "", "| scenario | trials | success % | mean actions (successes) | success <= 5 actions % "
           "| grasp success % | pushes / trial | success with / without a push | best grasp / push Q at the start "
           "| how trials ended |",
           "|---|---|---|---|---|---|---|---|---|---|"]

  def row(name, r):
    fmt = lambda v, pct=False: "-" if v is None else (f"{100 * v:.1f}" if pct else f"{v:.2f}")  # noqa: E731
    within = next(v for k, v in r.items() if k.startswith("success_within_"))
    mean = fmt(r["mean_actions"]) + ("" if r["std_actions"] is None else f" +- {r['std_actions']:.2f}")
    return (f"| {name} | {r['trials']} | {fmt(r['success_rate'], True)} | {mean} | {fmt(within, True)} "
            f"| {fmt(r['grasp_success_rate'], True)} | {r['pushes_per_trial']:.2f} | {push_split(r)} "
            f"| {fmt(r.get('first_grasp_q'))} / {fmt(r.get('first_push_q'))} | {ends_summary(r)} |")

  for name, r in result["scenarios"].items():
    lines.append(row(name, r))
  lines.append(row("**overall**", result["overall"]))
  return "\n".join(lines) + "\n"


def bar_chart(result: dict, path: str) -> None:
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  names = list(result["scenarios"])
  success = [100 * result["scenarios"][n]["success_rate"] for n in names]
  actions = [result["scenarios"][n]["mean_actions"] or 0.0 for n in names]
  fig, axes = plt.subplots(1, 2, figsize=(12, 4))
  axes[0].bar(range(len(names)), success, color="tab:blue")
  axes[0].set_ylabel("target grasp success (%)")
  axes[0].set_ylim(0, 100)
  axes[1].bar(range(len(names)), actions, color="tab:orange")
  axes[1].set_ylabel("mean actions (successful trials)")
  for ax in axes:
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels(names, rotation=45, ha="right", fontsize=8)
  fig.suptitle(f"{result['config']} on {os.path.basename(result['scenario_dir'])} "
               f"({result['overall']['trials']} trials)")
  fig.tight_layout()
  fig.savefig(path, dpi=120)
  plt.close(fig)


def main(argv: list[str] | None = None) -> int:
  parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  parser.add_argument("--checkpoint", required=True, help="training run folder")
  parser.add_argument("--scenarios", required=True, help="folder of *.json / *.txt scenarios")
  parser.add_argument("--trials", type=int, default=20)
  parser.add_argument("--max-actions", type=int, default=20)
  parser.add_argument("--seed", type=int, default=0)
  parser.add_argument("--step", type=int, default=None, help="checkpoint step (default: newest)")
  parser.add_argument("--out", required=True, help="result JSON path")
  args = parser.parse_args(argv)
  enable_compilation_cache()
  try:
    result = evaluate_run(args.checkpoint, args.scenarios, args.trials, args.max_actions,
                          args.seed, args.step)
  except (FileNotFoundError, ValueError) as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  write_json_atomic(args.out, result)
  stem = os.path.splitext(args.out)[0]
  with open(stem + ".md", "w") as f:
    f.write(markdown_table(result))
  bar_chart(result, stem + ".png")
  o = result["overall"]
  print(f"[evaluate] success {100 * o['success_rate']:.1f} % over {o['trials']} trials, mean actions "
        f"{o['mean_actions']}, wall {result['wall_time_s']:.1f} s -> {args.out}")
  if o.get("contacts_saturated"):
    print(f"[evaluate] warning: {o['contacts_saturated']} actions ran out of contact slots (every one of the "
          "train.env.scene.max_contacts kept touched), so some contacts were dropped; evaluate a run trained with a "
          "higher cap", file=sys.stderr)
  return 0


if __name__ == "__main__":
  sys.exit(main())
