cd /work/main
.venv/bin/python -m experiments.sweep --config cpu --out /tmp/rs/neither2 --seeds 3 --lr 1e-3 > /tmp/rs/neither2.log 2>&1
.venv/bin/python -m experiments.sweep --config cpu --out /tmp/rs/both2 --seeds 3 --lr 1e-3 --set train.env.rest_steps=600 --set train.env.scene.drop_stack=overlapping > /tmp/rs/both2.log 2>&1
