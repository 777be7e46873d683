"""A/B of the no-repeat rule on the `cpu` config's network-only chunk (forward, choice, replay, update; no physics):
the two trainers timed alternately, so that a drift of the shared machine hits both.

  python docs/results/repeats_mask_2026-12-17/network_ab.py [ROUNDS]
"""
import sys
import time

import jax

from experiments import configs as configs_lib
from mjx_grasp.agents import dqn

ITERS = 5
rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 4
trainers = {}
for rule in (True, False):
  cfg = configs_lib.get_config("cpu", [f"train.avoid_repeats={rule}", f"train.iterations_per_chunk={ITERS}"])
  trainer = dqn.make_train(cfg.train)
  hparams = configs_lib.make_hparams(cfg, trainer.env)
  state = trainer.init(jax.random.PRNGKey(cfg.seed), hparams)
  state, _ = trainer.learner_chunk(state, hparams)  # compile + warm-up
  jax.block_until_ready(state)
  trainers[rule] = [trainer, hparams, state, []]
for _ in range(rounds):
  for rule, entry in trainers.items():
    trainer, hparams, state, times = entry
    t0 = time.perf_counter()
    state, _ = trainer.learner_chunk(state, hparams)
    jax.block_until_ready(state)
    times.append((time.perf_counter() - t0) / ITERS)
    entry[2] = state
print("device:", jax.devices()[0].device_kind, "| jax", jax.__version__, f"| {ITERS} iterations per chunk")
for rule, (_, _, _, times) in trainers.items():
  print(f"avoid_repeats={rule}: s per iteration, best {min(times):.3f}, all "
        + " ".join(f"{t:.3f}" for t in times))
