"""Train the `smoke` config on the real MJX world, checkpoint it, and evaluate the checkpoint jitted on scenario
files of each format (native JSON, VPG and GIT text), as `experiments.evaluate` does. The evaluation takes one
action per trial: 64-68 s against 124-128 s for two (docs/results/eval_one_action_2026-12-25/). The multi-action
trials themselves (what a trial counts, when and why it stops) are tested on the toy world in
tests/test_scenario_evaluator.py, so no test here steps the MJX world twice inside the evaluator (the smoke
training above steps it from stepped states)."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from experiments import configs, train
from experiments import evaluate as evaluate_cli
from mjx_grasp.agents.evaluate import END_REASONS

SCENARIOS = os.path.join(os.path.dirname(__file__), "data", "scenarios")


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
  out = tmp_path_factory.mktemp("smoke_run")
  cfg = configs.get_config("smoke")
  lines = []
  summary = train.run(cfg, str(out), log=lines.append)
  return cfg, out, summary, lines


def test_smoke_trains_on_the_mjx_world(smoke_run):
  cfg, out, summary, lines = smoke_run
  rows = [json.loads(x) for x in open(out / "metrics.jsonl")]
  assert len(rows) == cfg.train.num_iterations
  assert all(np.isfinite(r["loss"]) for r in rows)
  assert all(r["physics_ok"] == 1.0 for r in rows)
  assert (out / "checkpoints" / f"step_{cfg.train.num_iterations:08d}").is_dir()
  assert any("actions/s" in line and "ETA" in line for line in lines)
  for name in ("summary.json", "learning_curves.png", "config.json"):
    assert (out / name).exists(), name
  # The greedy-vs-random summary ran through the training chunk without changing the trained parameters.
  for policy in ("eval_greedy", "eval_random_pixel"):
    assert summary[policy]["actions"] == cfg.eval_iterations * cfg.train.num_scenes
  assert summary["eval_random_pixel"]["push_ratio"] > 0.0 and summary["eval_greedy"]["grasps"] >= 0


def test_run_config_round_trips(smoke_run, tmp_path):
  cfg, out, _, _ = smoke_run
  logs = []
  assert evaluate_cli.load_run_config(str(out), log=logs.append) == cfg and not logs
  # A run saved before a setting existed loads with the code's default for it, and says so.
  data = json.loads((out / "config.json").read_text())
  del data["train"]["env"]["scene"]["max_finger_speed"]
  (tmp_path / "config.json").write_text(json.dumps(data))
  assert evaluate_cli.load_run_config(str(tmp_path), log=logs.append) == cfg
  assert len(logs) == 1 and "predates the settings train.env.scene.max_finger_speed:" in logs[0], logs


def test_evaluate_checkpoint_on_each_file_format(smoke_run, tmp_path):
  _, out, _, _ = smoke_run
  result_path = tmp_path / "eval.json"
  code = evaluate_cli.main(["--checkpoint", str(out), "--scenarios", SCENARIOS, "--trials", "2",
                            "--max-actions", "1", "--out", str(result_path)])
  assert code == 0
  result = json.loads(result_path.read_text())
  assert set(result) >= {"overall", "scenarios", "checkpoint", "device"}
  names = sorted(result["scenarios"])
  assert names == ["git_01", "git_02", "native_01", "native_02", "vpg_01", "vpg_02"]
  overall = result["overall"]
  assert overall["trials"] == 6 * 2
  assert {"success_rate", "mean_actions", "trials", "grasp_success_rate", "pushes_per_trial"} <= set(overall)
  assert 0.0 <= overall["success_rate"] <= 1.0
  for r in result["scenarios"].values():
    assert r["trials"] == 2
    assert r["physics_ok"]
    assert r["actions_per_trial"] == 1.0  # every trial ran its action
    assert set(r["ends"]) == set(END_REASONS) and abs(sum(r["ends"].values()) - 1.0) < 1e-6
    assert r["ends"]["target grasped"] == r["success_rate"]
    # The maps' best values on the first observation, which the greedy choice compared.
    assert np.isfinite(r["first_grasp_q"]) and np.isfinite(r["first_push_q"])
    assert r["contacts_saturated"] == 0  # the smoke world keeps every contact
  assert result["device"]["platform"] == "cpu"
  assert (tmp_path / "eval.md").exists() and (tmp_path / "eval.png").exists()


def test_saved_policy_is_a_run_folder_that_evaluate_reads(smoke_run, tmp_path):
  """``save_policy`` (used by ``experiments.reproduce``) writes the network variables alone, readable as a run."""
  import jax

  cfg, out, _, _ = smoke_run
  variables, iteration = evaluate_cli.load_policy(str(out))
  saved = tmp_path / "policy"
  evaluate_cli.save_policy(str(saved), cfg, variables, iteration, {"method": "smoke"})
  assert evaluate_cli.load_run_config(str(saved)) == cfg
  again, again_iteration = evaluate_cli.load_policy(str(saved))
  assert again_iteration == iteration == cfg.train.num_iterations
  assert jax.tree.structure(again) == jax.tree.structure(variables)
  for a, b in zip(jax.tree.leaves(again), jax.tree.leaves(variables)):
    np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_end_reason_names_why_each_episode_ended():
  from types import SimpleNamespace

  import jax.numpy as jnp

  from mjx_grasp.agents.evaluate import END_REASONS, end_reason

  # Seven scenes of 2 slots, target slot 0: running, grasped (and its slot gone), blown up, target pushed out,
  # workspace empty (the target gone too), no change, the world's episode limit.
  state = SimpleNamespace(
      done=jnp.array([False, True, True, True, True, True, True]),
      active=jnp.array([[1, 1], [0, 1], [1, 1], [0, 1], [0, 0], [1, 1], [1, 1]], bool),
      target_slot=jnp.zeros(7, jnp.int32),
      no_change_count=jnp.array([9, 0, 0, 0, 0, 10, 0]),
      num_actions=jnp.array([29, 1, 1, 1, 1, 10, 30]),
      info={"target_grasped": jnp.array([0, 1, 0, 0, 0, 0, 0], jnp.float32),
            "physics_ok": jnp.array([True, True, False, True, True, True, True])})
  names = [END_REASONS[int(i)] for i in end_reason(state, max_no_change=10, max_actions=30)]
  assert names == ["action limit", "target grasped", "physics failure", "target left the workspace",
                   "target left the workspace", "no change", "world's episode limit"]


def test_summary_counts_the_actions_that_ran_out_of_contact_slots():
  from mjx_grasp.agents.evaluate import EvalConfig, summarise

  trials = {"success": [[1.0, 0.0]], "success_action": [[2.0, 0.0]], "num_actions": [[2.0, 3.0]],
            "grasps": [[2.0, 1.0]], "grasp_successes": [[1.0, 0.0]], "pushes": [[0.0, 2.0]],
            "physics_ok": [[True, True]], "contacts_saturated": [[1.0, 2.0]]}
  summary = summarise({k: np.asarray(v) for k, v in trials.items()}, EvalConfig())
  assert summary["contacts_saturated"] == 3 and summary["success_rate"] == 0.5
  # The one trial that pushed failed, the one that did not push succeeded.
  assert summary["trials_with_push"] == 1
  assert summary["success_rate_with_push"] == 0.0 and summary["success_rate_without_push"] == 1.0
  trials["pushes"] = [[1.0, 3.0]]  # every trial pushed: no rate for the trials without a push
  summary = summarise({k: np.asarray(v) for k, v in trials.items()}, EvalConfig())
  assert summary["trials_with_push"] == 2
  assert summary["success_rate_with_push"] == 0.5 and summary["success_rate_without_push"] is None
  del trials["contacts_saturated"]  # results of an evaluator without the count: none reported
  assert "contacts_saturated" not in summarise({k: np.asarray(v) for k, v in trials.items()}, EvalConfig())


def test_evaluate_fails_clearly_without_a_run(tmp_path, capsys):
  code = evaluate_cli.main(["--checkpoint", str(tmp_path / "nope"), "--scenarios", SCENARIOS,
                            "--out", str(tmp_path / "x.json")])
  assert code == 2
  assert "config.json" in capsys.readouterr().err


def test_markdown_table_splits_success_by_whether_the_trial_pushed():
  def scenario(**extra):
    return {"trials": 4, "success_rate": 0.5, "mean_actions": 2.0, "std_actions": 0.5, "success_within_5": 0.5,
            "grasp_success_rate": 0.25, "pushes_per_trial": 0.75, "ends": {"target grasped": 0.5}, **extra}

  result = {"checkpoint": "run", "config": "smoke", "iteration": 3, "device": {"name": "cpu"}, "max_actions": 20,
            "scenarios": {"a": scenario(trials_with_push=3, success_rate_with_push=1 / 3,
                                        success_rate_without_push=1.0),
                          "old": scenario()},  # written before the split existed
            "overall": scenario(trials_with_push=0, success_rate_with_push=None, success_rate_without_push=0.5)}
  rows = {line.split(" | ")[0].strip("| *"): line for line in evaluate_cli.markdown_table(result).splitlines()
          if line.startswith("| ") and not line.startswith("| scenario")}
  assert "| 1 of 3 / 1 of 1 |" in rows["a"]
  assert "| 0.75 | - |" in rows["old"]
  assert "| 0 of 0 / 2 of 4 |" in rows["overall"]


def test_scenario_world_plays_the_scenarios_shapes_and_refuses_another_workspace():
  import dataclasses

  from mjx_grasp.push_grasp import scenarios as scen_lib

  cfg = configs.get_config("smoke", [], device_count=1)
  scenarios = scen_lib.load_scenarios(SCENARIOS)
  banked = dataclasses.replace(cfg.train, env=dataclasses.replace(cfg.train.env, scenario_dir="/a/training/bank"))
  env_cfg, slots = evaluate_cli.scenario_world(banked, scenarios)
  pool = scen_lib.pool_for_scenarios(scenarios)
  # The evaluator's and the oracle's world: no training bank, the scenarios' shapes, no more slots than they have.
  assert env_cfg.scenario_dir == "" and env_cfg.scene.object_pool == pool
  assert env_cfg.num_objects == min(cfg.train.env.num_objects, len(pool))
  assert env_cfg.max_actions == cfg.train.env.max_actions  # each caller sets its own episode length
  assert slots[0].shape[:2] == (len(scenarios), len(pool))
  generator_cfg, no_slots = evaluate_cli.scenario_world(cfg.train, None)
  assert no_slots is None and generator_cfg.scene.object_pool == cfg.train.env.scene.object_pool
  narrow = [dataclasses.replace(scenarios[0], workspace_size=0.3)]
  with pytest.raises(ValueError, match=f"'{scenarios[0].name}' is for a 0.3 m workspace but the config's world"):
    evaluate_cli.scenario_world(cfg.train, narrow)
