import sys, pickle, jax, numpy as np
from experiments import configs
from networks.q_maps import make_q_network
cfg = configs.cpu()
net = make_q_network(cfg.train.network, 64)
out = {}
for seed in range(8):
  v = jax.jit(net.init)(jax.random.PRNGKey(seed))
  flat = jax.tree_util.tree_flatten_with_path(v["params"])[0]
  out[seed] = {jax.tree_util.keystr(p): np.asarray(x) for p, x in flat}
pickle.dump(out, open(sys.argv[1], "wb"))
