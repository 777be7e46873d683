set -u
args=(--suite compile --config paper --iters 5 --parts network_init,init --set train.num_scenes=256 --set "train.phases=((0, 3), (50, 7))" --set train.replay.capacity=4096 --set "train.env.scene.object_pool=('cube','plank','pillar','cylinder','cube','plank','pillar',)")
echo "before (388c72f networks) $(date +%T)"
(cd /tmp/s23/head && PYTHONPATH=/tmp/s23/head timeout 900 /work/main/.venv/bin/python -m experiments.bench "${args[@]}" --json /tmp/s23/compile_before.json 2>&1 | grep -v -i warp | grep -v '^ \|^{\|^}')
echo "after $(date +%T)"
(cd /work/main && timeout 900 .venv/bin/python -m experiments.bench "${args[@]}" --json /tmp/s23/compile_after.json 2>&1 | grep -v -i warp | grep -v '^ \|^{\|^}')
echo "done $(date +%T)"
