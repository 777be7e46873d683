"""Device-resident replay: ring writes, uniform and surprise-prioritised sampling, compact storage."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_grasp.agents import replay


def _transition(n, value):
  obs = replay.compress_obs(jnp.full((n, 4, 4, 3), 0.5), jnp.full((n, 4, 4), 0.0123), jnp.ones((n, 4, 4)))
  z = jnp.zeros((n,), jnp.int32)
  return replay.Transition(obs_tm1=obs, primitive=z, rotation=z, row=z, col=z,
                           reward=jnp.full((n,), value, jnp.float32), done=jnp.zeros((n,)), obs_t=obs)


def _empty(cfg):
  one = jax.tree.map(lambda x: x[0], _transition(1, 0.0))
  return replay.init(one, cfg)


def test_compact_storage_round_trip_and_dtypes():
  colour = jnp.linspace(0, 1, 48).reshape(4, 4, 3)
  depth = jnp.linspace(0, 0.1, 16).reshape(4, 4)
  obs = replay.compress_obs(colour, depth, depth > 0.05)
  assert obs.colour.dtype == jnp.uint8 and obs.depth.dtype == jnp.float16 and obs.target_mask.dtype == jnp.uint8
  c, d, m = replay.decompress_obs(obs)
  np.testing.assert_allclose(c, colour, atol=0.5 / 255 + 1e-6)
  np.testing.assert_allclose(d, depth, atol=1e-4)  # float16: < 0.1 mm at these heights
  np.testing.assert_array_equal(m, (depth > 0.05).astype(np.float32))


def test_ring_buffer_wraps_and_counts():
  cfg = replay.ReplayConfig(capacity=5, kind="uniform")
  state = _empty(cfg)
  state, idx = replay.add(state, _transition(3, 1.0), cfg)
  np.testing.assert_array_equal(idx, [0, 1, 2])
  state, idx = replay.add(state, _transition(3, 2.0), cfg)
  np.testing.assert_array_equal(idx, [3, 4, 0])  # wrapped over the oldest
  assert int(state.size) == 5 and int(state.position) == 1
  np.testing.assert_array_equal(state.storage.reward, [2.0, 1.0, 1.0, 2.0, 2.0])


def test_uniform_samples_only_filled_slots():
  cfg = replay.ReplayConfig(capacity=64, kind="uniform")
  state, _ = replay.add(_empty(cfg), _transition(10, 1.0), cfg)
  idx, batch, valid = replay.sample(state, jax.random.PRNGKey(0), 2000, cfg)
  assert int(idx.min()) >= 0 and int(idx.max()) <= 9
  assert len(np.unique(idx)) == 10
  np.testing.assert_array_equal(batch.reward, 1.0)
  np.testing.assert_array_equal(valid, 1.0)


def test_empty_buffer_samples_are_invalid():
  cfg = replay.ReplayConfig(capacity=8, kind="prioritised")
  _, _, valid = replay.sample(_empty(cfg), jax.random.PRNGKey(0), 4, cfg)
  np.testing.assert_array_equal(valid, 0.0)


def test_prioritised_sampling_follows_surprise_power_law():
  cfg = replay.ReplayConfig(capacity=16, kind="prioritised", priority_exponent=2.0)
  state, idx = replay.add(_empty(cfg), _transition(10, 0.0), cfg)
  surprise = jnp.arange(10, dtype=jnp.float32)[::-1]  # slot 0 most surprising, slot 9 least
  state = replay.update_priorities(state, idx, surprise)
  draws, _, _ = replay.sample(state, jax.random.PRNGKey(1), 20000, cfg)
  counts = np.bincount(np.asarray(draws), minlength=16)
  assert counts[10:].sum() == 0  # empty slots never drawn
  # The more surprising half is drawn far more often than the less surprising half.
  assert counts[:5].sum() > 2.5 * counts[5:10].sum()
  # rank r (0 = least surprising) of n = 10 has probability P(round(9 sqrt(u)) = r) (VPG's rounding).
  u = np.linspace(0, 1, 200001)
  expected = np.bincount(np.round(9 * np.sqrt(u)).astype(int), minlength=10) / len(u)
  np.testing.assert_allclose(counts[:10][::-1] / 20000, expected, atol=0.015)


def test_non_finite_priorities_are_zeroed():
  cfg = replay.ReplayConfig(capacity=4)
  state, idx = replay.add(_empty(cfg), _transition(2, 0.0), cfg)
  state = replay.update_priorities(state, idx, jnp.array([jnp.nan, 3.0]))
  np.testing.assert_array_equal(state.priority[:2], [0.0, 3.0])


@pytest.mark.parametrize("kw, word", [({"capacity": 0}, "capacity"), ({"kind": "fifo"}, "kind"),
                                      ({"priority_exponent": 0.0}, "priority_exponent")])
def test_bad_replay_config_names_the_field(kw, word):
  with pytest.raises(ValueError, match=word):
    replay.ReplayConfig(**kw)


def test_left_out_transitions_are_not_written_and_take_no_priority():
  cfg = replay.ReplayConfig(capacity=4)
  state = _empty(cfg)
  batch = _transition(3, 0.0).replace(reward=jnp.array([1.0, 2.0, 3.0]))
  state, idx = replay.add(state, batch, cfg, keep=jnp.array([True, False, True]))
  assert int(state.size) == 2 and int(state.position) == 2
  np.testing.assert_array_equal(np.asarray(idx), [0, 4, 1])  # left out: index = capacity
  np.testing.assert_array_equal(np.asarray(state.storage.reward), [1.0, 3.0, 0.0, 0.0])
  state = replay.update_priorities(state, idx, jnp.array([0.5, 9.0, 0.7]))
  np.testing.assert_allclose(np.asarray(state.priority), [0.5, 0.7, 0.0, 0.0])
  state, idx = replay.add(state, batch, cfg, keep=jnp.array([False, True, True]))  # wraps
  np.testing.assert_array_equal(np.asarray(idx), [4, 2, 3])
  assert int(state.size) == 4 and int(state.position) == 0

