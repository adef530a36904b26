"""Files for printers, slicers and viewers: STL, 3MF and a glTF binary scene (GLB).

All three are written here, byte for byte the same for the same mesh (no time stamps, no ids):
- STL: binary, little-endian, one facet per triangle with its unit normal, in mm.
- 3MF (3MF core specification 1.3): a zip whose entries carry a fixed date; one <object> per
  part, unit millimeter, placed by a build item.
- GLB (glTF 2.0): one mesh and one named node per part, positions (float32), vertex normals,
  uint32 indices, and a PBR material with the part's colour; in place, in mm.
"""

from __future__ import annotations

import io
import json
import struct
import zipfile
from pathlib import Path

import numpy as np
import trimesh

from vdbmold.errors import InputError
from vdbmold.io import stl
from vdbmold.parts import bed as bed_mod
from vdbmold.parts.meshes import TriMesh
from vdbmold.parts.split import PrintPlan

ZIP_DATE = (1980, 1, 1, 0, 0, 0)
#: The gap (mm) between the channel pins on their plates (pins.3mf, or pins_1.3mf, pins_2.3mf...).
PIN_GAP = 5.0


def stl_bytes(mesh: TriMesh, name: str = "vdbmold") -> bytes:
    """A part's binary STL (io/stl.py), named in its header."""
    return stl.stl_bytes(mesh.vertices, mesh.faces, f"binary STL {name} (mm) written by vdbmold")


def read_stl(path: str | Path) -> TriMesh:
    """An STL file (binary or ASCII) as a triangle soup (three vertices per face; counts() joins
    them by position, as a slicer does)."""

    try:
        m = trimesh.load(str(path), file_type="stl", process=False, force="mesh")
    except Exception as exc:
        raise InputError(f"{path}: not a readable STL file ({exc})") from None
    if len(m.faces) == 0:
        raise InputError(f"{path}: not a readable STL file (no triangles in it)")
    return TriMesh(np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64))


def write_stl(path: str | Path, mesh: TriMesh, name: str = "vdbmold") -> None:
    with open(path, "wb") as fh:
        fh.write(stl_bytes(mesh, name))


_CONTENT_TYPES = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types">'
    '<Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships+xml"/>'
    '<Default Extension="model" ContentType="application/vnd.ms-package.3dmanufacturing-3dmodel+xml"/>'
    "</Types>\n"
)
_RELS = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">'
    '<Relationship Target="/3D/3dmodel.model" Id="rel0" '
    'Type="http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/></Relationships>\n'
)


def threemf_bytes(objects: list) -> bytes:
    """objects : list of (name, TriMesh) placed as they are (mm)."""
    out = io.StringIO()
    out.write(
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<model unit="millimeter" xml:lang="en-US" '
        'xmlns="http://schemas.microsoft.com/3dmanufacturing/core/2015/02">\n'
        '<metadata name="Application">vdbmold</metadata>\n<resources>\n'
    )
    for i, (name, m) in enumerate(objects, start=1):
        out.write(f'<object id="{i}" name="{name}" type="model"><mesh><vertices>\n')
        v = np.asarray(m.vertices, dtype=np.float64)
        f = np.asarray(m.faces, dtype=np.int64)
        # one format over all rows (a loop in C: the knot's parts in a fifth of the time)
        out.write(('<vertex x="%.6g" y="%.6g" z="%.6g"/>\n' * len(v)) % tuple(v.ravel().tolist()))
        out.write("</vertices><triangles>\n")
        out.write(('<triangle v1="%d" v2="%d" v3="%d"/>\n' * len(f)) % tuple(f.ravel().tolist()))
        out.write("</triangles></mesh></object>\n")
    out.write("</resources>\n<build>\n")
    for i in range(1, len(objects) + 1):
        out.write(f'<item objectid="{i}"/>\n')
    out.write("</build>\n</model>\n")
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, text in (
            ("[Content_Types].xml", _CONTENT_TYPES),
            ("_rels/.rels", _RELS),
            ("3D/3dmodel.model", out.getvalue()),
        ):
            info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            # level 1: a slicer reads either; level 6 costs 1.1 s on the knot's parts at 1 mm
            z.writestr(info, text.encode("utf-8"), compress_type=zipfile.ZIP_DEFLATED, compresslevel=1)
    return buf.getvalue()


def write_3mf(path: str | Path, objects: list) -> None:
    with open(path, "wb") as fh:
        fh.write(threemf_bytes(objects))


def _vertex_normals(v, f):
    t = v[f]
    fn = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    vn = np.zeros_like(v)
    for c in range(3):
        np.add.at(vn, f[:, c], fn)
    ln = np.linalg.norm(vn, axis=1, keepdims=True)
    return np.where(ln > 0, vn / np.maximum(ln, 1e-300), 0.0)


def glb_bytes(objects: list) -> bytes:
    """objects : list of (name, TriMesh, rgba (4,) floats in [0, 1])."""
    bin_parts, views, accessors, meshes, nodes, materials = [], [], [], [], [], []
    offset = 0

    def add_view(data: bytes, target: int):
        nonlocal offset
        pad = (-len(data)) % 4
        bin_parts.append(data + b"\x00" * pad)
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(data), "target": target})
        offset += len(data) + pad
        return len(views) - 1

    for i, (name, m, rgba) in enumerate(objects):
        v = np.asarray(m.vertices, dtype=np.float64)
        f = np.asarray(m.faces, dtype=np.int64)
        pos = v.astype("<f4")
        nrm = _vertex_normals(v, f).astype("<f4")
        idx = f.astype("<u4")
        pv = add_view(pos.tobytes(), 34962)
        accessors.append(
            {
                "bufferView": pv,
                "componentType": 5126,
                "count": int(len(pos)),
                "type": "VEC3",
                "min": [float(x) for x in pos.min(axis=0)],
                "max": [float(x) for x in pos.max(axis=0)],
            }
        )
        pa = len(accessors) - 1
        nv = add_view(nrm.tobytes(), 34962)
        accessors.append({"bufferView": nv, "componentType": 5126, "count": int(len(nrm)), "type": "VEC3"})
        na = len(accessors) - 1
        iv = add_view(idx.tobytes(), 34963)
        accessors.append({"bufferView": iv, "componentType": 5125, "count": int(idx.size), "type": "SCALAR"})
        ia = len(accessors) - 1
        materials.append(
            {
                "name": name,
                "pbrMetallicRoughness": {
                    "baseColorFactor": [float(c) for c in rgba],
                    "metallicFactor": 0.0,
                    "roughnessFactor": 0.7,
                },
                "doubleSided": True,
                **({"alphaMode": "BLEND"} if rgba[3] < 1 else {}),
            }
        )
        meshes.append(
            {"name": name, "primitives": [{"attributes": {"POSITION": pa, "NORMAL": na}, "indices": ia, "material": i}]}
        )
        nodes.append({"name": name, "mesh": i})
    doc = {
        "asset": {"version": "2.0", "generator": "vdbmold"},
        "scene": 0,
        "scenes": [{"name": "mold", "nodes": list(range(len(nodes)))}],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
        "accessors": accessors,
        "bufferViews": views,
        "buffers": [{"byteLength": offset}],
    }
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * ((-len(js)) % 4)
    binary = b"".join(bin_parts)
    total = 12 + 8 + len(js) + 8 + len(binary)
    return (
        struct.pack("<4sII", b"glTF", 2, total)
        + struct.pack("<I4s", len(js), b"JSON")
        + js
        + struct.pack("<I4s", len(binary), b"BIN\x00")
        + binary
    )


def write_glb(path: str | Path, objects: list) -> None:
    with open(path, "wb") as fh:
        fh.write(glb_bytes(objects))


def print_pose(mesh: TriMesh, bed: tuple | None = None) -> tuple[TriMesh, np.ndarray, np.ndarray]:
    """A rigid placement of a printed part on its flat base (bed.pose): the largest planar face
    it can rest on down onto z = 0, centred at x = y = 0; with a `bed` (width, depth, height mm)
    the base and the turn about the vertical that fit it, centred on the bed. Returns (placed
    TriMesh, 3x4 transform, the base's outward normal in the design's frame); computed once per
    mesh and bed (design.json and the 3MF files both ask). `bed_pose` gives the whole pose."""
    p = bed_pose(mesh, bed)
    return p.placed(mesh), p.transform(), p.down


def bed_pose(mesh: TriMesh, bed: tuple | None = None) -> bed_mod.BedPose:
    """bed.pose, kept on the mesh per bed (bed.cached_pose)."""
    return bed_mod.cached_pose(mesh, bed)


def print_pieces(name: str, mesh: TriMesh, plan: PrintPlan | None) -> list:
    """[(print name, TriMesh)] of a printed part: the pieces of its print `plan` when that cut it
    for the bed (parts/split.py), else the part itself."""
    return list(plan.pieces) if plan is not None and plan.pieces else [(name, mesh)]


def write_parts(
    folder: str | Path,
    parts: dict,
    object_mesh: TriMesh,
    colours: dict,
    pin_gap: float = PIN_GAP,
    bed: tuple | None = None,
) -> list:
    """Every part as STL (in place, mm), the printed ones also as 3MF on their flat base, turned
    to fit `bed` and centred on it (a part cut into pieces for the bed: each piece as STL in
    place and as 3MF; the pins together on as few plates as the bed takes), `object.stl`, and
    `assembly.glb`. Returns the files written."""

    folder = Path(folder)
    written = []
    write_stl(folder / "object.stl", object_mesh, "object")
    written.append("object.stl")
    for name, pt in parts.items():
        write_stl(folder / f"{name}.stl", pt.mesh, name)
        written.append(f"{name}.stl")
        if pt.material == "printed" and not name.startswith("pin_"):
            for piece, mesh in print_pieces(name, pt.mesh, pt.plan):
                if piece != name:  # a piece of a part cut for the bed: its STL in place too
                    write_stl(folder / f"{piece}.stl", mesh, piece)
                    written.append(f"{piece}.stl")
                placed, _, _ = print_pose(mesh, bed)
                write_3mf(folder / f"{piece}.3mf", [(piece, placed)])
                written.append(f"{piece}.3mf")
    pins = [(n, pt.mesh) for n, pt in parts.items() if n.startswith("pin_")]
    if pins:  # each pin lying along x, side by side
        plates = bed_mod.pin_plates([m for _, m in pins], pin_gap, bed)
        for k, plate in enumerate(plates, start=1):
            f = "pins.3mf" if len(plates) == 1 else f"pins_{k}.3mf"
            write_3mf(folder / f, [(pins[i][0], m) for i, m in plate])
            written.append(f)
    scene = [("object", object_mesh, colours["object"])]
    scene += [
        (
            n,
            pt.mesh,
            colours.get(n.rsplit("_plate", 1)[0], colours["pin"] if n.startswith("pin_") else (0.6, 0.6, 0.6, 1.0)),
        )
        for n, pt in parts.items()
        if not n.endswith("_plate")
    ]
    write_glb(folder / "assembly.glb", scene)
    written.append("assembly.glb")
    return written
