#!/usr/bin/env bash
# Solver-iterations probe (CPU, 2 cores): how many Newton iterations do our scenes use, do fewer keep the grasps,
# and what does a physics step cost at each setting? Run from anywhere: bash docs/results/solver_iterations_probe_2026-12-22/probe.sh [STEP]
# Commands run one at a time (the CPU has 2 cores). Each writes its JSON + log into this folder.
set -u
cd "$(dirname "$0")/../../.."
D=docs/results/solver_iterations_probe_2026-12-22
PY=.venv/bin/python
run() {  # run NAME CMD...: stdout+stderr to NAME.log, exit code and wall time appended to probe.log
  local name=$1; shift
  echo "[probe] $(date -u +%FT%TZ) start $name: $*" | tee -a "$D/probe.log"
  local t0=$(date +%s)
  "$@" >"$D/$name.log" 2>&1
  local rc=$?
  echo "[probe] $(date -u +%FT%TZ) end $name rc=$rc wall=$(( $(date +%s) - t0 ))s" | tee -a "$D/probe.log"
}
step=${1:-all}
# 1. grasp oracle, seed 0, 20 trials per shape, all 8 shapes: default (Newton 5 / ls 6) and three reduced settings
if [[ $step == all || $step == oracle_default ]]; then
  run oracle_default $PY -m experiments.oracle --trials 20 --seed 0 --json $D/oracle_default.json
fi
if [[ $step == all || $step == oracle_it3 ]]; then
  run oracle_it3 $PY -m experiments.oracle --trials 20 --seed 0 --set scene.iterations=3 --json $D/oracle_it3.json
fi
# iterations=3 already lost grasps on most shapes, so (time: the CPU was shared with a CI run) iterations=2 and
# iterations=3 + ls_iterations=3 ran on 4 shapes only, the oracle's own trials of them (trials.py: experiments.oracle's
# make_trial and seeding; a --shapes subset of the oracle would renumber the shapes and draw other trials):
# arch, plank and pillar (it3's three worst) and cube
FOUR=arch,plank,pillar,cube
if [[ $step == all || $step == oracle_it2 ]]; then
  run oracle_it2 $PY $D/trials.py --shape $FOUR --variants it2 --json $D/oracle_it2.json
fi
if [[ $step == all || $step == oracle_it3_ls3 ]]; then
  run oracle_it3_ls3 $PY $D/trials.py --shape $FOUR --variants it3_ls3 --json $D/oracle_it3_ls3.json
fi
# per-trial outcomes (gap, rise, tool error) of the arch, default vs iterations=3: how the grasps fail
if [[ $step == all || $step == arch_trials ]]; then
  run arch_trials $PY $D/trials.py --shape arch --variants base,it3 --json $D/arch_trials.json
fi
# 2. solver iterations per physics step (settle, push, grasp in 7-object clutter; single-shape oracle grasps)
if [[ $step == all || $step == niter ]]; then
  run niter $PY $D/niter_probe.py --json $D/niter.json
fi
# 2b. the clutter again after the env's 300 settling steps (EnvConfig.settle_steps; the bench's 200 left piles moving)
if [[ $step == all || $step == niter_settle300 ]]; then
  run niter_settle300 $PY $D/niter_probe.py --settle 300 --shapes --json $D/niter_settle300.json
fi
# 3. per-step cost: the physics bench's own timing (experiments/benchmarks/physics.py), solver + rollout stages only
#    (time), the four settings in one process, then in the reverse order
V="default;iterations=3;iterations=2;iterations=3,ls_iterations=3"
VREV="iterations=3,ls_iterations=3;iterations=2;iterations=3;default"
POOL=cube,plank,pillar,cylinder,cube,plank,pillar
if [[ $step == all || $step == physics ]]; then
  run physics $PY $D/physics_stages.py --stages solver --batch 16 --pool $POOL --variants "$V" --json $D/physics.json
fi
if [[ $step == all || $step == physics_rev ]]; then
  run physics_rev $PY $D/physics_stages.py --stages solver --batch 16 --pool $POOL --variants "$VREV" --json $D/physics_rev.json
fi
# 4. follow-up (iterations=3 failed): iterations=4 on the two shapes it3 hurt most (arch, pillar), the oracle's trials
if [[ $step == all || $step == it4 ]]; then
  run it4_trials $PY $D/trials.py --shape arch,pillar --variants it4 --json $D/it4_trials.json
fi
# 3b. the per-step cost with every variant timed on the same settled states (settled with the default solver): the
#     bench settles each variant with its own physics, and at iterations <= 3 its piles kept far fewer touching contacts
if [[ $step == all || $step == physics_same_state ]]; then
  run physics_same_state $PY $D/physics_stages.py --settle-default --stages solver --batch 16 --pool $POOL --variants "$V" \
    --json $D/physics_same_state.json
fi
