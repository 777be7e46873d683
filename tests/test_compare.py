"""`experiments.compare`: config differences, the aligned table and the figure, from run folders on disk."""

import json
import os

import pytest

from experiments import compare
from experiments import configs as configs_lib


def _write_run(folder, config, rows):
  os.makedirs(folder)
  with open(os.path.join(folder, "config.json"), "w") as f:
    json.dump(config, f)
  with open(os.path.join(folder, "metrics.jsonl"), "w") as f:
    f.writelines(json.dumps(r) + "\n" for r in rows)


def _rows(n, grasp_success, num_grasps=lambda i: 10.0):
  return [{"iteration": i, "grasp_success": grasp_success(i), "target_success": 0.1, "num_grasps": num_grasps(i),
           "push_ratio": 0.2, "predicted_q": 0.5, "loss": 0.01} for i in range(n)]


def test_compare_names_the_difference_and_aligns_the_rows(tmp_path, capsys):
  base = configs_lib.to_dict(configs_lib.get_config("smoke"))
  other = configs_lib.to_dict(configs_lib.get_config("smoke", ["hparams.learning_rate=3e-4",
                                                              "train.env.reward.partial_grasp=lands_on_target"]))
  # An old run folder: it predates the touch flag, which `BEFORE_ADDED` says was GIT's rule (False) then.
  del other["train"]["env"]["reward"]["touch_needs_change"]
  a, b = str(tmp_path / "a"), str(tmp_path / "b")
  # a's grasp success is its row's 0-based iteration / 100 and its grasps that iteration + 1, so that the table's
  # window (iterations 21-30 counted from 1: rows 20-29) and its weighting by grasps show in the mean.
  _write_run(a, base, _rows(30, lambda i: i / 100, num_grasps=lambda i: i + 1.0))
  # b ran longer; its late rows must not enter a table that compares the runs at a's last iteration.
  _write_run(b, other, _rows(30, lambda i: 0.2) + _rows(50, lambda i: 1.0)[30:])
  evaluation = str(tmp_path / "eval.json")
  with open(evaluation, "w") as f:
    json.dump({"overall": {"trials": 40, "success_rate": 0.25, "mean_actions": 3.0, "pushes_per_trial": 0.5,
                           "trials_with_push": 8, "success_rate_with_push": 0.5, "success_rate_without_push": 0.1875},
               "scenarios": {"s1": {"success_rate": 0.4}, "s2": {"success_rate": 0.1}}, "iteration": 29}, f)
  nothing = str(tmp_path / "nothing.json")  # an evaluation where no trial succeeded, written before the push split
  with open(nothing, "w") as f:
    json.dump({"overall": {"trials": 4, "success_rate": 0.0, "mean_actions": None, "pushes_per_trial": 0.0},
               "scenarios": {"s1": {"success_rate": 0.0}}, "iteration": 3}, f)
  figure = str(tmp_path / "ab.png")

  out = compare.main([a, b, "--labels", "A,B", "--window", "10", "--out", figure, "--eval", f"B@29={evaluation}",
                      "--eval", f"A@3={nothing}"])

  diff = out["differences"]
  assert set(diff) == {"hparams.learning_rate", "train.env.reward.partial_grasp", "train.env.reward.touch_needs_change"}
  assert diff["train.env.reward.partial_grasp"] == ["non_target_grasped", "lands_on_target"]
  assert diff["train.env.reward.touch_needs_change"] == [True, False]
  table = out["table"]
  assert "iterations 21-30" in table
  rows = range(20, 30)
  weighted = sum(i / 100 * (i + 1) for i in rows) / sum(i + 1 for i in rows)  # 0.2552, unweighted 0.245
  assert f"| A | 30 | {weighted:.3f} |" in table and "| B | 50 | 0.200 |" in table
  # The two evaluations' scenario lists differ, so each per-scenario rate is named.
  assert "| B@29 | 29 | 2 scenarios, 40 trials | 25.0 % | s1 40 %, s2 10 % | 3.00 | 0.50 | 4 of 8 / 6 of 32 |" in table
  assert "| A@3 | 3 | 1 scenario, 4 trials | 0.0 % | s1 0 % | - | 0.00 | - |" in table
  same = compare.main([a, b, "--eval", f"x={evaluation}", "--eval", f"y={evaluation}"])["table"]
  assert "| x | 29 | 2 scenarios, 40 trials | 25.0 % | 40 % / 10 % |" in same
  assert "Per scenario, in this order: s1, s2." in same
  assert os.path.getsize(figure) > 10_000
  assert "train.env.reward.partial_grasp" in capsys.readouterr().out


def test_window_mean_weights_by_grasps():
  rows = [{"iteration": 0, "grasp_success": 1.0, "num_grasps": 3.0},
          {"iteration": 1, "grasp_success": 0.0, "num_grasps": 1.0}]
  assert compare._window_mean(rows, "grasp_success", 2, 2, "num_grasps") == pytest.approx(0.75)
  assert compare._window_mean(rows, "grasp_success", 2, 2) == pytest.approx(0.5)


def test_compare_refuses_what_is_not_a_run_folder(tmp_path):
  with pytest.raises(FileNotFoundError, match="has no config.json"):
    compare.load_run(str(tmp_path))
  run = str(tmp_path / "torn")
  _write_run(run, {"name": "smoke"}, _rows(2, lambda i: 0.5))
  with open(os.path.join(run, "metrics.jsonl"), "a") as f:
    f.write('{"iteration": 2, "gra')
  with pytest.raises(ValueError, match="line 3 is not JSON"):
    compare.load_run(run)
  with pytest.raises(SystemExit):
    compare.main([run, run, "--labels", "only-one"])
  with pytest.raises(SystemExit):  # an evaluation file that is not there
    compare.main([run, "--eval", f"x={tmp_path / 'missing.json'}"])


def test_compare_labels_runs_by_folder_or_by_path_where_names_repeat(tmp_path):
  config = {"name": "smoke", "seed": 1}
  first, second = tmp_path / "one" / "paper", tmp_path / "two" / "paper"
  for folder in (first, second):
    os.makedirs(folder.parent)
    _write_run(str(folder), config, _rows(3, lambda i: 0.5))
  other = tmp_path / "three"
  _write_run(str(other), config, _rows(3, lambda i: 0.5))
  assert "| three | 3 |" in compare.main([str(other), str(first)])["table"]
  table = compare.main([str(first), str(second)])["table"]
  assert f"| {first} | 3 |" in table and f"| {second} | 3 |" in table
  assert compare.main([str(first), str(second)])["differences"] == {}


def test_config_differences_list_a_missing_group_setting_by_setting_and_tell_1_from_1_0():
  """One key per setting where a run lacks a whole group (or holds a plain value in its place), and values that
  print differently differ (1 and 1.0, true and 1): `configs.differences` with ``leaves`` and JSON sameness."""
  a = {"name": "x", "g": {"_type": "G", "p": 1, "q": [1]}, "lr": 1, "flag": True}
  b = {"name": "y", "lr": 1.0, "flag": 1}
  c = {"name": "z", "g": None, "lr": 1, "flag": True}
  absent, group = compare._ABSENT, compare._GROUP
  assert compare.config_differences([a, b, c]) == {
      "flag": [True, 1, True], "g": [group, absent, None], "g.p": [1, absent, absent], "g.q": [[1], absent, absent],
      "lr": [1, 1.0, 1]}
  assert compare.config_differences([a, dict(a, name="other")]) == {}
