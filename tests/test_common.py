"""The command-line tools' shared helpers: the persistent compilation cache (where it goes, how it is turned off,
that it is used; each case in a subprocess, as JAX reads its cache settings once per process) and the time limit.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

PROBE = r"""
import jax, jax.numpy as jnp
from experiments.common import enable_compilation_cache
jax.config.update('jax_persistent_cache_min_compile_time_secs', 0.0)
print('DIR', enable_compilation_cache())
jax.jit(lambda x: jnp.sin(x) * 2.0 + 1.0)(jnp.ones(7)).block_until_ready()
"""


def _probe(tmp_path, **env_vars):
  env = {k: v for k, v in os.environ.items() if k not in ("MJX_GRASP_COMPILATION_CACHE", "JAX_COMPILATION_CACHE_DIR",
                                                         "XDG_CACHE_HOME")}
  env.update(env_vars, XDG_CACHE_HOME=str(tmp_path / "xdg"))
  out = subprocess.run([sys.executable, "-c", PROBE], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120,
                       check=True)
  return next(line.split(" ", 1)[1] for line in out.stdout.splitlines() if line.startswith("DIR "))


def test_cache_defaults_to_the_user_cache_folder_and_stores_programs(tmp_path):
  folder = _probe(tmp_path)
  assert folder == str(tmp_path / "xdg" / "mjx_grasp" / "jax")
  assert os.listdir(folder), "the compiled program was not written to the cache"


def test_cache_folder_can_be_chosen_or_turned_off(tmp_path):
  assert _probe(tmp_path, MJX_GRASP_COMPILATION_CACHE=str(tmp_path / "mine")) == str(tmp_path / "mine")
  assert os.listdir(tmp_path / "mine")
  assert _probe(tmp_path, JAX_COMPILATION_CACHE_DIR=str(tmp_path / "jax_own")) == str(tmp_path / "jax_own")
  assert _probe(tmp_path, MJX_GRASP_COMPILATION_CACHE="off") == "None"
  assert not (tmp_path / "xdg").exists()  # off means nothing written anywhere


def test_progress_line_names_the_run_state_and_marks_the_compiling_chunk():
  import numpy as np

  from experiments.common import format_eta, progress_line

  metrics = {"loss": np.array([0.2, 0.4]), "epsilon": np.array([0.5, 0.5]), "grasp_success": np.array([0.0, 1.0]),
             "target_success": np.array([0.0, 0.5]), "push_ratio": np.array([0.25, 0.25]),
             "physics_failures": np.array([0, 1])}
  line = progress_line("train", 20, 100, 12.5, 3725.0, metrics, includes_compile=True)
  assert line.startswith("[train] it 20/100  12.5 actions/s  ETA 1:02:05  loss 0.3000")
  assert "grasp 0.50  target 0.25  push/grasp 0.25/0.75  physics failures 1" in line
  assert line.endswith("(rate and ETA include the compile)")
  assert "compile" not in progress_line("train", 30, 100, 12.5, 0.0, {**metrics, "physics_failures": np.zeros(2)})
  assert "contact cap" not in line
  capped = progress_line("train", 30, 100, 12.5, 0.0, {**metrics, "contacts_saturated": np.array([2.0, 1.0])})
  assert "contact cap reached in 3 actions (raise train.env.scene.max_contacts)" in capped
  assert format_eta(-5) == "0:00:00"


def test_failure_warning_names_only_the_kinds_of_failure_that_occurred():
  from experiments.common import failure_warning
  from mjx_grasp.agents.dqn import FAILURE_REASONS

  physics, loss = FAILURE_REASONS[2], FAILURE_REASONS[1]
  only_physics = failure_warning("sweep", {0: physics, 3: physics})
  assert only_physics.startswith("[sweep] warning: first failure of runs {0: ")
  assert "undone and not learned from" in only_physics and "parameters are lost" not in only_physics
  only_loss = failure_warning("sweep", {1: loss})
  assert "parameters are lost" in only_loss and "undone" not in only_loss
  both = failure_warning("sweep", {0: loss, 1: physics, 2: loss})
  assert both.index("parameters are lost") < both.index("undone")  # in the order the runs name them, once each
  assert both.count("parameters are lost") == 1


def test_a_time_limit_stops_before_the_chunk_that_would_pass_it():
  from experiments.common import next_chunk_would_overrun

  t0 = time.time() - 5.0  # 5 s spent (setup and compile count)
  assert not next_chunk_would_overrun(None, t0, 1e9)
  assert not next_chunk_would_overrun(10.0, t0, 3.0)  # 5 + 3 < 10: one more chunk fits
  assert next_chunk_would_overrun(10.0, t0, 6.0)  # 5 + 6 > 10
  assert next_chunk_would_overrun(10.0, t0, 3.0, after_s=3.0)  # with the checkpoint write after it
  assert not next_chunk_would_overrun(10.0, t0, None)  # only the compile-laden first chunk known: no forecast
  assert next_chunk_would_overrun(4.0, t0, None)  # already past it
