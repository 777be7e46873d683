"""Times the cpu config's network-only chunk (rule on), 4 chunks of 5 iterations after a warm-up."""
import time, jax
from experiments import configs as configs_lib
from mjx_grasp.agents import dqn
cfg = configs_lib.get_config("cpu", ["train.iterations_per_chunk=5"])
tr = dqn.make_train(cfg.train)
hp = configs_lib.make_hparams(cfg, tr.env)
s = tr.init(jax.random.PRNGKey(cfg.seed), hp)
s, _ = tr.learner_chunk(s, hp); jax.block_until_ready(s)
ts = []
for _ in range(4):
  t0 = time.perf_counter(); s, _ = tr.learner_chunk(s, hp); jax.block_until_ready(s); ts.append((time.perf_counter() - t0) / 5)
import mjx_grasp; print("RESULT", mjx_grasp.__file__, " ".join(f"{t:.3f}" for t in ts))
