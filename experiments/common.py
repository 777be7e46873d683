"""Small helpers shared by the command-line tools (no algorithms here)."""

from __future__ import annotations

import json
import os
import platform
import tempfile
import time
from typing import Any


def device_info() -> dict[str, Any]:
  """Names the accelerator (or CPU) that produced a figure."""
  import jax

  devices = jax.devices()
  d = devices[0]
  kind = getattr(d, "device_kind", d.platform)
  if d.platform == "cpu":
    kind = f"{platform.processor() or platform.machine()} ({os.cpu_count()} cores)"
  return {
      "platform": d.platform,
      "device_kind": kind,
      "device_count": len(devices),
      "jax_version": jax.__version__,
      "name": f"{len(devices)} x {kind}" if len(devices) > 1 else kind,
  }


CACHE_ENV = "MJX_GRASP_COMPILATION_CACHE"
_CACHE_OFF = ("off", "0", "false", "no", "none")


def enable_compilation_cache(log=print) -> str | None:
  """Turns on JAX's persistent compilation cache for a command-line run; call it before anything compiles.

  A rerun, a resumed run, or an evaluation or sweep of the same shapes then loads its compiled programs from disk
  instead of compiling them again: the ``smoke`` training run took 278 s the first time and 44 s the second on the
  2-core CPU (peak memory 7.4 GB against 1.8 GB), its two cached programs 4.7 MB on disk. Only programs that took
  at least ``jax_persistent_cache_min_compile_time_secs`` (1 s) to compile are stored.

  The folder is, first found: JAX's own setting (``JAX_COMPILATION_CACHE_DIR`` or ``jax.config``), then
  ``$MJX_GRASP_COMPILATION_CACHE``, then ``$XDG_CACHE_HOME/mjx_grasp/jax`` (``~/.cache/mjx_grasp/jax``).
  ``MJX_GRASP_COMPILATION_CACHE=off`` leaves the cache off. Benchmarks do not call this: they time compiles.

  Returns:
    the cache folder, or None when the cache is off.
  """
  import jax

  setting = os.environ.get(CACHE_ENV, "").strip()
  if setting.lower() in _CACHE_OFF:
    return None
  if jax.config.jax_compilation_cache_dir:
    return jax.config.jax_compilation_cache_dir
  path = setting or os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "mjx_grasp",
                                 "jax")
  try:
    os.makedirs(path, exist_ok=True)
  except OSError as e:
    log(f"compilation cache off: cannot create {path} ({e}); set {CACHE_ENV} to a writable folder, or to off")
    return None
  jax.config.update("jax_compilation_cache_dir", path)
  return path


def format_eta(seconds: float) -> str:
  seconds = int(max(seconds, 0))
  return f"{seconds // 3600:d}:{seconds % 3600 // 60:02d}:{seconds % 60:02d}"


def progress_line(label: str, iteration: int, total: int, rate: float, eta_s: float, metrics: dict,
                  includes_compile: bool = False) -> str:
  """One chunk's progress: iteration, actions/s, ETA and the chunk's mean loss, epsilon and success rates.

  ``includes_compile`` marks a process's first chunk, whose time (so rate and ETA) includes the chunk's compile.
  """
  import numpy as np

  mean = {k: float(np.mean(v)) for k, v in metrics.items()}
  failures = int(np.sum(metrics.get("physics_failures", 0)))
  saturated = int(np.sum(metrics.get("contacts_saturated", 0)))
  return (f"[{label}] it {iteration}/{total}  {rate:.1f} actions/s  ETA {format_eta(eta_s)}  "
          f"loss {mean['loss']:.4f}  eps {mean['epsilon']:.3f}  grasp {mean['grasp_success']:.2f}  "
          f"target {mean['target_success']:.2f}  push/grasp {mean['push_ratio']:.2f}/{1 - mean['push_ratio']:.2f}"
          + (f"  physics failures {failures}" if failures else "")
          + (f"  contact cap reached in {saturated} actions (raise train.env.scene.max_contacts)" if saturated else "")
          + ("  (rate and ETA include the compile)" if includes_compile else ""))


def failure_warning(label: str, failures: dict[int, str]) -> str:
  """The warning ``train_runs`` logs for runs that failed (run index -> ``FAILURE_REASONS`` value): what each kind
  of failure that occurred did to its run, and where to look closer."""
  from mjx_grasp.agents.dqn import FAILURE_REASONS

  consequences = {
      FAILURE_REASONS[1]: "after a non-finite loss a run's parameters are lost",
      FAILURE_REASONS[2]: ("a physics blow-up was undone and not learned from (side-by-side runs go on whatever "
                           "train.stop_on_physics_failure says)"),
  }
  seen = [consequences.get(kind, kind) for kind in dict.fromkeys(failures.values())]
  return (f"[{label}] warning: first failure of runs {failures}: {'; '.join(seen)}. experiments.train of one "
          "setting saves the offending scene, and stops unless train.stop_on_physics_failure=False tolerates it")


def next_chunk_would_overrun(time_limit_s: float | None, t0: float, chunk_s: float | None,
                             after_s: float = 0.0) -> bool:
  """True when, at the pace of the last steady chunk (``chunk_s``; None: only the first one has run, its time is
  mostly compile), one more chunk and ``after_s`` (e.g. the checkpoint write that follows a stop) would end past
  ``time_limit_s`` seconds counted from ``t0``: the loop stops before it rather than after crossing the budget.
  None: no limit."""
  if time_limit_s is None:
    return False
  return time.time() - t0 + (chunk_s or 0.0) + after_s >= time_limit_s


def train_runs(trainer: Any, rngs: Any, hparams: Any, *, label: str = "runs", time_limit_s: float | None = None,
               eval_iterations: int = 0, log=print) -> tuple[Any, dict[str, Any], dict[str, Any]]:
  """Trains ``len(rngs)`` runs side by side: init and every chunk are ONE vmapped, compiled call over all runs
  (a single run uses the trainer's own unvmapped programs, which ``experiments.train`` compiles and caches).

  The same computation as ``jax.jit(jax.vmap(trainer.train))`` split at the chunk boundary, so that the Python loop
  between chunks can print progress (iteration, actions/s, ETA, the runs' mean loss and success) and stop at a
  time limit with the chunks finished so far: a sweep or a reproduction of minutes no longer runs silent, and one
  that runs out of time still has a trained state to evaluate.

  Args:
    trainer: a ``dqn.Trainer``.
    rngs: (runs, 2) keys; hparams: an ``HParams`` pytree whose leaves have a leading runs axis.
    label: the progress lines' prefix.
    time_limit_s: a wall budget in seconds counted from before init (so compile included): the loop stops before
      a chunk that, at the last chunk's pace, would end past it (`next_chunk_would_overrun`; init and one chunk
      always run). None: run every chunk.
    eval_iterations: > 0: after training, each run's greedy policy and a random primitive-and-pixel policy act
      for this many iterations through the same compiled chunk (`evaluate_policies`), in ``info["evaluation"]``.

  Seeds: the vmapped programs are other programs than the unvmapped ones, and seed s of a grid is not bit for bit
  the run that ``experiments.train`` (or ``train_runs`` with one run) makes of seed s: the parameter init's rbg draw
  gives other numbers under vmap, so the runs start from other parameters drawn from the same distributions;
  each is deterministic.

  Returns:
    (states, metrics, info): the vmapped runner states, numpy metrics of shape (runs, iterations done) per key,
    and {"iterations", "iterations_planned", "stopped_early", "wall_s", "first_chunk_s_incl_compile",
    "init_s_incl_compile", "actions_per_s_after_first_chunk", "failures" (run index -> reason)}, and with
    ``eval_iterations`` "evaluation" (`evaluate_policies`' dict, each figure a list over the runs) and
    "wall_s_evaluation".
  """
  import jax
  import numpy as np

  from mjx_grasp.agents.dqn import FAILURE_REASONS

  cfg = trainer.config
  runs = int(np.shape(rngs)[0])
  per_chunk, total, scenes = cfg.iterations_per_chunk, cfg.num_iterations, cfg.num_scenes
  if runs == 1:
    # One run goes through the trainer's own jitted init and chunk, not vmapped ones: the same programs as
    # ``experiments.train`` of that config, so the persistent compilation cache has them after a training run. The
    # state stays unbatched in the loop (no per-chunk copies); the runs axis is added to what is returned.
    one = lambda tree: jax.tree.map(lambda x: x[0], tree)  # noqa: E731
    rng_1, hparams_1 = one(rngs), one(hparams)
    init = lambda: trainer.init(rng_1, hparams_1)  # noqa: E731
    run_chunk, hparams_in = trainer.run_chunk, hparams_1
    batched = lambda tree: jax.tree.map(lambda x: x[None], tree)  # noqa: E731
  else:
    init_all = jax.jit(jax.vmap(trainer.init))
    # The old state is dead once the chunk has run: donating it keeps one copy of the runs' replay on the device.
    run_chunk = jax.jit(jax.vmap(trainer.run_chunk), donate_argnums=0)
    init = lambda: init_all(rngs, hparams)  # noqa: E731
    hparams_in = hparams
    batched = lambda tree: tree  # noqa: E731
  chunk = lambda s: run_chunk(s, hparams_in)  # noqa: E731
  t0 = time.time()
  states = jax.block_until_ready(init())
  init_s = time.time() - t0
  log(f"[{label}] {runs} runs x {scenes} scenes: init in {init_s:.1f} s (incl. compile)")
  t_start, done, first_chunk_s, parts = time.time(), 0, None, []
  while done < total:
    tc = time.time()
    states, metrics = chunk(states)
    metrics = batched(jax.device_get(metrics))  # (runs, per_chunk) per key
    dt = time.time() - tc
    first = first_chunk_s is None
    first_chunk_s = dt if first else first_chunk_s
    done += per_chunk
    parts.append(metrics)
    rate = runs * per_chunk * scenes / max(dt, 1e-9)
    log(progress_line(label, done, total, rate, (total - done) * dt / per_chunk, metrics, includes_compile=first)
        + (f"  (means over {runs} runs)" if runs > 1 else ""))
    if done < total and next_chunk_would_overrun(time_limit_s, t0, None if first else dt):
      log(f"[{label}] time limit of {time_limit_s:g} s: another chunk would pass it, stopping at iteration "
          f"{done}/{total}")
      break
  wall = time.time() - t_start
  evaluation = None
  if eval_iterations > 0:
    t_eval = time.time()
    # The vmapped chunk donates its input: each policy starts from a copy of the trained states.
    evaluation = evaluate_policies(run_chunk, states, hparams_in, eval_iterations, per_chunk, scenes,
                                   copy_state=runs > 1)
    evaluation = jax.tree.map(lambda x: np.reshape(x, (runs,)).tolist(), evaluation)
    eval_s = time.time() - t_eval
    log(f"[{label}] greedy vs random-pixel grasp success per run: "
        + ", ".join(f"{g:.3f} vs {r:.3f}" for g, r in zip(evaluation["eval_greedy"]["grasp_success"],
                                                         evaluation["eval_random_pixel"]["grasp_success"]))
        + f" ({eval_iterations} iterations each, {eval_s:.0f} s)")
  states = batched(states)
  metrics = {k: np.concatenate([m[k] for m in parts], axis=1) for k in parts[0]}
  failed = np.asarray(jax.device_get(states.failure.failed)).reshape(runs)
  reasons = np.asarray(jax.device_get(states.failure.reason)).reshape(runs)
  failures = {int(i): FAILURE_REASONS.get(int(reasons[i]), "unknown") for i in np.flatnonzero(failed)}
  if failures:  # side-by-side runs never stop early, so say which runs saw one and what
    log(failure_warning(label, failures))
  steady = (done - per_chunk) * scenes * runs
  info = {
      "iterations": done, "iterations_planned": total, "stopped_early": done < total, "wall_s": wall,
      "init_s_incl_compile": init_s, "first_chunk_s_incl_compile": first_chunk_s,
      "actions_per_s_after_first_chunk": steady / max(wall - first_chunk_s, 1e-9) if steady > 0 else None,
      "failures": failures,
  }
  if evaluation is not None:
    info.update(evaluation=evaluation, wall_s_evaluation=eval_s)
  return states, metrics, info


def evaluate_policies(run_chunk: Any, state: Any, hparams: Any, iterations: int, iterations_per_chunk: int,
                      scenes: int, copy_state: bool = False) -> dict[str, Any]:
  """Greedy policy vs random primitive-and-pixel, each for ``iterations`` actions per scene, no learning.

  Both run through the training chunk ``run_chunk(state, hparams) -> (state, metrics)`` (a trainer's own, or the
  runs' vmapped one, whose figures then have a leading runs axis) with ``dqn.frozen_policy_hparams``: the compiled
  program is reused, the parameters stay as trained, and the training scenes go on (finished episodes restart from
  fresh scenes of the last phase). The states it returns are discarded; ``copy_state`` passes each policy a copy
  of ``state``, for a chunk that donates its input.

  An iteration executes the action chosen at the end of the one before (the runner state carries it), so the
  first iteration after training runs the training policy's last choice: each policy runs one iteration more and
  its first is left out of the figures (with one evaluation iteration, both policies' figures were that one
  training action's, the same for both).

  Returns {"eval_greedy": {...}, "eval_random_pixel": {...}, "grasp_success_vs_random"}: grasps, grasp success,
  target grasps per grasp, push ratio and actions, numpy arrays of shape () or (runs,).
  """
  import jax
  import jax.numpy as jnp
  import numpy as np

  from mjx_grasp.agents import dqn

  out: dict[str, Any] = {}
  for name, epsilon in (("greedy", 0.0), ("random_pixel", 1.0)):
    hp = dqn.frozen_policy_hparams(hparams, epsilon)
    rows, s = [], jax.tree.map(jnp.copy, state) if copy_state else state
    for _ in range(-(-(iterations + 1) // iterations_per_chunk)):
      s, metrics = run_chunk(s, hp)
      rows.append(jax.device_get(metrics))
    m = {k: np.concatenate([np.asarray(r[k]) for r in rows], axis=-1)[..., 1:iterations + 1] for k in rows[0]}
    grasps = np.sum(m["num_grasps"], axis=-1)
    per_grasp = lambda x: np.sum(x * m["num_grasps"], axis=-1) / np.maximum(grasps, 1.0)  # noqa: E731
    out[f"eval_{name}"] = {
        "grasps": grasps,
        "grasp_success": per_grasp(m["grasp_success"]),
        "target_success_per_grasp": per_grasp(m["target_success"]),
        "push_ratio": np.mean(m["push_ratio"], axis=-1),
        "actions": np.full(np.shape(grasps), iterations * scenes),
    }
  out["grasp_success_vs_random"] = out["eval_greedy"]["grasp_success"] - out["eval_random_pixel"]["grasp_success"]
  return out


def write_json_atomic(path: str, payload: Any) -> None:
  """Writes JSON via a temporary file + rename, so readers never see half a file."""
  directory = os.path.dirname(os.path.abspath(path))
  os.makedirs(directory, exist_ok=True)
  fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=".json")
  try:
    with os.fdopen(fd, "w") as f:
      json.dump(payload, f, indent=2, sort_keys=False, default=_jsonable)
      f.write("\n")
    os.replace(tmp, path)
  except BaseException:
    if os.path.exists(tmp):
      os.unlink(tmp)
    raise


def _jsonable(x: Any) -> Any:
  import numpy as np

  if isinstance(x, np.generic):
    return x.item()
  if isinstance(x, np.ndarray):
    return x.tolist()
  if hasattr(x, "__array__"):
    return np.asarray(x).tolist()
  raise TypeError(f"not JSON serialisable: {type(x).__name__}")
