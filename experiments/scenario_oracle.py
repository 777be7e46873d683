"""Scripted push-then-grasp oracle on scenario files: ``python -m experiments.scenario_oracle --scenarios DIR``.

Our policies take hard scenarios by grasping, never by pushing. Is that a failure to learn, or does the world give
pushes nothing to offer there? This answers it without a network. For every trial of every scenario (each with the
evaluator's own small random shift and turn of every object), it runs, by physics:

* **a direct grasp**: at the target's centre (the centroid of its heightmap mask), with each of the 8 distinct jaw
  axes of the 16 rotations: does any of them take the target?
* **one push, then a grasp**: 16 pushes, one per rotation, each aimed through the target's centre and starting on
  bare table: walking back from the centre against the push direction to the first pixel with no object within
  ``--clearance`` (as the trainer's inward exploratory pushes, `dqn.clear_push_starts`), so that in a tight pile
  the push starts behind the neighbours and drives them (a push started on top of them would skim over). The walk
  goes at most the world's push stroke (0.1 m), so that the push reaches the centre; where no pixel that close is
  clear it starts at the walk's end. After each push, the 8 grasps above on the new target centre. Does any push make a grasp work, and what
  dense reward did the world give the pushes that did?

The trials of one scenario run as one ``jit(vmap(...))`` (8 + 16 + 16 x 8 = 152 primitives per trial), all
scenarios through the one compiled program. It writes ``FILE.json`` ``{"scenarios": {name: {...}}, "overall":
{...}, "config", "overrides", "trials", "device"}`` and a markdown table beside it (``FILE.md``).

A direct grasp that works says a grasp-only policy can take the target; a push-then-grasp that works where no direct
grasp does says pushing would pay there, and how much the reward says so. The grasps are scripted (the centre, 8
axes), not searched over every pixel, so "no grasp works" is a lower bound on what a learnt policy could find.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from typing import Any

import numpy as np

from experiments import configs as configs_lib
from experiments.common import device_info, enable_compilation_cache, write_json_atomic
from experiments.evaluate import scenario_world

JAW_AXES = 8  # rotations 0..7 of 16: rotation k and k + 8 close the jaws along the same axis


def target_centre(target_mask):
  """(row, col) of the target's heightmap-mask centroid (float), and whether any target pixel is seen."""
  import jax.numpy as jnp

  h, w = target_mask.shape
  m = (target_mask > 0.5).astype(jnp.float32)
  total = m.sum()
  rows = jnp.arange(h, dtype=jnp.float32)[:, None]
  cols = jnp.arange(w, dtype=jnp.float32)[None, :]
  safe = jnp.maximum(total, 1.0)
  return (m * rows).sum() / safe, (m * cols).sum() / safe, total > 0


def make_oracle(env: Any, position_jitter: float, yaw_jitter: float, clearance: float):
  """``oracle(rngs (T,), slot_pos, slot_quat, slot_rgb, active, target_slot) -> dict of (T, ...) arrays`` for one
  scenario's T trials (jit it)."""
  import jax
  import jax.numpy as jnp

  from mjx_grasp.agents import dqn
  from mjx_grasp.push_grasp import primitives as primitives_lib

  k = env.num_rotations
  if k % 2:
    raise ValueError(f"the oracle needs an even number of rotations (jaw axes repeat every half turn), got {k}")
  axes = jnp.arange(k // 2, dtype=jnp.int32)
  push_rotations = jnp.arange(k, dtype=jnp.int32)
  clearance_px = int(math.ceil(clearance / float(env.pixel_size) - 1e-6))
  # A push starts at most its stroke behind the target's centre, so that it reaches the centre.
  reach_px = int(env.config.primitives.push_length / float(env.pixel_size))
  res = env.heightmap_size

  def pixel(value):
    return jnp.clip(jnp.round(value), 0, res - 1).astype(jnp.int32)

  def grasps(state):
    """The 8 centre grasps from ``state``: (target grasped (8,), grasped anything (8,))."""
    rc, cc, seen = target_centre(state.obs.target_mask)
    actions = env.Action(primitive=jnp.full_like(axes, primitives_lib.GRASP), rotation=axes,
                         row=jnp.full_like(axes, pixel(rc)), col=jnp.full_like(axes, pixel(cc)))
    after = jax.vmap(env.step, in_axes=(None, 0))(state, actions)
    ok = after.info["physics_ok"]
    return (after.info["target_grasped"] > 0.5) & ok & seen, (after.info["grasp_success"] > 0.5) & ok & seen

  def pushes(state):
    rc, cc, _ = target_centre(state.obs.target_mask)
    anchor = jnp.full_like(push_rotations, pixel(rc) * res + pixel(cc))
    depth = jnp.broadcast_to(state.obs.depth, (k,) + state.obs.depth.shape)
    start = dqn.clear_push_starts(anchor, depth, push_rotations, k, reach_px, clearance_px)
    actions = env.Action(primitive=jnp.full_like(push_rotations, primitives_lib.PUSH), rotation=push_rotations,
                         row=start // res, col=start % res)
    return jax.vmap(env.step, in_axes=(None, 0))(state, actions)

  def trial(rng, pos, quat, rgb, active, target):
    state = env.reset_to(rng, pos, quat, rgb, active, target, position_jitter=position_jitter,
                         yaw_jitter=yaw_jitter)
    direct_target, direct_any = grasps(state)
    pushed = pushes(state)
    live = pushed.info["physics_ok"] & ~pushed.done  # a push that lost the target (or blew up) ends the trial
    after_target, _ = jax.vmap(grasps)(pushed)  # (16, 8)
    return dict(direct_target=direct_target, direct_any=direct_any, push_then_grasp=after_target & live[:, None],
                push_reward=pushed.reward, push_changed=pushed.info["scene_changed"] > 0.5,
                push_margin=pushed.info["margin_increased"] > 0.5,
                push_touched=pushed.info["push_touched_target"] > 0.5, push_lost_target=pushed.info["target_lost"] > 0.5)

  def oracle(rngs, pos, quat, rgb, active, target):
    return jax.vmap(trial, in_axes=(0, None, None, None, None, None))(rngs, pos, quat, rgb, active, target)

  return oracle


def summarise(r: dict[str, np.ndarray]) -> dict:
  """Per-scenario (or overall) figures from a dict of (T, ...) trial arrays."""
  direct = r["direct_target"].any(-1)  # (T,)
  helpful = r["push_then_grasp"].any(-1)  # (T, 16): the push made some grasp work
  via_push = helpful.any(-1)
  rewards = r["push_reward"]
  mean = lambda x: float(np.mean(x)) if np.size(x) else None  # noqa: E731  (None: no such case; JSON has no NaN)
  return {
      "trials": int(direct.shape[0]),
      "direct_grasp_success": mean(direct),
      "direct_grasp_axes_that_work": mean(r["direct_target"]),
      "direct_grasp_lifts_something": mean(r["direct_any"].any(-1)),
      "push_then_grasp_success": mean(via_push),
      "push_then_grasp_where_no_direct": mean(via_push[~direct]),
      "either": mean(direct | via_push),
      "pushes_that_enable_a_grasp": mean(helpful),
      "push_reward_of_enabling_pushes": mean(rewards[helpful]),
      "push_reward_of_other_pushes": mean(rewards[~helpful]),
      "pushes_changing_the_scene": mean(r["push_changed"]),
      "pushes_with_margin_reward": mean(r["push_margin"]),
      "pushes_touching_the_target": mean(r["push_touched"]),
      "pushes_losing_the_target": mean(r["push_lost_target"]),
  }


def markdown_table(result: dict) -> str:
  lines = [f"Scripted oracle, config `{result['config']}`, {result['trials']} trials per scenario, "
           f"{result['device']['name']}. Direct: a centre grasp on the target, best of 8 jaw axes. Push: 16 pushes "
           "aimed through the target's centre from bare table (at most the push stroke behind it), each followed by "
           "the 8 grasps.", "",
           "| scenario | direct grasp takes the target | one push, then a grasp | push-then-grasp where no direct "
           "grasp works | pushes that enable a grasp | their reward / the other pushes' | pushes touching the "
           "target | pushes with the margin reward | pushes losing the target |",
           "|---|---|---|---|---|---|---|---|---|"]
  pct = lambda x: "-" if x is None else f"{100 * x:.0f} %"  # noqa: E731
  num = lambda x: "-" if x is None else f"{x:.2f}"  # noqa: E731
  for name, s in list(result["scenarios"].items()) + [("**overall**", result["overall"])]:
    lines.append(f"| {name} | {pct(s['direct_grasp_success'])} | {pct(s['push_then_grasp_success'])} | "
                 f"{pct(s['push_then_grasp_where_no_direct'])} | {pct(s['pushes_that_enable_a_grasp'])} | "
                 f"{num(s['push_reward_of_enabling_pushes'])} / {num(s['push_reward_of_other_pushes'])} | "
                 f"{pct(s['pushes_touching_the_target'])} | {pct(s['pushes_with_margin_reward'])} | "
                 f"{pct(s['pushes_losing_the_target'])} |")
  return "\n".join(lines) + "\n"


def run(scenario_dir: str, config: str = "paper", overrides: tuple[str, ...] = (), trials: int = 4, seed: int = 0,
        clearance: float = 0.015, log=print) -> dict:
  import jax

  from mjx_grasp.agents import evaluate as eval_lib
  from mjx_grasp.push_grasp import env as env_lib
  from mjx_grasp.push_grasp import scenarios as scen_lib

  if trials < 1:
    raise ValueError(f"--trials must be >= 1, got {trials}")
  if not clearance > 0:
    raise ValueError(f"--clearance must be > 0 metres, got {clearance}")
  cfg = configs_lib.get_config(config, list(overrides))
  scenarios = scen_lib.load_scenarios(scenario_dir)
  # The evaluator's world (and its workspace check), at the training world's episode length.
  env_cfg, slots = scenario_world(cfg.train, scenarios)
  env = env_lib.PushGraspEnv(env_cfg)
  ecfg = eval_lib.EvalConfig()
  oracle = jax.jit(make_oracle(env, ecfg.position_jitter, ecfg.yaw_jitter, clearance))
  keys = jax.random.split(jax.random.PRNGKey(seed), len(scenarios))
  per_scenario, raw = {}, []
  t0 = time.time()
  for i, s in enumerate(scenarios):
    t = time.time()
    r = jax.device_get(oracle(jax.random.split(keys[i], trials), *(x[i] for x in slots)))
    r = {k: np.asarray(v) for k, v in r.items()}
    raw.append(r)
    per_scenario[s.name] = summarise(r)
    p = per_scenario[s.name]
    log(f"[oracle] {s.name}: direct {100 * p['direct_grasp_success']:.0f} %, push then grasp "
        f"{100 * p['push_then_grasp_success']:.0f} % ({time.time() - t:.0f} s{', compile included' if i == 0 else ''})")
  overall = summarise({k: np.concatenate([r[k] for r in raw]) for k in raw[0]})
  return {"scenarios": per_scenario, "overall": overall, "config": config, "overrides": list(overrides),
          "trials": trials, "seed": seed, "clearance_m": clearance, "scenario_dir": os.path.abspath(scenario_dir),
          "wall_time_s": time.time() - t0, "device": device_info()}


def main(argv: list[str] | None = None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 1)[1],
                              formatter_class=argparse.RawDescriptionHelpFormatter)
  p.add_argument("--scenarios", required=True, help="folder of scenario files (the formats experiments.evaluate reads)")
  p.add_argument("--config", default="paper", help="named config whose world to use (default paper)")
  p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override (repeatable)")
  p.add_argument("--trials", type=int, default=4, help="trials per scenario, each with its own jitter (default 4)")
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--clearance", type=float, default=0.015,
                 help="a push starts where no object is within this distance (m, a square's half side; default "
                      "0.015, the trainer's explore_push_clearance)")
  p.add_argument("--out", required=True, help="result JSON path (a markdown table is written beside it)")
  args = p.parse_args(argv)
  enable_compilation_cache()
  try:
    result = run(args.scenarios, args.config, tuple(args.set), args.trials, args.seed, args.clearance)
  except (FileNotFoundError, ValueError, KeyError) as e:
    print(f"error: {e}", file=sys.stderr)
    return 2
  write_json_atomic(args.out, result)
  table = markdown_table(result)
  with open(os.path.splitext(args.out)[0] + ".md", "w") as f:
    f.write(table)
  print(table, end="")
  return 0


if __name__ == "__main__":
  sys.exit(main())
