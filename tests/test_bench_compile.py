"""The compile-time breakdown benchmark (``--suite compile``) on the smoke config's cheapest parts."""

from __future__ import annotations

import json

import jax
import pytest

from experiments import bench


def test_compile_breakdown_compiles_each_part_and_writes_its_seconds(tmp_path):
  out = tmp_path / "compile.json"
  cache_setting = jax.config.jax_enable_compilation_cache
  assert bench.main(["--suite", "compile", "--config", "smoke", "--parts", "network_init,q_maps,learner_chunk",
                     "--json", str(out)]) == 0
  result = json.loads(out.read_text())
  assert result["suite"] == "compile" and result["device"]["platform"] == "cpu"
  assert list(result["parts"]) == ["network_init", "q_maps", "learner_chunk"]
  for name, part in result["parts"].items():
    assert part["lower_s"] > 0 and part["compile_s"] > 0, name
  assert result["scenes"] == 2 and result["object_pool"] == ["cube", "plank"]
  assert jax.config.jax_enable_compilation_cache == cache_setting  # bypassed for the benchmark only


def test_compile_breakdown_names_an_unknown_part():
  with pytest.raises(SystemExit, match="unknown.*'physics'.*network_init"):
    bench.main(["--suite", "compile", "--config", "smoke", "--parts", "physics"])


def test_compile_breakdown_runs_each_part_when_asked(tmp_path):
  out = tmp_path / "compile.json"
  assert bench.main(["--suite", "compile", "--config", "smoke", "--parts", "network_init,q_maps", "--run",
                     "--json", str(out)]) == 0
  parts = json.loads(out.read_text())["parts"]
  for name, part in parts.items():  # both are fast: each is run twice
    assert part["first_run_s"] > 0 and part["second_run_s"] > 0, name


def test_compile_breakdown_runs_a_chunk_only_after_init():
  with pytest.raises(SystemExit, match="learner_chunk runs on init's state"):
    bench.main(["--suite", "compile", "--config", "smoke", "--parts", "network_init,learner_chunk", "--run"])
