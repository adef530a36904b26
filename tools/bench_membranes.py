"""Benchmark of the cut-mesh extractor and the smoothing, against VTK's vtkSurfaceNets3D.

Labels: concentric shells (radii 40, 70, 100, 120 voxels on a 256^3 grid), alternating 1 / 2,
so every shell boundary is a parting surface: about 0.6 M cut edges, 1.2 M faces. Reports
edges per second of our extraction, seconds of 10 smoothing iterations, and VTK's time and area
on the same labels (when the vtk package is installed).

    .venv/bin/python tools/bench_membranes.py --n 256 --out bench_membranes.json
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np


def main(argv=None):

    from vdbmold.analysis import cut_mesh
    from vdbmold.analysis.escape import parting_cut
    from vdbmold.analysis.smoothing import smooth
    from vdbmold.grid import Grid

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=256)
    ap.add_argument("--out", default="bench_membranes.json")
    args = ap.parse_args(argv)
    n = args.n
    g = Grid(1.0, (0.0, 0.0, 0.0), (n, n, n))
    X, Y, Z = g.centers()
    c = (n - 1) / 2
    r = np.sqrt((X - c) ** 2 + (Y - c) ** 2 + (Z - c) ** 2)
    radii = np.array([40, 70, 100, 120]) * n / 256
    lab = (1 + (np.searchsorted(radii, r) % 2)).astype(np.int8)
    lab[[0, -1]] = 0
    lab[:, [0, -1]] = 0
    lab[:, :, [0, -1]] = 0
    cuts = parting_cut(lab)
    n_edges = int(sum(x.sum() for x in cuts))
    times = []
    for _ in range(3):
        t = time.perf_counter()
        mesh = cut_mesh.extract(cuts, g, side=lab)
        times.append(time.perf_counter() - t)
    t_ext = float(np.median(times))
    t = time.perf_counter()
    sm = smooth(mesh, g, iterations=10)
    t_smooth = time.perf_counter() - t
    rec = {
        "grid": n,
        "cut_edges": n_edges,
        "faces": int(len(mesh.faces)),
        "extract_s": t_ext,
        "edges_per_s": n_edges / t_ext,
        "smooth10_s": t_smooth,
        "area": mesh.area(),
        "smoothed_area": sm.area(),
        "exact_area": float(4 * np.pi * (radii**2).sum()),
    }
    try:
        import vtk
        from vtk.util import numpy_support

        img = vtk.vtkImageData()
        img.SetDimensions(n, n, n)
        img.GetPointData().SetScalars(numpy_support.numpy_to_vtk(lab.ravel(order="F").astype(np.int16), deep=True))
        for smoothing in (False, True):
            sn = vtk.vtkSurfaceNets3D()
            sn.SetInputData(img)
            sn.GenerateLabels(2, 1, 2)
            if not smoothing:
                sn.SmoothingOff()
            t = time.perf_counter()
            sn.Update()
            tv = time.perf_counter() - t
            tri = vtk.vtkTriangleFilter()
            tri.SetInputData(sn.GetOutput())
            tri.Update()
            mp = vtk.vtkMassProperties()
            mp.SetInputData(tri.GetOutput())
            mp.Update()
            key = "vtk_smoothed" if smoothing else "vtk"
            rec[key + "_s"] = tv
            rec[key + "_area"] = mp.GetSurfaceArea()
        rec["extract_over_vtk_time"] = t_ext / rec["vtk_s"]
    except ImportError:
        rec["vtk"] = "not installed"
    print(json.dumps(rec, indent=1))
    Path(args.out).write_text(json.dumps(rec, indent=1) + "\n")


if __name__ == "__main__":
    main()
