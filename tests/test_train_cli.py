"""The training command: SIGKILL + resume equals an uninterrupted run; the real-world smoke run; CLI errors.

The kill/resume test runs the trainer on the trivial world (tests/toy_world.py)
in subprocesses that share a persistent compilation cache, so only the first
one compiles. The smoke test trains the named ``smoke`` config on the MJX world.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

RUN_TOY = r"""
import sys, time
sys.path.insert(0, 'tests')
import jax
jax.config.update('jax_compilation_cache_dir', sys.argv[3])
jax.config.update('jax_persistent_cache_min_compile_time_secs', 0.0)
jax.config.update('jax_persistent_cache_min_entry_size_bytes', 0)
import dataclasses
from test_dqn import toy_run_config
from toy_world import ToyWorld
from experiments import train
cfg = dataclasses.replace(toy_run_config(num_iterations=8), eval_iterations=0, q_map_figures=0, keep_checkpoints=10)
delay = float(sys.argv[2])
train.run(cfg, sys.argv[1], env=ToyWorld(), on_chunk=lambda it: time.sleep(delay))
print('RUN_DONE')
"""


def _run_toy(out, cache, delay=0.0, **kw):
  return subprocess.Popen([sys.executable, "-c", RUN_TOY, str(out), str(delay), str(cache)], cwd=ROOT,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kw)


def _final_state(run_dir):
  from mjx_grasp import checkpoint as ckpt

  state, meta = ckpt.restore_checkpoint(os.path.join(run_dir, "checkpoints"), step=8)
  return state, meta


def test_sigkill_then_resume_equals_uninterrupted(tmp_path):
  cache = tmp_path / "jax_cache"
  full, killed = tmp_path / "full", tmp_path / "killed"
  p = _run_toy(full, cache)
  out, _ = p.communicate(timeout=400)
  assert p.returncode == 0 and "RUN_DONE" in out, out

  p = _run_toy(killed, cache, delay=5.0)
  deadline = time.time() + 300
  while not (killed / "checkpoints" / "step_00000002").exists():
    assert p.poll() is None, p.stdout.read()
    assert time.time() < deadline, "no checkpoint appeared"
    time.sleep(0.2)
  os.kill(p.pid, signal.SIGKILL)  # mid-run: sleeping between chunk 1 and chunk 2
  p.wait(timeout=30)
  from mjx_grasp import checkpoint as ckpt

  assert ckpt.latest_checkpoint_step(str(killed / "checkpoints")) == 2

  p = _run_toy(killed, cache)
  out, _ = p.communicate(timeout=400)
  assert p.returncode == 0 and "resumed toy" in out and "at iteration 2" in out, out

  a, _ = _final_state(str(full))
  b, _ = _final_state(str(killed))
  import jax

  for (path, x), y in zip(jax.tree_util.tree_flatten_with_path(a["params"])[0], jax.tree.leaves(b["params"])):
    np.testing.assert_array_equal(x, y, err_msg=jax.tree_util.keystr(path))
  for key in ("opt_state", "replay", "rng", "iteration"):
    for x, y in zip(jax.tree.leaves(a[key]), jax.tree.leaves(b[key])):
      np.testing.assert_array_equal(x, y, err_msg=key)
  rows_a = [json.loads(x) for x in open(full / "metrics.jsonl")]
  rows_b = [json.loads(x) for x in open(killed / "metrics.jsonl")]
  assert [r["iteration"] for r in rows_b] == list(range(8))
  assert rows_a == rows_b


def test_cli_rejects_bad_config_before_compiling(tmp_path):
  pytest.importorskip("mjx_grasp.push_grasp.env", reason="the MJX world (issue 2) has not landed yet")
  for item, key in (("lr=-1e-4", "hparams.learning_rate"), ("train.bogus=1", "bogus"),
                    ("hparams.epsilon_start=2", "epsilon_start")):
    t0 = time.time()
    out = subprocess.run([sys.executable, "-m", "experiments.train", "--config", "smoke", "--out",
                          str(tmp_path / "bad"), "--set", item], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2 and key in out.stderr, out.stderr
    assert not (tmp_path / "bad").exists()  # failed before writing (or compiling) anything


def test_cli_refuses_another_configs_run_folder_with_a_message(tmp_path, capsys):
  """An --out that holds another config's run: exit 2 and one line naming the difference, not a traceback."""
  from experiments import configs as configs_lib
  from experiments import train

  out = tmp_path / "run"
  (out / "checkpoints" / "step_00000002").mkdir(parents=True)
  stored = configs_lib.to_dict(configs_lib.get_config("smoke", ["train.num_scenes=4"]))
  (out / "config.json").write_text(json.dumps(stored))
  assert train.main(["--config", "smoke", "--out", str(out)]) == 2
  err = capsys.readouterr().err
  assert err.startswith("error: ") and "holds a run of a different config" in err and "num_scenes" in err, err


# The smoke config on the real MJX world (train -> checkpoint -> evaluate) is tests/test_evaluate.py.


def test_time_limit_stops_checkpointed_and_the_same_command_finishes(tmp_path):
  import dataclasses

  sys.path.insert(0, os.path.join(ROOT, "tests"))
  from test_dqn import toy_run_config
  from toy_world import ToyWorld

  from experiments import train
  from mjx_grasp import checkpoint as ckpt

  cfg = dataclasses.replace(toy_run_config(num_iterations=8), eval_iterations=0, q_map_figures=0, checkpoint_every=4)
  out = str(tmp_path / "run")
  summary = train.run(cfg, out, env=ToyWorld(), time_limit_s=1e-6, log=lambda s: None)
  # Stopped after the first chunk (2 iterations), off the checkpoint_every=4 grid, yet checkpointed.
  assert summary["stopped_early"] and summary["iterations"] == 2 and summary["iterations_planned"] == 8
  assert ckpt.latest_checkpoint_step(os.path.join(out, "checkpoints")) == 2
  # A run written by older code: a changed setting refuses to resume, naming it; a setting added since (missing
  # from the stored config) resumes with a warning naming it, since the run is the user's work.
  path = os.path.join(out, "config.json")
  with open(path) as f:
    stored = json.load(f)
  with open(path, "w") as f:
    json.dump({**stored, "checkpoint_every": 5}, f)
  with pytest.raises(ValueError, match=r"differs at checkpoint_every \(stored 5, now 4\)"):
    train.run(cfg, out, env=ToyWorld(), log=lambda s: None)
  with open(path, "w") as f:
    json.dump({k: v for k, v in stored.items() if k != "keep_checkpoints"}, f)
  # ... and a checkpoint written before the runner state had ``recent`` (the no-repeat memory) and the world's
  # ``truncated`` flag (a key inside the scenes' info dicts) resumes too.
  ckpt_dir = os.path.join(out, "checkpoints")
  old_state, meta = ckpt.restore_checkpoint(ckpt_dir, step=2)
  assert "recent" in old_state
  for part in (old_state["env_state"], old_state["failure"]["env_state"]):
    del part["info"]["truncated"]
  shutil.rmtree(os.path.join(ckpt_dir, "step_00000002"))
  ckpt.save_checkpoint(ckpt_dir, 2, {k: v for k, v in old_state.items() if k != "recent"}, meta)
  logs = []
  summary = train.run(cfg, out, env=ToyWorld(), log=logs.append)
  assert any("before the settings keep_checkpoints existed" in line for line in logs), logs
  assert any("before the runner state had recent, env_state.info.truncated, failure.env_state.info.truncated"
             in line for line in logs), logs
  assert not summary["stopped_early"] and summary["iterations"] == 8
  assert [json.loads(x)["iteration"] for x in open(os.path.join(out, "metrics.jsonl"))] == list(range(8))
