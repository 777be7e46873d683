"""Greedy evaluation of a push-grasp policy on scenario sets, in one jitted batch.

Every trial of every scenario runs side by side: the scenes are stacked into
one batch of ``S * T`` (scenarios x trials), the policy acts greedily (no
exploration) for up to ``max_actions`` actions, and a trial freezes once its
episode ends (target grasped, physics failure, target out of the workspace, or
the world's own limits: no change, its episode length); ``END_REASONS`` names
why each trial ended. Each trial gets its own physics randomness: the scenario's object
poses are perturbed by a small random shift and yaw before physics settles
them, so trials of one scenario differ the way repeated real trials do.

Agents see the world only through ``reset_to / step / observe``; the policy is
a function ``q_maps(colour, depth, target_mask) -> (q_push, q_grasp)``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mjx_grasp.agents import repeats
from mjx_grasp.agents.greedy import greedy_actions


@dataclasses.dataclass(frozen=True)
class EvalConfig:
  """Static evaluation settings.

  Attributes:
    max_actions: actions per trial (GIT: success = target grasped within 20).
    success_within: also report success within this many actions (5).
    position_jitter: std of the per-trial shift of every object (m).
    yaw_jitter: std of the per-trial rotation of every object about z (rad).
    grasping_only: the policy never pushes (the Grasping-only baseline).
    avoid_repeats: skip actions that changed nothing on the scene since they were taken (the trainer's
      ``TrainConfig.avoid_repeats``, ``mjx_grasp.agents.repeats``); without it a greedy policy whose best grasp
      fails without moving anything repeats it until the world's ``max_no_change`` ends the trial.
    repeat_radius: radius (m) of an excluded neighbourhood.
  """

  max_actions: int = 20
  success_within: int = 5
  position_jitter: float = 0.002
  yaw_jitter: float = 0.02
  grasping_only: bool = False
  avoid_repeats: bool = True
  repeat_radius: float = 0.01

  def __post_init__(self):
    if self.max_actions < 1:
      raise ValueError(f"max_actions must be >= 1, got {self.max_actions}")
    if self.success_within < 1:
      raise ValueError(f"success_within must be >= 1, got {self.success_within}")
    if self.position_jitter < 0 or self.yaw_jitter < 0:
      raise ValueError("position_jitter and yaw_jitter must be >= 0")
    if not self.repeat_radius >= 0:
      raise ValueError(f"repeat_radius must be >= 0 metres, got {self.repeat_radius!r}")


# Why a trial ended (``end_reason``), first match in this order. "action limit" = still running after the
# evaluation's ``max_actions``; the others are the world's own episode ends. (The world also ends an episode whose
# workspace is empty, but then the target has left it too, or was grasped: that reason never shows on its own.)
END_REASONS = ("action limit", "target grasped", "physics failure", "target left the workspace", "no change",
               "world's episode limit")
_WORLD_LIMIT = END_REASONS.index("world's episode limit")


def end_reason(state: Any, max_no_change: int, max_actions: int) -> jax.Array:
  """Index into ``END_REASONS`` of why each of a batch of world states' episode is done (0 where it is not)."""
  info = state.info
  target_active = jnp.take_along_axis(state.active, state.target_slot[:, None].astype(jnp.int32), axis=1)[:, 0]
  conditions = (info["target_grasped"] > 0.5, ~info["physics_ok"].astype(bool), ~target_active,
                state.no_change_count >= max_no_change, state.num_actions >= max_actions)
  # The first condition that holds wins (codes 1, 2, ... in END_REASONS' order).
  reason = jnp.select(conditions, [jnp.int32(code) for code in range(1, len(conditions) + 1)], jnp.int32(0))
  return jnp.where(state.done, reason, 0)


def make_scenario_evaluator(env: Any, q_maps: Callable, cfg: EvalConfig
                            ) -> Callable:
  """Builds ``evaluate(policy_params, rng, slots, trials) -> per-trial results``.

  Args:
    env: a push-grasp world with ``reset_to``, ``step`` and ``Action``.
    q_maps: ``q_maps(policy_params, colour, depth, target_mask) -> (q_push,
      q_grasp)`` for a batch (B, ...) of observations.
    cfg: evaluation settings.

  Returns:
    A function ``evaluate(policy_params, rng, slot_pos (S,N,3), slot_quat
    (S,N,4), slot_rgb (S,N,3), active (S,N), target_slot (S,), trials)`` (jit
    it with ``trials`` static) returning a dict of (S, trials) arrays:
    ``success``, ``num_actions`` (actions taken), ``success_action`` (the
    action that grasped the target, 0 if none), ``grasps``,
    ``grasp_successes``, ``pushes``, ``physics_ok``, ``end_reason`` (an index
    into ``END_REASONS``), ``contacts_saturated`` (actions that ran out of
    contact slots: `scene.SceneConfig.max_contacts` too low for them), and
    ``first_push_q`` / ``first_grasp_q``: the best value of each map on the
    trial's first observation, which says how far the
    greedy choice is from the other primitive (the push map is read for a
    grasping-only policy too, though it never acts on it).
  """
  action_cls = env.Action
  repeat_radius_px = cfg.repeat_radius / float(env.pixel_size)

  def evaluate(policy_params, rng, slot_pos, slot_quat, slot_rgb, active,
               target_slot, trials: int):
    s = slot_pos.shape[0]
    rep = lambda x: jnp.repeat(jnp.asarray(x), trials, axis=0)  # noqa: E731
    pos, quat, rgb, act, tgt = map(rep, (slot_pos, slot_quat, slot_rgb, active,
                                         target_slot))
    keys = jax.random.split(rng, s * trials)
    # Each trial: the scene with every object shifted and turned a little (its own physics randomness).
    state = jax.vmap(lambda *a: env.reset_to(*a, position_jitter=cfg.position_jitter, yaw_jitter=cfg.yaw_jitter)
                     )(keys, pos, quat, rgb, act, tgt)
    b = s * trials
    zeros_f = jnp.zeros((b,), jnp.float32)
    def ends(st):
      reason = end_reason(st, env.config.max_no_change, env.config.max_actions)
      # A world whose limit is this evaluation's (``--max-actions`` >= its own) ends at the evaluation's limit.
      return jnp.where((reason == _WORLD_LIMIT) & (st.num_actions >= cfg.max_actions), 0, reason)

    carry0 = dict(state=state, finished=state.done, success=zeros_f,
                  num_actions=zeros_f, success_action=zeros_f, grasps=zeros_f,
                  grasp_successes=zeros_f, pushes=zeros_f,
                  physics_ok=jnp.ones((b,), bool), end_reason=ends(state),
                  first_push_q=zeros_f, first_grasp_q=zeros_f, contacts_saturated=zeros_f,
                  recent=repeats.init(b, repeats.memory_for(env)))

    best = lambda q: q.reshape(b, -1).max(-1).astype(jnp.float32)  # noqa: E731

    def body(carry, t):
      state = carry["state"]
      obs = state.obs
      q_push, q_grasp = q_maps(policy_params, obs.colour, obs.depth,
                               obs.target_mask)
      exclude = (repeats.exclusion_masks(carry["recent"], q_grasp.shape, repeat_radius_px) if cfg.avoid_repeats
                 else None)
      action = greedy_actions(q_push, q_grasp, cfg.grasping_only, action_cls, exclude)
      stepped = jax.vmap(env.step, in_axes=(0, 0, None, None))(
          state, action, None, env.default_reward_weights())
      live = ~carry["finished"]
      livef = live.astype(jnp.float32)
      info = stepped.info
      grasped = live & (info["target_grasped"] > 0.5)
      out = dict(
          state=jax.tree.map(
              lambda a, b_: jnp.where(
                  live.reshape(live.shape + (1,) * (a.ndim - 1)), a, b_),
              stepped, state),
          finished=carry["finished"] | (live & stepped.done),
          success=jnp.maximum(carry["success"], grasped.astype(jnp.float32)),
          num_actions=carry["num_actions"] + livef,
          success_action=jnp.where(grasped, (t + 1).astype(jnp.float32),
                                   carry["success_action"]),
          grasps=carry["grasps"] + livef * info["grasp"],
          grasp_successes=carry["grasp_successes"]
          + livef * info["grasp"] * info["grasp_success"],
          pushes=carry["pushes"] + livef * info["push"],
          physics_ok=carry["physics_ok"] & (~live | info["physics_ok"]),
          end_reason=jnp.where(live, ends(stepped), carry["end_reason"]),
          contacts_saturated=carry["contacts_saturated"] + livef * info.get("contacts_saturated", 0.0),
          recent=repeats.remember(carry["recent"], action, info, stepped.done),
          first_push_q=jnp.where(t == 0, best(q_push), carry["first_push_q"]),
          first_grasp_q=jnp.where(t == 0, best(q_grasp), carry["first_grasp_q"]),
      )
      return out, None

    final, _ = jax.lax.scan(body, carry0, jnp.arange(cfg.max_actions))
    keys_out = ("success", "num_actions", "success_action", "grasps",
                "grasp_successes", "pushes", "physics_ok", "end_reason", "first_push_q", "first_grasp_q",
                "contacts_saturated")
    return {k: final[k].reshape(s, trials) for k in keys_out}

  return evaluate


def summarise(results: dict[str, np.ndarray], cfg: EvalConfig) -> dict:
  """Success rate, actions and grasp statistics of (..., trials) result arrays."""
  success = np.asarray(results["success"], bool).ravel()
  actions = np.asarray(results["success_action"], float).ravel()
  grasps = np.asarray(results["grasps"], float).ravel()
  good_grasps = np.asarray(results["grasp_successes"], float).ravel()
  pushes = np.asarray(results["pushes"], float).ravel()
  n = success.size
  succ_actions = actions[success]
  pushed = pushes > 0
  out = {
      "trials": int(n),
      "success_rate": float(success.mean()) if n else 0.0,
      "mean_actions": float(succ_actions.mean()) if succ_actions.size else None,
      "std_actions": float(succ_actions.std()) if succ_actions.size else None,
      f"success_within_{cfg.success_within}": float(
          (success & (actions <= cfg.success_within)).mean()) if n else 0.0,
      "grasp_success_rate": (float(good_grasps.sum() / grasps.sum())
                             if grasps.sum() else None),
      "pushes_per_trial": float(pushes.mean()) if n else 0.0,
      # Does pushing pay where the policy does push? Success of the trials with at least one push against the rest
      # (trials end at the target's grasp, so every push counted came before it).
      "trials_with_push": int(pushed.sum()),
      "success_rate_with_push": float(success[pushed].mean()) if pushed.any() else None,
      "success_rate_without_push": float(success[~pushed].mean()) if not pushed.all() else None,
      "actions_per_trial": float(np.asarray(results["num_actions"]).mean()),
      "physics_ok": bool(np.asarray(results["physics_ok"]).all()),
  }
  for name in ("first_grasp_q", "first_push_q"):  # mean best value of each map on the first observations
    if name in results:
      out[name] = float(np.asarray(results[name], float).mean()) if n else None
  if "contacts_saturated" in results:  # actions whose physics ran out of contact slots (0 unless capped too low)
    out["contacts_saturated"] = int(np.asarray(results["contacts_saturated"]).sum())
  if "end_reason" in results:  # fraction of the trials that ended for each reason (``END_REASONS``)
    reasons = np.asarray(results["end_reason"]).ravel()
    out["ends"] = {name: float((reasons == code).mean()) if n else 0.0 for code, name in enumerate(END_REASONS)}
  return out


def stack_slots(slot_tuples: Sequence[tuple]) -> tuple[np.ndarray, ...]:
  """Stacks per-scenario ``scenario_to_slots`` tuples into (S, ...) arrays."""
  cols = list(zip(*slot_tuples))
  return tuple(np.stack([np.asarray(c) for c in col]) for col in cols)
