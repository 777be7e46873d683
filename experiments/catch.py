"""Ball catching with a BPTT recurrent actor-critic: train, evaluate, reproduce the paper's experiments.

  python -m experiments.catch train --config default --out runs/catch [--set key=value ...]
  python -m experiments.catch evaluate --checkpoint runs/catch --out eval.json [--force none|constant|random]
  python -m experiments.catch reproduce --out runs/catch-reproduce [--config paper] [--seeds 3] [--set key=value ...]
  python -m experiments.catch sweep --grid lr=1e-3,3e-3 alpha=3,10 --seeds 2 [--set key=value ...] --out s.json

Configs: default (RNN, no force), ff, rnn_const_force, rnn_random_force, ff_random_force, ff_const_force, paper /
ff_paper (the paper's learning rule exactly; the others depart from it in five settings, see CatchSettings), smoke
(tests).
Test grid: robot start offsets -4, -2, 0, 2, 4 m (from the centre of the landing range, 12 m from the launcher)
x landing points 8, 10, 12, 14, 16 m; a catch is the robot within ``catch_radius`` (0.5 m) of the landing point
when the ball lands.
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

TEST_STARTS = (-4.0, -2.0, 0.0, 2.0, 4.0)
TEST_LANDINGS = (8.0, 10.0, 12.0, 14.0, 16.0)
FORCE_TESTS = ("none", "constant", "random")


@dataclasses.dataclass(frozen=True)
class CatchSettings:
  """Every setting a run can have (``--set key=value`` overrides any of them).

  The defaults are the best measured, which depart from the paper's rule in five settings (the ``paper`` config
  restores it): ``actor_lambda=1`` (the actor's credit for a noise kick is the trial's discounted later TD errors,
  not only the next one: a kick changes the robot's velocity more than its next position, so its payoff comes over
  the following steps), ``separate=True`` (critic and actor get their own hidden layer), ``alpha=30``, an
  exploration floor ``noise_end=0.1`` (the paper's 0.01) and a 3x longer schedule (4,920 updates, the noise
  decaying over 3e6 steps instead of 1e6). Measured on the 2-core CPU, greedy test grid, seeds 0 / 1 / 2: catch
  1.00 / 0.88 / 0.96 (mean |error| 0.25 / 0.28 / 0.23 m); the first four changes on the paper's 1,640-update
  schedule gave 0.64 / 0.68 / 0.44, and the paper's rule 0.32 / 0.20 / 0.20.
  """

  network: str = "rnn"
  hidden: int = 20
  separate: bool = True
  num_envs: int = 64
  num_iterations: int = 4920
  truncation: int = 0
  optimiser: str = "adam"
  lr_anneal: bool = True
  control_period: int = 20
  physics_unroll: int = 1  # MJX steps per loop iteration (see CatchEnvConfig); only speed depends on it
  lean_physics: bool = False  # carry only qpos/qvel/time through the physics loop (CatchEnvConfig); speed only
  target: str = "landing"
  force_mode: str = "none"
  noise_decay_steps: float = 3e6
  noise_end: float = 0.1  # where the exploration schedule ends (the paper's 0.01); see TrainConfig
  wheel_radius: float = 0.4
  resistance: str = "coulomb"
  lr: float = 0.003
  alpha: float = 30.0
  gamma: float = 0.9
  sigma: float = 2.0
  force_magnitude: float = 0.5
  noise_corr: float = 0.0
  sigma_end_ratio: float = 1.0
  critic_warmup: float = 0.0
  actor_lambda: float = 1.0
  critic_lambda: float = 0.0
  catch_radius: float = 0.5
  seed: int = 0
  log_every: int = 1230

  def __post_init__(self):
    check_traced_setting("sigma_end_ratio", self.sigma_end_ratio)
    check_traced_setting("critic_warmup", self.critic_warmup, self.num_iterations)
    check_traced_setting("actor_lambda", self.actor_lambda)
    check_traced_setting("critic_lambda", self.critic_lambda)

  def train_config(self):
    from mjx_grasp.agents.actor_critic import TrainConfig
    from mjx_grasp.ball_catch.env import CatchEnvConfig

    env = CatchEnvConfig(control_period=self.control_period, target=self.target, force_mode=self.force_mode,
                         wheel_radius=self.wheel_radius, resistance=self.resistance,
                         physics_unroll=self.physics_unroll, lean_physics=self.lean_physics)
    return TrainConfig(env=env, network=self.network, hidden=self.hidden, separate=self.separate,
                       num_envs=self.num_envs, num_iterations=self.num_iterations, truncation=self.truncation,
                       optimiser=self.optimiser, lr_anneal=self.lr_anneal, noise_decay_steps=self.noise_decay_steps,
                       noise_end=self.noise_end)

  def hparams(self):
    from mjx_grasp.agents.actor_critic import HParams

    return HParams(lr=self.lr, alpha=self.alpha, gamma=self.gamma, sigma=self.sigma,
                   force_magnitude=self.force_magnitude, noise_corr=self.noise_corr,
                   sigma_end_ratio=self.sigma_end_ratio, critic_warmup=self.critic_warmup,
                   actor_lambda=self.actor_lambda, critic_lambda=self.critic_lambda)


def check_traced_setting(key: str, value: float, num_iterations: int | None = None) -> None:
  """Rejects values of the settings beyond the paper that would silently ruin a run (traced, so not checkable
  inside the compiled trainer)."""
  if key == "sigma_end_ratio" and not value > 0:
    raise ValueError(f"sigma_end_ratio={value} must be > 0 (the reward width ends at sigma * sigma_end_ratio; "
                     "1 keeps it constant, the paper's).")
  if key in ("actor_lambda", "critic_lambda") and not 0 <= value <= 1:
    raise ValueError(f"{key}={value} must be in [0, 1] (0 = the paper's one-step TD error).")
  if key == "critic_warmup" and value < 0:
    raise ValueError(f"critic_warmup={value} must be >= 0 updates (0 = no warm-up, the paper's).")
  if key == "critic_warmup" and num_iterations is not None and value >= num_iterations:
    raise ValueError(f"critic_warmup={value} >= num_iterations={num_iterations}: the actor would never learn; "
                     "use fewer warm-up updates.")


PAPER_RULE: dict[str, Any] = {"actor_lambda": 0.0, "separate": False, "alpha": 10.0, "noise_end": 0.01,
                              "num_iterations": 1640, "noise_decay_steps": 1e6, "log_every": 410}

CONFIGS: dict[str, dict[str, Any]] = {
    "default": {},
    "ff": {"network": "ff"},
    "rnn_const_force": {"force_mode": "constant"},
    "rnn_random_force": {"force_mode": "random"},
    "ff_random_force": {"network": "ff", "force_mode": "random"},
    "ff_const_force": {"network": "ff", "force_mode": "constant"},
    # The paper's learning rule and schedule (one-step TD credit, one shared hidden layer, noise 2 -> 0.01 over 1e6
    # steps = 1,640 trials). Not the paper's: the choices it leaves open, as tuned for it (Adam, lr 3e-3 annealed
    # linearly to 0, alpha 10), the library's 64 trials averaged per update, and the 0.2 s control period.
    "paper": PAPER_RULE,
    "ff_paper": {**PAPER_RULE, "network": "ff"},
    # Tiny and quick, for tests: a few updates of a few trials.
    "smoke": {"num_envs": 4, "num_iterations": 6, "log_every": 3, "hidden": 6},
}


def parse_overrides(pairs: list[str] | None) -> dict[str, Any]:
  """Parses ``key=value`` strings against CatchSettings' fields, rejecting unknown keys by name."""
  fields = {f.name: f for f in dataclasses.fields(CatchSettings)}
  out: dict[str, Any] = {}
  for pair in pairs or []:
    if "=" not in pair:
      raise ValueError(f"--set {pair!r} is not key=value; e.g. --set lr=0.003.")
    key, value = pair.split("=", 1)
    if key not in fields:
      raise ValueError(f"--set {key!r} is not a setting; known settings: {', '.join(sorted(fields))}.")
    kind = type(fields[key].default)
    if kind is bool:
      if value.lower() not in ("true", "false", "1", "0"):
        raise ValueError(f"--set {key}={value!r}: expected true or false.")
      out[key] = value.lower() in ("true", "1")
      continue
    try:
      out[key] = kind(float(value)) if kind is int and value.replace(".", "").isdigit() else kind(value)
    except ValueError as e:
      raise ValueError(f"--set {key}={value!r}: expected a {kind.__name__}.") from e
  return out


def make_settings(config: str, overrides: dict[str, Any] | None = None) -> CatchSettings:
  if config not in CONFIGS:
    raise ValueError(f"--config {config!r} is unknown; choose one of {', '.join(CONFIGS)}.")
  return CatchSettings(**{**CONFIGS[config], **(overrides or {})})


# ------------------------------------------------------------------------------------------------ checkpoints
def _save(directory: str, params, metadata: dict) -> None:
  """Saves the network parameters and ``metadata`` as a checkpoint of ``directory`` (atomic)."""
  from mjx_grasp.checkpoint import save_checkpoint

  save_checkpoint(directory, int(metadata.get("iteration", 0)), params, metadata=metadata)


def _load(directory: str):
  """Returns (params, metadata) saved by ``_save``."""
  from mjx_grasp.checkpoint import read_metadata, restore_checkpoint

  metadata = read_metadata(directory)  # raises FileNotFoundError naming the path
  template = _template_params(CatchSettings(**metadata["settings"]))
  return restore_checkpoint(directory, target=template)


def _check_out_folder(out: str, settings: CatchSettings) -> None:
  """Refuses an --out that holds a run of other settings (it would be overwritten); the same settings train again
  to the same result (one seed, one machine), so re-running a command is safe."""
  from mjx_grasp.checkpoint import latest_checkpoint_step, read_metadata

  if latest_checkpoint_step(out) is None:
    return
  try:
    stored = read_metadata(out).get("settings", {})
  except ValueError as e:
    raise ValueError(f"--out {out} holds a catch checkpoint that cannot be read ({e}); use another --out, or delete "
                     "that folder to train over it") from e
  current = json.loads(json.dumps(dataclasses.asdict(settings)))
  changed = [f"{k} (stored {stored[k]!r}, now {v!r})" for k, v in current.items() if k in stored and stored[k] != v]
  if changed:
    raise ValueError(f"--out {out} holds a catch run of other settings, which differ at {'; '.join(changed[:6])}"
                     f"{f' and {len(changed) - 6} more' if len(changed) > 6 else ''}; use another --out, or delete "
                     "that folder to train over it")


def _template_params(settings: CatchSettings):
  import jax
  import jax.numpy as jnp

  from mjx_grasp.agents.actor_critic import make_network

  net = make_network(settings.train_config())
  return net.init(jax.random.PRNGKey(0), net.initial_hidden(), jnp.zeros((2,), jnp.float32))


# ------------------------------------------------------------------------------------------------ evaluation
def _force_torques(force: str, magnitude: float, shape, seed: int = 123):
  if force == "none":
    return np.zeros(shape, np.float32)
  if force == "constant":
    return np.full(shape, magnitude, np.float32)
  if force == "random":
    return np.random.default_rng(seed).uniform(-magnitude, magnitude, shape).astype(np.float32)
  raise ValueError(f"--force {force!r} is unknown; use one of {FORCE_TESTS}.")


_GRID_RUNNERS: dict[Any, Any] = {}


def _grid_runner(settings: CatchSettings):
  """The jitted greedy test-grid rollout for this world/network shape, compiled once per process and reused
  (evaluating several forces, seeds or checkpoints of the same shape costs one compile)."""
  import jax

  from mjx_grasp.agents.actor_critic import catch_stats, make_network, rollout
  from mjx_grasp.ball_catch.env import CatchEnv

  cfg = settings.train_config()
  key = (cfg.env, cfg.network, cfg.hidden, cfg.separate, settings.catch_radius)
  if key not in _GRID_RUNNERS:
    env = CatchEnv(cfg.env)
    network = make_network(cfg)

    @jax.jit
    def run(params, starts, landings, torques, env_params):
      state0 = jax.vmap(env.reset_to)(starts, landings, torques)
      traj = rollout(env, network, params, state0, jax.random.PRNGKey(0), 0.0, env_params)
      err, caught = catch_stats(traj.final, settings.catch_radius)
      return err, caught, traj

    _GRID_RUNNERS[key] = run
  return _GRID_RUNNERS[key]


def evaluate_params(settings: CatchSettings, params, force: str, env=None, network=None):
  """Greedy trials on the test grid under ``force``; returns (summary dict, per-trial arrays).

  ``env`` / ``network`` are accepted for compatibility and ignored: the compiled runner is cached per shape.
  """
  import jax
  import jax.numpy as jnp

  del env, network
  s_grid, l_grid = np.meshgrid(np.asarray(TEST_STARTS, np.float32), np.asarray(TEST_LANDINGS, np.float32),
                               indexing="ij")
  torques = _force_torques(force, settings.force_magnitude, s_grid.shape)
  run = _grid_runner(settings)
  err, caught, traj = jax.device_get(run(params, jnp.asarray(s_grid.ravel()), jnp.asarray(l_grid.ravel()),
                                         jnp.asarray(torques.ravel()), settings.hparams().env_params()))
  err = err.reshape(s_grid.shape)
  caught = caught.reshape(s_grid.shape)
  by_start = {f"{s:+.0f}": {"catch_rate": float(caught[i].mean()), "mean_abs_error_m": float(err[i].mean())}
              for i, s in enumerate(TEST_STARTS)}
  summary = {"catch_rate": float(caught.mean()), "mean_abs_error_m": float(err.mean()), "by_start": by_start,
             "force": force, "force_magnitude": settings.force_magnitude, "network": settings.network,
             "catch_radius_m": settings.catch_radius, "starts_m": list(TEST_STARTS),
             "landings_m": list(TEST_LANDINGS)}
  if force == "random":
    summary["compensation_slope"] = compensation_slope(torques.ravel(), traj.torque, traj.active)
  return summary, {"err": err, "caught": caught, "torques": torques, "traj": traj}


def compensation_slope(external, torque, active) -> float:
  """Least-squares slope of each trial's mean motor torque (while the ball flies) against its external torque.

  -1 means the motor cancels the disturbance exactly (the paper's Figs. 12-14 feedback compensation), 0 that it
  ignores it. Args: external (B,) Nm; torque, active (T, B) as in the rollout's Trajectory.
  """
  active = np.asarray(active, np.float64)
  mean_torque = (np.asarray(torque, np.float64) * active).sum(0) / np.maximum(active.sum(0), 1.0)
  x = np.asarray(external, np.float64)
  x = x - x.mean()
  return float(np.dot(x, mean_torque - mean_torque.mean()) / max(np.dot(x, x), 1e-12))


# ------------------------------------------------------------------------------------------------ figures
def _plt():
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  return plt


def plot_trajectories(arrays, settings: CatchSettings, path: str, title: str, landing_index: int = 2) -> None:
  """Figs. 4-7 style: robot and ball x over time from every start, ball height, actor and critic outputs."""
  plt = _plt()
  traj = arrays["traj"]
  dt = settings.control_period * 0.01
  n_l = len(TEST_LANDINGS)
  fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
  for i, s in enumerate(TEST_STARTS):
    b = i * n_l + landing_index
    active = np.concatenate([[True], traj.active[:, b]])
    t = np.arange(traj.robot_x.shape[0])[active] * dt
    (line,) = axes[0].plot(t, traj.robot_x[active, b], label=f"robot, start {s:+.0f} m")
    axes[1].plot(t, traj.actor[active, b], color=line.get_color())
    axes[2].plot(t, traj.value[active, b], color=line.get_color())
  b = landing_index
  active = np.concatenate([[True], traj.active[:, b]])
  t = np.arange(traj.robot_x.shape[0])[active] * dt
  axes[0].plot(t, traj.ball_x[active, b], "k--", label="ball x")
  ax_z = axes[0].twinx()
  ax_z.plot(t, traj.ball_z[active, b], "k:", label="ball height")
  ax_z.set_ylabel("ball height (m)")
  axes[0].axhline(TEST_LANDINGS[landing_index], color="grey", lw=0.5)
  axes[0].set_ylabel("x (m)")
  axes[0].legend(fontsize=7, loc="upper left")
  axes[1].set_ylabel("actor output")
  axes[1].axhline(0.5, color="grey", lw=0.5)
  axes[2].set_ylabel("critic output")
  axes[2].set_xlabel("time (s)")
  axes[0].set_title(title)
  fig.tight_layout()
  fig.savefig(path, dpi=110)
  plt.close(fig)


def plot_training(metrics: dict, path: str, title: str) -> None:
  plt = _plt()
  keys = ("reward", "value", "catch_rate", "abs_error_m", "noise")
  fig, axes = plt.subplots(len(keys), 1, figsize=(6, 9), sharex=True)
  for ax, k in zip(axes, keys):
    y = np.asarray(metrics[k])
    y = y.reshape(-1, y.shape[-1]) if y.ndim > 1 else y[None]
    for row in y:
      ax.plot(row, lw=0.7)
    ax.set_ylabel(k)
  axes[0].set_title(title)
  axes[-1].set_xlabel("iteration (one batch of trials)")
  fig.tight_layout()
  fig.savefig(path, dpi=100)
  plt.close(fig)


# ------------------------------------------------------------------------------------------------ commands
def _progress(settings: CatchSettings, t0: float, compiled_at: list):
  cfg = settings.train_config()

  def callback(done, metrics):
    now = time.time()
    if not compiled_at:
      compiled_at.append((now, done))
    elapsed = now - t0
    t_first, n_first = compiled_at[0]
    if done > n_first:
      rate = (done - n_first) / max(now - t_first, 1e-9)
      steps_per_s = rate * cfg.control_steps_per_iteration * np.prod(np.shape(metrics["reward"])[:-1] or [1])
      speed = f"{steps_per_s:,.0f} control steps/s  elapsed {elapsed:.0f}s  ETA {(settings.num_iterations - done) / rate:.0f}s"
    else:  # the first report comes after the compile: no rate yet
      later = " (rate and ETA from the next report)" if done < settings.num_iterations else ""
      speed = f"compiled and ran in {elapsed:.0f}s{later}"
    print(f"iter {done}/{settings.num_iterations}  {speed}  reward {np.mean(metrics['reward'][..., -1]):.4f}  "
          f"critic {np.mean(metrics['value'][..., -1]):.3f}  catch {np.mean(metrics['catch_rate'][..., -1]):.2f}  "
          f"|err| {np.mean(metrics['abs_error_m'][..., -1]):.2f} m  noise {np.mean(metrics['noise'][..., -1]):.3f}",
          flush=True)

  return callback


def train_settings(settings: CatchSettings, seeds=None, verbose: bool = True):
  """Trains one run (``seeds`` None) or several seeds vmapped in one compiled call; returns (params, metrics)."""
  import jax

  from mjx_grasp.agents.actor_critic import make_train, run_chunks

  cfg = settings.train_config()
  hparams = settings.hparams()
  train = make_train(cfg, catch_radius=settings.catch_radius)
  chunk = max(1, min(settings.log_every, settings.num_iterations))
  t0 = time.time()
  callback = _progress(settings, t0, []) if verbose else None
  if seeds is None:
    state = jax.jit(train.init)(jax.random.PRNGKey(settings.seed), hparams)
    run = jax.jit(lambda s, n: train.run(s, hparams, n), static_argnums=1)
    state, metrics = run_chunks(run, state, settings.num_iterations, chunk, callback)
  else:
    rngs = jax.vmap(jax.random.PRNGKey)(np.asarray(seeds))
    state = jax.jit(jax.vmap(train.init, in_axes=(0, None)))(rngs, hparams)
    run = jax.jit(lambda s, n: jax.vmap(lambda si: train.run(si, hparams, n))(s), static_argnums=1)
    state, metrics = run_chunks(run, state, settings.num_iterations, chunk, callback, time_axis=1)
  return state.params, metrics, train


def cmd_train(args) -> int:
  from experiments.common import device_info, write_json_atomic

  settings = make_settings(args.config, parse_overrides(args.set))
  _check_out_folder(args.out, settings)
  os.makedirs(args.out, exist_ok=True)
  print(f"training {args.config}: {dataclasses.asdict(settings)}", flush=True)
  t0 = time.time()
  params, metrics, train = train_settings(settings)
  train_s = time.time() - t0
  with open(os.path.join(args.out, "metrics.jsonl"), "w") as f:
    for i in range(settings.num_iterations):
      f.write(json.dumps({"iteration": i + 1, **{k: float(v[i]) for k, v in metrics.items()}}) + "\n")
  meta = {"settings": dataclasses.asdict(settings), "config": args.config, "iteration": settings.num_iterations,
          "train_seconds": train_s, "device": device_info()}
  _save(args.out, params, meta)
  results = {}
  for force in ("none",) + (() if settings.force_mode == "none" else (settings.force_mode,)):
    summary, arrays = evaluate_params(settings, params, force, env=train.env, network=train.network)
    summary["device"] = device_info()
    results[force] = summary
    write_json_atomic(os.path.join(args.out, f"eval_{force}.json"), summary)
    plot_trajectories(arrays, settings, os.path.join(args.out, f"trajectories_{force}.png"),
                      f"{settings.network.upper()} trained force={settings.force_mode}, tested force={force}")
    print(f"eval force={force}: catch rate {summary['catch_rate']:.2f}, mean |err| "
          f"{summary['mean_abs_error_m']:.2f} m", flush=True)
  plot_training(metrics, os.path.join(args.out, "training.png"), f"{args.config} training")
  print(f"done in {time.time() - t0:.0f}s (training {train_s:.0f}s); wrote {args.out}", flush=True)
  return 0


def cmd_evaluate(args) -> int:
  from experiments.common import device_info, write_json_atomic

  params, meta = _load(args.checkpoint)
  settings = CatchSettings(**meta["settings"])
  summary, _ = evaluate_params(settings, params, args.force)
  summary["device"] = device_info()
  write_json_atomic(args.out, summary)
  print(json.dumps({k: summary[k] for k in ("catch_rate", "mean_abs_error_m", "force", "network")}))
  return 0


def cmd_reproduce(args) -> int:
  """RNN and FF x (no force, constant force, random force) training, several seeds vmapped; 2x2 grid + table."""
  import jax

  from experiments.common import device_info, write_json_atomic

  overrides = parse_overrides(args.set)
  os.makedirs(args.out, exist_ok=True)
  seeds = list(range(args.seeds))
  results: dict[str, Any] = {}
  examples: dict[str, Any] = {}
  for network in ("rnn", "ff"):
    for train_force in ("none", "constant", "random"):
      settings = make_settings(args.config, {**overrides, "network": network, "force_mode": train_force})
      print(f"== {network} trained with force={train_force}, seeds {seeds}", flush=True)
      params, metrics, train = train_settings(settings, seeds=seeds)
      tests = ("none", "constant") if train_force != "random" else ("none", "random")
      for test in tests:
        per_seed = []
        for k in range(len(seeds)):
          p = jax.tree_util.tree_map(lambda x: x[k], params)
          summary, arrays = evaluate_params(settings, p, test, env=train.env, network=train.network)
          per_seed.append(summary)
          if k == 0:
            examples[(network, train_force, test)] = (settings, arrays)
        key = f"{network}/train_{train_force}/test_{test}"
        rates = [s["catch_rate"] for s in per_seed]
        errs = [s["mean_abs_error_m"] for s in per_seed]
        results[key] = {"catch_rate_mean": float(np.mean(rates)), "catch_rate_std": float(np.std(rates)),
                        "abs_error_mean_m": float(np.mean(errs)), "abs_error_std_m": float(np.std(errs)),
                        "per_seed": per_seed}
        if test == "random":
          slopes = [s["compensation_slope"] for s in per_seed]
          results[key].update(compensation_slope_mean=float(np.mean(slopes)),
                              compensation_slope_std=float(np.std(slopes)))
        print(f"{key}: catch {np.mean(rates):.2f} +- {np.std(rates):.2f}, |err| {np.mean(errs):.2f} m", flush=True)
      plot_training(metrics, os.path.join(args.out, f"training_{network}_{train_force}.png"),
                    f"{network} trained with force={train_force}")
  write_json_atomic(os.path.join(args.out, "results.json"), {"results": results, "device": device_info(),
                                                            "seeds": seeds, "overrides": overrides})
  _write_table(results, os.path.join(args.out, "table.md"), len(seeds))
  for network in ("rnn", "ff"):
    settings, arrays = examples[(network, "none", "none")]
    plot_trajectories(arrays, settings, os.path.join(args.out, f"fig4-7_trajectories_{network}.png"),
                      f"{network.upper()}, no force (landing 12 m)")
  _plot_force_grid(examples, os.path.join(args.out, "fig8-11_constant_force_grid.png"))
  _plot_random_force(examples, os.path.join(args.out, "fig12-14_random_force.png"))
  print(f"wrote {args.out}", flush=True)
  return 0


def _write_table(results, path, n_seeds) -> None:
  rows = [("trained without force, tested without", "train_none/test_none"),
          ("trained without force, tested with 0.5 Nm", "train_none/test_constant"),
          ("trained with 0.5 Nm, tested without", "train_constant/test_none"),
          ("trained with 0.5 Nm, tested with 0.5 Nm", "train_constant/test_constant"),
          ("trained with random force, tested without", "train_random/test_none"),
          ("trained with random force, tested with random", "train_random/test_random")]
  lines = [f"Catch rate on the 5 x 5 test grid (catch radius 0.5 m) and mean |robot - landing| (m), mean +- std "
           f"over {n_seeds} seeds.", "", "| condition | RNN catch | FF catch | RNN abs err (m) | FF abs err (m) |",
           "| --- | --- | --- | --- | --- |"]
  for label, key in rows:
    r, f = results[f"rnn/{key}"], results[f"ff/{key}"]
    lines.append(f"| {label} | {r['catch_rate_mean']:.2f} +- {r['catch_rate_std']:.2f} | "
                 f"{f['catch_rate_mean']:.2f} +- {f['catch_rate_std']:.2f} | "
                 f"{r['abs_error_mean_m']:.2f} +- {r['abs_error_std_m']:.2f} | "
                 f"{f['abs_error_mean_m']:.2f} +- {f['abs_error_std_m']:.2f} |")
  r, f = results["rnn/train_random/test_random"], results["ff/train_random/test_random"]
  lines += ["", "Random-force compensation (trained and tested with U(-0.5, 0.5) Nm): least-squares slope of each "
            "trial's mean motor torque against its external torque; -1 = exact cancellation, 0 = none.", "",
            "| network | slope |", "| --- | --- |",
            f"| RNN | {r['compensation_slope_mean']:.2f} +- {r['compensation_slope_std']:.2f} |",
            f"| FF | {f['compensation_slope_mean']:.2f} +- {f['compensation_slope_std']:.2f} |"]
  with open(path, "w") as fh:
    fh.write("\n".join(lines) + "\n")


def _plot_force_grid(examples, path: str, landing_index: int = 2) -> None:
  """Figs. 8-11: RNN robot trajectories from starts -4..4 m, trained with/without x tested with/without 0.5 Nm."""
  plt = _plt()
  fig, axes = plt.subplots(2, 2, figsize=(10, 7), sharex=True, sharey=True)
  n_l = len(TEST_LANDINGS)
  for i, train_force in enumerate(("none", "constant")):
    for j, test in enumerate(("none", "constant")):
      settings, arrays = examples[("rnn", train_force, test)]
      traj = arrays["traj"]
      ax = axes[i, j]
      dt = settings.control_period * 0.01
      for k, s in enumerate(TEST_STARTS):
        b = k * n_l + landing_index
        active = np.concatenate([[True], traj.active[:, b]])
        ax.plot(np.arange(len(active))[active] * dt, traj.robot_x[active, b], label=f"start {s:+.0f}")
      ax.axhline(TEST_LANDINGS[landing_index], color="k", ls="--", lw=0.8)
      rate = arrays["caught"].mean()
      ax.set_title(f"trained {'with' if train_force == 'constant' else 'without'} force, tested "
                   f"{'with' if test == 'constant' else 'without'} (grid catch {rate:.0%})", fontsize=9)
  axes[0, 0].legend(fontsize=7)
  for ax in axes[-1]:
    ax.set_xlabel("time (s)")
  for ax in axes[:, 0]:
    ax.set_ylabel("robot x (m)")
  fig.tight_layout()
  fig.savefig(path, dpi=110)
  plt.close(fig)


def _plot_random_force(examples, path: str) -> None:
  """Figs. 12-14: under random force, the mean actor torque against the disturbance, RNN vs FF."""
  plt = _plt()
  fig, axes = plt.subplots(1, 2, figsize=(10, 4))
  for network, marker in (("rnn", "o"), ("ff", "x")):
    settings, arrays = examples[(network, "random", "random")]
    traj = arrays["traj"]
    mask = traj.active
    mean_torque = (traj.torque * mask).sum(0) / np.maximum(mask.sum(0), 1)
    axes[0].scatter(arrays["torques"].ravel(), mean_torque, marker=marker,
                    label=f"{network.upper()} (catch {arrays['caught'].mean():.0%})")
    axes[1].scatter(arrays["torques"].ravel(), arrays["err"].ravel(), marker=marker, label=network.upper())
  axes[0].plot([-0.5, 0.5], [0.5, -0.5], "k--", lw=0.8, label="exact cancellation")
  axes[0].set_xlabel("external torque (Nm)")
  axes[0].set_ylabel("mean motor torque in the trial (Nm)")
  axes[0].legend(fontsize=8)
  axes[1].set_xlabel("external torque (Nm)")
  axes[1].set_ylabel("|robot - landing| at landing (m)")
  axes[1].legend(fontsize=8)
  fig.suptitle("trained and tested with random force U(-0.5, 0.5) Nm")
  fig.tight_layout()
  fig.savefig(path, dpi=110)
  plt.close(fig)


SWEEPABLE = ("lr", "alpha", "gamma", "sigma", "force_magnitude", "noise_corr", "sigma_end_ratio", "critic_warmup",
             "actor_lambda", "critic_lambda")


def _parse_grid(pairs: list[str], num_iterations: int | None = None) -> dict[str, list[float]]:
  grid: dict[str, list[float]] = {}
  for pair in pairs or []:
    key, _, values = pair.partition("=")
    if key not in SWEEPABLE or not values:
      raise ValueError(f"--grid {pair!r}: use key=v1,v2,... with key one of {', '.join(SWEEPABLE)} (traced "
                       f"settings; change static ones with --set).")
    try:
      grid[key] = [float(v) for v in values.split(",")]
    except ValueError:
      raise ValueError(f"--grid {pair!r}: {key}'s values must be numbers separated by commas, e.g. "
                       f"{key}=1e-3,3e-3") from None
    for v in grid[key]:
      check_traced_setting(key, v, num_iterations)
  return grid


def cmd_sweep(args) -> int:
  """Trains every combination of ``--grid`` values x ``--seeds`` seeds in ONE compiled, vmapped call and
  evaluates each on the test grid (greedy). Writes a JSON ranking the settings by catch rate."""
  import itertools

  import jax
  import jax.numpy as jnp

  from experiments.common import device_info, write_json_atomic
  from mjx_grasp.agents.actor_critic import catch_stats, make_train, rollout

  settings = make_settings(args.config, parse_overrides(args.set))
  grid = _parse_grid(args.grid, settings.num_iterations)
  combos = [dict(zip(grid, vals)) for vals in itertools.product(*grid.values())] or [{}]
  rows = [(c, seed) for c in combos for seed in range(args.seeds)]
  base = dataclasses.asdict(settings)
  # One row per run; settings not in the grid come from --set / the config, broadcast over the rows.
  hp = dataclasses.replace(settings.hparams(),
                           **{k: jnp.asarray([c[k] for c, _ in rows], jnp.float32) for k in grid}
                           ).broadcast(len(rows))
  rngs = jax.vmap(jax.random.PRNGKey)(jnp.asarray([settings.seed + seed for _, seed in rows]))
  train = make_train(settings.train_config(), catch_radius=settings.catch_radius)
  env, network = train.env, train.network
  s_grid, l_grid = np.meshgrid(np.asarray(TEST_STARTS, np.float32), np.asarray(TEST_LANDINGS, np.float32),
                               indexing="ij")
  tests = ("none",) + (() if settings.force_mode == "none" else (settings.force_mode,))
  torques = {t: jnp.asarray(_force_torques(t, settings.force_magnitude, s_grid.shape).ravel()) for t in tests}

  def one(rng, hparams):
    state, metrics = train(rng, hparams)
    out = {}
    for t in tests:
      s0 = jax.vmap(env.reset_to)(jnp.asarray(s_grid.ravel()), jnp.asarray(l_grid.ravel()), torques[t])
      traj = rollout(env, network, state.params, s0, jax.random.PRNGKey(0), 0.0, hparams.env_params())
      err, caught = catch_stats(traj.final, settings.catch_radius)
      out[t] = (jnp.mean(caught.astype(jnp.float32)), jnp.mean(err))
    tail = max(1, settings.num_iterations // 10)
    return out, {k: jnp.mean(v[-tail:]) for k, v in metrics.items()}

  t0 = time.time()
  evals, tails = jax.device_get(jax.jit(jax.vmap(one))(rngs, hp))
  seconds = time.time() - t0
  results = []
  for i, c in enumerate(combos):
    idx = [j for j, (cj, _) in enumerate(rows) if cj is c]
    entry = {"setting": c}
    for t in tests:
      rates, errs = np.asarray(evals[t][0])[idx], np.asarray(evals[t][1])[idx]
      entry[f"catch_{t}"] = [float(x) for x in rates]
      entry[f"catch_{t}_mean"] = float(rates.mean())
      entry[f"abs_err_{t}_mean_m"] = float(np.nanmean(errs))
    entry["train_tail"] = {k: float(np.mean(np.asarray(v)[idx])) for k, v in tails.items()}
    results.append(entry)
  results.sort(key=lambda e: -e["catch_none_mean"])
  for e in results:
    print(f"{e['setting']}: catch {e['catch_none_mean']:.2f} {e['catch_none']}  |err| "
          f"{e['abs_err_none_mean_m']:.2f} m  train reward {e['train_tail']['reward']:.4f}", flush=True)
  print(f"{len(rows)} runs in one call: {seconds:.0f}s", flush=True)
  if args.out:
    write_json_atomic(args.out, {"static": base, "grid": grid, "seeds": args.seeds, "results": results,
                                 "seconds": seconds, "device": device_info()})
  return 0


def main(argv: list[str] | None = None) -> int:
  parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
  sub = parser.add_subparsers(dest="command", required=True)
  p = sub.add_parser("train", help="train one config, evaluate it and write figures")
  p.add_argument("--config", default="default", help=f"one of {', '.join(CONFIGS)}")
  p.add_argument("--out", required=True)
  p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
  p = sub.add_parser("evaluate", help="evaluate a checkpoint on the test grid")
  p.add_argument("--checkpoint", required=True)
  p.add_argument("--out", required=True)
  p.add_argument("--force", default="none", choices=FORCE_TESTS)
  p = sub.add_parser("reproduce", help="RNN vs FF, with and without force, several seeds; table + figures")
  p.add_argument("--config", default="default",
                 help="base settings (network and force are set per run): default, or paper for its exact rule")
  p.add_argument("--out", required=True)
  p.add_argument("--seeds", type=int, default=3)
  p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
  p = sub.add_parser("sweep", help="train a grid of traced settings x seeds in one vmapped call, rank them")
  p.add_argument("--config", default="default", help=f"one of {', '.join(CONFIGS)}")
  p.add_argument("--grid", nargs="*", default=[], metavar="KEY=V1,V2")
  p.add_argument("--seeds", type=int, default=2)
  p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE")
  p.add_argument("--out", default=None, help="JSON file for the ranking")
  args = parser.parse_args(argv)
  from experiments.common import enable_compilation_cache

  enable_compilation_cache()
  try:
    return {"train": cmd_train, "evaluate": cmd_evaluate, "reproduce": cmd_reproduce,
            "sweep": cmd_sweep}[args.command](args)
  except (ValueError, FileNotFoundError) as e:
    print(f"error: {e}", file=sys.stderr)
    return 2


if __name__ == "__main__":
  sys.exit(main())
