"""Benchmark of the escape-distance solvers on a full 256^3 grid.

Omega = the whole cube minus a central ball (about 16 M voxels), cost 1 / (phi^2 + eps) with
phi the distance to the ball, targets on the cube's faces (side by the sign of x). Prints and
writes seconds and peak memory per solver, each in a fresh process.

    .venv/bin/python tools/bench_escape.py --n 256 --out bench_escape.json
"""

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, sys, time
import numpy as np
from vdbmold.memory import peak_memory_mb
from vdbmold.analysis import escape
from vdbmold.grid import Grid
n, solver = int(sys.argv[1]), sys.argv[2]
g = Grid(1.0, (0.0, 0.0, 0.0), (n, n, n))
X, Y, Z = g.centers()
c = (n - 1) / 2
phi = (np.sqrt((X - c) ** 2 + (Y - c) ** 2 + (Z - c) ** 2) - 0.23 * n).astype(np.float32)
omega = phi > 0
omega[[0, -1], :, :] = False; omega[:, [0, -1], :] = False; omega[:, :, [0, -1]] = False
face = np.zeros(g.shape, bool)
face[[1, -2], 1:-1, 1:-1] = True; face[1:-1, [1, -2], 1:-1] = True; face[1:-1, 1:-1, [1, -2]] = True
face &= omega
src = np.argwhere(face)
side = np.where(src[:, 0] < c, 1, 2).astype(np.int8)
small = np.zeros((8, 8, 8), bool); small[2:6, 2:6, 2:6] = True
escape.escape_distances(small, np.ones((8, 8, 8), np.float32), np.array([[3, 3, 3]]), np.ones(1, np.int8),
                        np.zeros(1), Grid(1.0, (0.0, 0.0, 0.0), (8, 8, 8)), 0.25, solver)  # compile
t = time.perf_counter()
e = escape.escape_distances(omega, phi, src, side, np.zeros(len(src)), g, 0.25, solver)
dt = time.perf_counter() - t
print("BENCH" + json.dumps({"solver": solver, "n": n, "omega_voxels": int(omega.sum()), "seconds": dt,
                            "peak_memory_mb": peak_memory_mb(), "unreached": e.unreached}))
"""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=256)
    ap.add_argument("--solvers", nargs="*", default=["fmm", "dijkstra"])
    ap.add_argument("--out", default="bench_escape.json")
    args = ap.parse_args(argv)
    recs = []
    for s in args.solvers:
        r = subprocess.run([sys.executable, "-c", CHILD, str(args.n), s], capture_output=True, text=True, cwd=ROOT)
        line = [x for x in r.stdout.splitlines() if x.startswith("BENCH")]
        rec = json.loads(line[0][5:]) if line else {"solver": s, "error": r.stderr.strip()[-300:]}
        recs.append(rec)
        print(rec)
    Path(args.out).write_text(json.dumps(recs, indent=1) + "\n")


if __name__ == "__main__":
    main()
