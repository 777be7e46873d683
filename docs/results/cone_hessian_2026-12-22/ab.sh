#!/usr/bin/env bash
# MJX's dense elliptic-cone Newton Hessian (MJX_GRASP_DENSE_CONE_HESSIAN=1) against the library's blocked one,
# one process after the other on the same machine with nothing else running: the env suite (settling, physics,
# primitives at 16 scenes of the 7-slot pool) and the cpu config's end-to-end trainer (actions/s).
# Run from the repository root: bash docs/results/cone_hessian_2026-12-22/ab.sh OUT_DIR
set -u
out=${1:?output folder}
mkdir -p "$out"
POOL=cube,plank,pillar,cylinder,cube,plank,pillar
for mode in dense blocked; do
  if [ $mode = dense ]; then export MJX_GRASP_DENSE_CONE_HESSIAN=1; else unset MJX_GRASP_DENSE_CONE_HESSIAN; fi
  .venv/bin/python -m experiments.bench --suite env --batch 16 --pool $POOL --json "$out/env_$mode.json" \
    > "$out/env_$mode.log" 2>&1
  .venv/bin/python -m experiments.bench --suite train --config cpu --iters 5 --skip-env-only --skip-network-only \
    --json "$out/train_cpu_$mode.json" > "$out/train_cpu_$mode.log" 2>&1
done
