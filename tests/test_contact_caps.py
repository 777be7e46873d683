"""MJX's contact caps (`scene.SceneConfig.max_contacts`, ``max_geom_pairs``) and the saturation check."""

import json

import jax
import numpy as np
import pytest
from mujoco import mjx

from experiments import bench
from mjx_grasp.push_grasp import scene

# The pool of conftest.sliding_pair, whose settled, sliding state each capped and uncapped model here starts from.
# That state was settled with elliptic cones and these models have the default pyramidal ones: the cone changes
# no array's layout, and every comparison is between models of the same cone, so only the start is not quite rest.
POOL = ("cube", "plank")
STEPS = 20


def test_caps_are_validated():
  for name in ("max_contacts", "max_geom_pairs"):
    for bad in (0, -3, 2.5, True, "8"):
      with pytest.raises(ValueError, match=f"SceneConfig.{name} must be an integer >= 1 or None"):
        scene.SceneConfig(**{name: bad})


def _contact_slots(cfg: scene.SceneConfig) -> int:
  model, layout = scene.build_model(cfg)
  return int(scene.initial_data(model, layout)._impl.contact.dist.shape[-1])


def test_max_contacts_sizes_mjx_contact_arrays():
  full = _contact_slots(scene.SceneConfig(object_pool=POOL))
  assert full > 12  # 4 per candidate pair: table, pads and the other object for each of the two
  assert _contact_slots(scene.SceneConfig(object_pool=POOL, max_contacts=12)) == 12
  assert _contact_slots(scene.SceneConfig(object_pool=POOL, max_contacts=10 * full)) == full


def test_max_geom_pairs_reaches_the_model():
  model, _ = scene.build_model(scene.SceneConfig(object_pool=POOL, max_geom_pairs=2, max_contacts=9))
  assert model.numeric("max_geom_pairs").data[0] == 2
  assert model.numeric("max_contact_points").data[0] == 9
  assert model.nnumeric == 2
  assert scene.build_model(scene.SceneConfig(object_pool=POOL))[0].nnumeric == 0  # no cap: MJX's own layout


@pytest.fixture(scope="module")
def sliding(sliding_pair):
  """The two objects settled (without a cap), one sliding: (qpos, qvel, ctrl) to start each model from."""
  d = sliding_pair[3]
  return d.qpos, d.qvel, d.ctrl


def _roll(cap: int | None, start):
  """STEPS physics steps of the scene with ``cap`` from ``start``: (qpos after, saturated at any step, touching)."""
  model, layout = scene.build_model(scene.SceneConfig(object_pool=POOL, max_contacts=cap))
  m = mjx.put_model(model)
  qpos, qvel, ctrl = start
  d = scene.initial_data(model, layout).replace(qpos=qpos, qvel=qvel, ctrl=ctrl)

  def body(d, _):
    d = mjx.step(m, d)
    return d, (scene.contacts_saturated(d), scene.touching_contacts(d))

  d, (saturated, touching) = jax.jit(lambda d: jax.lax.scan(body, d, None, length=STEPS))(d)
  return np.asarray(d.qpos), bool(saturated.any()), np.asarray(touching)


@pytest.fixture(scope="module")
def uncapped(sliding):
  return _roll(None, sliding)


def test_a_cap_above_the_touching_contacts_keeps_the_physics(sliding, uncapped):
  qpos, saturated, touching = uncapped
  assert not saturated and touching.min() >= 4  # at least one object resting on its 4 corners
  capped_qpos, capped_saturated, capped_touching = _roll(int(touching.max()) + 4, sliding)
  assert not capped_saturated
  np.testing.assert_array_equal(capped_touching, touching)
  # The same forces: only the contacts' order (so float32 rounding) differs from the uncapped run.
  np.testing.assert_allclose(capped_qpos, qpos, rtol=0, atol=1e-4)
  assert np.abs(capped_qpos - sliding[0]).max() > 1e-3  # and the scene did move in those steps


def test_a_cap_below_them_is_reported(sliding, uncapped):
  cap = 4
  assert uncapped[2].max() > cap  # without the cap, more contacts touch at some step than it keeps
  _, saturated, touching = _roll(cap, sliding)
  assert saturated and touching.max() == cap


def test_env_benchmark_takes_the_cap(tmp_path, capsys):
  assert bench.main(["--suite", "env", "--batch", "2", "--max-contacts", "0"]) == 2
  assert "SceneConfig.max_contacts must be an integer >= 1" in capsys.readouterr().err
  out = tmp_path / "env.json"
  assert bench.main(["--suite", "env", "--batch", "2", "--objects", "1", "--pool", "cube", "--max-contacts", "8",
                     "--settle-steps", "5", "--steps", "5", "--repeats", "1", "--skip-primitives",
                     "--json", str(out)]) == 0
  result = json.loads(out.read_text())
  assert result["max_contacts"] == 8 and result["physics_steps_per_s"] > 0
