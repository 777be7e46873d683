import sys, time, jax, jax.numpy as jnp, numpy as np
from networks.q_maps import QNetConfig, make_q_network
arch, streams = sys.argv[1], sys.argv[2]
cfg = QNetConfig(arch=arch, compute_dtype="bfloat16", cam=(arch != "densenet121"), streams=streams)
net = make_q_network(cfg, 224)
key = jax.random.PRNGKey(0)
t0 = time.perf_counter(); lo = jax.jit(net.init).lower(key); t1 = time.perf_counter(); c = lo.compile(); t2 = time.perf_counter()
v = jax.block_until_ready(c(key)); t3 = time.perf_counter()
print(f"{arch} {streams} init: lower {t1-t0:.1f} s, compile {t2-t1:.1f} s, run {t3-t2:.2f} s", flush=True)
v2 = jax.jit(net.init)(key)
print("same key same params:", all(bool(jnp.array_equal(a, b)) for a, b in zip(jax.tree.leaves(v), jax.tree.leaves(v2))))
