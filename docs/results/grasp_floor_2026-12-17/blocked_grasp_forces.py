"""Peak pad contact forces and pad heights of the tests fixture blocked_grasps (floor / guard / unguarded)."""
import numpy as np
import tests.test_primitives as T
r = T.blocked_grasps.__wrapped__()
for k in ("floor", "guard", "unguarded"):
  oc, tr = r[k]
  pb = tr["pad_bottom"]; f = tr["pad_force"]; p = tr["obj_pos"]
  print(k, "min pad bottom", pb.min().round(4), "at step", pb.argmin(), "force close max", f[110:160].max().round(1), "descend max", f[:110].max().round(1),
        "lift max", f[160:].max().round(1), "neighbour z min", p[:, 1, 2].min().round(4), "moved", np.linalg.norm(p[-1]-p[0], axis=1).round(4), "success", oc.grasp_success)
  print("   pad bottom at 100,110,120,140,159,170:", pb[[100,110,120,140,159,170]].round(4), " force:", f[[100,110,120,140,159,170]].round(1))
