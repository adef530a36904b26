"""CI: check the design folder that the README's first command wrote.

    .venv/bin/python .ci/check_design.py trefoil_mold

Every file the design folder is known to hold is there and readable (grids with the design's
grid, meshes with faces, pictures as PNG), design.json says both silicone pieces are balls and
records the versions it was made with, and `vdbmold check` agrees from the files alone. Prints
one line per problem and exits 1 if there is any.
"""

import json
import subprocess
import sys
from pathlib import Path

#: the files of the design folder (README, docs/method.md "The design folder"); add new ones here
EXPECTED = [
    "design.json",
    "object_sdf.vdb",
    "escape.vdb",
    "sides.vdb",
    "cuts.vdb",
    "membranes.ply",
    "parting.ply",
    "sides.png",
    "membranes.png",
    "pouring.png",
    "report.html",
    "INSTRUCTIONS.md",
    # the parts (the fabrication stage; the plates may be left out, with a note, where they fail)
    "object.stl",
    "silicone_1.stl",
    "silicone_2.stl",
    "shell_1.stl",
    "shell_2.stl",
    "shell_1.3mf",
    "shell_2.3mf",
    "metamold_1.stl",
    "metamold_2.stl",
    "metamold_1.3mf",
    "metamold_2.3mf",
    "pins.3mf",
    "assembly.glb",
    "parts.png",
]
#: the parts a design names in design.json `parts` must all be there, each with faces
PART_KEYS = ("file", "role", "material", "volume_cm3", "checks", "boolean")
GRIDS = {"object_sdf.vdb": "object_sdf", "escape.vdb": "escape", "sides.vdb": "sides", "cuts.vdb": "cuts"}


def problems(folder: Path):
    import numpy as np
    import trimesh

    from vdbmold.io import vdb

    out = []
    if not folder.is_dir():
        return [f"{folder} is not a folder"]
    for name in EXPECTED:
        p = folder / name
        if not p.is_file() or p.stat().st_size == 0:
            out.append(f"{name} is missing or empty")
    if not (folder / "design.json").is_file():
        return out
    doc = json.loads((folder / "design.json").read_text())
    pieces = (doc.get("metrics") or {}).get("pieces") or []
    betti = [p.get("betti") for p in pieces]
    if betti != [[1, 0, 0], [1, 0, 0]]:
        out.append(f"design.json: the silicone pieces are not two balls: Betti numbers {betti}")
    if not (doc.get("release") or {}).get("balls"):
        out.append("design.json: release.balls is not true")
    versions = doc.get("versions") or {}
    missing = [
        k
        for k in ("numpy", "scipy", "numba", "trimesh", "manifold3d", "gudhi", "scikit-image", "openvdb", "python")
        if not versions.get(k)
    ]
    if missing:
        out.append(f"design.json: no version recorded for {', '.join(missing)}")
    for k in ("timings", "parameters", "grid", "directions"):
        if not doc.get(k):
            out.append(f"design.json: '{k}' is missing or empty")
    g = doc.get("grid") or {}
    for name, grid_name in GRIDS.items():
        if not (folder / name).is_file():
            continue
        try:
            arr, grid = vdb.read_grid(folder / name, grid_name)
        except Exception as exc:
            out.append(f"{name}: cannot read grid '{grid_name}' ({exc})")
            continue
        if not np.isclose(grid.voxel_size, g.get("voxel_size", -1)) or arr.size == 0:
            out.append(f"{name}: voxel size {grid.voxel_size} or shape {arr.shape} does not match design.json's grid")
    for name in ("membranes.ply", "parting.ply"):
        if (folder / name).is_file():
            m = trimesh.load(folder / name, process=False)
            if len(getattr(m, "faces", [])) == 0:
                out.append(f"{name}: no faces")
    parts = doc.get("parts") or {}
    if not parts:
        out.append("design.json: no parts (the fabrication stage did not run)")
    for name, e in parts.items():
        missing = [k for k in PART_KEYS if k not in e]
        if missing:
            out.append(f"design.json parts.{name}: no {', '.join(missing)}")
            continue
        f = folder / e["file"]
        c = e["checks"]
        if not f.is_file() or f.stat().st_size <= 84:
            out.append(f"{e['file']} is missing or holds no triangles")
        elif not (c.get("closed") and c.get("manifold") and c.get("bodies") == 1):
            out.append(f"{e['file']}: not one closed manifold body ({c})")
    if not (doc.get("fabrication") or {}).get("ok"):
        failed = [c["name"] for c in (doc.get("fabrication") or {}).get("checks", []) if not c.get("ok")]
        out.append(f"design.json: fabrication checks failed: {'; '.join(failed) or 'none recorded'}")
    for name in EXPECTED:
        if (
            name.endswith(".png")
            and (folder / name).is_file()
            and (folder / name).read_bytes()[:8] != b"\x89PNG\r\n\x1a\n"
        ):
            out.append(f"{name}: not a PNG file")
    r = subprocess.run([sys.executable, "-m", "vdbmold", "check", str(folder)], capture_output=True, text=True)
    if r.returncode != 0:
        out.append(f"vdbmold check {folder} exited with {r.returncode}: {(r.stdout + r.stderr).strip()}")
    return out


def main(argv):
    if len(argv) != 1:
        print("usage: python .ci/check_design.py DESIGN_FOLDER", file=sys.stderr)
        return 2
    folder = Path(argv[0])
    found = problems(folder)
    for p in found:
        print(f"check_design: {folder}: {p}", file=sys.stderr)
    if not found:
        print(
            f"check_design: {folder}: {len(EXPECTED)} files, both pieces balls, every part one closed "
            f"manifold body, the parts' checks passed, versions recorded: ok"
        )
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
