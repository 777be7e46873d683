"""The compiled DQN loop on a trivial heightmap world (tests/toy_world.py) with the real tiny Q-network.

The MJX world is exercised by the smoke test in test_train_cli.py; here the
learner itself: finite updates, replay filling, auto-reset, vmapped seeds and a
learning-rate sweep sharing one compiled program, the chunked vmapped runner against
the one-call ``jax.vmap(trainer.train)``, sharding over 2 CPU devices, and the stop
on a physics blow-up.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
from toy_world import ToyConfig, ToyWorld  # noqa: E402

from experiments import common, configs, sweep, train  # noqa: E402
from mjx_grasp.agents import dqn, replay  # noqa: E402
from networks.q_maps import QNetConfig  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY_NET = QNetConfig(arch="tiny", base_width=4, norm_groups=4, cam_reduction=2)


def toy_run_config(**train_kw) -> configs.RunConfig:
  kw = dict(env=ToyConfig(), network=TINY_NET, num_scenes=2, num_iterations=4, iterations_per_chunk=2,
            replay=replay.ReplayConfig(capacity=32), replay_batch=2, phases=((0, 2), (2, 4)))
  kw.update(train_kw)
  return configs.RunConfig(name="toy", train=dqn.TrainConfig(**kw), checkpoint_every=2, keep_checkpoints=2,
                           eval_iterations=2, q_map_figures=1)


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
  # A persistent compilation cache lets train.run / the sweep reuse the fixture's compiled chunk
  # (identical programs) instead of compiling it again.
  jax.config.update("jax_compilation_cache_dir", str(tmp_path_factory.mktemp("jax_cache")))
  jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
  cfg = toy_run_config()
  env = ToyWorld()
  trainer = dqn.make_train(cfg.train, env=env)
  return cfg, env, trainer, configs.make_hparams(cfg, env)


def test_pure_pieces():
  np.testing.assert_allclose(dqn.huber(jnp.array([0.5, -3.0]), 1.0), [0.125, 2.5])
  hp = dqn.default_hparams({"w": 1.0})
  np.testing.assert_allclose(dqn.epsilon_at(hp, jnp.int32(0)), 0.5)
  np.testing.assert_allclose(dqn.epsilon_at(hp, jnp.int32(1000)), 0.5 * 0.9998**1000, rtol=1e-4)  # float32 decay
  np.testing.assert_allclose(dqn.epsilon_at(hp, jnp.int32(100000)), 0.1)
  phases = ((0, 3), (1250, 7))
  assert int(dqn.num_objects_at(phases, jnp.int32(1249))) == 3 and int(dqn.num_objects_at(phases, jnp.int32(1250))) == 7


def test_chunks_learn_with_finite_loss_and_fill_replay(toy):
  cfg, env, trainer, hp = toy
  state = trainer.init(jax.random.PRNGKey(0), hp)
  p0 = jax.tree.map(np.asarray, state.params)
  state, m1 = trainer.run_chunk(state, hp)
  state, m2 = trainer.run_chunk(state, hp)
  assert int(state.iteration) == 4
  assert int(state.replay.size) == 4 * cfg.train.num_scenes  # B new transitions per iteration
  for m in (m1, m2):
    assert m["loss"].shape == (2,) and np.all(np.isfinite(m["loss"])) and np.all(m["loss"] > 0)
    assert set(m) >= {"grasp_success", "target_success", "push_ratio", "epsilon", "predicted_q", "label"}
  changed = jax.tree.map(lambda a, b: float(np.max(np.abs(np.asarray(b) - a))), p0, state.params)
  assert max(jax.tree.leaves(changed)) > 0  # the update moved the parameters
  assert not bool(state.failure.failed)
  # Stored actions are the executed ones, in range.
  stored = jax.device_get(state.replay.storage)
  assert stored.rotation[:8].max() < 16 and stored.row[:8].max() < env.heightmap_size
  assert np.all(np.isin(stored.primitive[:8], [0, 1]))


def test_targets_bootstrap_through_time_limits_and_blow_ups_are_not_stored(toy):
  """The replay's ``done`` says "no bootstrap": 1 where the target was grasped (the episode ended), 0 where the
  toy's action limit only cut the episode short; and a primitive whose physics blew up is not stored at all."""
  cfg, env, trainer, hp = toy
  state = trainer.init(jax.random.PRNGKey(0), hp)
  metrics = []
  for _ in range(4):  # 8 actions per scene: every episode of the toy (5 actions at most) has ended once
    state, m = trainer.run_chunk(state, hp)
    metrics.append(m)
  stored = jax.device_get(state.replay.storage)
  n = int(state.replay.size)
  assert n == 8 * cfg.train.num_scenes
  ended = sum(float(np.sum(m["episodes_done"])) for m in metrics)
  grasped = int(np.sum(stored.reward[:n] == 1.0))
  assert ended > grasped  # some episodes were truncated ...
  np.testing.assert_array_equal(stored.done[:n], (stored.reward[:n] == 1.0).astype(np.float32))  # ... and bootstrap

  # The toy world's physics "blows up" on the 3rd action of every episode (a traced setting: same program).
  blow_up = configs.make_hparams(dataclasses.replace(cfg, hparams=dataclasses.replace(
      cfg.hparams, reward_weights=(("physics_fail_at", 3.0),))), env)
  state = trainer.init(jax.random.PRNGKey(0), blow_up)
  failures = 0.0
  for _ in range(2):
    state, m = trainer.run_chunk(state, blow_up)
    failures += float(np.sum(m["physics_failures"]))
  assert failures > 0 and int(state.replay.size) == 4 * cfg.train.num_scenes - failures


def test_vpg_rule_gives_an_action_that_changed_nothing_no_bootstrap():
  cfg = toy_run_config(bootstrap_unchanged=False, num_iterations=2)
  env = ToyWorld()
  trainer = dqn.make_train(cfg.train, env=env)
  hp = configs.make_hparams(cfg, env)
  state = trainer.init(jax.random.PRNGKey(0), hp)
  for _ in range(12):  # until the buffer holds both kinds (one chunk for this key; how soon depends on the init)
    state, _ = trainer.run_chunk(state, hp)
    n = int(state.replay.size)
    stored = jax.device_get(state.replay.storage)
    # In the toy world an action changes the scene exactly when it earns a reward; a target grasp ends the episode.
    expected = (stored.reward[:n] == 1.0) | (stored.reward[:n] == 0.0)
    if expected.any() and not expected.all():
      break
  assert expected.any() and not expected.all(), "no changed-but-not-done transition in 12 chunks"
  np.testing.assert_array_equal(stored.done[:n], expected.astype(np.float32))


def test_grasping_only_never_pushes(toy):
  cfg = toy_run_config(grasping_only=True, num_iterations=2)
  env = ToyWorld()
  trainer = dqn.make_train(cfg.train, env=env)
  hp = configs.make_hparams(cfg, env)
  # The env part alone (random actions) is cheap to compile and shows the action sampler's rule.
  state = trainer.init(jax.random.PRNGKey(0), hp)
  state, m = trainer.env_chunk(state, hp)
  np.testing.assert_array_equal(m["push_ratio"], 0.0)
  np.testing.assert_array_equal(np.asarray(state.action.primitive), 1)  # greedy choice at init: grasp map only


def test_vmapped_seeds_differ_and_lr_sweep_shares_one_program(toy, tmp_path):
  cfg, env, _, _ = toy
  summary = sweep.sweep(cfg, str(tmp_path), seeds=2, lrs=[1e-4, 1e-2], env=env, log=lambda s: None)
  runs = summary["runs"]
  assert len(runs) == 4 and all(r["finite"] for r in runs)
  losses = {}
  for r in runs:
    rows = [json.loads(x) for x in open(tmp_path / f"run_{r['run']:03d}" / "metrics.jsonl")]
    assert len(rows) == cfg.train.num_iterations
    losses[(r["seed"], r["learning_rate"])] = [x["loss"] for x in rows]
  seeds = sorted({s for s, _ in losses})
  assert losses[(seeds[0], 1e-4)] != losses[(seeds[1], 1e-4)]  # seeds give different runs
  assert losses[(seeds[0], 1e-4)] != losses[(seeds[0], 1e-2)]  # so do learning rates
  assert all(r["eval_greedy"]["actions"] == cfg.eval_iterations * cfg.train.num_scenes for r in runs)
  assert "greedy grasp success" in (tmp_path / "summary.md").read_text()


def test_chunked_vmapped_runs_equal_the_one_call_train_and_stop_at_a_time_limit(toy):
  cfg, env, trainer, hp = toy
  rngs = jnp.stack([jax.random.PRNGKey(7), jax.random.PRNGKey(8)])
  hparams = jax.tree.map(lambda x: jnp.stack([jnp.asarray(x)] * 2), hp)
  lines = []
  states, metrics, info = common.train_runs(trainer, rngs, hparams, label="t", log=lines.append)
  one_states, one_metrics = jax.jit(jax.vmap(trainer.train))(rngs, hparams)
  assert set(metrics) == set(one_metrics) and metrics["loss"].shape == (2, cfg.train.num_iterations)
  for k in metrics:
    np.testing.assert_allclose(metrics[k], np.asarray(one_metrics[k]), rtol=1e-5, atol=1e-6, err_msg=k)
  jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6), states.params,
               one_states.params)
  assert not info["stopped_early"] and info["iterations"] == cfg.train.num_iterations and not info["failures"]
  assert sum("actions/s" in line and "ETA" in line for line in lines) == cfg.train.num_chunks  # one per chunk

  # One run takes the trainer's own (unvmapped) programs: the run `experiments.train` makes of that seed. (Not bit
  # for bit the vmapped run of the same key: the init's rbg draw gives other numbers under vmap.)
  single_states, single, _ = common.train_runs(trainer, rngs[1:], jax.tree.map(lambda x: x[1:], hparams),
                                               log=lines.append)
  assert single_states.iteration.shape == (1,) and single["loss"].shape == (1, cfg.train.num_iterations)
  state = trainer.init(rngs[1], hp)
  by_chunk = []
  for _ in range(cfg.train.num_chunks):
    state, m = trainer.run_chunk(state, hp)
    by_chunk.append(m)
  for k in metrics:
    np.testing.assert_array_equal(single[k], np.concatenate([m[k] for m in by_chunk])[None], err_msg=k)

  _, short, info = common.train_runs(trainer, rngs, hparams, time_limit_s=1e-6, log=lines.append)
  assert info["stopped_early"] and info["iterations"] == cfg.train.iterations_per_chunk
  assert short["loss"].shape == (2, cfg.train.iterations_per_chunk)
  np.testing.assert_allclose(short["loss"], metrics["loss"][:, :cfg.train.iterations_per_chunk], rtol=1e-5)
  assert "time limit" in lines[-1]


def test_side_by_side_runs_evaluate_each_trained_policy_and_keep_the_trained_state(toy):
  cfg, env, trainer, hp = toy
  rngs = jnp.stack([jax.random.PRNGKey(7), jax.random.PRNGKey(8)])
  hparams = jax.tree.map(lambda x: jnp.stack([jnp.asarray(x)] * 2), hp)
  lines = []
  # 3 evaluation iterations and the first one, left out (it runs training's last choice): two chunks of 2.
  states, _, info = common.train_runs(trainer, rngs, hparams, eval_iterations=3, log=lines.append)
  ev = info["evaluation"]
  for policy in ("eval_greedy", "eval_random_pixel"):
    assert ev[policy]["actions"] == [3 * cfg.train.num_scenes] * 2
    assert all(0.0 <= g <= 1.0 for g in ev[policy]["grasp_success"])
    assert all(0.0 <= g <= 3 * cfg.train.num_scenes for g in ev[policy]["grasps"])
  assert "greedy vs random-pixel grasp success per run" in lines[-1]
  # The vmapped chunk donates its input: evaluating from copies leaves the trained states as trained.
  plain, _, _ = common.train_runs(trainer, rngs, hparams, log=lambda s: None)
  jax.tree.map(np.testing.assert_array_equal, states.params, plain.params)

  # One run: the same figures as experiments.train's evaluation of that state (the same programs).
  one, _, one_info = common.train_runs(trainer, rngs[:1], jax.tree.map(lambda x: x[:1], hparams), eval_iterations=3,
                                       log=lambda s: None)
  direct = train.evaluate_policies(trainer, jax.tree.map(lambda x: x[0], one), hp, 3)
  for policy in ("eval_greedy", "eval_random_pixel"):
    assert {k: v[0] for k, v in one_info["evaluation"][policy].items()} == direct[policy]


@pytest.mark.parametrize("iterations", [1, 3])
def test_policy_evaluation_leaves_out_the_action_that_training_chose(iterations):
  # A chunk whose every iteration reports the epsilon its executed action was chosen with: the action chosen at the
  # end of the iteration before (the runner state carries it), 0.3 for the one that training left.
  def run_chunk(chosen_with, hparams):
    def iteration(chosen_with, _):
      return hparams.epsilon_start, {"num_grasps": jnp.float32(1.0), "grasp_success": chosen_with,
                                     "target_success": jnp.float32(0.0), "push_ratio": chosen_with}
    return jax.lax.scan(iteration, chosen_with, None, length=2)

  out = common.evaluate_policies(run_chunk, jnp.float32(0.3), dqn.default_hparams(()), iterations,
                                 iterations_per_chunk=2, scenes=4)
  greedy, random_pixel = out["eval_greedy"], out["eval_random_pixel"]
  assert greedy["grasps"] == random_pixel["grasps"] == iterations
  assert greedy["grasp_success"] == greedy["push_ratio"] == 0.0
  assert random_pixel["grasp_success"] == random_pixel["push_ratio"] == 1.0
  assert greedy["actions"] == iterations * 4 and out["grasp_success_vs_random"] == -1.0


def test_physics_blow_up_stops_with_iteration_and_scene_saved(toy, tmp_path):
  cfg, env, _, _ = toy
  # Same shapes as the fixture's trainer (a persistent-cache hit); the toy world reports a
  # physics blow-up on the 3rd action of an episode.
  cfg = dataclasses.replace(cfg, hparams=dataclasses.replace(cfg.hparams, reward_weights=(("physics_fail_at", 3.0),)))
  with pytest.raises(train.TrainingFailure, match=r"physics blow-up .*at iteration 2, scene 0"):
    train.run(cfg, str(tmp_path), env=env, log=lambda s: None)
  saved = np.load(tmp_path / "failure_scene.npz")
  assert int(saved["iteration"]) == 2 and int(saved["reason"]) == 2
  assert any("centres" in k for k in saved.files)
  assert not (tmp_path / "checkpoints" / "step_00000004").exists()  # stopped at the chunk of the failure


SHARDED = r"""
import os, sys
sys.path.insert(0, 'tests')
import jax
assert jax.device_count() == 2, jax.devices()
from test_dqn import toy_run_config
from toy_world import ToyWorld
from experiments import configs
from mjx_grasp.agents import dqn
cfg = toy_run_config(num_iterations=2)
try:
  configs.validate(toy_run_config(num_scenes=3))
  raise SystemExit('B=3 on 2 devices was accepted')
except ValueError as e:
  assert 'num_scenes=3' in str(e), e
env = ToyWorld()
tr = dqn.make_train(cfg.train, env=env)
hp = configs.make_hparams(cfg, env)
s = tr.init(jax.random.PRNGKey(0), hp)
s, m = tr.run_chunk(s, hp)
leaf = s.env_state.centres
assert len(leaf.sharding.device_set) == 2 and not leaf.sharding.is_fully_replicated, leaf.sharding
assert bool(jax.numpy.all(jax.numpy.isfinite(m['loss'])))
print('SHARDED_OK')
"""


def test_scene_batch_shards_over_two_cpu_devices():
  env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
  out = subprocess.run([sys.executable, "-c", SHARDED], cwd=ROOT, env=env, capture_output=True, text=True,
                       timeout=400)
  assert "SHARDED_OK" in out.stdout, out.stdout + out.stderr


@pytest.mark.parametrize("num_fresh", [1, 2, 5])
def test_auto_reset_gives_each_done_scene_its_own_fresh_scene(num_fresh):
  calls = []

  def reset_fn(rng):
    calls.append(1)  # traced once: the while-loop body is one compiled reset
    return {"x": jax.random.uniform(rng, (num_fresh,), minval=10.0, maxval=20.0), "age": jnp.zeros((num_fresh,))}

  stepped = {"x": jnp.arange(5, dtype=jnp.float32), "age": jnp.full((5,), 7.0)}
  done = jnp.array([True, False, True, True, False])
  out = jax.jit(lambda s, d, k: dqn.auto_reset(reset_fn, s, d, k, num_fresh))(stepped, done, jax.random.PRNGKey(0))
  x, age = np.asarray(out["x"]), np.asarray(out["age"])
  np.testing.assert_array_equal(x[[1, 4]], [1.0, 4.0])  # running episodes untouched
  np.testing.assert_array_equal(age[[1, 4]], [7.0, 7.0])
  assert np.all(age[[0, 2, 3]] == 0.0) and np.all(x[[0, 2, 3]] >= 10.0)  # done ones fresh ...
  assert len(set(x[[0, 2, 3]].tolist())) == 3  # ... and each a different fresh scene
  assert len(calls) == 1
  # No episode ended: nothing changes (and no reset round runs).
  none = jax.jit(lambda s, d, k: dqn.auto_reset(reset_fn, s, d, k, num_fresh))(
      stepped, jnp.zeros((5,), bool), jax.random.PRNGKey(0))
  np.testing.assert_array_equal(np.asarray(none["x"]), np.arange(5))


def test_reset_fraction_is_validated_and_rounded_to_devices():
  with pytest.raises(ValueError, match="reset_fraction"):
    dqn.validate_config(dqn.TrainConfig(num_scenes=4, reset_fraction=0.0), device_count=1)
  assert dqn.fresh_scenes_per_round(dqn.TrainConfig(num_scenes=256, reset_fraction=0.5), 1) == 128
  assert dqn.fresh_scenes_per_round(dqn.TrainConfig(num_scenes=4, reset_fraction=0.25), 1) == 1
  assert dqn.fresh_scenes_per_round(dqn.TrainConfig(num_scenes=4, reset_fraction=0.25), 2) == 2
  assert dqn.fresh_scenes_per_round(dqn.TrainConfig(num_scenes=8, reset_fraction=1.0), 4) == 8


def test_frozen_policy_chunk_keeps_parameters_and_explores_as_told(toy):
  cfg, env, trainer, hp = toy
  state = trainer.init(jax.random.PRNGKey(3), hp)
  for epsilon in (0.0, 1.0):
    out, metrics = trainer.run_chunk(state, dqn.frozen_policy_hparams(hp, epsilon))
    for a, b in zip(jax.tree.leaves(state.params), jax.tree.leaves(out.params)):
      np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(metrics["epsilon"], epsilon)
  assert float(np.mean(metrics["push_ratio"])) > 0.0  # epsilon 1: random primitives, some pushes


def test_a_frozen_greedy_trainer_does_not_repeat_an_action_that_changed_nothing(toy):
  # The toy world's fresh Q-network grasps at pixels that mostly hit the bare table (no change), so a greedy
  # policy that learns nothing would repeat them; here every chosen action differs from the unchanged tries.
  _, env, trainer, hp = toy
  frozen = dqn.frozen_policy_hparams(hp, 0.0)
  state = trainer.init(jax.random.PRNGKey(5), hp)
  checked = 0
  for _ in range(4):
    state, _ = trainer.run_chunk(state, frozen)
    recent, action = jax.device_get((state.recent, state.action))
    for b in range(trainer.config.num_scenes):
      for k in range(int(recent.unchanged[b])):
        same = (recent.primitive[b, k] == action.primitive[b]) & (recent.rotation[b, k] == action.rotation[b])
        near = (recent.row[b, k] - action.row[b]) ** 2 + (recent.col[b, k] - action.col[b]) ** 2 <= 1
        assert not (same and near), (b, k)
        checked += 1
  assert checked > 0  # some scenes were left unchanged, so the rule was exercised


def test_learner_microbatches_and_chunked_acting_give_the_same_run(toy):
  cfg, env, trainer, hp = toy
  # 2 new + 2 replayed samples per update in microbatches of 3 (one padded), acting one scene per network call.
  chunked_cfg = dataclasses.replace(cfg.train, learner_microbatch=3,
                                    network=dataclasses.replace(TINY_NET, scenes_per_call=1))
  chunked = dqn.make_train(chunked_cfg, env=env)
  state = trainer.init(jax.random.PRNGKey(4), hp)
  whole, m_whole = trainer.run_chunk(state, hp)
  parts, m_parts = chunked.run_chunk(state, hp)
  np.testing.assert_allclose(m_parts["loss"], m_whole["loss"], rtol=1e-4)
  for a, b in zip(jax.tree.leaves(whole.params), jax.tree.leaves(parts.params)):
    np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-4, atol=1e-6)
  assert float(np.max(np.abs(np.asarray(m_whole["loss"])))) > 0


def test_learner_microbatch_is_validated():
  with pytest.raises(ValueError, match="learner_microbatch"):
    dqn.validate_config(dqn.TrainConfig(learner_microbatch=-1), device_count=1)
  with pytest.raises(ValueError, match="learner_microbatch.*BatchNorm"):
    dqn.validate_config(dqn.TrainConfig(learner_microbatch=8, network=QNetConfig(arch="tiny", norm="batch")),
                        device_count=1)


def test_exploration_pixels_start_near_an_object_or_anywhere_on_an_empty_table():
  depth = np.zeros((3, 16, 16), np.float32)
  depth[0, 2:4, 12:15] = 0.03   # one block near a corner
  depth[1, 8, 8] = 0.004        # lower than OBJECT_MIN_HEIGHT: not an object
  draw = jax.jit(lambda k: dqn.exploration_pixels(k, jnp.asarray(depth), 2))
  pixels = np.stack([np.asarray(draw(k)) for k in jax.random.split(jax.random.PRNGKey(0), 200)])  # (200, 3)
  rows, cols = pixels // 16, pixels % 16
  # Scene 0: within 2 pixels (a square) of the block, clipped to the map, and spread over that square.
  assert rows[:, 0].min() >= 0 and rows[:, 0].max() <= 5 and cols[:, 0].min() >= 10 and cols[:, 0].max() <= 15
  assert len(set(pixels[:, 0].tolist())) > 20
  # Scenes 1 and 2 hold no object: uniform over the whole map.
  for scene in (1, 2):
    assert rows[:, scene].min() <= 2 and rows[:, scene].max() >= 13 and cols[:, scene].min() <= 2
  with pytest.raises(ValueError, match="explore_radius must be >= 0"):
    dqn.validate_config(dqn.TrainConfig(env=ToyConfig(), network=TINY_NET, explore_radius=-0.01), 1)


def test_inward_pushes_start_on_bare_table_and_run_into_an_object():
  h = w = 24
  depth = np.zeros((2, h, w), np.float32)
  depth[0, 10:14, 10:14] = 0.03  # one block in the middle; scene 1 is an empty table
  clearance, walk = 2, 8
  draw = jax.jit(lambda k, rot: dqn.inward_push_pixels(k, jnp.asarray(depth), rot, 16, walk, clearance))
  rows, cols = np.nonzero(depth[0] > dqn.OBJECT_MIN_HEIGHT)
  for rotation in range(16):
    d_row, d_col = (float(v) for v in dqn.push_direction_pixels(jnp.int32(rotation), 16))
    for k in jax.random.split(jax.random.PRNGKey(rotation), 5):
      start = int(draw(k, jnp.full((2,), rotation, jnp.int32))[0])
      r, c = divmod(start, w)
      # bare table: no block pixel within the clearance square of the start ...
      assert np.all(np.maximum(np.abs(rows - r), np.abs(cols - c)) > clearance), (rotation, r, c)
      # ... and the push line from it reaches the block within the walk plus the clearance
      line = [(round(r + t * d_row), round(c + t * d_col)) for t in range(walk + clearance + 2)]
      assert any(depth[0, y, x] > 0 for y, x in line if 0 <= y < h and 0 <= x < w), (rotation, r, c)
  # no object left: uniform over the map
  starts = np.stack([np.asarray(draw(k, jnp.zeros((2,), jnp.int32)))[1]
                     for k in jax.random.split(jax.random.PRNGKey(99), 50)])
  assert len(set(starts.tolist())) > 30
  # 0 degrees pushes along +col, a quarter turn along +row (the worlds' convention)
  np.testing.assert_allclose(dqn.push_direction_pixels(jnp.int32(0), 16), (0.0, 1.0), atol=1e-6)
  np.testing.assert_allclose(dqn.push_direction_pixels(jnp.int32(4), 16), (1.0, 0.0), atol=1e-6)


def test_inward_pushes_are_validated():
  with pytest.raises(ValueError, match="explore_pushes_inward needs explore_radius > 0"):
    dqn.validate_config(dqn.TrainConfig(env=ToyConfig(), network=TINY_NET, explore_pushes_inward=True), 1)
  with pytest.raises(ValueError, match="explore_push_clearance must be >= 0"):
    dqn.validate_config(dqn.TrainConfig(env=ToyConfig(), network=TINY_NET, explore_radius=0.05,
                                        explore_push_clearance=-0.01), 1)
  # A radius under half a pixel (the toy world's is 1 cm) would round to uniform exploration: make_train says so.
  with pytest.raises(ValueError, match=r"explore_radius=0.004 m is under half of this world's pixel \(0.0100 m\)"):
    dqn.make_train(dqn.TrainConfig(env=ToyConfig(), network=TINY_NET, explore_radius=0.004), ToyWorld())


def test_exploring_near_objects_trains_and_its_random_actions_start_by_an_object(toy):
  """Exploratory grasps within explore_radius of an object; inward pushes clear of every object (the clearance)
  where the walk finds such a pixel, and within the walk of their object in any case."""
  cfg, env, _, hp = toy
  radius_px, clearance_px = 4, 1
  trainer = dqn.make_train(dataclasses.replace(
      cfg.train, explore_radius=radius_px * float(env.pixel_size), explore_pushes_inward=True,
      explore_push_clearance=clearance_px * float(env.pixel_size)), env=env)
  state = trainer.init(jax.random.PRNGKey(5), hp)
  state, metrics = trainer.run_chunk(state, hp)
  assert np.all(np.isfinite(np.asarray(metrics["loss"])))
  pushes = clear_pushes = 0
  for _ in range(3):  # epsilon 1: every action exploratory
    state, _ = trainer.run_chunk(state, dqn.frozen_policy_hparams(hp, 1.0))
    depth = np.asarray(state.env_state.obs.depth)
    for b in range(depth.shape[0]):
      rows, cols = np.nonzero(depth[b] > dqn.OBJECT_MIN_HEIGHT)
      r, c = int(state.action.row[b]), int(state.action.col[b])
      distance = np.min(np.maximum(np.abs(rows - r), np.abs(cols - c)))  # square distance to the nearest object
      assert distance <= radius_px, (b, r, c)
      if int(state.action.primitive[b]) == 0:
        pushes += 1
        clear_pushes += int(distance > clearance_px)
  assert pushes > 0 and clear_pushes >= pushes / 2, (pushes, clear_pushes)


def test_target_pushes_start_on_bare_table_behind_the_target_and_run_through_it():
  h = w = 24
  depth = np.zeros((2, h, w), np.float32)
  mask = np.zeros((2, h, w), np.float32)
  depth[0, 10:13, 10:13] = 0.03  # the target, with a neighbour pressed against its low-col side
  mask[0, 10:13, 10:13] = 1.0
  depth[0, 10:13, 7:10] = 0.03
  depth[1, 5:8, 5:8] = 0.03  # scene 1: an object, but no target in view
  reach = 8  # pixels: an aimed push starts at most this far behind its target pixel
  draw = jax.jit(lambda k, rot: dqn.target_push_pixels(k, jnp.asarray(mask), jnp.asarray(depth), rot, 16, reach, 1))
  rows, cols = np.nonzero(depth[0] > dqn.OBJECT_MIN_HEIGHT)
  for rotation in range(16):
    d_row, d_col = (float(v) for v in dqn.push_direction_pixels(jnp.int32(rotation), 16))
    start, has_target = draw(jax.random.PRNGKey(rotation), jnp.full((2,), rotation, jnp.int32))
    assert bool(has_target[0]) and not bool(has_target[1])
    r, c = divmod(int(start[0]), w)
    # on bare table (nothing within one pixel), and the push line from it crosses the target within the reach
    assert np.all(np.maximum(np.abs(rows - r), np.abs(cols - c)) > 1), (rotation, r, c)
    line = [(round(r + t * d_row), round(c + t * d_col)) for t in range(reach + 1)]
    assert any(mask[0, y, x] > 0 for y, x in line if 0 <= y < h and 0 <= x < w), (rotation, r, c)
  # Pushing along +col (rotation 0), the start lies behind the neighbour: the push drives it into the target.
  start, _ = draw(jax.random.PRNGKey(0), jnp.zeros((2,), jnp.int32))
  assert int(start[0]) % w < 7


def test_exploratory_pushes_aimed_at_the_target_train_and_run_through_it(toy):
  cfg, env, _, hp = toy
  with pytest.raises(ValueError, match=r"explore_target_pushes .* must be in \[0, 1\]"):
    dqn.validate_config(dataclasses.replace(cfg.train, explore_target_pushes=1.5), 1)
  with pytest.raises(ValueError, match="explore_target_push_reach must be > 0"):
    dqn.validate_config(dataclasses.replace(cfg.train, explore_target_push_reach=0.0), 1)
  reach = 0.05  # m: 5 of the toy's 1 cm pixels
  reach_px = int(reach / float(env.pixel_size))
  trainer = dqn.make_train(dataclasses.replace(cfg.train, explore_target_pushes=1.0, explore_target_push_reach=reach),
                           env=env)
  state = trainer.init(jax.random.PRNGKey(6), hp)
  state, metrics = trainer.run_chunk(state, hp)
  assert np.all(np.isfinite(np.asarray(metrics["loss"])))
  pushes = through = 0
  for _ in range(8):  # epsilon 1: every action exploratory, every push aimed (state.action: the next action,
    # chosen on state.env_state.obs)
    state, _ = trainer.run_chunk(state, dqn.frozen_policy_hparams(hp, 1.0))
    mask = np.asarray(state.env_state.obs.target_mask)
    for b in range(mask.shape[0]):
      r, c = int(state.action.row[b]), int(state.action.col[b])
      h, w = mask[b].shape
      # A target by the edge of the toy's 16 x 16 map may leave no bare pixel behind it: the walk then ends
      # clipped to the border, off the line (`clear_push_starts`). Every other aimed push crosses the target
      # within the reach.
      if int(state.action.primitive[b]) != 0 or not mask[b].any() or r in (0, h - 1) or c in (0, w - 1):
        continue
      pushes += 1
      d_row, d_col = (float(v) for v in dqn.push_direction_pixels(state.action.rotation[b], env.num_rotations))
      line = [(round(r + t * d_row), round(c + t * d_col)) for t in range(reach_px + 1)]
      through += any(mask[b, y, x] > 0.5 for y, x in line if 0 <= y < h and 0 <= x < w)
  assert pushes >= 2 and through == pushes, (pushes, through)


def test_an_aimed_push_reach_past_the_worlds_stroke_is_refused():
  train = configs.get_config("smoke").train
  with pytest.raises(ValueError, match=r"explore_target_push_reach=0.2 m is longer than the world's push stroke"):
    dqn.make_train(dataclasses.replace(train, explore_target_pushes=0.5, explore_target_push_reach=0.2))
