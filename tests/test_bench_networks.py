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
  progress = [line for line in capsys.readouterr().out.splitlines() if line.startswith("[bench networks float32]")]
  assert [line.split("] ")[1].split(" ")[0] for line in progress[:4]] == ["tiny", "initialised", "inference", "SGD"]
  assert len(progress) == 5 and progress[4].endswith("ms per SGD step of 2 scene(s)")
