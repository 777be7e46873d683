import sys, time, jax, jax.numpy as jnp, numpy as np
from networks.q_maps import QNetConfig, make_q_network
arch, streams = sys.argv[1], sys.argv[2]
cfg = QNetConfig(arch=arch, compute_dtype="bfloat16", cam=(arch == "resnet50"), streams=streams)
net = make_q_network(cfg, 224)
key = jax.random.PRNGKey(0)
def timed(name, f, *a):
  t0 = time.perf_counter(); lo = jax.jit(f).lower(*a); t1 = time.perf_counter(); c = lo.compile(); t2 = time.perf_counter()
  out = jax.block_until_ready(c(*a)); t3 = time.perf_counter()
  print(f"{name}: lower {t1-t0:.1f} s, compile {t2-t1:.1f} s, run {t3-t2:.2f} s", flush=True)
  return out
abstract = jax.eval_shape(net.init, key)
leaves = jax.tree.leaves(abstract)
print(arch, streams, len(leaves), "leaves", sum(int(np.prod(l.shape)) for l in leaves), "params", flush=True)
if "cur" in sys.argv: timed("current init", net.init, key)
shapes = [l.shape for l in leaves]
def per_leaf(key):
  k = jax.random.wrap_key_data(jax.random.bits(key, (4,), jnp.uint32), impl="rbg")
  ks = jax.random.split(k, len(shapes))
  return [jax.random.normal(kk, s) for kk, s in zip(ks, shapes)]
def flat(key):
  k = jax.random.wrap_key_data(jax.random.bits(key, (4,), jnp.uint32), impl="rbg")
  sizes = [int(np.prod(s)) for s in shapes]
  z = jax.random.normal(k, (sum(sizes),))
  offs = np.cumsum([0] + sizes)
  return [z[o:o + n].reshape(s) for o, n, s in zip(offs[:-1], sizes, shapes)]
timed("per-leaf normal draws", per_leaf, key)
timed("one flat draw, sliced", flat, key)
