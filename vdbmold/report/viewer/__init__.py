"""The report's interactive 3D view: three.js (vendored) and the scene it shows.

The files beside this module are package data:

- ``three-bundle.min.js``: three.js r187 (npm package ``three@0.187.0``) with its GLTFLoader and
  OrbitControls, bundled into one minified classic script by esbuild 0.28.2 from
  ``tools/viewer/entry.js`` (``tools/build_viewer.sh`` rebuilds it from the npm registry);
  three.js is MIT-licensed, ``LICENSE-three.txt``.
- ``viewer.js``: vdbmold's own viewer (rotate, explode, show or hide each part).

The report inlines both scripts and the scene as a base64 glTF binary, because a page opened
from ``file://`` may not fetch its neighbours (Chromium refuses): the page makes no request.
Meshes are decimated by vertex clustering first, so that the page stays a few MB.
"""

from __future__ import annotations

from importlib import resources

import numpy as np
import trimesh
from numpy.typing import ArrayLike
from trimesh.exchange.gltf import export_glb

from vdbmold.analysis.cut_mesh import TAG_MEMBRANE, TAG_PARTING
from vdbmold.geometry import cluster_vertices
from vdbmold.report.design_folder import DesignFolder, glb_meshes

THREE_VERSION = "0.187.0"
THREE_SOURCE = "npm package three@0.187.0, bundled with esbuild 0.28.2 (tools/build_viewer.sh)"
#: Faces of the whole scene the page carries at most (about 2.5 MB of base64).
MAX_SCENE_FACES = 100_000


def asset(name: str) -> str:
    """The text of a file beside this module (three-bundle.min.js, viewer.js, LICENSE-three.txt)."""
    return resources.files(__name__).joinpath(name).read_text(encoding="utf-8")


def decimate(vertices: ArrayLike, faces: ArrayLike, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """At most about `max_faces` faces by vertex clustering (geometry.cluster_vertices, the cell
    grown until the faces fit; for display only: it may change the topology), without unused
    vertices. Returns (vertices (n, 3) float64, faces (m, 3) int64)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) <= max_faces or len(f) == 0:
        return v, f
    tri = v[f]
    area = float(np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum() / 2)
    cell = max(np.sqrt(2.0 * area / max_faces), 1e-9)
    for _ in range(12):
        nv, nf = cluster_vertices(v, f, cell)
        if len(nf) <= max_faces:
            used = np.unique(nf)
            remap = np.full(len(nv), -1, np.int64)
            remap[used] = np.arange(len(used))
            return nv[used], remap[nf]
        cell *= 1.2
    return nv, nf


def scene_glb(meshes: dict, max_faces: int = MAX_SCENE_FACES) -> bytes:
    """A glTF binary of named meshes ({name: (vertices, faces)}, mm, in place), each decimated to
    its share of `max_faces`; one node per mesh, named as the mesh."""
    meshes = {k: m for k, m in meshes.items() if m is not None and len(m[1])}
    total = sum(len(m[1]) for m in meshes.values())
    scene = trimesh.Scene()
    for name, (v, f) in meshes.items():
        share = max(2000, int(max_faces * len(f) / max(total, 1)))
        dv, df = decimate(v, f, share)
        scene.add_geometry(trimesh.Trimesh(dv, df, process=False), node_name=name, geom_name=name)
    return export_glb(scene, include_normals=False)


def design_scene(folder: DesignFolder) -> tuple[bytes, str]:
    """The scene of a design folder for the 3D view: (glb bytes, what it shows).

    assembly.glb where the parts are built (decimated); otherwise a preview made from the
    analysis: the object, the two silicone pieces (voxel surfaces), the parting surface and the
    membranes.
    """
    if folder.has("assembly.glb"):
        meshes = glb_meshes(folder.path / "assembly.glb")
        if meshes:
            return scene_glb(meshes), "assembly.glb (decimated for the page)"
    meshes = {"object": folder.object_mesh}
    for k in (1, 2):
        pm = folder.piece_mesh(k)
        meshes[f"silicone_{k}"] = pm[:2] if pm is not None else None
    c = folder.cut_mesh
    if c is not None:
        for name, tag in (("parting", TAG_PARTING), ("membranes", TAG_MEMBRANE)):
            if np.any(c.tags == tag):
                p = c.part(tag)
                meshes[name] = (p.vertices, p.faces)
    return (
        scene_glb(meshes),
        "a preview from the analysis (the parts are not built): object, silicone pieces "
        "(voxel surfaces), parting surface and membranes",
    )
