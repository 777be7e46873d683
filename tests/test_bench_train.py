"""The end-to-end trainer benchmark (``--suite train``, the GPU programme's first call) on the trivial world: every
part it times runs, and its figures are consistent with one another."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

sys.path.insert(0, os.path.dirname(__file__))
from test_dqn import toy_run_config  # noqa: E402
from toy_world import ToyWorld  # noqa: E402

from experiments.benchmarks import train as bench_train  # noqa: E402
from mjx_grasp.agents import dqn  # noqa: E402


def test_train_benchmark_times_each_part_on_the_toy_world(tmp_path):
  parser = argparse.ArgumentParser()
  parser.add_argument("--json")  # experiments.bench adds it for every suite
  bench_train.add_arguments(parser)
  path = tmp_path / "bench.json"
  args = parser.parse_args(["--iters", "2", "--repeats", "1", "--set", "train.explore_radius=0.02",
                            "--json", str(path)])
  cfg = toy_run_config(iterations_per_chunk=args.iters, num_iterations=args.iters)
  result = bench_train.measure(cfg, dqn.make_train(cfg.train, env=ToyWorld()), args)

  # ``run`` applies the --set overrides to the named config (``chunk_config``); the result names them, so that two
  # results say which settings they differ in.
  assert result["overrides"] == ["train.explore_radius=0.02"]
  assert result["scenes"] == cfg.train.num_scenes and result["iterations_per_chunk"] == 2
  for part in ("end_to_end", "network_only", "env_only"):
    figures = result[part]
    assert figures["actions_per_s"] > 0 and figures["compile_s"] > 0, part
    assert math.isclose(figures["actions_per_s"] * figures["s_per_iteration"], cfg.train.num_scenes), part
  # Each share is its part's time per iteration over the whole chunk's.
  for name in ("network", "env"):
    assert math.isclose(result[f"share_{name}"],
                        result[f"{name}_only"]["s_per_iteration"] / result["end_to_end"]["s_per_iteration"])
  assert result["replay_bytes"] > 0 and result["init_s_incl_compile"] >= result["init_compile_s"] > 0
  # The file written part by part (kept if a run is stopped at its time limit) holds every part.
  written = json.loads(path.read_text())
  assert written["partial"] and {"end_to_end", "network_only", "env_only"} <= set(written)
  assert written["device"]["platform"] == "cpu"


def test_bad_benchmark_arguments_print_one_error_line(capsys):
  from experiments import bench

  assert bench.main(["--suite", "train", "--config", "bogus"]) == 2
  err = capsys.readouterr().err
  assert err.startswith("error: unknown config 'bogus'") and "Traceback" not in err, err


def test_a_dependencys_value_error_keeps_its_traceback():
  """Only this repository's input checks become one error line; a ValueError from JAX itself is re-raised."""
  import jax.numpy as jnp
  import pytest

  from experiments import bench

  with pytest.raises(ValueError) as info:
    jnp.split(jnp.ones(5), 2)
  assert not bench._raised_here(info.value)
  with pytest.raises(ValueError) as info:
    _check_like_a_suite()
  assert bench._raised_here(info.value)


def _check_like_a_suite():
  raise ValueError("--iters must be >= 1")
