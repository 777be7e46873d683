"""`networks.initializers`: the one-flat-draw parameter init gives flax's distributions, shapes and constants, and the
same parameters for the same key."""

from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from networks import initializers
from networks.initializers import _TRUNCATED_STD, VarianceScaling, init_with_one_draw
from networks.q_maps import QNetConfig, make_q_network


@pytest.mark.parametrize("scale,mode,distribution", [(2.0, "fan_out", "normal"), (1.0, "fan_in", "truncated_normal"),
                                                     (1e-3, "fan_in", "normal")])
def test_plain_call_is_flaxs_variance_scaling(scale, mode, distribution):
  key, shape = jax.random.PRNGKey(3), (3, 3, 16, 32)
  ours = VarianceScaling(scale, mode, distribution)(key, shape)
  flax_init = nn.initializers.variance_scaling(scale, mode, distribution)(key, shape)
  np.testing.assert_allclose(np.asarray(ours), np.asarray(flax_init), rtol=1e-5, atol=1e-9)


def test_bad_settings_name_the_field():
  with pytest.raises(ValueError, match="mode='fan_avg'"):
    VarianceScaling(1.0, "fan_avg")
  with pytest.raises(ValueError, match="distribution='uniform'"):
    VarianceScaling(1.0, "fan_in", "uniform")


class _Net(nn.Module):
  """Random kernels of both kinds, a flax-default one (not ours), constants and a shape repeated (slices differ)."""

  @nn.compact
  def __call__(self, x):
    he = VarianceScaling(2.0, "fan_out", "normal")
    x = nn.Conv(64, (3, 3), use_bias=False, kernel_init=he, name="a")(x)
    x = nn.GroupNorm(8, name="norm")(x)
    x = nn.Conv(64, (3, 3), use_bias=False, kernel_init=he, name="b")(x)
    x = nn.Conv(64, (3, 3), use_bias=False, kernel_init=he, name="c")(x)
    x = nn.Dense(128, kernel_init=VarianceScaling(1.0, "fan_in", "truncated_normal"), name="lecun")(x)
    return nn.Dense(4, name="flax_default")(x)


def test_one_draw_init_has_flaxs_structure_constants_and_spread():
  x, key = jnp.zeros((1, 8, 8, 3)), jax.random.PRNGKey(0)
  plain = _Net().init(key, x)
  flat = jax.jit(lambda k: init_with_one_draw(_Net().init, k, x))(key)
  assert jax.tree.structure(flat) == jax.tree.structure(plain)
  for a, b in zip(jax.tree.leaves(flat), jax.tree.leaves(plain)):
    assert a.shape == b.shape and a.dtype == b.dtype
  p, q = flat["params"], plain["params"]
  np.testing.assert_array_equal(p["norm"]["scale"], q["norm"]["scale"])  # constants exactly as flax makes them
  np.testing.assert_array_equal(p["lecun"]["bias"], q["lecun"]["bias"])
  np.testing.assert_array_equal(p["flax_default"]["kernel"], q["flax_default"]["kernel"])  # not ours: flax's draw
  for name, std in (("a", np.sqrt(2.0 / (9 * 64))), ("b", np.sqrt(2.0 / (9 * 64))), ("lecun", np.sqrt(1.0 / 64))):
    kernel = np.asarray(p[name]["kernel"])
    assert abs(kernel.std() / std - 1.0) < 0.05, name  # 2,000-37,000 samples: a few % of sampling error
    assert abs(kernel.mean()) < 0.1 * std, name
  assert np.abs(np.asarray(p["lecun"]["kernel"])).max() <= 2.0 * np.sqrt(1.0 / 64) / _TRUNCATED_STD + 1e-6
  assert not np.allclose(p["b"]["kernel"], p["c"]["kernel"])  # same shape, different slices of the draw


def test_q_network_init_is_deterministic_and_differs_by_key():
  net = make_q_network(QNetConfig(arch="tiny", num_rotations=4), 32)
  init = jax.jit(net.init)
  first, again, other = init(jax.random.PRNGKey(7)), init(jax.random.PRNGKey(7)), init(jax.random.PRNGKey(8))
  leaves = list(zip(jax.tree.leaves(first), jax.tree.leaves(again), jax.tree.leaves(other)))
  assert all(np.array_equal(a, b) for a, b, _ in leaves)
  assert any(not np.array_equal(a, c) for a, _, c in leaves)
  assert all(np.isfinite(np.asarray(a)).all() for a, _, _ in leaves)


def test_an_init_that_changes_between_traces_is_refused_by_name():
  traces = []

  def init(key):  # asks for more samples on its second trace than it was counted for on the first
    traces.append(key)
    return {"w": VarianceScaling(1.0, "fan_in")(key, (4 * len(traces), 2))}

  with pytest.raises(RuntimeError, match="same shapes in the same order"):
    init_with_one_draw(init, jax.random.PRNGKey(0))
  assert initializers._active() == []  # nothing left behind for the next init
