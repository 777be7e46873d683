"""The same trained parameters, evaluated greedily with and without the no-repeat rule (one-off attribution).

  python docs/results/cpu_train_repeats_2026-12-17/without_rule.py RUN_DIR

RUN_DIR: a finished `make train` (cpu) run folder. Restores its last checkpoint, rebuilds the trainer with
`train.avoid_repeats` False and runs `experiments.train.evaluate_policies` (greedy and random, the same comparison
the run's summary made with the rule on), printing both.
"""

import dataclasses
import json
import os
import sys

import jax

from experiments import configs as configs_lib
from experiments import evaluate as eval_cli
from experiments import train as train_cli
from mjx_grasp import checkpoint as ckpt
from mjx_grasp.agents import dqn

run_dir = sys.argv[1]
cfg = eval_cli.load_run_config(run_dir)
cfg = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, avoid_repeats=False))
trainer = dqn.make_train(cfg.train)
hparams = configs_lib.make_hparams(cfg, trainer.env)
template = trainer.init(jax.random.PRNGKey(cfg.seed), hparams)
state, _ = ckpt.restore_checkpoint(os.path.join(run_dir, "checkpoints"), target=template)
print("iteration", int(state.iteration))
out = train_cli.evaluate_policies(trainer, state, hparams, cfg.eval_iterations)
print("without the rule:", json.dumps(out))
with open(os.path.join(run_dir, "summary.json")) as f:
  s = json.load(f)
print("with the rule (the run's summary):", json.dumps({k: s[k] for k in ("eval_greedy", "eval_random_pixel")}))
