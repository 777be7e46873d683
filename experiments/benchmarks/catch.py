"""Benchmark of the ball-catching trainer: control steps per second during BPTT actor-critic training.

``python -m experiments.bench --suite catch [--envs 64] [--iterations 20] [--sweep 0] [--network rnn]``

Times the jitted training scan (rollout of ``--envs`` trials through MJX + BPTT update) after a warm-up call that
compiles it. ``--sweep K`` vmaps K settings (seeds x learning rates) into the same compiled call and reports the
aggregate rate. Imports only jax / mujoco / flax / optax (no checkpointing), to stay lean on the GPU machine.
"""

from __future__ import annotations

import argparse
import time


def add_arguments(parser: argparse.ArgumentParser) -> None:
  parser.add_argument("--envs", type=int, default=64, help="environments (trials) per update")
  parser.add_argument("--iterations", type=int, default=20, help="updates per timed call")
  parser.add_argument("--control-period", type=int, default=10, help="simulation steps per control step")
  parser.add_argument("--network", choices=("rnn", "ff"), default="rnn")
  parser.add_argument("--sweep", type=int, default=0, help="vmap this many settings into one call (0 = single)")
  parser.add_argument("--repeats", type=int, default=2, help="timed calls; the best is reported")


def run(args) -> dict:
  import jax
  import jax.numpy as jnp
  import numpy as np

  from mjx_grasp.agents.actor_critic import HParams, TrainConfig, make_train
  from mjx_grasp.ball_catch.env import CatchEnvConfig

  if args.envs < 1 or args.iterations < 1 or args.sweep < 0:
    raise ValueError("--envs and --iterations must be >= 1 and --sweep >= 0.")
  cfg = TrainConfig(env=CatchEnvConfig(control_period=args.control_period), network=args.network,
                    num_envs=args.envs, num_iterations=args.iterations)
  train = make_train(cfg)
  n_settings = max(args.sweep, 1)
  if args.sweep:
    # Seeds x a log-spaced learning-rate grid: different traced settings, one compiled call.
    lrs = jnp.asarray(np.geomspace(1e-3, 3e-2, n_settings), jnp.float32)
    hparams = HParams(lr=lrs, alpha=1.0).broadcast(n_settings)
    rngs = jax.vmap(jax.random.PRNGKey)(jnp.arange(n_settings))
    fn = jax.jit(jax.vmap(train))
  else:
    hparams = HParams()
    rngs = jax.random.PRNGKey(0)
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
  sim_steps = control_steps * args.control_period
  paper_schedule_trials = cfg.noise_decay_steps / cfg.sim_steps_per_iteration
  return {
      "envs": args.envs,
      "settings_vmapped": n_settings,
      "iterations": args.iterations,
      "network": args.network,
      "control_period": args.control_period,
      "compile_plus_first_call_s": compile_s,
      "timed_call_s": best,
      "control_steps_per_s": control_steps / best,
      "sim_steps_per_s": sim_steps / best,
      "updates_per_s": n_settings * args.iterations / best,
      # The paper's 1e6-simulation-step schedule = this many updates of the batch, at the measured rate.
      "paper_schedule_updates": paper_schedule_trials,
      "paper_schedule_s": paper_schedule_trials / (n_settings * args.iterations / best) * n_settings,
      "final_reward_mean": float(np.mean(np.asarray(metrics["reward"])[..., -1])),
  }
