"""The Q-network benchmark (``--suite networks``) on the tiny trunk: every figure it reports, and a progress line as
each part finishes (so that a device call cut off by its time limit still shows where the time went)."""

from __future__ import annotations

import json

from experiments import bench


def test_networks_benchmark_reports_inference_and_sgd_figures_with_progress(tmp_path, capsys):
  out = tmp_path / "networks.json"
  assert bench.main(["--suite", "networks", "--arch", "tiny", "--resolution", "32", "--batch", "2", "--iters", "1",
                     "--warmup", "0", "--dtype", "float32", "--json", str(out)]) == 0
  result = json.loads(out.read_text())
  assert result["config"]["arch"] == "tiny" and result["config"]["batch"] == 2
  figures = result["results"]["float32"]
  assert figures["params"] > 0 and figures["init_s"] > 0 and figures["infer_compile_s"] > 0
  assert figures["infer_ms_per_call"] > 0 and figures["inferences_per_s"] > 0
  assert figures["gflops_per_inference"] > 0 and figures["flops_source"] == "jaxpr"
  assert figures["sgd_ms_per_step"] > 0 and figures["sgd_batch_scenes"] == 2
  assert 0 < figures["train_lower_s"] <= figures["train_compile_s"]
  progress = [line.split("] ")[1] for line in capsys.readouterr().out.splitlines()
              if line.startswith("[bench networks float32]")]
  # A line before each slow part of the SGD step too: a call cut off in a minutes-long compile says which part.
  assert [line.split(" ")[0] for line in progress[:4]] == ["tiny", "initialised", "inference", "rotation"]
  assert [line.split(";")[0].split(" in ")[0] for line in progress[4:8]] == [
      "SGD step: counting its FLOPs ...", "SGD step: counted", "SGD step: lowered", "SGD step compiled"]
  assert len(progress) == 9 and progress[8].endswith("ms per SGD step of 2 scene(s)")
  assert figures["rotation_resample_ms_per_call"] > 0 and "breakdown_ms_per_call" not in figures


def test_networks_benchmark_can_time_the_sgd_step_alone(tmp_path, capsys):
  out = tmp_path / "networks.json"
  assert bench.main(["--suite", "networks", "--arch", "tiny", "--resolution", "32", "--batch", "1", "--iters", "1",
                     "--warmup", "0", "--dtype", "float32", "--skip-inference", "--json", str(out)]) == 0
  result = json.loads(out.read_text())
  figures = result["results"]["float32"]
  assert result["config"]["skip_inference"] and figures["sgd_ms_per_step"] > 0 and figures["params"] > 0
  assert not {"infer_ms_per_call", "infer_compile_s", "rotation_resample_ms_per_call"} & set(figures)
  assert "compiling inference" not in capsys.readouterr().out
  refusals = {"--skip-train": "--skip-train skips it: nothing would be left to measure",
              "--breakdown": "--breakdown times the acting pass's parts"}
  for conflict, why in refusals.items():  # refused before anything is built
    assert bench.main(["--suite", "networks", "--arch", "tiny", "--resolution", "32", "--skip-inference",
                       conflict]) == 2
    err = capsys.readouterr().err
    assert "--skip-inference measures the SGD step alone" in err and why in err and "drop one of them" in err


def test_networks_breakdown_times_each_part_of_the_acting_pass(tmp_path):
  out = tmp_path / "networks.json"
  assert bench.main(["--suite", "networks", "--arch", "tiny", "--resolution", "32", "--batch", "1", "--iters", "1",
                     "--warmup", "0", "--dtype", "float32", "--skip-train", "--breakdown", "--json", str(out)]) == 0
  figures = json.loads(out.read_text())["results"]["float32"]
  parts = figures["breakdown_ms_per_call"]
  assert set(parts) == {"rotate_in_ms", "rotate_back_ms", "trunks_heads_as_configured_ms", "trunks_heads_no_cam_ms",
                        "trunks_heads_no_norm_ms", "trunks_heads_no_norm_no_cam_ms"}
  assert all(ms > 0 for ms in parts.values())
  # The parts are rounded to 3 decimals each, the sum before rounding.
  assert abs(figures["rotation_resample_ms_per_call"] - parts["rotate_in_ms"] - parts["rotate_back_ms"]) <= 0.002
  assert set(figures["breakdown_shares"]) == {"rotation", "trunks_heads", "norm_of_trunks_heads",
                                              "cam_of_trunks_heads"}
  assert "sgd_ms_per_step" not in figures
  # Each variant is the network it names: CAM and the norms carry parameters, so removing them removes those.
  params = figures["breakdown_params"]
  assert params["as_configured"] == figures["params"]
  assert params["no_norm_no_cam"] < min(params["no_cam"], params["no_norm"])
  assert max(params["no_cam"], params["no_norm"]) < params["as_configured"]
