#!/usr/bin/env bash
# Timestep probe (CPU, 2 cores): does a 4 ms physics step with every primitive duration halved keep grasps working,
# and what does one physics step cost? Run from the repo root: bash docs/results/timestep_probe_2026-12-22/probe.sh
# Commands run one at a time (the CPU has 2 cores). Each writes its JSON + log into this folder.
set -u
cd "$(dirname "$0")/../../.."
D=docs/results/timestep_probe_2026-12-22
PY=.venv/bin/python
run() {  # run NAME CMD...: stdout+stderr to NAME.log, exit code and wall time appended
  local name=$1; shift
  echo "[probe] $(date -u +%FT%TZ) start $name: $*" | tee -a "$D/probe.log"
  local t0=$(date +%s)
  "$@" >"$D/$name.log" 2>&1
  local rc=$?
  echo "[probe] $(date -u +%FT%TZ) end $name rc=$rc wall=$(( $(date +%s) - t0 ))s" | tee -a "$D/probe.log"
}
step=${1:-all}
# 1. grasp oracle, baseline (2 ms, default durations) and variant (4 ms, every duration halved)
if [[ $step == all || $step == base ]]; then
  run oracle_base $PY -m experiments.oracle --trials 20 --json $D/base.json
fi
if [[ $step == all || $step == dt4 ]]; then
  run oracle_dt4 $PY -m experiments.oracle --trials 20 --set scene.timestep=0.004 \
    --set "primitives.grasp_steps=(55, 25, 55, 15)" --set "primitives.push_steps=(55, 75, 15, 5)" --json $D/dt4.json
fi
# 2. per-step cost, default vs 4 ms
if [[ $step == all || $step == physics ]]; then
  run physics $PY -m experiments.bench --suite physics --batch 16 --variants "default;timestep=0.004" --json $D/physics.json
fi
# 3. only if the 4 ms variant failed a shape: 3 ms with durations x 2/3 (rounded)
if [[ $step == dt3 ]]; then
  run oracle_dt3 $PY -m experiments.oracle --trials 20 --set scene.timestep=0.003 \
    --set "primitives.grasp_steps=(73, 33, 73, 20)" --set "primitives.push_steps=(73, 100, 20, 7)" --json $D/dt3.json
fi
# 4. follow-ups (arch failed 1/20 at 4 ms): per-trial arch outcomes, and a second, larger sample (seed 1, 60 trials)
if [[ $step == arch ]]; then
  run arch_trials_seed0 $PY $D/arch_trials.py --json $D/arch_trials_seed0.json
  run arch_trials_seed0_dt4_settle30 $PY $D/arch_trials.py --variants dt4 --settle 30 --json $D/arch_trials_seed0_dt4_settle30.json
  run arch_trials_seed1_n60 $PY $D/arch_trials.py --seed 1 --trials 60 --json $D/arch_trials_seed1_n60.json
fi
if [[ $step == dt4_seed1 ]]; then
  run oracle_dt4_seed1_n60 $PY -m experiments.oracle --trials 60 --seed 1 --set scene.timestep=0.004 \
    --set "primitives.grasp_steps=(55, 25, 55, 15)" --set "primitives.push_steps=(55, 75, 15, 5)" --json $D/dt4_seed1_n60.json
fi
if [[ $step == dt3_seed1 ]]; then
  run oracle_dt3_seed1_n60 $PY -m experiments.oracle --trials 60 --seed 1 --set scene.timestep=0.003 \
    --set "primitives.grasp_steps=(73, 33, 73, 20)" --set "primitives.push_steps=(73, 100, 20, 7)" --json $D/dt3_seed1_n60.json
fi
# 5. the per-step cost again, variants in the other order (order / noise check)
if [[ $step == physics_rev ]]; then
  run physics_rev $PY -m experiments.bench --suite physics --batch 16 --variants "timestep=0.004;default" --json $D/physics_rev.json
fi
if [[ $step == hc ]]; then  # half_cylinder failed 3/60 at 4 ms (seed 1): the same trials at 2 ms and 3 ms
  run hc_trials_seed1_n60 $PY $D/arch_trials.py --shape half_cylinder --seed 1 --trials 60 --variants base,dt4,dt3 --json $D/hc_trials_seed1_n60.json
fi
if [[ $step == arch_dt3 ]]; then  # arch failed 1/60 at 3 ms (seed 1): which trial
  run arch_trials_seed1_n60_dt3 $PY $D/arch_trials.py --seed 1 --trials 60 --variants dt3 --json $D/arch_trials_seed1_n60_dt3.json
fi
