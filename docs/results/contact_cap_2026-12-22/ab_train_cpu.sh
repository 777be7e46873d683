#!/usr/bin/env bash
# The contact cap on the cpu config's end-to-end trainer: how many contacts touch in its world (4 objects of the
# cube, cube, plank, cylinder pool: 80 candidates), then actions/s with all contacts and with the 48 deepest, one
# process after the other on the same machine with nothing else running.
# Run from the repository root: bash docs/results/contact_cap_2026-12-22/ab_train_cpu.sh OUT_DIR
set -u
out=${1:?output folder}
mkdir -p "$out"
.venv/bin/python docs/results/contact_cap_2026-12-22/touching_probe.py --pool cube,cube,plank,cylinder --objects 4 \
  --batch 16 --primitives 4 --json "$out/touching_cpu_pool.json" > "$out/touching_cpu_pool.log" 2>&1
for cap in none 48; do
  .venv/bin/python -m experiments.bench --suite train --config cpu --iters 5 --skip-env-only --skip-network-only \
    --set train.env.scene.max_contacts=$cap --json "$out/train_cpu_cap_$cap.json" > "$out/train_cpu_cap_$cap.log" 2>&1
done
