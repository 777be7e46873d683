"""Parameter initialisation that compiles fast: every random tensor of a network drawn from one flat draw.

Flax draws each parameter tensor with its own key, so a jitted ``init`` holds one random-number kernel (and its
transform to a normal) per tensor. That is what makes the init slow to compile, not the draws' cost: on the 2-core
CPU, 1,460 per-tensor normal draws of the shapes of the ``vpg_target`` network (four DenseNet-121) compiled in 128 s,
the same numbers drawn as one flat vector and sliced into the tensors in 29 s. On the H100 the paper network's
parameter init (458 tensors) was half of the trainer init's 96 s compile.

`VarianceScaling` is a flax initializer (``init(key, shape, dtype)``), the same distribution as
``flax.linen.initializers.variance_scaling`` for the "normal" and "truncated_normal" distributions. Called plainly it
draws from its key, as flax's. Under `init_with_one_draw` it takes its standard samples from a vector drawn once for
the whole network instead (one flat draw per distribution), in the order flax calls the initializers (module call
order, deterministic). Parameters made by other initializers (constants such as GroupNorm's scale and bias, or
another library's random ones) come out exactly as they would without it.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import threading
from typing import Any, Callable, Iterator

import jax
import jax.numpy as jnp

# The standard deviation of a standard normal truncated to (-2, 2), as flax / jax use for "truncated_normal".
_TRUNCATED_STD = 0.87962566103423978
_DISTRIBUTIONS = ("normal", "truncated_normal")


def _fans(shape: tuple[int, ...]) -> tuple[int, int]:
  """(fan_in, fan_out) of a kernel whose last two axes are (in, out), as flax's default axes."""
  if len(shape) < 2:
    raise ValueError(f"a variance-scaling initializer needs a kernel of rank >= 2 (..., in, out); got shape {shape}")
  receptive = math.prod(shape[:-2])
  return shape[-2] * receptive, shape[-1] * receptive


def _standard(distribution: str, key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
  if distribution == "normal":
    return jax.random.normal(key, shape, jnp.float32)
  return jax.random.truncated_normal(key, -2.0, 2.0, shape, jnp.float32)


_ORDER_MESSAGE = ("the init asked for other samples than when counted: its initializers must be called with the "
                  "same shapes in the same order on every trace (pass the plain Module.init, not a jitted one)")


class _FlatDraws:
  """Hands out consecutive slices of one pre-drawn standard vector per distribution (or counts what is asked for)."""

  def __init__(self, vectors: dict[str, jax.Array] | None):
    self.vectors = vectors  # None: only count
    self.used = dict.fromkeys(_DISTRIBUTIONS, 0)

  def take(self, distribution: str, shape: tuple[int, ...]) -> jax.Array:
    start, size = self.used[distribution], math.prod(shape)
    self.used[distribution] = start + size
    if self.vectors is None:  # the counting pass, whose values are discarded: no random op to trace
      return jnp.zeros(shape, jnp.float32)
    if start + size > self.vectors[distribution].shape[0]:
      raise RuntimeError(_ORDER_MESSAGE)
    return self.vectors[distribution][start:start + size].reshape(shape)


class _Stack(threading.local):
  """Per thread, the `init_with_one_draw` calls being traced (innermost last)."""

  def __init__(self):
    self.draws: list[_FlatDraws] = []


_STACK = _Stack()


def _active() -> list[_FlatDraws]:
  return _STACK.draws


@contextlib.contextmanager
def _drawing(draws: _FlatDraws) -> Iterator[_FlatDraws]:
  _active().append(draws)
  try:
    yield draws
  finally:
    _active().pop()


@dataclasses.dataclass(frozen=True)
class VarianceScaling:
  """A flax initializer: samples of variance ``scale / fan`` (fan = fan_in or fan_out of a (..., in, out) kernel)."""

  scale: float
  mode: str  # "fan_in" | "fan_out"
  distribution: str = "normal"  # "normal" | "truncated_normal"

  def __post_init__(self):
    if self.mode not in ("fan_in", "fan_out"):
      raise ValueError(f"mode={self.mode!r}: use 'fan_in' or 'fan_out'")
    if self.distribution not in _DISTRIBUTIONS:
      raise ValueError(f"distribution={self.distribution!r}: use one of {_DISTRIBUTIONS}")

  def stddev(self, shape: tuple[int, ...]) -> float:
    fan_in, fan_out = _fans(shape)
    std = math.sqrt(self.scale / (fan_in if self.mode == "fan_in" else fan_out))
    return std / _TRUNCATED_STD if self.distribution == "truncated_normal" else std

  def __call__(self, key: jax.Array, shape: Any, dtype: Any = jnp.float32) -> jax.Array:
    shape = tuple(int(d) for d in shape)
    active = _active()
    standard = active[-1].take(self.distribution, shape) if active else _standard(self.distribution, key, shape)
    return (standard * self.stddev(shape)).astype(dtype)


def init_with_one_draw(init: Callable[..., Any], key: jax.Array, *args: Any, **kwargs: Any) -> Any:
  """``init(key, *args, **kwargs)`` (a flax ``Module.init``) with every `VarianceScaling` parameter drawn from one
  flat vector per distribution, itself drawn from ``key``. Jit it as the plain init; the same key gives the same
  parameters.

  Pass the plain ``Module.init``, not a jitted one: a jitted function traced before would replay its cached trace
  and never call the initializers. The vectors are a temporary as large as the random parameters (210 MB for the
  paper network). Not for flax's lifted transforms that create parameters per step or copy (``nn.scan``,
  ``nn.vmap`` with ``variable_axes={"params": 0}``): the initializer is traced once there, so every copy would get
  the same slice."""
  with _drawing(_FlatDraws(None)) as counting:
    jax.eval_shape(lambda k: init(k, *args, **kwargs), key)  # traces only: how many samples of each kind
  keys = jax.random.split(jax.random.fold_in(key, 0x5eed), len(_DISTRIBUTIONS))
  vectors = {dist: _standard(dist, k, (n,)) for dist, k, n in zip(_DISTRIBUTIONS, keys, counting.used.values())}
  with _drawing(_FlatDraws(vectors)) as drawing:
    variables = init(key, *args, **kwargs)
  if drawing.used != counting.used:
    raise RuntimeError(f"{_ORDER_MESSAGE}; asked for {drawing.used} samples, counted {counting.used}")
  return variables
