"""The jaxpr FLOP counter of the network benchmark: hand-counted layers, loops, gradients, and XLA's own count of the
paper's ResNet-50 Q-networks on the CPU (where the lowered program's analysis works)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import pytest

from experiments.benchmarks.flops import count_flops


def _conv(x, w):
  return jax.lax.conv_general_dilated(x, w, (1, 1), "SAME", dimension_numbers=("NHWC", "HWIO", "NHWC"))


X = jnp.zeros((2, 8, 8, 4))
W = jnp.zeros((3, 3, 4, 8))
CONV_FLOPS = 2 * (2 * 8 * 8 * 8) * (4 * 3 * 3)  # 2 x output elements x (input features x window)


def test_matmul_and_convolution_are_counted_by_hand():
  assert count_flops(jnp.matmul, jnp.zeros((5, 3)), jnp.zeros((3, 7))) == 2 * 5 * 3 * 7
  assert count_flops(_conv, X, W) == CONV_FLOPS
  def grouped(x, w):
    return jax.lax.conv_general_dilated(x, w, (1, 1), "SAME", dimension_numbers=("NHWC", "HWIO", "NHWC"),
                                        feature_group_count=2)

  assert count_flops(grouped, X, jnp.zeros((3, 3, 2, 8))) == CONV_FLOPS / 2  # each output sees half the inputs
  assert count_flops(lambda x: jnp.tanh(x) * 2.0, X) == 0  # element-wise work is left out


def test_gradient_of_a_convolution_is_three_convolutions():
  # Forward, the input's gradient and the weight's gradient: each as many multiply-adds as the forward.
  grad = jax.value_and_grad(lambda w, x: jnp.sum(_conv(x, w)), argnums=(0, 1))
  assert count_flops(grad, W, X) == 3 * CONV_FLOPS


def test_scan_counts_its_body_length_times_cond_its_dearest_branch_and_while_is_refused():
  def scanned(x, w):
    return jax.lax.scan(lambda c, _: (_conv(c, w[..., :4]), None), x, None, length=5)[0]

  assert count_flops(scanned, X, W) == 5 * CONV_FLOPS / 2
  assert count_flops(lambda p, x, w: jax.lax.cond(p, lambda: _conv(x, w), lambda: jnp.zeros((2, 8, 8, 8))),
                     True, X, W) == CONV_FLOPS
  assert count_flops(jax.jit(_conv), X, W) == CONV_FLOPS  # through a nested jit
  with pytest.raises(ValueError, match="while loop"):
    count_flops(lambda x: jax.lax.while_loop(lambda c: c[0, 0, 0, 0] < 1, lambda c: c + 1, x), X)


def test_resnet50_q_networks_match_xla_count_on_cpu():
  from networks.q_maps import QNetConfig, make_q_network

  net = make_q_network(QNetConfig(arch="resnet50", compute_dtype="bfloat16"), 224)
  variables = jax.eval_shape(net.init, jax.random.PRNGKey(0))
  args = (variables, jnp.zeros((1, 224, 224, 3)), jnp.zeros((1, 224, 224)), jnp.zeros((1, 224, 224)))
  ours = count_flops(net.apply, *args)
  xla = jax.jit(net.apply).lower(*args).cost_analysis()
  xla = (xla[0] if isinstance(xla, (list, tuple)) else xla)["flops"]
  # XLA skips the padded window positions (and adds element-wise work): 542 against our 545 GFLOP per scene.
  assert ours == pytest.approx(xla, rel=0.02)
  assert 500e9 < ours < 600e9
