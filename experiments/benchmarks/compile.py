"""Where the trainer's compile time goes: ``python -m experiments.bench --suite compile [--config paper]``.

The paper-size trainer compiles for minutes (its init alone 96 s on an H100, README), and one device command may
run 10. This suite compiles the trainer's programs one at a time, cheapest first, from abstract inputs
(``jax.eval_shape``: nothing is executed, no scene is simulated), and prints the trace + lower and the XLA compile
seconds of each as it finishes, so a run stopped at its time limit still says which part took the time:

  network_init   the Q-networks' parameters (tiny canvas)
  q_maps         both Q maps at all rotations for the B scenes (one acting forward pass)
  env_reset      ``vmap(env.reset)`` over the B scenes (drop + settle by physics + render)
  env_step       ``vmap(env.step)`` over the B scenes (one primitive by physics + render + reward)
  init           the trainer's init (network init + reset + first acting pass + replay)
  env_chunk      a chunk of physics-only iterations (random actions, auto-reset)
  learner_chunk  a chunk of network-only iterations (acting, targets, update; the scenes frozen)
  run_chunk      the real chunk: everything of an iteration

The persistent compilation cache is bypassed (``jax_enable_compilation_cache`` off) so that each figure is a
compile, not a cache read.

``--run`` also executes each compiled part and prints its first run's seconds (and a second run's, when the first
took under ``--rerun-below`` s): on an H100 the paper-size init ran for 278-329 s after compiling in 37 s, and
this says which part runs that long. Each part runs on the outputs of the parts before it where they exist
(``env_step`` on ``env_reset``'s scenes, the chunks on ``init``'s state, ``q_maps`` on ``network_init``'s
parameters) and on zeros of the right shapes otherwise (``q_maps`` without a reset: a convolution's time does not
depend on the pixels).
"""

from __future__ import annotations

import time

PARTS = ("network_init", "q_maps", "env_reset", "env_step", "init", "env_chunk", "learner_chunk", "run_chunk")


def lower_and_compile(fn, fn_args: tuple, label: str):
  """Traces and lowers ``fn`` (jitted here unless it already is) at ``fn_args``, then compiles it, announcing each
  step under ``label`` as it starts, so that a run stopped at its time limit says which step it was in.

  Returns (compiled, lower_s, compile_s)."""
  import jax

  jitted = fn if hasattr(fn, "lower") else jax.jit(fn)
  print(f"{label}: tracing and lowering ...", flush=True)
  t0 = time.perf_counter()
  lowered = jitted.lower(*fn_args)
  lower_s = time.perf_counter() - t0
  print(f"{label}: lowered in {lower_s:.1f} s; compiling ...", flush=True)
  t0 = time.perf_counter()
  compiled = lowered.compile()
  return compiled, lower_s, time.perf_counter() - t0


def add_arguments(parser) -> None:
  parser.add_argument("--config", default="paper", help="named training config (experiments/configs.py)")
  parser.add_argument("--batch", type=int, default=None, help="scenes B (default: the config's)")
  parser.add_argument("--iters", type=int, default=1,
                      help="iterations per chunk (the scan body compiles once; XLA inlines a chunk of 1, which on "
                           "the CPU compiles in under half the time)")
  parser.add_argument("--parts", default=",".join(PARTS), help=f"comma list, in this order, of {', '.join(PARTS)}")
  parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
  parser.add_argument("--run", action="store_true", help="also run each compiled part and time it")
  parser.add_argument("--rerun-below", type=float, default=30.0,
                      help="with --run: time a second run when the first took under this many seconds")


def _parts(text: str) -> list[str]:
  parts = [p.strip() for p in text.split(",") if p.strip()]
  unknown = sorted(set(parts) - set(PARTS))
  if unknown or not parts:
    raise SystemExit(f"--parts: unknown {unknown or 'empty list'}; choose from {', '.join(PARTS)}")
  return parts


def run(args) -> dict:
  import jax

  parts = _parts(args.parts)
  chunks = [p for p in parts if p.endswith("_chunk")]
  if args.run and chunks and ("init" not in parts or parts.index("init") > parts.index(chunks[0])):
    raise SystemExit(f"--run: {chunks[0]} runs on init's state; list init before it in --parts")
  cache_was_on = jax.config.jax_enable_compilation_cache
  jax.config.update("jax_enable_compilation_cache", False)
  try:
    return _run(args, parts)
  finally:  # the caller's setting back (the test suite runs this in a process that uses the cache)
    jax.config.update("jax_enable_compilation_cache", cache_was_on)


def _run(args, parts: list[str]) -> dict:
  import jax
  import jax.numpy as jnp

  from experiments import configs as configs_lib
  from experiments.benchmarks.train import chunk_config
  from experiments.common import device_info, write_json_atomic
  from mjx_grasp.agents import dqn

  cfg = chunk_config(args)
  t0 = time.perf_counter()
  trainer = dqn.make_train(cfg.train)
  build_s = time.perf_counter() - t0
  env, network, b = trainer.env, trainer.network, cfg.train.num_scenes
  hparams = configs_lib.make_hparams(cfg, env)
  rng = jax.random.PRNGKey(cfg.seed)
  keys = jax.random.split(rng, b)
  num_objects = jnp.int32(cfg.train.phases[-1][1])  # traced, as in the trainer

  # Abstract arguments of every part (shapes and dtypes only).
  state = jax.eval_shape(trainer.init, rng, hparams)
  variables = {"params": state.params, **state.net_state}
  obs = state.env_state.obs
  reset_batch = jax.vmap(env.reset, in_axes=(0, None))
  step_batch = jax.vmap(env.step, in_axes=(0, 0, 0, None))
  programs = {
      "network_init": (network.init, (rng,)),
      "q_maps": (network.apply, (variables, obs.colour, obs.depth, obs.target_mask)),
      "env_reset": (reset_batch, (keys, num_objects)),
      "env_step": (step_batch, (state.env_state, state.action, keys, hparams.reward_weights)),
      "init": (trainer.init, (rng, hparams)),
      "env_chunk": (trainer.env_chunk, (state, hparams)),
      "learner_chunk": (trainer.learner_chunk, (state, hparams)),
      "run_chunk": (trainer.run_chunk, (state, hparams)),
  }
  result = {"config": cfg.name, "scenes": b, "iterations_per_chunk": args.iters, "build_s": build_s,
            "heightmap": configs_lib._heightmap_size(cfg.train.env), "network": configs_lib.to_dict(cfg.train.network),
            "object_pool": list(cfg.train.env.scene.object_pool), "parts": {}}
  print(f"[bench compile] {cfg.name}: {b} scenes, parts {', '.join(parts)}", flush=True)
  def save_partial():  # after each compile and each run, so that a run stopped at its time limit keeps them
    if args.json:
      write_json_atomic(args.json, {"suite": "compile", "device": device_info(), "partial": True, **result})

  outputs: dict = {}  # with --run: each part's result, the next parts' inputs
  for name in parts:
    fn, fn_args = programs[name]
    compiled, lower_s, compile_s = lower_and_compile(fn, fn_args, f"[bench compile] {name}")
    result["parts"][name] = {"lower_s": lower_s, "compile_s": compile_s}
    print(f"{name}: lower {lower_s:.1f} s, compile {compile_s:.1f} s", flush=True)
    save_partial()
    if args.run:
      concrete = _concrete_args(name, fn_args, outputs, rng, keys, num_objects, hparams)
      print(f"[bench compile] {name}: running ...", flush=True)
      outputs[name], times = _time_runs(compiled, concrete, args.rerun_below)
      result["parts"][name].update(times)
      print(f"{name}: " + ", ".join(f"{k} {v:.2f} s" for k, v in times.items()), flush=True)
      save_partial()
  return result


def _zeros_like(tree):
  import jax
  import jax.numpy as jnp

  return jax.tree.map(lambda a: jnp.zeros(a.shape, a.dtype), tree)


def _concrete_args(name: str, abstract_args: tuple, outputs: dict, rng, keys, num_objects, hparams) -> tuple:
  """``name``'s arguments as arrays: the earlier parts' outputs where they exist, zeros of the shapes otherwise."""
  if name == "network_init":
    return (rng,)
  if name == "q_maps":
    variables = outputs.get("network_init")
    variables = dict(variables) if variables is not None else _zeros_like(abstract_args[0])
    return (variables, *_zeros_like(abstract_args[1:]))
  if name == "env_reset":
    return (keys, num_objects)
  if name == "env_step":
    env_state = outputs.get("env_reset", None)
    env_state = env_state if env_state is not None else _zeros_like(abstract_args[0])
    return (env_state, _zeros_like(abstract_args[1]), keys, hparams.reward_weights)
  if name == "init":
    return (rng, hparams)
  return (outputs["init"], hparams)  # the chunks (run() checked that init comes first)


def _time_runs(compiled, fn_args: tuple, rerun_below: float):
  """Runs ``compiled`` once (and again when that took under ``rerun_below`` s); returns (output, seconds)."""
  import jax

  t0 = time.perf_counter()
  out = jax.block_until_ready(compiled(*fn_args))
  times = {"first_run_s": time.perf_counter() - t0}
  if times["first_run_s"] < rerun_below:
    t0 = time.perf_counter()
    out = jax.block_until_ready(compiled(*fn_args))
    times["second_run_s"] = time.perf_counter() - t0
  return out, times
