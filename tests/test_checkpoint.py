"""orbax checkpoints: round trip, keep-k, atomic layout, clear errors, lazy import."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from mjx_grasp import checkpoint as ckpt

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@struct.dataclass
class _State:
  params: dict
  step: jax.Array
  rng: jax.Array


def _state(v):
  return _State(params={"w": jnp.full((3, 2), v, jnp.float32), "u8": jnp.arange(4, dtype=jnp.uint8),
                        "h": jnp.full((2,), v, jnp.float16)},
                step=jnp.int32(int(v)), rng=jax.random.PRNGKey(int(v)))


def test_round_trip_keeps_structure_dtypes_and_metadata(tmp_path):
  s = _state(3.0)
  ckpt.save_checkpoint(str(tmp_path), 7, s, {"config": "smoke"})
  restored, meta = ckpt.restore_checkpoint(str(tmp_path), target=_state(0.0))
  assert isinstance(restored, _State)
  for a, b in zip(jax.tree.leaves(s), jax.tree.leaves(restored)):
    assert a.dtype == b.dtype
    np.testing.assert_array_equal(a, b)
  assert meta == {"step": 7, "config": "smoke"}


def test_restored_leaves_keep_the_targets_shardings_zero_size_ones_too(tmp_path):
  """A sharding is part of a compiled program's cache key: a resumed run must hand its chunk the same ones."""
  mesh = jax.sharding.Mesh(np.array(jax.devices()), ("batch",))
  sharded = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))

  def placed(v):
    return jax.device_put({"x": jnp.full((len(jax.devices()), 3), v), "empty": jnp.zeros((len(jax.devices()), 0))},
                          sharded)

  ckpt.save_checkpoint(str(tmp_path), 1, placed(2.0))
  restored, _ = ckpt.restore_checkpoint(str(tmp_path), target=placed(0.0))
  np.testing.assert_array_equal(restored["x"], 2.0)
  assert restored["empty"].shape == (len(jax.devices()), 0)
  for name in ("x", "empty"):
    assert restored[name].sharding == sharded, name


def test_keep_last_k_and_latest_step(tmp_path):
  for step in (2, 4, 6, 8):
    ckpt.save_checkpoint(str(tmp_path), step, _state(float(step)), keep=2)
  assert ckpt.all_checkpoint_steps(str(tmp_path)) == [6, 8]
  assert ckpt.latest_checkpoint_step(str(tmp_path)) == 8
  restored, _ = ckpt.restore_checkpoint(str(tmp_path), target=_state(0.0), step=6)
  assert int(restored.step) == 6


def test_unfinished_save_is_invisible_and_cleaned(tmp_path):
  ckpt.save_checkpoint(str(tmp_path), 1, _state(1.0))
  # What a save killed mid-way leaves: a temporary folder, never a step_ folder.
  debris = tmp_path / ".tmp-step_00000002-999"
  (debris / "state").mkdir(parents=True)
  assert ckpt.latest_checkpoint_step(str(tmp_path)) == 1
  ckpt.save_checkpoint(str(tmp_path), 3, _state(3.0))
  assert not debris.exists()
  assert sorted(os.listdir(tmp_path)) == ["step_00000001", "step_00000003"]


def test_missing_checkpoints_raise_file_not_found(tmp_path):
  with pytest.raises(FileNotFoundError, match="no checkpoint directory"):
    ckpt.restore_checkpoint(str(tmp_path / "nope"))
  with pytest.raises(FileNotFoundError, match="no checkpoint"):
    ckpt.restore_checkpoint(str(tmp_path))
  ckpt.save_checkpoint(str(tmp_path), 1, _state(1.0))
  with pytest.raises(FileNotFoundError, match="step 5"):
    ckpt.restore_checkpoint(str(tmp_path), step=5)


def test_corrupt_checkpoints_raise_value_error(tmp_path):
  ckpt.save_checkpoint(str(tmp_path), 1, _state(1.0))
  path = tmp_path / "step_00000001"
  os.remove(path / "metadata.json")
  with pytest.raises(ValueError, match="corrupt"):
    ckpt.restore_checkpoint(str(tmp_path))
  ckpt.save_checkpoint(str(tmp_path), 2, _state(2.0))
  shutil.rmtree(tmp_path / "step_00000002" / "state")
  with pytest.raises(ValueError, match="corrupt"):
    ckpt.restore_checkpoint(str(tmp_path), step=2)
  ckpt.save_checkpoint(str(tmp_path), 3, _state(3.0))
  wrong = _State(params={"w": jnp.zeros((5, 5))}, step=jnp.int32(0), rng=jax.random.PRNGKey(0))
  with pytest.raises(ValueError, match="step_00000003"):
    ckpt.restore_checkpoint(str(tmp_path), target=wrong, step=3)


def test_trainer_and_benchmark_do_not_import_orbax():
  code = ("import sys; import mjx_grasp.checkpoint, mjx_grasp.agents.dqn, experiments.configs, "
          "experiments.benchmarks.train; assert 'orbax' not in sys.modules and "
          "'orbax.checkpoint' not in sys.modules, 'orbax imported eagerly'")
  subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, timeout=120)
