"""Q-network benchmark: ``python -m experiments.bench --suite networks --batch B --json OUT``.

Measures, per compute dtype:
- Q-map inferences/s: one inference = both maps (push and grasp), all R rotations, one scene (`QNetwork.apply`).
- SGD steps/s: one DQN-like update on a batch of B scenes: forward the executed rotation k and k + R/2 (the grasp
  symmetry label VPG back-propagates) with gradients, Huber loss on the executed pixel only, optax SGD with momentum
  0.9 and weight decay 2e-5 (the paper's optimiser).
- The acting pass's rotation resampling (in and back) per call, and with --breakdown the trunks + heads alone on
  ready canvases, as configured and without CAM and / or normalisation layers: where an inference's time goes.
- FLOPs per inference / per step counted from the jaxpr (convolutions and matrix products; `flops.py` says why not
  XLA's cost analysis), achieved TFLOP/s, and the fraction of the device's peak.

Peaks used (per dtype, dense, no sparsity): H100 / H200 bfloat16: 800 TFLOP/s (a large bf16 matmul measured on the
project's H100; the datasheet says 989). float32: 67 TFLOP/s, the H100 SXM non-tensor FP32 peak. XLA's default
precision lets float32 convs run on TF32 tensor cores on Hopper, so the float32 result also reports the fraction of
the dense TF32 datasheet peak (495 TFLOP/s); pass --fp32-precision highest to forbid TF32. Other devices: no peak
unless --peak-tflops is given.
"""

from __future__ import annotations

import argparse
import contextlib
import time
from typing import Any

PEAK_TFLOPS = {"bfloat16": 800.0, "float32": 67.0}
TF32_PEAK_TFLOPS = 495.0
_HOPPER = ("H100", "H200", "GH200")


def add_arguments(parser: argparse.ArgumentParser) -> None:
  parser.add_argument("--batch", type=int, default=2, help="scenes per inference call / per SGD step")
  parser.add_argument("--resolution", type=int, default=224, help="heightmap side (pixels)")
  parser.add_argument("--arch", default="resnet50",
                      help="trunk arch (resnet50 = paper; densenet121 = the VPG / GIT baselines; tiny for a CPU check)")
  parser.add_argument("--dtype", choices=("float32", "bfloat16", "both"), default="both")
  parser.add_argument("--iters", type=int, default=10, help="timed calls per measurement")
  parser.add_argument("--warmup", type=int, default=2, help="untimed calls after compiling")
  parser.add_argument("--output-stride", type=int, default=None, help="dilate the trunk to this stride")
  parser.add_argument("--norm", choices=("group", "batch", "none"), default="group",
                      help="none: no normalisation layers (what they cost; not a network to train)")
  parser.add_argument("--head", choices=("vpg", "git"), default="vpg")
  parser.add_argument("--shared-trunk", action="store_true", help="one trunk, two heads (GIT) instead of two nets")
  parser.add_argument("--no-cam", action="store_true", help="ablation: no channel attention (needed by densenet121)")
  parser.add_argument("--streams", choices=("joint", "colour_depth"), default="joint",
                      help="colour_depth: VPG's colour + mask and depth trunks (the vpg_target network with "
                           "--arch densenet121 --no-cam)")
  parser.add_argument("--skip-train", action="store_true", help="only measure inference")
  parser.add_argument("--skip-inference", action="store_true",
                      help="only measure the SGD step (so that a big network's long compile has the whole time limit)")
  parser.add_argument("--breakdown", action="store_true",
                      help="also time the trunks + heads alone on ready canvases, as configured and without CAM "
                           "and / or normalisation layers (one more compile each), to show where the acting "
                           "pass's time goes")
  parser.add_argument("--fp32-precision", choices=("default", "highest"), default="default",
                      help="matmul/conv precision of float32 runs (default allows TF32 on GPUs)")
  parser.add_argument("--peak-tflops", type=float, default=None,
                      help="override the device peak (TFLOP/s) used for the fraction, for every dtype")


def _time(fn, args, iters: int, warmup: int) -> float:
  """Seconds per call of `fn(*args)` (outputs blocked on, so asynchronous dispatch is not mistaken for speed)."""
  import jax

  for _ in range(warmup):
    jax.block_until_ready(fn(*args))
  start = time.perf_counter()
  for _ in range(iters):
    out = fn(*args)
  jax.block_until_ready(out)
  return (time.perf_counter() - start) / iters


def _say(dtype: str, message: str) -> None:
  """A progress line as each part finishes: a run cut off by its time limit (a device call) still shows where the
  time went."""
  print(f"[bench networks {dtype}] {message}", flush=True)


def _peak(dtype: str, device: dict, override: float | None) -> float | None:
  if override is not None:
    return override
  if device["platform"] == "gpu" and any(h in device["device_kind"] for h in _HOPPER):
    return PEAK_TFLOPS[dtype]
  return None


def _acting_parts(args: argparse.Namespace, cfg: Any, net: Any, obs: tuple, dtype: str, infer_s: float) -> dict:
  """The acting pass in its parts: the rotation resampling in (rotate + pad + normalise + cast, the B x R canvases
  materialised as the trunk reads them) and back (both maps rotated back, cropped and upsampled), always; with
  --breakdown also the trunks + heads alone on ready canvases, as configured and with CAM and / or every
  normalisation layer removed (`norm="none"`), each its own compiled program on the same canvases."""
  import dataclasses

  import jax
  import jax.numpy as jnp

  from networks import rotation
  from networks.q_maps import QMapModel, make_q_network
  from networks.resnet import count_params

  b, r, n, f = args.batch, cfg.num_rotations, args.resolution, net.feature_size
  angles = jnp.broadcast_to(rotation.rotation_angles(jnp.arange(r), r), (b, r))

  # The acting pass's own two resampling steps (`QNetwork.apply_rotations`).
  def rotate_in(colour, depth, mask):
    return net.rotated_canvases(colour, depth, mask, angles)

  def rotate_back(push, grasp):
    return net.maps_over_heightmap(push, angles), net.maps_over_heightmap(grasp, angles)

  # Compiled before timing, so that no compile lands in a measurement even with --warmup 0.
  rotate_in = jax.jit(rotate_in).lower(*obs).compile()
  canvases = jax.block_until_ready(rotate_in(*obs))
  maps = jax.random.normal(jax.random.PRNGKey(0), (2, b * r, f, f), jnp.float32)
  maps = (maps[0], maps[1])
  rotate_back = jax.jit(rotate_back).lower(*maps).compile()
  parts = {"rotate_in_ms": _time(rotate_in, obs, args.iters, args.warmup) * 1e3,
           "rotate_back_ms": _time(rotate_back, maps, args.iters, args.warmup) * 1e3}
  out: dict[str, Any] = {"rotation_resample_ms_per_call": round(parts["rotate_in_ms"] + parts["rotate_back_ms"], 3)}
  _say(dtype, f"rotation resampling: in {parts['rotate_in_ms']:.2f} ms, back {parts['rotate_back_ms']:.2f} ms "
              f"per call")
  if not args.breakdown:
    return out
  variants = {"as_configured": cfg}
  if cfg.cam:
    variants["no_cam"] = dataclasses.replace(cfg, cam=False)
  if cfg.norm != "none":
    variants["no_norm"] = dataclasses.replace(cfg, norm="none")
    if cfg.cam:
      variants["no_norm_no_cam"] = dataclasses.replace(cfg, norm="none", cam=False)
  params = {}
  for name, vcfg in variants.items():
    variables = jax.jit(make_q_network(vcfg, n).init)(jax.random.PRNGKey(1234))
    params[name] = count_params(variables["params"])
    model = QMapModel(vcfg)
    forward = jax.jit(lambda v, x, model=model: model.apply(v, x, False))
    t0 = time.perf_counter()
    forward = forward.lower(variables, canvases).compile()
    compile_s = time.perf_counter() - t0
    parts[f"trunks_heads_{name}_ms"] = _time(forward, (variables, canvases), args.iters, args.warmup) * 1e3
    _say(dtype, f"trunks + heads, {name}: {parts[f'trunks_heads_{name}_ms']:.2f} ms per call of {b * r} canvases "
                f"(compiled in {compile_s:.1f} s)")
    del variables
  full = parts["trunks_heads_as_configured_ms"]
  shares = {"rotation": (parts["rotate_in_ms"] + parts["rotate_back_ms"]) / (infer_s * 1e3),
            "trunks_heads": full / (infer_s * 1e3)}
  if "no_norm" in variants:
    # What removing the normalisation layers saves, as a share of the trunks + heads as configured.
    shares["norm_of_trunks_heads"] = 1.0 - parts["trunks_heads_no_norm_ms"] / full
  if "no_cam" in variants:
    shares["cam_of_trunks_heads"] = 1.0 - parts["trunks_heads_no_cam_ms"] / full
  out["breakdown_ms_per_call"] = {k: round(v, 3) for k, v in parts.items()}
  out["breakdown_params"] = params
  out["breakdown_shares"] = {k: round(v, 4) for k, v in shares.items()}
  out["breakdown_note"] = ("shares of the acting pass (infer_ms_per_call) for rotation and trunks_heads; norm / cam "
                           "shares are what removing them saves of trunks_heads; parts are separate programs, so "
                           "they need not sum to the whole")
  _say(dtype, "shares: " + ", ".join(f"{k} {v:.1%}" for k, v in shares.items()))
  return out


def _bench_dtype(args: argparse.Namespace, dtype: str, device: dict) -> dict:
  import jax
  import jax.numpy as jnp
  import numpy as np

  from networks.q_maps import QNetConfig, make_q_network
  from networks.resnet import count_params

  cfg = QNetConfig(arch=args.arch, compute_dtype=dtype, output_stride=args.output_stride, norm=args.norm,
                   head=args.head, shared_trunk=args.shared_trunk, cam=not args.no_cam, streams=args.streams)
  net = make_q_network(cfg, args.resolution)
  n, b, r = args.resolution, args.batch, cfg.num_rotations
  _say(dtype, f"{args.arch} ({args.streams}) at {n} x {n}, {b} scene(s) x {r} rotations: initialising ...")
  t0 = time.perf_counter()
  variables = jax.block_until_ready(jax.jit(net.init)(jax.random.PRNGKey(1234)))
  init_s = time.perf_counter() - t0
  rng = np.random.default_rng(0)
  colour = jnp.asarray(rng.uniform(0, 1, (b, n, n, 3)), jnp.float32)
  depth = jnp.asarray(rng.uniform(0, 0.1, (b, n, n)), jnp.float32)
  mask = jnp.asarray(rng.uniform(0, 1, (b, n, n)) > 0.9, jnp.float32)

  result: dict[str, Any] = {
      "compute_dtype": dtype,
      "padded_size": net.padded_size,
      "padding_area_ratio": round(net.padded_size ** 2 / n ** 2, 3),
      "q_cells_per_rotation": f"{net.feature_size}x{net.feature_size}",
      "stride": cfg.stride,
      "params": count_params(variables["params"]),
      "init_s": round(init_s, 2),
  }
  peak = _peak(dtype, device, args.peak_tflops)
  obs = (colour, depth, mask)
  if args.skip_inference:
    _say(dtype, f"initialised in {init_s:.1f} s ({result['params']:,} params)")
  else:
    _say(dtype, f"initialised in {init_s:.1f} s ({result['params']:,} params); compiling inference ...")
    result.update(_inference(args, net, cfg, variables, obs, dtype, peak))
  if not args.skip_train:
    result.update(_sgd_step(args, net, cfg, variables, obs, dtype, peak, rng))
  result["peak_tflops_used"] = peak
  return result


def _inference(args: argparse.Namespace, net: Any, cfg: Any, variables: Any, obs: tuple, dtype: str,
               peak: float | None) -> dict:
  import jax

  from experiments.benchmarks.flops import count_flops

  colour, depth, mask = obs
  b = args.batch
  result: dict[str, Any] = {}

  # Inference: all R rotations of B scenes through the trunk as one batch of B * R canvases.
  t0 = time.perf_counter()
  infer_lowered = jax.jit(net.apply).lower(variables, colour, depth, mask)
  infer = infer_lowered.compile()
  result["infer_compile_s"] = round(time.perf_counter() - t0, 2)
  sec = _time(infer, (variables, colour, depth, mask), args.iters, args.warmup)
  # Counted from the jaxpr (see experiments/benchmarks/flops.py for why not XLA's cost analysis).
  flops, result["flops_source"] = count_flops(net.apply, variables, colour, depth, mask), "jaxpr"
  result["infer_ms_per_call"] = round(sec * 1e3, 3)
  result["inferences_per_s"] = round(b / sec, 2)
  _say(dtype, f"inference compiled in {result['infer_compile_s']:.1f} s: {sec * 1e3:.2f} ms per call, "
              f"{b / sec:,.1f} inferences/s")
  result["gflops_per_inference"] = round(flops / b / 1e9, 3)
  achieved = flops / sec / 1e12
  result["infer_tflops_per_s"] = round(achieved, 3)
  if peak:
    result["infer_fraction_of_peak"] = round(achieved / peak, 4)
    if dtype == "float32" and args.peak_tflops is None:
      result["infer_fraction_of_tf32_peak"] = round(achieved / TF32_PEAK_TFLOPS, 4)

  result.update(_acting_parts(args, cfg, net, obs, dtype, sec))
  return result


def _sgd_step(args: argparse.Namespace, net: Any, cfg: Any, variables: Any, obs: tuple, dtype: str,
              peak: float | None, rng: Any) -> dict:
  """One SGD step of a DQN-like loss on the executed pixels, compiled and timed; a progress line before each of its
  slow parts (a big network's FLOP count, lowering and compile each take minutes on a GPU)."""
  import jax
  import jax.numpy as jnp
  import optax

  from experiments.benchmarks.flops import count_flops
  from networks import rotation

  colour, depth, mask = obs
  n, b, r = args.resolution, args.batch, cfg.num_rotations
  result: dict[str, Any] = {}
  tx = optax.chain(optax.add_decayed_weights(2e-5), optax.sgd(1e-4, momentum=0.9))
  opt_state = jax.jit(tx.init)(variables["params"])
  # A DQN-like batch: executed primitive, rotation and pixel per scene, and a target value.
  primitive = jnp.asarray(rng.integers(0, 2, b), jnp.int32)
  k = jnp.asarray(rng.integers(0, r, b), jnp.int32)
  rows = jnp.asarray(rng.integers(0, n, b), jnp.int32)
  cols = jnp.asarray(rng.integers(0, n, b), jnp.int32)
  target = jnp.asarray(rng.uniform(0, 1, b), jnp.float32)
  rotations = jnp.stack([k, rotation.half_turn(k, r)], axis=1)

  def loss_fn(params, batch_stats):
    vs = {"params": params, **({"batch_stats": batch_stats} if batch_stats is not None else {})}
    (q_push, q_grasp), new_vs = net.apply_rotations(vs, colour, depth, mask, rotations, True)
    idx = jnp.arange(b)
    q_k = jnp.where(primitive == 0, q_push[idx, 0, rows, cols], q_grasp[idx, 0, rows, cols])
    loss = optax.huber_loss(q_k, target)
    # A parallel-jaw grasp at k is the grasp at k + R/2: VPG trains that rotation with the same label.
    loss = loss + jnp.where(primitive == 1, optax.huber_loss(q_grasp[idx, 1, rows, cols], target), 0.0)
    return jnp.mean(loss), new_vs.get("batch_stats")

  def sgd_step(params, batch_stats, opt_state):
    (loss, batch_stats), grads = jax.value_and_grad(loss_fn, has_aux=True)(params, batch_stats)
    updates, opt_state = tx.update(grads, opt_state, params)
    return optax.apply_updates(params, updates), batch_stats, opt_state, loss

  state = (variables["params"], variables.get("batch_stats"), opt_state)
  _say(dtype, "SGD step: counting its FLOPs ...")
  # Counted before the step runs: it donates (deletes) these buffers.
  t0 = time.perf_counter()
  flops, result["sgd_flops_source"] = count_flops(sgd_step, *state), "jaxpr"
  _say(dtype, f"SGD step: counted in {time.perf_counter() - t0:.1f} s; lowering ...")
  t0 = time.perf_counter()
  step_lowered = jax.jit(sgd_step, donate_argnums=(0, 1, 2)).lower(*state)
  result["train_lower_s"] = round(time.perf_counter() - t0, 2)
  _say(dtype, f"SGD step: lowered in {result['train_lower_s']:.1f} s; compiling ...")
  step = step_lowered.compile()
  result["train_compile_s"] = round(time.perf_counter() - t0, 2)  # lowering included, as before it was split out
  _say(dtype, f"SGD step compiled in {result['train_compile_s']:.1f} s, lowering included; timing ...")
  for _ in range(args.warmup):
    state = step(*state)[:3]
  jax.block_until_ready(state)
  start = time.perf_counter()
  for _ in range(args.iters):
    *state, loss = step(*state)
  jax.block_until_ready(loss)
  sec = (time.perf_counter() - start) / args.iters
  result["sgd_steps_per_s"] = round(1.0 / sec, 3)
  result["sgd_ms_per_step"] = round(sec * 1e3, 3)
  result["sgd_batch_scenes"] = b
  result["sgd_final_loss"] = float(loss)
  _say(dtype, f"{sec * 1e3:.2f} ms per SGD step of {b} scene(s)")
  result["gflops_per_sgd_step"] = round(flops / 1e9, 3)
  achieved = flops / sec / 1e12
  result["sgd_tflops_per_s"] = round(achieved, 3)
  if peak:
    result["sgd_fraction_of_peak"] = round(achieved / peak, 4)
  return result


def run(args: argparse.Namespace) -> dict:
  import jax

  from experiments.common import device_info

  if args.batch < 1 or args.iters < 1 or args.warmup < 0:
    raise ValueError(f"--batch ({args.batch}) and --iters ({args.iters}) must be >= 1 and --warmup >= 0")
  if args.skip_inference and args.skip_train:
    raise ValueError("--skip-inference measures the SGD step alone and --skip-train skips it: nothing would be left "
                     "to measure; drop one of them")
  if args.skip_inference and args.breakdown:
    raise ValueError("--skip-inference measures the SGD step alone, but --breakdown times the acting pass's parts: "
                     "drop one of them")
  device = device_info()
  dtypes = ("float32", "bfloat16") if args.dtype == "both" else (args.dtype,)
  results = {}
  for dtype in dtypes:
    highest = dtype == "float32" and args.fp32_precision == "highest"
    with jax.default_matmul_precision("highest") if highest else contextlib.nullcontext():
      results[dtype] = _bench_dtype(args, dtype, device)
  return {
      "config": {"arch": args.arch, "resolution": args.resolution, "batch": args.batch, "iters": args.iters,
                 "warmup": args.warmup,
                 "output_stride": args.output_stride, "norm": args.norm, "head": args.head,
                 "shared_trunk": args.shared_trunk, "cam": not args.no_cam, "streams": args.streams,
                 "fp32_precision": args.fp32_precision, "breakdown": args.breakdown,
                 "skip_inference": args.skip_inference, "skip_train": args.skip_train},
      "peaks_note": "bf16 800 TFLOP/s (measured H100 matmul), fp32 67 TFLOP/s (H100 non-tensor); TF32 495",
      "results": results,
      "device_name": device["name"],
  }
