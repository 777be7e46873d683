"""Benchmark of the whole trainer: ``python -m experiments.bench --suite train [--config paper] [--batch B] [--iters N]``.

One action = render + both Q-nets at all rotations + primitive physics + one
update (for each of the B scenes). Reports end-to-end actions/s of the real
compiled chunk, and, measured separately in the same process, the network part
alone (forward + update, the scene frozen) and the physics part alone (random
actions, no network), plus peak device memory where the backend reports it.
Needs no orbax (nothing is checkpointed).
"""

from __future__ import annotations

import time


def add_arguments(parser) -> None:
  parser.add_argument("--config", default="paper", help="named training config (experiments/configs.py)")
  parser.add_argument("--batch", type=int, default=None, help="scenes B (default: the config's)")
  parser.add_argument("--iters", type=int, default=10, help="iterations per timed chunk")
  parser.add_argument("--repeats", type=int, default=2, help="timed chunks per measurement (after a warm-up)")
  parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
  parser.add_argument("--skip-env-only", action="store_true",
                      help="skip the world-only measurement (it compiles the physics once more)")
  parser.add_argument("--skip-network-only", action="store_true",
                      help="skip the network-only measurement (it compiles the networks and the update once more: "
                           "minutes at the paper's sizes)")


def chunk_config(args):
  """The named config (``args.config`` + ``--set`` overrides) run as one chunk of ``args.iters`` iterations, at
  ``args.batch`` scenes when given: what a trainer benchmark times or compiles."""
  from experiments import configs as configs_lib

  overrides = list(args.overrides) + [f"train.iterations_per_chunk={args.iters}",
                                      f"train.num_iterations={args.iters}", f"checkpoint_every={args.iters}"]
  if args.batch is not None:
    overrides.append(f"train.num_scenes={args.batch}")
  return configs_lib.get_config(args.config, overrides)


def _time_chunk(fn, state, hparams, repeats):
  import jax

  t0 = time.perf_counter()
  state, _ = fn(state, hparams)
  jax.block_until_ready(state)
  compile_s = time.perf_counter() - t0
  times = []
  for _ in range(repeats):
    t0 = time.perf_counter()
    state, _ = fn(state, hparams)
    jax.block_until_ready(state)
    times.append(time.perf_counter() - t0)
  return state, compile_s, min(times)


def run(args) -> dict:
  from mjx_grasp.agents import dqn

  cfg = chunk_config(args)
  return measure(cfg, dqn.make_train(cfg.train), args)


def measure(cfg, trainer, args) -> dict:
  """Times ``trainer`` (built from ``cfg``, on any world) as ``run`` does; ``args`` as ``add_arguments`` parses."""
  import jax

  from experiments import configs as configs_lib
  from experiments.benchmarks.compile import lower_and_compile
  from experiments.common import device_info, write_json_atomic
  from mjx_grasp.agents import replay as replay_lib

  hparams = configs_lib.make_hparams(cfg, trainer.env)
  # Init lowered, compiled and run as three timed steps, each announced, so that a run stopped at its time limit
  # (as on an H100 at the paper's sizes) still says which step it was in.
  print(f"[bench train] {cfg.name}: {cfg.train.num_scenes} scenes", flush=True)
  rng = jax.random.PRNGKey(cfg.seed)
  compiled, init_lower_s, init_compile_s = lower_and_compile(trainer.init, (rng, hparams), "[bench train] init")
  print(f"[bench train] init compiled in {init_compile_s:.1f} s; running ...", flush=True)
  t0 = time.perf_counter()
  state = compiled(rng, hparams)
  jax.block_until_ready(state)
  init_run_s = time.perf_counter() - t0
  init_s = init_lower_s + init_compile_s + init_run_s
  print(f"[bench train] init ran in {init_run_s:.1f} s ({init_s:.1f} s in all)", flush=True)
  b, n = cfg.train.num_scenes, args.iters
  result = {"config": cfg.name, "overrides": list(args.overrides), "scenes": b, "iterations_per_chunk": n,
            "init_s_incl_compile": init_s,
            "init_lower_s": init_lower_s, "init_compile_s": init_compile_s, "init_run_s": init_run_s,
            "replay_bytes": replay_lib.nbytes(state.replay),
            "heightmap": configs_lib._heightmap_size(cfg.train.env), "network": configs_lib.to_dict(cfg.train.network)}
  parts = [("end_to_end", trainer.run_chunk)]
  if not args.skip_network_only:
    parts.append(("network_only", trainer.learner_chunk))
  if not args.skip_env_only:
    parts.append(("env_only", trainer.env_chunk))
  for name, fn in parts:
    print(f"[bench train] {name}: compiling and timing {args.repeats} chunk(s) of {n} iterations ...", flush=True)
    state, compile_s, best = _time_chunk(fn, state, hparams, args.repeats)
    result[name] = {"actions_per_s": n * b / best, "s_per_iteration": best / n, "compile_s": compile_s}
    print(f"{name}: {n * b / best:,.1f} actions/s ({best / n:.3f} s per iteration of {b} scenes; "
          f"compile + first call {compile_s:.1f} s)", flush=True)
    if args.json:  # a part at a time, so that a run stopped at its time limit keeps what it measured
      write_json_atomic(args.json, {"suite": "train", "device": device_info(), "partial": True, **result})
  e2e = result["end_to_end"]["s_per_iteration"]
  for name in ("network", "env"):
    if f"{name}_only" in result:
      result[f"share_{name}"] = result[f"{name}_only"]["s_per_iteration"] / e2e
  stats = None
  try:
    stats = jax.devices()[0].memory_stats()
  except Exception:  # noqa: BLE001 - backends without memory stats
    stats = None
  result["peak_memory_bytes"] = (stats or {}).get("peak_bytes_in_use")
  return result
