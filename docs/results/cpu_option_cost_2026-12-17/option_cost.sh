#!/usr/bin/env bash
# The exploration options' cost in the end-to-end trainer: cpu config, off then on, one process each, same machine.
cd /work/main && . .venv/bin/activate
export MJX_GRASP_COMPILATION_CACHE=off
for variant in off on; do
  if [ $variant = on ]; then extra="--set train.explore_radius=0.05 --set train.explore_pushes_inward=True"; else extra=""; fi
  date -u +%H:%M:%S
  python -m experiments.bench --suite train --config cpu --iters 10 --repeats 3 --skip-env-only --skip-network-only \
    $extra --json /tmp/s20/option_cost_$variant.json 2>&1 | grep -v warp | tail -15
done
date -u +%H:%M:%S
