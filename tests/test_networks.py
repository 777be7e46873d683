"""Tests of networks/: ResNet + CAM trunks, rotation geometry, and the fully convolutional Q maps."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from networks import chunks, rotation
from networks.attention import ChannelAttention, cam_param_count
from networks.q_maps import QNetConfig, make_q_network
from networks.densenet import ARCHS as DENSE_ARCHS
from networks.densenet import DenseNetTrunk
from networks.resnet import ARCHS, count_params

SIZE = 32  # heightmap side for the tiny networks
TINY = QNetConfig(arch="tiny")


def _obs(rng: np.random.Generator, batch: int, size: int = SIZE):
  colour = jnp.asarray(rng.uniform(0, 1, (batch, size, size, 3)), jnp.float32)
  depth = jnp.asarray(rng.uniform(0, 0.08, (batch, size, size)), jnp.float32)
  mask = jnp.asarray(rng.uniform(0, 1, (batch, size, size)) > 0.8, jnp.float32)
  return colour, depth, mask


def _paths(tree) -> dict[tuple, tuple]:
  flat = jax.tree_util.tree_flatten_with_path(tree)[0]
  return {tuple(k.key for k in path): leaf.shape for path, leaf in flat}


@pytest.fixture(scope="module")
def tiny():
  """The default tiny network, its variables and jitted functions, shared by several tests."""
  net = make_q_network(TINY, SIZE)
  variables = net.init(jax.random.PRNGKey(0))
  return net, variables, jax.jit(net.apply), jax.jit(net.apply_rotations, static_argnames="train")


# ----------------------------------------------------------------------------------------------------- config


@pytest.mark.parametrize("kwargs, field", [
    (dict(arch="resnet5"), "arch"),
    (dict(head="dense"), "head"),
    (dict(norm="layer"), "norm"),
    (dict(compute_dtype="float16"), "compute_dtype"),
    (dict(num_rotations=15), "num_rotations"),
    (dict(cam_reduction=0), "cam_reduction"),
    (dict(arch="tiny", output_stride=32), "output_stride"),
    (dict(rotation_padding="reflect"), "rotation_padding"),
    (dict(base_width=0), "base_width"),
    (dict(scenes_per_call=-1), "scenes_per_call"),
    (dict(streams="rgbd"), "streams"),
    (dict(arch="densenet121"), "cam=True needs a ResNet arch"),
    (dict(arch="densenet121", cam=False, output_stride=16), "output_stride"),
])
def test_config_rejects_bad_fields(kwargs, field):
  with pytest.raises(ValueError, match=field):
    QNetConfig(**kwargs)


def test_bad_heightmap_and_inputs_raise(tiny):
  with pytest.raises(ValueError, match="heightmap_size"):
    make_q_network(QNetConfig(arch="resnet50"), 16)  # stride 32 > 16 pixels
  with pytest.raises(ValueError, match="heightmap_size"):
    make_q_network(TINY, 32.0)
  net, variables, _, _ = tiny
  colour, depth, mask = _obs(np.random.default_rng(0), 1)
  with pytest.raises(ValueError, match="colour"):
    net.apply(variables, colour[:, :16], depth, mask)
  with pytest.raises(ValueError, match="depth"):
    net.apply(variables, colour, depth[..., None], mask)
  with pytest.raises(ValueError, match="rotations"):
    net.apply_rotations(variables, colour, depth, mask, jnp.array([1, 2]), False)
  with pytest.raises(ValueError, match="train"):
    net.apply_rotations(variables, colour, depth, mask, jnp.array([[1]]), jnp.array(True))


# -------------------------------------------------------------------------------------------------------- CAM


def test_cam_matches_hand_computation():
  # F: one 2 x 2 image with 4 channels; reduction 2 -> hidden width 2.
  f = np.array([[[1.0, -2.0, 0.5, 3.0], [0.0, 1.0, -1.0, 2.0]],
                [[2.0, 0.0, 1.5, -1.0], [-1.0, 3.0, 0.0, 0.0]]], np.float32)[None]
  w1 = np.array([[0.5, -1.0], [1.0, 0.5], [-0.5, 0.25], [0.2, 0.1]], np.float32)
  b1 = np.array([0.1, -0.2], np.float32)
  w2 = np.array([[1.0, -0.5, 0.3, 0.0], [-1.0, 0.2, 0.5, 1.5]], np.float32)
  b2 = np.array([0.0, 0.1, -0.1, 0.2], np.float32)
  params = {"params": {"fc1": {"kernel": w1, "bias": b1}, "fc2": {"kernel": w2, "bias": b2}}}
  out = ChannelAttention(reduction=2).apply(params, jnp.asarray(f))

  # By hand: per-channel mean and max over the 4 pixels, one shared MLP on each, sigmoid of the sum.
  avg = np.array([(1 + 0 + 2 - 1) / 4, (-2 + 1 + 0 + 3) / 4, (0.5 - 1 + 1.5 + 0) / 4, (3 + 2 - 1 + 0) / 4])
  mx = np.array([2.0, 3.0, 1.5, 3.0])

  def mlp(v):
    hidden = np.maximum(v @ w1 + b1, 0.0)
    return hidden @ w2 + b2

  gate = 1.0 / (1.0 + np.exp(-(mlp(avg) + mlp(mx))))
  np.testing.assert_allclose(np.asarray(out), f * gate[None, None, None, :], rtol=1e-5, atol=1e-6)
  # Exactly one MLP (two Dense layers) is shared by both descriptors.
  assert set(params["params"]) == {"fc1", "fc2"}
  variables = ChannelAttention(reduction=2).init(jax.random.PRNGKey(0), jnp.asarray(f))
  assert count_params(variables["params"]) == cam_param_count(4, 2) == 4 * 2 + 2 + 2 * 4 + 4


# -------------------------------------------------------------------------------------------------- rotation


def test_rotation_moves_action_direction_to_plus_col():
  n, p = 33, 48
  for k in (0, 1, 3, 4, 6, 10, 13):
    theta = k * 2 * math.pi / 16
    img = np.zeros((1, n, n, 1), np.float32)
    # A bright pixel 10 px from the centre in the action direction (d_col, d_row) = (cos, sin).
    img[0, round(16 + 10 * math.sin(theta)), round(16 + 10 * math.cos(theta)), 0] = 1.0
    out = rotation.rotate_and_pad(jnp.asarray(img), jnp.full((1, 1), theta), p)[0, 0, ..., 0]
    r, c = np.unravel_index(int(jnp.argmax(out)), out.shape)
    centre = (p - 1) / 2
    assert abs(r - centre) <= 1.0 and abs(c - (centre + 10)) <= 1.0, (k, r, c)


def test_half_turn_is_the_opposite_action_direction():
  for r in (2, 8, 16):
    k = jnp.arange(r)
    twin = rotation.half_turn(k, r)
    angle = rotation.rotation_angles(twin, r) - rotation.rotation_angles(k, r)
    np.testing.assert_allclose(np.cos(angle), -1.0, atol=1e-6)  # exactly opposite
    np.testing.assert_array_equal(rotation.half_turn(twin, r), k)  # an involution
  assert int(rotation.half_turn(jnp.int32(6), 7)) == 2  # odd R: (R - 1) / 2 steps on, the documented fallback


def test_rotate_then_unrotate_is_identity_on_central_region():
  n = 40
  p = rotation.padded_size(n, 1)
  assert p >= n * math.sqrt(2)
  yy, xx = np.mgrid[0:n, 0:n].astype(np.float32)
  # Smooth content (bilinear resampling is exact for linear functions, close for smooth ones) plus noise for the
  # multiples of 90 degrees, which must come back exactly.
  smooth = np.sin(xx / 5.0) * np.cos(yy / 7.0) + 0.02 * xx
  noisy = np.random.default_rng(0).normal(size=(n, n)).astype(np.float32)
  imgs = jnp.asarray(np.stack([smooth, noisy])[..., None])
  angles = jnp.broadcast_to(rotation.rotation_angles(jnp.arange(16), 16), (2, 16))
  canvas = rotation.rotate_and_pad(imgs, angles, p)[..., 0]  # (2, 16, P, P)
  back = rotation.unrotate_crop_upsample(canvas, angles, (n, n), p, 1)  # (2, 16, n, n)
  central = (xx - (n - 1) / 2) ** 2 + (yy - (n - 1) / 2) ** 2 <= (0.4 * n) ** 2
  for k in range(16):
    err_smooth = np.abs(np.asarray(back[0, k]) - smooth)[central].max()
    assert err_smooth < 0.05, (k, err_smooth)
    if k % 4 == 0:
      np.testing.assert_allclose(np.asarray(back[1, k]), noisy, atol=1e-4)
  # Not vacuous: the intermediate canvases really are rotated.
  assert float(jnp.abs(canvas[0, 1] - canvas[0, 0]).max()) > 0.5


def test_q_maps_of_symmetric_input_are_rotated_copies(tiny):
  # Finer Q maps (stride 4) so the comparison is dominated by the rotation, not by the 8-pixel cells.
  cfg = QNetConfig(arch="tiny", output_stride=4)
  net = make_q_network(cfg, SIZE)
  variables = net.init(jax.random.PRNGKey(1))
  yy, xx = np.mgrid[0:SIZE, 0:SIZE].astype(np.float32)
  r2 = (xx - (SIZE - 1) / 2) ** 2 + (yy - (SIZE - 1) / 2) ** 2
  bump = np.exp(-r2 / (2 * 5.0 ** 2)).astype(np.float32)
  ring = np.exp(-(np.sqrt(r2) - 9.0) ** 2 / (2 * 2.0 ** 2)).astype(np.float32)
  # Radially symmetric raw channels on a raw-zero background, so the zero padding is symmetric too.
  colour = jnp.asarray(np.stack([bump, ring, 0.5 * bump], -1)[None])
  depth = jnp.asarray(0.05 * ring[None])
  # A smooth "mask": a binary disc is not rotation-symmetric on a pixel grid, its staircase edge would dominate.
  mask = jnp.asarray(bump[None])
  q_push, q_grasp = jax.jit(net.apply)(variables, colour, depth, mask)
  central = r2 <= (0.35 * SIZE) ** 2
  for q in (q_push[0], q_grasp[0]):
    span = float(q[0].max() - q[0].min())
    assert span > 0
    angles = rotation.rotation_angles(jnp.arange(16), 16)[None]
    # Q_0 rotated by +theta_k (an exact bilinear rotation of the full-resolution map).
    rotated = rotation.unrotate_crop_upsample(jnp.broadcast_to(q[0], (1, 16) + q[0].shape), angles,
                                              (SIZE, SIZE), SIZE, 1)[0]
    for k in range(1, 16):
      err = float(np.abs(np.asarray(q[k] - rotated[k]))[central].max()) / span
      naive = float(np.abs(np.asarray(q[k] - q[0]))[central].max()) / span
      assert err < 0.05, (k, err)  # measured <= 0.02: bilinear interpolation error only
      if k % 4:  # off-axis rotations: un-rotated maps would be clearly wrong, so the check is not vacuous
        assert naive > 4 * err, (k, err, naive)


# ------------------------------------------------------------------------------------------ shapes / configs


@pytest.mark.parametrize("cfg", [
    QNetConfig(arch="tiny", norm="batch"),
    QNetConfig(arch="tiny", head="git", shared_trunk=True),
    QNetConfig(arch="tiny", cam=False, rotation_padding="edge", output_stride=4),
    QNetConfig(arch="tiny", compute_dtype="bfloat16", num_rotations=8),
    QNetConfig(arch="tiny", cam=False, streams="colour_depth"),
], ids=["batchnorm", "git-shared", "nocam-edge-os4", "bf16-R8", "vpg-streams"])
def test_output_shapes_for_configs(cfg):
  net = make_q_network(cfg, SIZE)
  variables = net.init(jax.random.PRNGKey(0))
  assert ("batch_stats" in variables) == (cfg.norm == "batch")
  assert all(x.dtype == jnp.float32 for x in jax.tree_util.tree_leaves(variables["params"]))
  assert net.padded_size % cfg.stride == 0 and net.padded_size >= SIZE * math.sqrt(2)
  assert net.feature_size == net.padded_size // cfg.stride
  colour, depth, mask = _obs(np.random.default_rng(0), 2)
  q_push, q_grasp = jax.jit(net.apply)(variables, colour, depth, mask)
  r = cfg.num_rotations
  for q in (q_push, q_grasp):
    assert q.shape == (2, r, SIZE, SIZE) and q.dtype == jnp.float32
    assert bool(jnp.all(jnp.isfinite(q)))
  params = variables["params"]
  trunks = ("trunk",) if cfg.streams == "joint" else ("colour_trunk", "depth_trunk")
  if cfg.shared_trunk:
    assert set(params) == {*trunks, "push_head", "grasp_head"}
  else:
    assert set(params) == {f"{net}_{t}" for net in ("push", "grasp") for t in trunks} | {"push_head", "grasp_head"}
    assert not np.allclose(q_push, q_grasp)  # two separately initialised networks
  (qp, qg), new_vars = net.apply_rotations(variables, colour, depth, mask, jnp.array([[0, r // 2], [1, 3]]), True)
  assert qp.shape == qg.shape == (2, 2, SIZE, SIZE)
  if cfg.norm == "batch":
    old = jax.tree_util.tree_leaves(variables["batch_stats"])
    new = jax.tree_util.tree_leaves(new_vars["batch_stats"])
    assert any(not np.allclose(a, b) for a, b in zip(old, new))  # train mode updated the running averages
  if cfg.compute_dtype == "bfloat16":
    f32 = make_q_network(QNetConfig(arch="tiny", num_rotations=8), SIZE)
    ref, _ = f32.apply(variables, colour, depth, mask)
    corr = np.corrcoef(np.asarray(ref).ravel(), np.asarray(q_push).ravel())[0, 1]
    assert corr > 0.99 and not np.array_equal(np.asarray(ref), np.asarray(q_push))


def test_output_stride_dilation_keeps_params_and_refines_map():
  a = make_q_network(QNetConfig(arch="resnet18"), 64)
  b = make_q_network(QNetConfig(arch="resnet18", output_stride=8), 64)
  pa = jax.eval_shape(a.init, jax.random.PRNGKey(0))["params"]
  pb = jax.eval_shape(b.init, jax.random.PRNGKey(0))["params"]
  assert _paths(pa) == _paths(pb)
  assert (a.padded_size, a.feature_size) == (96, 3) and (b.padded_size, b.feature_size) == (96, 12)


# ------------------------------------------------------------------------------------------ ResNet-50 / CAM off


def test_resnet50_trunk_param_count():
  net = make_q_network(QNetConfig(arch="resnet50", cam=True), 224)
  params = jax.eval_shape(net.init, jax.random.PRNGKey(0))["params"]
  trunk = params["push_trunk"]
  without_cam = count_params(trunk, exclude=("cam",))
  # torchvision's resnet50 has 25,557,032 params; minus the 2048 x 1000 fc (2,049,000) and plus 2 more stem input
  # channels (2 x 7 x 7 x 64 = 6,272) gives 23,514,304.
  assert abs(without_cam - 23.5e6) / 23.5e6 < 0.01
  assert without_cam == 23_514_304
  spec = ARCHS["resnet50"]
  expected_cam = sum(n * cam_param_count(64 * 2 ** i * 4, 16) for i, n in enumerate(spec.stage_sizes))
  assert count_params(trunk) - without_cam == expected_cam == 2_530_992
  assert net.padded_size == 320 and net.feature_size == 10  # 224 * sqrt(2) = 316.8 -> 320
  assert count_params(params["grasp_trunk"]) == count_params(trunk)


def test_densenet121_trunk_is_torchvisions():
  trunk = DenseNetTrunk(norm="batch")
  variables = jax.eval_shape(lambda: trunk.init(jax.random.PRNGKey(0), jnp.zeros((1, 64, 64, 3)), False))
  # torchvision's densenet121 has 7,978,856 params; minus the 1024 x 1000 classifier (1,025,000).
  assert count_params(variables["params"]) == 6_953_856
  out = jax.eval_shape(lambda v: trunk.apply(v, jnp.zeros((1, 320, 320, 3)), False), variables)
  assert out.shape == (1, 10, 10, 1024) and DENSE_ARCHS["densenet121"].native_stride == 32
  # In the Q-network: VPG's colour + mask and depth trunks, per primitive.
  net = make_q_network(QNetConfig(arch="densenet121", cam=False, streams="colour_depth"), 224)
  params = jax.eval_shape(net.init, jax.random.PRNGKey(0))["params"]
  assert count_params(params["push_colour_trunk"]) == 6_953_856 + 7 * 7 * 64  # a 4th (mask) stem channel
  assert count_params(params["push_depth_trunk"]) == 6_953_856 - 2 * 7 * 7 * 64  # one stem channel
  assert (net.padded_size, net.feature_size) == (320, 10)


def test_densenet_cells_stay_centred():
  """Output cell (i, j) of a stride-s trunk must be centred on input pixel (s i, s j), as `rotation` assumes (the
  ResNets' symmetric padding). With every kernel an average and the norms identities the trunk is a positive map
  that commutes with flips about a centred cell: a bump on pixel (64, 64) of a 129 x 129 input must give a 5 x 5
  output symmetric about cell (2, 2). torchvision's 2 x 2 transition pools would put the cells 14 pixels off."""
  trunk = DenseNetTrunk(norm="batch")
  rows, cols = np.indices((129, 129))
  bump = np.exp(-((rows - 64) ** 2 + (cols - 64) ** 2) / (2 * 20.0 ** 2))
  x = jnp.asarray(np.broadcast_to(bump[None, :, :, None], (1, 129, 129, 3)), jnp.float32)
  variables = trunk.init(jax.random.PRNGKey(0), x, False)

  def averaging(path, leaf):
    return jnp.full_like(leaf, 1.0 / math.prod(leaf.shape[:-1])) if path[-1].key == "kernel" else leaf

  variables = {**variables, "params": jax.tree_util.tree_map_with_path(averaging, variables["params"])}
  out = np.asarray(trunk.apply(variables, x, False)[0].sum(-1))
  assert out.shape == (5, 5) and out.min() > 0
  np.testing.assert_allclose(out, out[::-1, ::-1], rtol=1e-5)
  np.testing.assert_allclose(out, out.T, rtol=1e-5)
  assert out.argmax() == 12  # the centre cell


def test_colour_depth_streams_see_their_own_channels():
  """VPG's layout: the colour trunk reads r, g, b and the mask, the depth trunk only the depth."""
  net = make_q_network(QNetConfig(arch="tiny", cam=False, streams="colour_depth"), SIZE)
  variables = net.init(jax.random.PRNGKey(0))
  colour, depth, mask = _obs(np.random.default_rng(1), 1)
  params = variables["params"]
  assert params["push_colour_trunk"]["stem_conv"]["kernel"].shape[2] == 4
  assert params["push_depth_trunk"]["stem_conv"]["kernel"].shape[2] == 1
  base = net.apply(variables, colour, depth, mask)
  for changed in ((1 - colour, depth, mask), (colour, depth + 0.02, mask), (colour, depth, 1 - mask)):
    assert not np.allclose(net.apply(variables, *changed)[0], base[0])  # every input reaches the Q maps


def test_cam_off_changes_only_cam(tiny):
  net_on, variables_on, apply_on, _ = tiny
  net_off = make_q_network(QNetConfig(arch="tiny", cam=False), SIZE)
  variables_off = net_off.init(jax.random.PRNGKey(0))
  paths_on, paths_off = _paths(variables_on), _paths(variables_off)
  assert paths_off == {p: s for p, s in paths_on.items() if "cam" not in p}
  assert len(paths_on) > len(paths_off)

  # Saturate every gate (fc2 bias +40 -> sigmoid = 1): the CAM network must then equal the CAM-free network with
  # the same remaining weights, i.e. CAM is the only difference.
  def saturate(path, leaf):
    keys = [k.key for k in path]
    if "cam" in keys and keys[-2:] == ["fc2", "bias"]:
      return jnp.full_like(leaf, 40.0)
    return leaf

  gated = jax.tree_util.tree_map_with_path(saturate, variables_on)

  def strip(tree):
    return {k: strip(v) for k, v in tree.items() if k != "cam"} if isinstance(tree, dict) else tree

  stripped = strip(dict(variables_on))
  colour, depth, mask = _obs(np.random.default_rng(3), 1)
  on = apply_on(gated, colour, depth, mask)
  off = jax.jit(net_off.apply)(stripped, colour, depth, mask)
  np.testing.assert_allclose(np.asarray(on[0]), np.asarray(off[0]), rtol=1e-5, atol=1e-5)
  np.testing.assert_allclose(np.asarray(on[1]), np.asarray(off[1]), rtol=1e-5, atol=1e-5)
  # With the initial (unsaturated) gates CAM does change the Q maps.
  ungated = np.asarray(apply_on(variables_on, colour, depth, mask)[0])
  gated_q = np.asarray(on[0])
  assert np.abs(ungated - gated_q).max() > 0.05 * np.abs(gated_q).max()


def test_norm_none_drops_exactly_the_normalisation_layers(tiny):
  """norm="none" (what the networks benchmark's --breakdown times) keeps every conv and CAM weight and removes the
  GroupNorm scales and biases, nothing else."""
  _, variables_group, apply_group, _ = tiny
  net_none = make_q_network(QNetConfig(arch="tiny", norm="none"), SIZE)
  variables_none = net_none.init(jax.random.PRNGKey(0))
  paths_group, paths_none = _paths(variables_group), _paths(variables_none)
  assert paths_none == {p: s for p, s in paths_group.items() if not any("norm" in k for k in p)}
  assert len(paths_group) > len(paths_none)
  colour, depth, mask = _obs(np.random.default_rng(4), 1)
  q_push, q_grasp = jax.jit(net_none.apply)(variables_none, colour, depth, mask)
  assert q_push.shape == apply_group(variables_group, colour, depth, mask)[0].shape
  assert np.isfinite(np.asarray(q_push)).all() and np.isfinite(np.asarray(q_grasp)).all()


# ------------------------------------------------------------------------------------ apply_rotations / vmap


def test_apply_rotations_matches_apply_slices_and_has_gradients(tiny):
  net, variables, apply, apply_rot = tiny
  colour, depth, mask = _obs(np.random.default_rng(1), 2)
  full_push, full_grasp = apply(variables, colour, depth, mask)
  rots = jnp.array([[3, 11], [0, 7]])
  for train in (False, True):  # GroupNorm: train and acting modes are the same network
    (qp, qg), _ = apply_rot(variables, colour, depth, mask, rots, train=train)
    idx = np.asarray(rots)
    for b in range(2):
      np.testing.assert_allclose(np.asarray(qp[b]), np.asarray(full_push[b, idx[b]]), rtol=1e-4, atol=1e-5)
      np.testing.assert_allclose(np.asarray(qg[b]), np.asarray(full_grasp[b, idx[b]]), rtol=1e-4, atol=1e-5)

  def loss(params):
    (qp, qg), _ = net.apply_rotations({"params": params}, colour, depth, mask, rots[:, :1], True)
    return jnp.sum(qp[:, 0, 5, 7] ** 2) + jnp.sum(qg[:, 0, 20, 9])

  grads = jax.jit(jax.grad(loss))(variables["params"])
  norms = {k: float(global_norm(v)) for k, v in grads.items()}
  assert all(np.isfinite(n) and n > 0 for n in norms.values()), norms


def test_chunks_deal_rows_round_robin_and_invert():
  x = jnp.arange(7 * 2).reshape(7, 2)
  tree, valid = chunks.split_rows({"x": x, "y": -jnp.arange(7)}, 3)  # 3 chunks of 3 rows, 2 of them padding
  assert tree["x"].shape == (3, 3, 2) and valid.shape == (3, 3)
  # Row i lands in chunk i % 3; padding repeats the last row and is marked invalid.
  np.testing.assert_array_equal(tree["y"][:, 0], [0, -1, -2])
  np.testing.assert_array_equal(tree["y"][1], [-1, -4, -6])
  assert int(valid.sum()) == 7 and not bool(valid[1, 2]) and not bool(valid[2, 2])
  back = chunks.merge_rows(tree, 7)
  np.testing.assert_array_equal(back["x"], x)
  np.testing.assert_array_equal(back["y"], -jnp.arange(7))
  doubled, seen = chunks.map_rows(lambda a, b: (a + b, jnp.full(a.shape[0], a.shape[0])), (x, x), 3)
  np.testing.assert_array_equal(doubled, 2 * x)
  np.testing.assert_array_equal(seen, 3)  # fn saw chunks of 3 rows


def test_scenes_per_call_gives_the_same_q_maps(tiny):
  net, variables, apply, _ = tiny
  chunked = make_q_network(QNetConfig(arch="tiny", scenes_per_call=2), SIZE)
  colour, depth, mask = _obs(np.random.default_rng(5), 3)  # 3 scenes: two chunks, one padded
  for whole, parts in zip(apply(variables, colour, depth, mask),
                          jax.jit(chunked.apply)(variables, colour, depth, mask)):
    assert parts.shape == whole.shape
    np.testing.assert_allclose(np.asarray(parts), np.asarray(whole), rtol=1e-5, atol=1e-6)


def global_norm(tree) -> jax.Array:
  return jnp.sqrt(sum(jnp.sum(jnp.square(x)) for x in jax.tree_util.tree_leaves(tree)))


def test_batchnorm_acting_uses_running_averages():
  net = make_q_network(QNetConfig(arch="tiny", norm="batch"), SIZE)
  variables = net.init(jax.random.PRNGKey(0))
  colour, depth, mask = _obs(np.random.default_rng(2), 2)
  full_push, _ = jax.jit(net.apply)(variables, colour, depth, mask)
  (qp, _), same = net.apply_rotations(variables, colour, depth, mask, jnp.array([[5], [9]]), False)
  # A rotation's Q map does not depend on which other rotations share the batch.
  np.testing.assert_allclose(np.asarray(qp[:, 0]), np.asarray(full_push[[0, 1], [5, 9]]), rtol=1e-4, atol=1e-5)
  assert same is variables


def test_vmap_over_agents(tiny):
  net, _, apply, _ = tiny
  agents = 2
  variables = jax.vmap(net.init)(jax.random.split(jax.random.PRNGKey(7), agents))
  colour, depth, mask = _obs(np.random.default_rng(4), agents * 1)
  colour, depth, mask = (x.reshape((agents, 1) + x.shape[1:]) for x in (colour, depth, mask))
  q_push, q_grasp = jax.jit(jax.vmap(net.apply, in_axes=(0, 0, 0, 0)))(variables, colour, depth, mask)
  assert q_push.shape == q_grasp.shape == (agents, 1, 16, SIZE, SIZE)
  for a in range(agents):
    one = jax.tree_util.tree_map(lambda x: x[a], variables)
    ref_push, _ = apply(one, colour[a], depth[a], mask[a])
    np.testing.assert_allclose(np.asarray(q_push[a]), np.asarray(ref_push), rtol=1e-4, atol=1e-5)
  assert not np.allclose(np.asarray(q_push[0]), np.asarray(q_push[1]))  # different agents, different nets
