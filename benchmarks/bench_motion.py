"""Figures for lowlevel.motion: planning times on random 7-D queries among boxes, wrapper overhead."""
import time, resource
import numpy as np
from lowlevel.motion import MotionParams, plan_joint_motion, JointPath, _Checker
from ompl import base as ob

class BoxWorld:
    def __init__(self, boxes): self.boxes = np.asarray(boxes, float)
    def __call__(self, q):
        return not bool(np.all((q > self.boxes[:, 0]) & (q < self.boxes[:, 1]), axis=1).any())

def make_world(seed, n=7, m=6):
    rng = np.random.default_rng(seed)
    c = rng.uniform(-2, 2, (m, n)); h = rng.uniform(0.4, 1.2, (m, n))
    h[:, 2:] = 10.0  # boxes are "slabs" in joints 0-1, extruded along the rest: they block
    return BoxWorld(np.stack([c - h, c + h], axis=1))

n = 7
lower, upper = np.full(n, -np.pi), np.full(n, np.pi)
world = make_world(0)
rng = np.random.default_rng(1)
def sample_valid():
    while True:
        q = rng.uniform(lower, upper)
        if world(q): return q
times = {"straight": [], "rrt": []}; fails = 0; lb = []; la = []; checks = []
rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
N = 200
for i in range(N):
    qs, qg = sample_valid(), sample_valid()
    r = plan_joint_motion(world, qs, qg, lower, upper, MotionParams(seed=i, time_limit=2.0))
    if not isinstance(r, JointPath): fails += 1; continue
    key = "straight" if r.method == "straight" else "rrt"
    times[key].append(r.planning_time_s); checks.append(r.n_validity_checks)
    if key == "rrt": lb.append(r.length_before_simplify); la.append(r.length_after_simplify)
allt = np.array(times["straight"] + times["rrt"])
print(f"{N} random 7-D queries, 6 box obstacles: {len(times['straight'])} straight, {len(times['rrt'])} RRTConnect, {fails} failures")
print(f"all: median {np.median(allt)*1e3:.1f} ms, p95 {np.percentile(allt,95)*1e3:.1f} ms, max {allt.max()*1e3:.1f} ms")
rt = np.array(times["rrt"])
print(f"RRTConnect only: median {np.median(rt)*1e3:.1f} ms, p95 {np.percentile(rt,95)*1e3:.1f} ms")
lb, la = np.array(lb), np.array(la)
print(f"path length before simplify: median {np.median(lb):.2f} rad, after {np.median(la):.2f} rad; ratio after/before median {np.median(la/lb):.2f}")
print(f"validity checks per query: median {np.median(checks):.0f}")
print("maxrss growth kB", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0)

# wrapper overhead
triv = lambda q: True
chk = _Checker(triv, lower, upper, "bench")
space = ob.RealVectorStateSpace(n); b = ob.RealVectorBounds(n); b.setLow(-np.pi); b.setHigh(np.pi); space.setBounds(b)
s = space.allocState(); s[0:n] = [0.1] * n; cb = chk.ompl_callback(space)
q = np.full(n, 0.1)
M = 200000
t = time.perf_counter()
for _ in range(M): triv(q)
t_direct = (time.perf_counter() - t) / M
t = time.perf_counter()
for _ in range(M): cb(s)
t_wrap = (time.perf_counter() - t) / M
print(f"trivial is_valid direct: {t_direct*1e6:.2f} us/call; through the OMPL-state wrapper: {t_wrap*1e6:.2f} us/call -> {1/t_wrap:,.0f} checks/s, overhead {(t_wrap-t_direct)*1e6:.2f} us/check")
t = time.perf_counter()
for _ in range(M): world(q)
print(f"box-world is_valid alone: {(time.perf_counter()-t)/M*1e6:.2f} us/call")
# end-to-end inside OMPL: a hard query with trivial-cost validity (checks/s from the planner)
si = ob.SpaceInformation(space)
a = space.allocState(); a[0:n] = [-3.0] * n
g = space.allocState(); g[0:n] = [3.0] * n
for name, fn in [("plain lambda", lambda st: True), ("wrapper+trivial", _Checker(triv, lower, upper, "b").ompl_callback(space))]:
    si.setStateValidityChecker(fn)
    si.setStateValidityCheckingResolution(1e-6)
    si.setup()
    cnt = space.validSegmentCount(a, g)
    t = time.perf_counter(); si.checkMotion(a, g); dt = time.perf_counter() - t
    print(f"OMPL checkMotion, {name}: {dt/cnt*1e6:.2f} us/check ({cnt/dt:,.0f} checks/s)")
# time split, no simplification vs simplification, on RRT queries
rng = np.random.default_rng(1)
ts, tn = [], []
for i in range(200):
    qs, qg = sample_valid(), sample_valid()
    r1 = plan_joint_motion(world, qs, qg, lower, upper, MotionParams(seed=i, time_limit=2.0, simplify=False))
    if r1.method == "straight": continue
    r2 = plan_joint_motion(world, qs, qg, lower, upper, MotionParams(seed=i, time_limit=2.0))
    tn.append(r1.planning_time_s); ts.append(r2.planning_time_s)
print(f"RRT queries: median without simplify {np.median(tn)*1e3:.1f} ms, with {np.median(ts)*1e3:.1f} ms")
