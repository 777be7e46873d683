"""Benchmark of the ball-catching trainer: control steps per second during BPTT actor-critic training.

``python -m experiments.bench --suite catch [--config default] [--envs 64] [--iterations 20] [--sweep 0]
[--network rnn]``

Times, for a named ``experiments.catch`` config (its settings, with ``--envs`` / ``--iterations`` /
``--control-period`` / ``--network`` / ``--set`` overriding theirs), the jitted training scan (rollout of ``--envs``
trials through MJX + BPTT update) after a warm-up call that compiles it. ``--sweep K`` vmaps K settings (seeds x
learning rates) into the same compiled call and reports the aggregate rate. Imports only jax / mujoco / flax /
optax (no checkpointing), to stay lean on the GPU machine.
"""

from __future__ import annotations

import argparse
import time

# The paper's training schedule: 1e6 simulation steps (its noise decays over them).
PAPER_SCHEDULE_SIM_STEPS = 1e6


def add_arguments(parser: argparse.ArgumentParser) -> None:
  parser.add_argument("--config", default="default",
                      help="experiments.catch config whose learning rule is timed (default; paper = the paper's rule)")
  parser.add_argument("--envs", type=int, default=64, help="environments (trials) per update")
  parser.add_argument("--iterations", type=int, default=20, help="updates per timed call")
  parser.add_argument("--control-period", type=int, default=None,
                      help="simulation steps per control step (default: the config's)")
  parser.add_argument("--network", choices=("rnn", "ff"), default=None, help="default: the config's")
  parser.add_argument("--sweep", type=int, default=0, help="vmap this many settings into one call (0 = single)")
  parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                      help="override any experiments.catch setting (e.g. physics_unroll=20)")
  parser.add_argument("--repeats", type=int, default=2, help="timed calls; the best is reported")


def run(args) -> dict:
  import jax
  import jax.numpy as jnp
  import numpy as np

  from mjx_grasp.agents.actor_critic import make_train
  from experiments.catch import make_settings, parse_overrides

  if args.envs < 1 or args.iterations < 1 or args.sweep < 0:
    raise ValueError("--envs and --iterations must be >= 1 and --sweep >= 0.")
  overrides = {**parse_overrides(args.set), "num_envs": args.envs, "num_iterations": args.iterations}
  if args.control_period is not None:
    overrides["control_period"] = args.control_period
  if args.network is not None:
    overrides["network"] = args.network
  settings = make_settings(args.config, overrides)
  schedule_updates = make_settings(args.config).num_iterations  # the config's own training length
  cfg = settings.train_config()
  train = make_train(cfg)
  n_settings = max(args.sweep, 1)
  if args.sweep:
    # Seeds x a log-spaced learning-rate grid: different traced settings, one compiled call.
    lrs = jnp.asarray(np.geomspace(1e-3, 3e-2, n_settings), jnp.float32)
    hparams = settings.hparams().replace(lr=lrs).broadcast(n_settings)
    rngs = jax.vmap(jax.random.PRNGKey)(jnp.arange(n_settings))
    fn = jax.jit(jax.vmap(train))
  else:
    hparams = settings.hparams()
    rngs = jax.random.PRNGKey(settings.seed)
    fn = jax.jit(train)
  t0 = time.perf_counter()
  jax.block_until_ready(fn(rngs, hparams))
  compile_s = time.perf_counter() - t0
  best = float("inf")
  for _ in range(args.repeats):
    t0 = time.perf_counter()
    _, metrics = fn(rngs, hparams)
    jax.block_until_ready(metrics)
    best = min(best, time.perf_counter() - t0)
  control_steps = n_settings * args.iterations * cfg.control_steps_per_iteration
  sim_steps = control_steps * settings.control_period
  updates_per_s = n_settings * args.iterations / best
  paper_schedule_updates = PAPER_SCHEDULE_SIM_STEPS / cfg.sim_steps_per_iteration
  return {
      "config": args.config,
      "envs": args.envs,
      "settings_vmapped": n_settings,
      "iterations": args.iterations,
      "network": settings.network,
      "control_period": settings.control_period,
      "physics_unroll": settings.physics_unroll,
      "lean_physics": settings.lean_physics,
      "compile_plus_first_call_s": compile_s,
      "timed_call_s": best,
      "control_steps_per_s": control_steps / best,
      "sim_steps_per_s": sim_steps / best,
      "updates_per_s": updates_per_s,
      # The paper's 1e6-simulation-step schedule = this many updates of the batch, at the measured rate (per
      # setting: the vmapped settings train side by side).
      "paper_schedule_updates": paper_schedule_updates,
      "paper_schedule_s": paper_schedule_updates / updates_per_s * n_settings,
      # The config's own schedule (the default trains 3x longer than the paper) at the measured rate.
      "config_schedule_updates": schedule_updates,
      "config_schedule_s": schedule_updates / updates_per_s * n_settings,
      "final_reward_mean": float(np.mean(np.asarray(metrics["reward"])[..., -1])),
  }
