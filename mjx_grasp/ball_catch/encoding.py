"""Localised (population) coding of scalar sensor signals, as in the paper: 20 units per signal.

Each unit has a Gaussian receptive field; centres tile [low, high] evenly and the width is the centre spacing, so
neighbouring fields overlap (a value half-way between two centres drives both to exp(-1/8) ~ 0.88). Values
outside the range are clipped to it, so they drive the edge unit hardest instead of silencing the layer.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
from flax import linen as nn

# The paper's sensor ranges (m): ball x relative to the robot, ball height.
CATCH_SIGNAL_RANGES = ((-19.0, 14.0), (0.0, 46.0))


@dataclasses.dataclass(frozen=True)
class LocalisedCodeConfig:
  """Static settings of the code.

  Attributes:
    ranges: one (low, high) per input signal.
    units_per_signal: receptive fields per signal (the paper's 20).
    width_in_spacings: Gaussian standard deviation in units of the centre spacing.
  """

  ranges: tuple[tuple[float, float], ...] = CATCH_SIGNAL_RANGES
  units_per_signal: int = 20
  width_in_spacings: float = 1.0

  def __post_init__(self):
    if self.units_per_signal < 2:
      raise ValueError(f"units_per_signal={self.units_per_signal} must be >= 2 to tile a range.")
    for lo, hi in self.ranges:
      if not hi > lo:
        raise ValueError(f"range ({lo}, {hi}) must have high > low.")
    if self.width_in_spacings <= 0:
      raise ValueError("width_in_spacings must be positive.")

  @property
  def num_outputs(self) -> int:
    return len(self.ranges) * self.units_per_signal


def unit_centres(low: float, high: float, units: int):
  """Centres of the receptive fields tiling [low, high]."""
  return jnp.linspace(low, high, units)


def localise(values, cfg: LocalisedCodeConfig = LocalisedCodeConfig()):
  """Encodes signals (..., S) into (..., S * units) activities in (0, 1]."""
  values = jnp.asarray(values)
  if values.shape[-1] != len(cfg.ranges):
    raise ValueError(
        f"got {values.shape[-1]} signals, the code has {len(cfg.ranges)} ranges; pass one value per range.")
  codes = []
  for i, (lo, hi) in enumerate(cfg.ranges):
    centres = unit_centres(lo, hi, cfg.units_per_signal)
    width = cfg.width_in_spacings * (hi - lo) / (cfg.units_per_signal - 1)
    v = jnp.clip(values[..., i:i + 1], lo, hi)
    codes.append(jnp.exp(-0.5 * ((v - centres) / width) ** 2))
  return jnp.concatenate(codes, axis=-1)


class LocalisedCode(nn.Module):
  """The code as a parameter-free flax layer."""

  cfg: LocalisedCodeConfig = LocalisedCodeConfig()

  @nn.compact
  def __call__(self, values):
    return localise(values, self.cfg)
