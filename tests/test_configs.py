"""Named configs and --set overrides: bad values fail before any compile, naming the key."""

from __future__ import annotations

import json
import os
import sys

import pytest

sys.path.insert(0, os.path.dirname(__file__))
from test_dqn import toy_run_config  # noqa: E402

from experiments import configs  # noqa: E402


def _override(*items, device_count=1):
  cfg = configs.apply_overrides(toy_run_config(), configs.parse_overrides(list(items)))
  configs.validate(cfg, device_count=device_count)
  return cfg


def test_dotted_keys_and_aliases_apply():
  cfg = _override("hparams.learning_rate=3e-4", "gamma=0.7", "train.network.arch=tiny", "scenes=4",
                  "train.replay.kind=uniform", "train.phases=((0, 1), (2, 3))", "train.grasping_only=true")
  assert cfg.hparams.learning_rate == 3e-4 and cfg.hparams.gamma == 0.7 and cfg.train.num_scenes == 4
  assert cfg.train.replay.kind == "uniform" and cfg.train.phases == ((0, 1), (2, 3)) and cfg.train.grasping_only


@pytest.mark.parametrize("item, key", [
    ("hparams.learnig_rate=1e-3", "learnig_rate"),
    ("train.nope=1", "nope"),
    ("lr=-1e-4", "hparams.learning_rate"),
    ("hparams.epsilon_start=1.5", "hparams.epsilon_start"),
    ("hparams.epsilon_end=-0.1", "hparams.epsilon_end"),
    ("gamma=1.0", "hparams.gamma"),
    ("scenes=2.5", "train.num_scenes"),
    ("train.replay.kind=fifo", "train.replay.kind"),
    ("train.network.arch=resnet7", "train.network.arch"),
    ("train.target_network=sometimes", "target_network"),
    ("train.iterations_per_chunk=3", "iterations_per_chunk"),
    ("checkpoint_every=3", "checkpoint_every"),
    ("train.network=3", "train.network"),
    ("train.replay.capacity=1", "replay.capacity=1 is smaller than num_scenes=2"),
])
def test_bad_overrides_name_the_key(item, key):
  with pytest.raises(ValueError, match=key.replace(".", r"\.")):
    _override(item)


def test_batch_not_divisible_by_devices_fails_by_name():
  with pytest.raises(ValueError, match="num_scenes=3"):
    _override("scenes=3", device_count=2)
  _override("scenes=4", device_count=2)


def test_heightmap_smaller_than_network_stride_fails_by_name():
  # resnet18 has stride 32; the toy world's 16 x 16 heightmap cannot carry it.
  with pytest.raises(ValueError, match="heightmap"):
    _override("train.network.arch=resnet18")


def test_malformed_override_and_unknown_config():
  with pytest.raises(ValueError, match="key=value"):
    configs.parse_overrides(["lr"])
  with pytest.raises(ValueError, match="unknown config"):
    configs.get_config("nonexistent")


def test_reward_weight_overrides():
  from toy_world import ToyWorld

  cfg = _override("hparams.reward_weights=(('target_grasp', 2.0),)")
  hp = configs.make_hparams(cfg, ToyWorld())
  assert float(hp.reward_weights["target_grasp"]) == 2.0
  with pytest.raises(ValueError, match="unknown weight"):
    configs.make_hparams(_override("hparams.reward_weights=(('bogus', 2.0),)"), ToyWorld())


def test_named_configs_build_and_validate():
  pytest.importorskip("mjx_grasp.push_grasp.env", reason="the MJX world (issue 2) has not landed yet")
  for name in configs.CONFIGS:
    cfg = configs.get_config(name, device_count=1)
    assert cfg.name in (name, "ours")
  smoke = configs.get_config("smoke")
  assert smoke.train.num_scenes == 2 and configs._heightmap_size(smoke.train.env) <= 64
  paper = configs.get_config("paper")
  assert paper.train.network.arch == "resnet50" and paper.train.network.cam
  assert configs._heightmap_size(paper.train.env) == 224 and paper.seed == 1234
  assert paper.hparams.learning_rate == 1e-4 and paper.hparams.gamma == 0.5
  assert configs.get_config("grasping_only").train.grasping_only
  assert not configs.get_config("vpg_target").train.network.cam
  assert configs.get_config("git").train.network.shared_trunk


def test_differences_name_each_changed_added_and_removed_key():
  stored = {"a": 1, "b": {"c": 2, "d": [1, 2], "gone": 0}}
  current = {"a": 1, "b": {"c": 3, "d": [1, 2], "new": None}}
  assert configs.differences(stored, current) == [
      ("b.c", 2, 3), ("b.gone", 0, configs.MISSING), ("b.new", configs.MISSING, None)]
  assert configs.differences(stored, stored) == []
  assert configs.added_since(stored, current) == ["b.new"]


def test_a_setting_added_since_counts_with_the_value_the_code_had_before_it(tmp_path):
  """A run written before ``train.network.streams`` existed had one joint trunk per network: an old VPG-Target is
  another config than today's two-stream one (refused, and evaluated as it was trained), while an old run of
  any config that still uses one trunk is the same config and is not told about the setting."""
  from experiments import evaluate

  def old(name):
    stored = json.loads(json.dumps(configs.to_dict(configs.get_config(name))))
    del stored["train"]["network"]["streams"]
    return stored

  vpg = json.loads(json.dumps(configs.to_dict(configs.get_config("vpg_target"))))
  assert configs.changed_since(old("vpg_target"), vpg) == [("train.network.streams", "joint", "colour_depth")]
  ours = json.loads(json.dumps(configs.to_dict(configs.get_config("ours"))))
  assert configs.changed_since(old("ours"), ours) == [] and configs.added_since(old("ours"), ours) == []
  (tmp_path / "config.json").write_text(json.dumps(old("vpg_target")))
  assert evaluate.load_run_config(str(tmp_path), log=lambda s: None).train.network.streams == "joint"


def test_a_run_from_before_touch_needs_change_had_gits_push_touch_reward():
  """A stored run without ``train.env.reward.touch_needs_change`` paid a push through the target without a scene
  change: under today's default (True) it is another config (refused on resume, naming the key), and the same one
  again with the flag set False."""
  stored = json.loads(json.dumps(configs.to_dict(configs.get_config("ours"))))
  del stored["train"]["env"]["reward"]["touch_needs_change"]
  current = json.loads(json.dumps(configs.to_dict(configs.get_config("ours"))))
  assert current["train"]["env"]["reward"]["touch_needs_change"] is True
  assert configs.changed_since(stored, current) == [("train.env.reward.touch_needs_change", False, True)]
  current["train"]["env"]["reward"]["touch_needs_change"] = False
  assert configs.changed_since(stored, current) == [] and configs.added_since(stored, current) == []


SCENARIOS = os.path.join(os.path.dirname(__file__), "..", "experiments", "scenarios")


@pytest.mark.parametrize("item, message", [
    ("train.env.scenario_dir=/no/such/folder", r"scenario directory /no/such/folder does not exist"),
    (f"train.env.scenario_dir={SCENARIOS}/hard", r"'hard_01_walled_in' needs 4 'cube' \(pool has 2\) slots; give the world a scene.object_pool"),  # the cpu pool is smaller
    ("train.env.scenario_fraction=1.5", r"scenario_fraction must be in \[0, 1\]"),
])
def test_training_scenarios_that_cannot_be_used_fail_by_name(item, message):
  key = r"train\.env\.scenario_dir=.* cannot be trained on: .*" if "dir" in item else ""
  with pytest.raises(ValueError, match=key + message):
    configs.get_config("cpu", [item], device_count=1)
  cfg = configs.get_config("cpu", [f"train.env.scenario_dir={SCENARIOS}/train_cpu", "train.env.scenario_fraction=0.25"],
                           device_count=1)
  assert cfg.train.env.scenario_fraction == 0.25


def test_the_paper_bank_fits_the_paper_runs_pool_and_not_the_whole_block_set():
  # experiments/gpu_run.sh's POOL (two each of cube, plank and pillar, one cylinder) against `paper`'s one of each.
  paper_bank = [f"train.env.scenario_dir={SCENARIOS}/train_paper",
                "train.env.scene.object_pool=('cube','plank','pillar','cylinder','cube','plank','pillar')"]
  assert configs.get_config("paper", paper_bank, device_count=1).train.env.scenario_dir.endswith("train_paper")
  with pytest.raises(ValueError, match=r"'train_p01_pillar_walls' needs 2 'cube' \(pool has 1\), 2 'pillar'"):
    configs.get_config("paper", paper_bank[:1], device_count=1)


def test_inward_exploratory_pushes_must_start_clear_of_the_push_surface_margin():
  inward = ["train.explore_radius=0.05", "train.explore_pushes_inward=True"]
  with pytest.raises(ValueError, match=r"train\.explore_push_clearance=0\.005 is below "
                                       r"train\.env\.push_surface_margin=0\.01"):
    configs.get_config("cpu", inward + ["train.explore_push_clearance=0.005"], device_count=1)
  with pytest.raises(ValueError, match=r"train\.explore_pushes_inward needs explore_radius > 0"):
    configs.get_config("cpu", ["train.explore_pushes_inward=True"], device_count=1)
  assert configs.get_config("cpu", inward, device_count=1).train.explore_pushes_inward


def test_an_explore_radius_under_half_a_pixel_fails_before_the_world_is_built():
  # The cpu world's pixel is 0.448 m / 64 = 7 mm: 3 mm would round to 0 pixels, i.e. uniform exploration.
  with pytest.raises(ValueError, match=r"train\.explore_radius=0\.003 m is under half of this world's pixel "
                                       r"\(0\.0070 m\)"):
    configs.get_config("cpu", ["train.explore_radius=0.003"], device_count=1)
  assert configs.get_config("cpu", ["train.explore_radius=0.004"], device_count=1).train.explore_radius == 0.004
