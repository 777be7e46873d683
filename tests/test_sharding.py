"""Scale-out through jax.sharding: the same run on 1 and on 4 (forced CPU) devices gives the same result.

Each run is a subprocess because the device count is fixed when jax starts. The learner is the real trainer with
the tiny Q-network on the trivial heightmap world (tests/toy_world.py), so the comparison is about the sharding of
the scene batch, not about MJX.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

RUN = r"""
import json, sys
sys.path.insert(0, 'tests')
import jax, numpy as np
from test_dqn import toy_run_config
from toy_world import ToyWorld
from experiments import configs
from mjx_grasp.agents import dqn
cfg = toy_run_config(num_scenes=4, num_iterations=4)
env = ToyWorld()
tr = dqn.make_train(cfg.train, env=env)
hp = configs.make_hparams(cfg, env)
s = tr.init(jax.random.PRNGKey(7), hp)
jax.block_until_ready(s)
# XLA compiles per chunk, counted through jax's public monitoring events.
compiles = []
jax.monitoring.register_event_duration_secs_listener(
    lambda event, secs, **kw: compiles.append(event) if event == '/jax/core/compile/backend_compile_duration' else None)
chunk_compiles = []
for _ in range(2):
  before = len(compiles)
  s, m = tr.run_chunk(s, hp)
  jax.block_until_ready(s)
  chunk_compiles.append(len(compiles) - before)
leaf = s.env_state.centres
params = [np.asarray(x, np.float64).ravel() for x in jax.tree.leaves(s.params)]
print("RESULT" + json.dumps({
    "devices": jax.device_count(),
    "shards": len(leaf.sharding.device_set),
    "params": np.concatenate(params).tolist(),
    "centres": np.asarray(leaf).tolist(),
    "loss": np.asarray(m["loss"]).tolist(),
    "chunk_compiles": chunk_compiles,
}))
"""


def _run(devices: int) -> dict:
  env = dict(os.environ, XLA_FLAGS=f"--xla_force_host_platform_device_count={devices}", JAX_PLATFORMS="cpu")
  out = subprocess.run([sys.executable, "-c", RUN], cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
  lines = [x for x in out.stdout.splitlines() if x.startswith("RESULT")]
  assert lines, out.stdout + out.stderr
  return json.loads(lines[-1][len("RESULT"):])


def test_sharded_and_unsharded_runs_agree():
  one, four = _run(1), _run(4)
  assert one["devices"] == 1 and four["devices"] == 4
  assert four["shards"] == 4  # the scene batch really is split over the 4 devices
  # A chunk's output has its input's shardings, so the second chunk reuses the first one's compile.
  assert one["chunk_compiles"][0] > 0 and four["chunk_compiles"][0] > 0  # the counter sees the first compile
  assert one["chunk_compiles"][1] == 0 and four["chunk_compiles"][1] == 0
  np.testing.assert_array_equal(one["centres"], four["centres"])  # same scenes, same actions
  np.testing.assert_allclose(one["loss"], four["loss"], rtol=1e-4, atol=1e-6)
  np.testing.assert_allclose(one["params"], four["params"], rtol=1e-4, atol=1e-6)
