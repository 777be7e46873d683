cd /work/main
for s in 1 2 3; do
  start=$(date +%s)
  .venv/bin/python -m experiments.train --config cpu --out /tmp/s23/seed_$s --set seed=$s > /tmp/s23/seed_$s.log 2>&1
  echo "seed $s rc=$? wall=$(( $(date +%s) - start ))s $(date -u +%T)" >> /tmp/s23/seeds.log
done
