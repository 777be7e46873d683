"""Figures of a training run (matplotlib, Agg backend: no display needed).

* ``learning_curves``: the paper's Figs. 5 / 9 / 10 from ``metrics.jsonl`` rows:
  grasp and target success rate (moving average over grasps), push ratio,
  predicted Q of the executed actions, and the Huber loss, against iteration.
* ``compare_learning_curves``: several runs' curves in one figure (``experiments.compare``).
* ``q_maps``: for a few scenes, the colour heightmap, the target mask and the
  push / grasp Q maps (max over rotations) with the greedy action marked.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def _plt():
  import matplotlib

  matplotlib.use("Agg")
  import matplotlib.pyplot as plt

  return plt


def moving_average(values: np.ndarray, weights: np.ndarray | None = None, window: int = 50) -> np.ndarray:
  """Trailing moving average; with ``weights`` (e.g. grasps per iteration) a weighted one."""
  values = np.asarray(values, np.float64)
  weights = np.ones_like(values) if weights is None else np.asarray(weights, np.float64)
  window = max(1, min(window, len(values)))
  kernel = np.ones(window)
  num = np.convolve(values * weights, kernel)[: len(values)]
  den = np.convolve(weights, kernel)[: len(values)]
  return np.where(den > 0, num / np.maximum(den, 1e-12), np.nan)


def learning_curves(rows: list[dict], path: str, title: str = "", window: int | None = None) -> str:
  """Writes the learning-curve figure for metric rows (one per iteration); returns ``path``."""
  if not rows:
    raise ValueError("no metric rows to plot: metrics.jsonl is empty; train at least one chunk first")
  plt = _plt()
  it = np.array([r["iteration"] for r in rows])
  col = lambda k: np.array([r[k] for r in rows])  # noqa: E731
  window = window or max(1, min(200, len(rows) // 5))
  grasps = col("num_grasps")
  fig, axes = plt.subplots(1, 3, figsize=(15, 4))
  ax = axes[0]
  ax.plot(it, moving_average(col("grasp_success"), grasps, window), label="grasp success")
  ax.plot(it, moving_average(col("target_success"), grasps, window), label="target grasp success")
  ax.plot(it, moving_average(col("push_ratio"), None, window), label="push ratio", alpha=0.6)
  ax.set_xlabel("iteration (actions per scene)")
  ax.set_ylabel(f"rate (moving avg, {window} it)")
  ax.set_ylim(-0.02, 1.02)
  ax.legend()
  ax.set_title("success rate (Fig. 5)")
  ax = axes[1]
  ax.plot(it, moving_average(col("predicted_q"), None, window), label="predicted Q of executed action")
  ax.plot(it, moving_average(col("label"), None, window), label="target y = r + gamma max Q'", alpha=0.7)
  ax.plot(it, moving_average(col("reward"), None, window), label="reward", alpha=0.7)
  ax.set_xlabel("iteration")
  ax.legend()
  ax.set_title("predicted Q (Fig. 9)")
  ax = axes[2]
  ax.plot(it, col("loss"), alpha=0.3, label="Huber loss")
  ax.plot(it, moving_average(col("loss"), None, window), label="moving average")
  ax.set_yscale("log")
  ax.set_xlabel("iteration")
  ax.legend()
  ax.set_title("loss (Fig. 10)")
  if title:
    fig.suptitle(title)
  fig.tight_layout()
  fig.savefig(path, dpi=100)
  plt.close(fig)
  return path


def compare_learning_curves(runs: dict[str, list[dict]], path: str, window: int = 25, title: str = "") -> str:
  """Several runs' learning curves in one figure (label -> metric rows); returns ``path``.

  Four panels against iteration: grasp success, target grasps per grasp (both averaged over grasps, as the single
  run's figure), the push ratio, and the predicted Q of the executed actions; each a trailing ``window``-iteration
  moving average."""
  if not runs or any(not rows for rows in runs.values()):
    raise ValueError("every run to compare needs metric rows: train each at least one chunk first")
  plt = _plt()
  panels = (("grasp_success", "num_grasps", "grasp success"),
            ("target_success", "num_grasps", "target grasps per grasp"),
            ("push_ratio", None, "push ratio"),
            ("predicted_q", None, "predicted Q of executed actions"))
  fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.8))
  for ax, (key, weight, name) in zip(axes, panels):
    for label, rows in runs.items():
      it = np.array([r["iteration"] for r in rows]) + 1  # iterations done, as checkpoints and the table count
      weights = None if weight is None else np.array([r[weight] for r in rows])
      ax.plot(it, moving_average(np.array([r[key] for r in rows]), weights, window), label=label)
    ax.set_xlabel("iterations done (actions per scene)")
    ax.set_title(f"{name}\n(moving avg, {window} it)", fontsize=10)
    if key != "predicted_q":
      ax.set_ylim(-0.02, 1.02)
  axes[0].legend(fontsize=8)
  if title:
    fig.suptitle(title)
  fig.tight_layout()
  fig.savefig(path, dpi=100)
  plt.close(fig)
  return path


def q_maps(trainer: Any, state: Any, path: str, num_scenes: int = 4) -> str:
  """Q maps of the current scenes of a runner state over their heightmaps; returns ``path``."""
  import jax

  plt = _plt()
  obs = state.env_state.obs
  n = min(num_scenes, obs.depth.shape[0])
  colour, depth, mask = (np.asarray(jax.device_get(x))[:n] for x in (obs.colour, obs.depth, obs.target_mask))
  q_push, q_grasp = jax.device_get(trainer.q_maps(state.params, state.net_state, colour, depth, mask))
  q_push, q_grasp = np.asarray(q_push), np.asarray(q_grasp)
  fig, axes = plt.subplots(n, 4, figsize=(13, 3.2 * n), squeeze=False)
  for i in range(n):
    axes[i, 0].imshow(np.clip(colour[i], 0, 1), origin="lower")
    axes[i, 0].contour(mask[i], levels=[0.5], colors="yellow", linewidths=1, origin="lower")
    axes[i, 0].set_title("colour heightmap (target outlined)")
    axes[i, 1].imshow(depth[i], origin="lower", cmap="viridis")
    axes[i, 1].set_title("depth (m)")
    for j, (name, q) in enumerate((("push", q_push[i]), ("grasp", q_grasp[i]))):
      k, r, c = np.unravel_index(np.argmax(q), q.shape)
      axes[i, 2 + j].imshow(np.clip(colour[i], 0, 1), origin="lower")
      im = axes[i, 2 + j].imshow(q.max(axis=0), origin="lower", cmap="jet", alpha=0.6)
      axes[i, 2 + j].plot([c], [r], "w*", markersize=12)
      theta = 2 * np.pi * k / q.shape[0]
      # The arrow scales with the map: a fixed few pixels vanish at 224 x 224.
      length, width = 0.06 * q.shape[-1], 0.01 * q.shape[-1]
      axes[i, 2 + j].arrow(c, r, length * np.cos(theta), length * np.sin(theta), color="white", width=width)
      # Two lines: one line overran the next panel's title at the paper's figure width.
      axes[i, 2 + j].set_title(f"Q {name}, max over rotations\nbest k={k}, q={q.max():.2f}", fontsize=10)
      fig.colorbar(im, ax=axes[i, 2 + j], fraction=0.046)
  for ax in axes.ravel():
    ax.set_xticks([])
    ax.set_yticks([])
  fig.tight_layout()
  fig.savefig(path, dpi=80)
  plt.close(fig)
  return path
