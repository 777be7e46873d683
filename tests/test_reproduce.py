"""experiments.reproduce without training: method configs at a preset's scale, the tables, the figure, bad input.

The training and evaluation it drives are the trainer's and evaluator's (tests/test_dqn.py, tests/test_evaluate.py);
a whole reproduction of even the smoke preset compiles for ~10 min on 2 CPU cores, so it is not part of the suite.
"""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from experiments import reproduce


def test_method_configs_keep_their_method_at_the_preset_scale():
  cfgs = {m: reproduce.method_config(m, "smoke", []) for m in reproduce.METHODS}
  smoke = cfgs["ours"].train
  for m, cfg in cfgs.items():  # every method at the smoke preset's size
    assert cfg.name == m
    t = cfg.train
    assert (t.num_scenes, t.num_iterations, t.network.arch, t.env.heightmap.resolution) == \
        (smoke.num_scenes, smoke.num_iterations, smoke.network.arch, smoke.env.heightmap.resolution)
  assert cfgs["ours"].train.network.cam and cfgs["ours"].train.env.reward.variant == "dense"
  assert cfgs["grasping_only"].train.grasping_only and not cfgs["ours"].train.grasping_only
  assert not cfgs["vpg_target"].train.network.cam and cfgs["vpg_target"].train.env.reward.variant == "sparse"
  assert cfgs["vpg_target"].train.network.streams == "colour_depth"  # VPG's colour and depth trunks
  assert cfgs["git"].train.network.shared_trunk and cfgs["git"].train.network.head == "git"
  # GIT keeps its own reward rules at every scale; the others have the library's defaults.
  rules = {m: (c.train.env.reward.partial_grasp, c.train.env.reward.touch_needs_change) for m, c in cfgs.items()}
  assert rules.pop("git") == ("lands_on_target", False)
  assert set(rules.values()) == {("non_target_grasped", True)}
  assert not cfgs["ablation_dense_no_attention"].train.network.cam
  assert cfgs["ablation_dense_no_attention"].train.env.reward.variant == "dense"
  assert cfgs["ablation_neither"].train.env.reward.variant == "sparse"
  # No two methods train the same thing; VPG-Target without its two streams is the "neither" ablation, and
  # reproduce would then train that configuration once and report it under both names.
  def same_runs(overrides):
    keys = {}
    for m in reproduce.METHODS:
      keys.setdefault(reproduce._config_key(reproduce.method_config(m, "smoke", overrides)), []).append(m)
    return sorted(sorted(v) for v in keys.values() if len(v) > 1)

  assert same_runs([]) == []
  assert same_runs(["train.network.streams=joint"]) == [["ablation_neither", "vpg_target"]]
  # Overrides apply to every method, and are validated.
  assert reproduce.method_config("git", "smoke", ["train.num_iterations=6"]).train.num_iterations == 6
  with pytest.raises(ValueError, match="train.num_scenez"):
    reproduce.method_config("ours", "smoke", ["train.num_scenez=2"])
  with pytest.raises(ValueError, match="unknown method"):
    reproduce.method_config("nope", "smoke", [])


def _scenario_result(success, actions):
  return {"success_rate": success, "mean_actions": actions, "pushes_per_trial": 1.0 - success,
          "first_grasp_q": 0.5 + success / 4, "first_push_q": 0.5,
          "ends": {"target grasped": success, "action limit": 1.0 - success, "physics failure": 0.0}}


def _fake_method(cfg, success_by_seed, iterations=4, failures=None):
  seeds = len(success_by_seed)
  hard = [{"overall": _scenario_result(np.mean(s), 2.0 + i),
           "scenarios": {f"hard_{j:02d}": _scenario_result(v, 1.0 + j) for j, v in enumerate(s)}}
          for i, s in enumerate(success_by_seed)]
  curve = np.linspace(0, 1, iterations)
  return {"config": reproduce.configs_lib.to_dict(cfg), "description": "", "seeds": seeds,
          "training": {"train_wall_s": 12.0, "iterations": iterations, "iterations_planned": 2 * iterations,
                       "curves": {"target_success": [curve.tolist()] * seeds, "loss": [curve.tolist()] * seeds},
                       "target_grasps_total": [3.0] * seeds, "iteration_to_80pct": [3] * seeds,
                       "failures": failures or {}},
          "evaluation": {"hard": hard}}


def test_tables_and_figure_from_results(tmp_path):
  results = {"preset": "smoke", "seeds": 2, "trials": 5, "max_actions": 20, "scenario_sets": ["hard"],
             "device": {"name": "test CPU"}, "methods": {
                 "grasping_only": _fake_method(reproduce.method_config("grasping_only", "smoke", []),
                                               [[0.0, 0.2], [0.2, 0.2]]),
                 "ours": _fake_method(reproduce.method_config("ours", "smoke", []), [[1.0, 0.8], [0.6, 1.0]],
                                      failures={"1": "physics blow-up"}),
                 "ablation_neither": {**_fake_method(reproduce.method_config("ablation_neither", "smoke", []),
                                                     [[0.5, 0.5], [0.5, 0.5]]), "same_as": "vpg_target"}}}
  text = reproduce.write_tables(results, str(tmp_path / "tables.md"))
  assert "ablation_neither is the same configuration as vpg_target here" in text
  assert (tmp_path / "tables.md").read_text() == text
  for title in ("Table 2", "Table 3", "Table 4", "Table 5-like", "Overall per scenario set"):
    assert title in text
  # Table 2, overall row: mean +- std over seeds of each seed's overall success, in %.
  overall = [line for line in text.splitlines() if line.startswith("| overall |")][0]
  assert overall == "| overall | 15.0 +- 5.0 | 85.0 +- 5.0 |"  # grasping-only then ours (Table 2's order)
  assert "| hard_01 | 20.0 +- 0.0 | 90.0 +- 10.0 |" in text
  # The training table says how far each method trained and which seeds saw a failure.
  assert "| ours | 4 of 8 | 3.00 +- 0.00 | 3.00 +- 0.00 | 12 | 1: physics blow-up |" in text
  assert "| grasping_only | 4 of 8 | 3.00 +- 0.00 | 3.00 +- 0.00 | 12 | none |" in text
  # How trials ended: each reason's mean share over seeds, most frequent first, zero shares left out.
  assert "| ours | target grasped 85 %, action limit 15 % |" in text
  # Pushes per trial and the maps' best first values, mean +- std over seeds of each seed's overall.
  assert "| ours | 0.15 +- 0.05 pushes; Q grasp 0.71 +- 0.01 / push 0.50 +- 0.00 |" in text
  assert "test CPU" in text
  reproduce.plot_curves(results, str(tmp_path / "curves.png"))
  assert (tmp_path / "curves.png").stat().st_size > 1000


@pytest.mark.parametrize("args, message", [
    (["--seeds", "0"], "--seeds and --trials must be >= 1"),
    (["--time-limit-s", "0"], "--time-limit-s must be > 0"),
    (["--set", "train.num_scenez=2"], "train.num_scenez"),
])
def test_bad_arguments_fail_before_anything_compiles(tmp_path, capsys, args, message):
  assert reproduce.main(["--out", str(tmp_path / "r"), "--preset", "smoke", *args]) == 2
  assert message in capsys.readouterr().err
  assert not (tmp_path / "r").exists()  # nothing written


def test_scenarios_of_another_workspace_fail_before_training(tmp_path, capsys):
  hard = tmp_path / "scenarios" / "hard"
  hard.mkdir(parents=True)
  cube = {"shape": "cube", "rgb": [1, 0, 0], "pos": [0, 0, 0.025], "euler": [0, 0, 0], "target": True}
  (hard / "wide.json").write_text(json.dumps({"workspace": {"size": 0.6}, "objects": [cube]}))
  assert reproduce.main(["--out", str(tmp_path / "r"), "--preset", "smoke", "--scenarios", str(tmp_path / "scenarios"),
                         "--random-scenes", "0"]) == 2
  assert "'wide' is for a 0.6 m workspace" in capsys.readouterr().err


def test_a_plain_scenario_folder_fails_with_the_layout_it_needs(tmp_path, capsys):
  plain = tmp_path / "plain"
  plain.mkdir()
  cube = {"shape": "cube", "rgb": [1, 0, 0], "pos": [0, 0, 0.025], "euler": [0, 0, 0], "target": True}
  (plain / "one.json").write_text(json.dumps({"objects": [cube]}))
  assert reproduce.main(["--out", str(tmp_path / "r"), "--preset", "smoke", "--scenarios", str(plain)]) == 2
  assert "has neither a hard/ nor an easy/ subfolder" in capsys.readouterr().err
  assert not (tmp_path / "r").exists()


def test_the_same_command_goes_on_from_the_methods_it_finished(tmp_path, capsys):
  """A reproduction killed after some methods keeps them: the same command trains only the others (here none),
  while other arguments or another config for a finished method are refused before anything trains."""
  import argparse

  from experiments.common import device_info

  hard = tmp_path / "scenarios" / "hard"
  hard.mkdir(parents=True)
  cube = {"shape": "cube", "rgb": [1, 0, 0], "pos": [0, 0, 0.025], "euler": [0, 0, 0], "target": True}
  (hard / "hard_00.json").write_text(json.dumps({"objects": [cube]}))
  out = tmp_path / "r"
  out.mkdir()
  # With one stream VPG-Target is the "neither" ablation, for the same-configuration branch below.
  joint = ["train.network.streams=joint"]
  argv = ["--out", str(out), "--preset", "smoke", "--seeds", "2", "--trials", "5", "--random-scenes", "0",
          "--scenarios", str(tmp_path / "scenarios"), "--set", *joint]
  run_args = argparse.Namespace(preset="smoke", seeds=2, trials=5, max_actions=20, time_limit_s=None)
  sets = {"hard": {"kind": "files", "scenarios": [argparse.Namespace(name="hard_00")]}}
  ours = _fake_method(reproduce.method_config("ours", "smoke", joint), [[1.0], [0.5]])
  vpg = _fake_method(reproduce.method_config("vpg_target", "smoke", joint), [[0.5], [0.5]])
  stored = {"preset": "smoke", "seeds": 2, "trials": 5, "max_actions": 20, "scenario_sets": ["hard"],
            "device": device_info(), "methods": {"ours": ours, "vpg_target": vpg}, "wall_s": 30.0,
            "run": reproduce._run_key(run_args, sets, device_info()["name"])}
  (out / "results.json").write_text(json.dumps(stored))

  assert reproduce.main(argv + ["--methods", "ours"]) == 0
  assert "ours: already in" in capsys.readouterr().out
  assert json.loads((out / "results.json").read_text())["methods"]["ours"] == json.loads(json.dumps(ours))
  assert (out / "tables.md").exists()
  # A method of a kept method's configuration, asked for in a later call, is reported as that one, not trained;
  # its policies folder is a link to that one's.
  (out / "policies" / "vpg_target" / "seed_0").mkdir(parents=True)
  assert reproduce.main(argv + ["--methods", "ablation_neither"]) == 0
  assert "ablation_neither: the same configuration as vpg_target" in capsys.readouterr().out
  os.remove(out / "policies" / "ablation_neither")
  assert reproduce.main(argv + ["--methods", "ablation_neither"]) == 0  # kept, and its link made again
  assert "ablation_neither: already in" in capsys.readouterr().out
  neither = json.loads((out / "results.json").read_text())["methods"]["ablation_neither"]
  assert neither["same_as"] == "vpg_target" and neither["evaluation"] == json.loads(json.dumps(vpg["evaluation"]))
  assert sorted(p.name for p in (out / "policies").iterdir()) == ["ablation_neither", "vpg_target"]  # none trained
  assert os.readlink(out / "policies" / "ablation_neither") == "vpg_target"
  assert (out / "policies" / "ablation_neither" / "seed_0").is_dir()

  assert reproduce.main([*argv[:7], "3", *argv[8:], "--methods", "ours"]) == 2  # --trials 3
  assert "holds a reproduction of other arguments (they differ at trials)" in capsys.readouterr().err
  # Other overrides are refused for every kept method, also one this call does not name.
  assert reproduce.main(argv + ["--methods", "git", "--set", "train.num_iterations=6"]) == 2
  assert "holds ours trained with another config (it differs at train.num_iterations)" in capsys.readouterr().err
  (out / "results.json").write_text(json.dumps({k: v for k, v in stored.items() if k != "run"}))
  assert reproduce.main(argv + ["--methods", "ours"]) == 2
  assert "was written before reproductions recorded their arguments" in capsys.readouterr().err


def test_saved_policy_of_a_method_at_a_preset_reads_back_as_its_run(tmp_path):
  """A method's config is saved under its method name ("ours"); reading it back must not fall back to that
  name's paper-scale template."""
  from experiments import evaluate

  cfg = reproduce.method_config("ours", "smoke", [])
  variables = {"params": {"conv": {"kernel": np.arange(6.0).reshape(2, 3)}}}
  run = tmp_path / "policies" / "ours" / "seed_0"
  evaluate.save_policy(str(run), cfg, {"params": {"conv": {"kernel": np.zeros((2, 3))}}}, 8)  # an older policy
  evaluate.save_policy(str(run), cfg, variables, 4, {"method": "ours", "seed_index": 0})
  assert evaluate.load_run_config(str(run)) == cfg
  loaded, iteration = evaluate.load_policy(str(run))
  assert iteration == 4  # the older policy's higher step is gone, not loaded
  np.testing.assert_array_equal(np.asarray(loaded["params"]["conv"]["kernel"]), variables["params"]["conv"]["kernel"])
