"""FLOPs of a JAX function, counted from its jaxpr: convolutions and matrix products, 2 per multiply-add.

Why not XLA's cost analysis: after GPU compilation the convolutions are cuDNN custom calls that it counts as zero
(an H100, 2026-12-15: 12 of the 542 GFLOP of a ResNet-50 Q-map inference), and on the GPU machine's jax 0.11.2 the
lowered program's analysis gave no count at all, so the network benchmark fell back to the compiled one and reported
11 GFLOP per inference (2026-12-22, `docs/results/h100_paper_2026-12-22/`). A jaxpr is the same on every backend and
jax version, so its count is too. Element-wise work (normalisation, activations) is left out: it is a few per cent
of a convolutional network's FLOPs and runs far from the matrix units' peak, which is what the figure is set against.
"""

from __future__ import annotations

import math
from typing import Any, Callable

# Primitives whose FLOPs are counted; every other equation counts only through the sub-jaxprs it holds.
COUNTED = ("conv_general_dilated", "dot_general")


def count_flops(fn: Callable[..., Any], *args: Any, **kwargs: Any) -> float:
  """FLOPs of one call ``fn(*args, **kwargs)`` (traced, not run): the convolutions and matrix products of its jaxpr,
  those inside ``scan`` bodies times the scan length and, of ``cond``, the dearest branch.

  Raises ValueError if the function holds a ``while`` loop (its trip count is not known from the jaxpr).
  """
  import jax

  return _jaxpr_flops(jax.make_jaxpr(fn)(*args, **kwargs).jaxpr)


def _jaxpr_flops(jaxpr: Any) -> float:
  total = 0.0
  for eqn in jaxpr.eqns:
    name = eqn.primitive.name
    if name == "conv_general_dilated":
      total += _conv_flops(eqn)
    elif name == "dot_general":
      total += _dot_flops(eqn)
    elif name == "scan":
      total += eqn.params["length"] * _jaxpr_flops(_inner(eqn.params["jaxpr"]))
    elif name == "cond":
      total += max(_jaxpr_flops(_inner(branch)) for branch in eqn.params["branches"])
    elif name == "while":
      raise ValueError("count_flops: the function holds a while loop, whose trip count the jaxpr does not give; "
                       "count a function without it (e.g. one iteration of the loop's body)")
    else:  # pjit, remat, custom_jvp_call / custom_vjp_call, ...: whatever jaxprs they hold, once each
      total += sum(_jaxpr_flops(sub) for sub in _sub_jaxprs(eqn.params))
  return total


def _inner(jaxpr: Any) -> Any:
  """The open jaxpr of a ``ClosedJaxpr`` (or the jaxpr itself)."""
  return jaxpr.jaxpr if hasattr(jaxpr, "consts") else jaxpr


def _is_jaxpr(value: Any) -> bool:
  return hasattr(value, "eqns") or (hasattr(value, "jaxpr") and hasattr(value.jaxpr, "eqns"))


def _sub_jaxprs(params: dict) -> list:
  found = []
  for value in params.values():
    for item in value if isinstance(value, (tuple, list)) else (value,):
      if _is_jaxpr(item):
        found.append(_inner(item))
  return found


def _conv_flops(eqn: Any) -> float:
  """2 x output elements x (input features per group x kernel window): the same for the forward convolution and
  the two that its gradient is (the weight gradient's "kernel" is the output gradient, its window the image)."""
  rhs_shape = eqn.invars[1].aval.shape
  rhs_spec = eqn.params["dimension_numbers"].rhs_spec  # (out feature dim, in feature dim, spatial dims ...)
  window = math.prod(rhs_shape[d] for d in rhs_spec[2:])
  return 2.0 * math.prod(eqn.outvars[0].aval.shape) * rhs_shape[rhs_spec[1]] * window


def _dot_flops(eqn: Any) -> float:
  (lhs_contracting, _), _ = eqn.params["dimension_numbers"]
  lhs_shape = eqn.invars[0].aval.shape
  return 2.0 * math.prod(eqn.outvars[0].aval.shape) * math.prod(lhs_shape[d] for d in lhs_contracting)
