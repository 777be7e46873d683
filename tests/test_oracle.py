"""The grasp oracle (``python -m experiments.oracle``): its physics overrides and one small real run."""

from __future__ import annotations

import json

import pytest

from experiments import oracle


def test_oracle_overrides_reach_the_world_and_bad_keys_are_named():
  cfg, pcfg = oracle.world_configs(["scene.timestep=0.004", "primitives.grasp_steps=(55, 25, 55, 15)"])
  assert cfg.timestep == 0.004 and pcfg.grasp_steps == (55, 25, 55, 15)
  with pytest.raises(ValueError, match="SceneConfig has no field 'timestepp'"):
    oracle.world_configs(["scene.timestepp=0.004"])
  with pytest.raises(ValueError, match="takes scene.FIELD or primitives.FIELD"):
    oracle.world_configs(["train.num_scenes=2"])
  with pytest.raises(SystemExit):  # argparse's error names the key and exits before anything compiles
    oracle.main(["--set", "primitives.grasp_steps=(1, 2)"])


def test_oracle_grasps_a_cube_with_an_override(tmp_path):
  # A cube alone touches far fewer than 64 contacts, so the cap leaves its physics as it is: the grasp must hold.
  out = tmp_path / "oracle.json"
  assert oracle.main(["--shapes", "cube", "--trials", "2", "--set", "scene.max_contacts=64",
                      "--json", str(out)]) == 0
  result = json.loads(out.read_text())
  assert result["passed"] and result["overrides"] == ["scene.max_contacts=64"]
  cube = result["shapes"]["cube"]
  assert cube["trials"] == 2 and cube["grasp_success"] == 1.0 and cube["physics_ok"] == 1.0
  assert cube["per_trial"]["grasp_success"] == [1.0, 1.0] and len(cube["per_trial"]["rise"]) == 2


def test_a_shape_draws_the_same_trials_in_any_subset():
  # Keyed by the shape, not by its place in --shapes: a subset repeats the full run's trials of that shape.
  cube = oracle.trial_rngs("cube", 3, seed=0)
  assert (cube == oracle.trial_rngs("cube", 3, seed=0)).all()
  assert not (cube == oracle.trial_rngs("plank", 3, seed=0)).all()
  assert not (cube == oracle.trial_rngs("cube", 3, seed=1)).all()
  with pytest.raises(ValueError):
    oracle.trial_rngs("sphere", 3, seed=0)
