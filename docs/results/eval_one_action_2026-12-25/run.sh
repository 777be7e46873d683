set -e
cd /work/main
export MJX_GRASP_COMPILATION_CACHE=off
python -m experiments.train --config smoke --out /tmp/evtime/smoke > /tmp/evtime/train.log 2>&1
for a in 2 1 2 1; do
  s=$(date +%s.%N)
  python -m experiments.evaluate --checkpoint /tmp/evtime/smoke --scenarios tests/data/scenarios --trials 2 --max-actions $a --out /tmp/evtime/eval_$a.json > /tmp/evtime/eval_$a.log 2>&1
  e=$(date +%s.%N)
  echo "max_actions=$a wall $(python -c "print(round($e-$s,1))") s" >> /tmp/evtime/times.txt
done
echo done >> /tmp/evtime/times.txt
