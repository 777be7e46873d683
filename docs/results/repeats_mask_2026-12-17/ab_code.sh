# Usage: git worktree add /tmp/base 5e1b09b; BASE=/tmp/base bash ab_code.sh  (from the repository root)
# Alternates the two trees' network-only timing (net_one.py), each imported from its own tree.
here=$(pwd)
for round in 1 2; do
  for tree in "$BASE" "$here"; do
    echo "$tree $(cd "$tree" && PYTHONPATH="$tree" "$here/.venv/bin/python" "$here/docs/results/repeats_mask_2026-12-17/net_one.py" 2>&1 | grep RESULT)"
  done
done
