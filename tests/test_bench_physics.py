"""The physics breakdown benchmark (experiments/benchmarks/physics.py)."""

import json

import pytest

from experiments import bench
from experiments.benchmarks import physics
from mjx_grasp import mjx_solver
from mjx_grasp.push_grasp import scene


def test_variants_parse_into_scene_settings_and_a_hessian():
  base = scene.SceneConfig()
  assert physics.parse_variant("default", base) == (base, "blocked")
  cfg, hessian = physics.parse_variant("solver=CG, iterations=3, cone_hessian=dense", base)
  assert (cfg.solver, cfg.iterations, hessian) == ("CG", 3, "dense")
  capped = physics.parse_variant("max_contacts=64,max_geom_pairs=8", base)[0]
  assert (capped.max_contacts, capped.max_geom_pairs) == (64, 8)
  assert physics.parse_variant("max_object_speed=none", base)[0].max_object_speed is None


@pytest.mark.parametrize("variant, message", [
    ("solverr=CG", "not KEY=VALUE with KEY a SceneConfig field"),
    ("iterations=two", "iterations must be an integer, got 'two'"),
    ("cone_hessian=sparse", "cone_hessian='sparse'; choose blocked or dense"),
    ("solver=PGS", "SceneConfig.solver must be 'Newton' or 'CG'"),
    ("robot=1", "robot is not a number or a string setting"),
    ("max_contacts=0", "SceneConfig.max_contacts must be an integer >= 1 or None"),
])
def test_bad_variants_fail_before_compiling_with_the_setting_named(variant, message, capsys):
  assert bench.main(["--suite", "physics", "--variants", f"default;{variant}"]) == 2
  assert message in capsys.readouterr().err


def test_stages_picks_what_is_timed_and_names_an_unknown_one(tmp_path, capsys):
  out = tmp_path / "physics.json"
  assert bench.main(["--suite", "physics", "--batch", "2", "--objects", "1", "--pool", "cube", "--stages", "rollout",
                     "--settle-steps", "5", "--reps", "2", "--repeats", "1", "--json", str(out)]) == 0
  variant = json.loads(out.read_text())["variants"]["default"]
  assert list(variant["ms_per_batched_step"]) == ["rollout"]
  assert variant["scene_steps_per_s"] > 0 and variant["stages_sum_ms"] is None
  assert bench.main(["--suite", "physics", "--stages", "rollout,solvr"]) == 2
  assert "solvr not among smooth" in capsys.readouterr().err


def test_a_tiny_breakdown_times_every_stage_and_restores_the_default(tmp_path):
  out = tmp_path / "physics.json"
  assert bench.main(["--suite", "physics", "--batch", "2", "--objects", "1", "--pool", "cube",
                     "--variants", "cone=elliptic,cone_hessian=dense", "--settle-steps", "5", "--reps", "2",
                     "--repeats", "1", "--json", str(out)]) == 0
  result = json.loads(out.read_text())
  variant = result["variants"]["cone=elliptic,cone_hessian=dense"]  # the cones the blocked Hessian is for
  assert set(variant["ms_per_batched_step"]) == set(physics.STAGES)
  assert all(ms > 0 for ms in variant["ms_per_batched_step"].values())
  assert variant["ncon"] > 0 and variant["nefc"] > 0 and variant["scene_steps_per_s"] > 0
  if mjx_solver._original is not None:
    assert variant["cone_hessian"] == "dense"
    assert mjx_solver.installed()  # the library's Hessian is back for whatever runs next in the process
