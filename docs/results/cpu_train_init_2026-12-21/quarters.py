import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
n = len(rows); q = n // 4
def agg(rs):
  g = sum(r["num_grasps"] for r in rs)
  s = sum(r["grasp_success"] * r["num_grasps"] for r in rs)
  t = sum(r["target_success"] * r["num_grasps"] for r in rs)
  return s / max(g, 1), t / max(g, 1), t
parts = [agg(rows[i*q:(i+1)*q]) for i in range(4)]
print("grasp success by quarter", " / ".join(f"{p[0]:.2f}" for p in parts))
print("target per grasp by quarter", " / ".join(f"{p[1]:.2f}" for p in parts))
last = agg(rows[-16:]); print(f"last 16: grasp {last[0]:.2f} target {last[1]:.2f}")
print("target grasps in all", round(sum(p[2] for p in parts)), "push ratio mean", round(sum(r["push_ratio"] for r in rows)/n, 3))
