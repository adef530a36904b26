"""PNG pictures of meshes and grid slices, so a person can look at what a stage made.

Meshes are drawn with vdbmold's own z-buffer (kernels/raster.py, orthographic, headless);
slices and the figure layout use matplotlib (Agg backend, no display needed).
"""

from __future__ import annotations

import os

import matplotlib
import numpy as np
import trimesh
from matplotlib.figure import Figure
from numpy.typing import ArrayLike

matplotlib.use("Agg")  # before pyplot: no display needed
import matplotlib.pyplot as plt

from vdbmold.analysis.cut_mesh import CutMesh
from vdbmold.analysis.pouring import pocket_vertices
from vdbmold.geometry import view_basis
from vdbmold.grid import Grid
from vdbmold.kernels.raster import zbuffer

PathLike = str | os.PathLike


def shade(
    vertices: ArrayLike,
    faces: ArrayLike,
    direction: ArrayLike = (-1.0, -1.5, -0.8),
    size: int = 480,
    colors: ArrayLike | None = None,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
    up: ArrayLike = (0.0, 0.0, 1.0),
) -> np.ndarray:
    """An RGB image (size, size, 3) float of a mesh seen along `direction` (orthographic).

    colors : (m, 3) per-face RGB in [0, 1], optional (default light grey).
    up : (3,) the direction drawn upwards in the image (as near as the view allows).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    r, u, fw = view_basis(direction, up)
    p = np.stack([v @ r, -(v @ u), v @ fw], axis=1)
    lo = p[:, :2].min(axis=0) if bounds is None else bounds[0]
    hi = p[:, :2].max(axis=0) if bounds is None else bounds[1]
    scale = 0.92 * size / max(float((hi - lo).max()), 1e-9)
    centre = (lo + hi) / 2
    px = np.empty_like(p)
    px[:, :2] = (p[:, :2] - centre) * scale + size / 2
    px[:, 2] = p[:, 2]
    depth, ids = zbuffer(np.ascontiguousarray(px), np.ascontiguousarray(f), size, size)
    tri = v[f]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    light = -fw + 0.6 * u + 0.3 * r
    light /= np.linalg.norm(light)
    lam = np.abs(n @ light)
    base = np.full((len(f), 3), 0.82) if colors is None else np.asarray(colors, dtype=np.float64)
    face_rgb = base * (0.25 + 0.75 * lam[:, None])
    img = np.ones((size, size, 3))
    hit = ids >= 0
    img[hit] = face_rgb[ids[hit]]
    return img


SIDE_COLORS = np.array([[1.0, 1.0, 1.0], [0.95, 0.55, 0.2], [0.25, 0.5, 0.9], [0.55, 0.55, 0.55]])


def side_slices(
    path: PathLike,
    side: np.ndarray,
    object_sdf: np.ndarray,
    grid: Grid,
    directions: list | None = None,
    title: str = "",
    positions: ArrayLike | None = None,
) -> None:
    """A PNG with three orthogonal slices of the side labels: side 1 orange, side 2 blue,
    the object grey, outside the mold white; arrows show the parting directions (projected)."""
    fig, axs = plt.subplots(1, 3, figsize=(15, 5.2))
    for a, ax in enumerate(axs):
        k = grid.shape[a] // 2 if positions is None else int(positions[a])
        lab = np.take(side, k, axis=a).astype(np.int64)
        obj = np.take(object_sdf, k, axis=a) < 0
        lab = np.where(obj, 3, lab)
        other = [b for b in range(3) if b != a]
        x0, x1 = grid.axis(other[0])[[0, -1]]
        y0, y1 = grid.axis(other[1])[[0, -1]]
        ax.imshow(SIDE_COLORS[lab].transpose(1, 0, 2), origin="lower", extent=[x0, x1, y0, y1], interpolation="nearest")
        if directions is not None:
            c = [(x0 + x1) / 2, (y0 + y1) / 2]
            L = 0.3 * min(x1 - x0, y1 - y0)
            for d, col in zip(directions, ("#c05000", "#1040a0")):
                ax.annotate(
                    "",
                    xy=(c[0] + L * d[other[0]], c[1] + L * d[other[1]]),
                    xytext=c,
                    arrowprops=dict(arrowstyle="->", color=col, lw=2),
                )
        ax.set_xlabel("xyz"[other[0]] + " (mm)")
        ax.set_ylabel("xyz"[other[1]] + " (mm)")
        ax.set_title(f"{'xyz'[a]} = {grid.axis(a)[k]:.1f} mm", fontsize=10)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


INVENTED_COLOR = (0.85, 0.2, 0.6)


def _image_layout(fig: Figure, suptitle: bool = True) -> None:
    """A fixed layout for rows of images with one-line titles under a one-line suptitle
    (tight_layout measures every text of the figure: a tenth of a second a figure)."""
    height = fig.get_figheight()
    rows = fig.axes[0].get_gridspec().nrows if fig.axes else 1
    fig.subplots_adjust(
        left=0.005,
        right=0.995,
        bottom=0.1 / height,
        top=1 - (0.7 if suptitle else 0.3) / height,
        wspace=0.02,
        hspace=0.35 / (height / rows) if rows > 1 else 0.0,
    )


def invented_figure(
    path: PathLike, vertices: np.ndarray, faces: np.ndarray, invented: np.ndarray, share: float, size: int = 420
) -> None:
    """A PNG: the solid's surface from above and from below, the faces that no input triangle
    lies near (invented when the openings were closed) in magenta."""
    col = np.where(np.asarray(invented, dtype=bool)[:, None], INVENTED_COLOR, (0.76, 0.76, 0.79))
    views = [((-1.0, -1.5, -0.8), "from above (+z)"), ((1.0, 1.5, 0.9), "from below (-z)")]
    fig, axs = plt.subplots(1, 2, figsize=(10, 5))
    for ax, (view, title) in zip(axs, views):
        ax.imshow(shade(vertices, faces, direction=view, size=size, colors=col))
        ax.set_title(title, fontsize=10)
        ax.set_axis_off()
    fig.suptitle(f"the solid's surface: {share:.1%} invented (magenta: no input triangle near)", fontsize=11)
    _image_layout(fig)
    fig.savefig(path, dpi=80)
    plt.close(fig)


TAG_COLORS = {1: (0.95, 0.6, 0.25), 2: (0.85, 0.15, 0.2)}


def cut_mesh_figure(
    path: PathLike,
    cut_mesh: CutMesh,
    obj_vertices: np.ndarray,
    obj_faces: np.ndarray,
    directions: list,
    size: int = 420,
) -> None:
    """A PNG: the cut mesh C (parting orange, membranes red) with the object (grey), from two
    sides, looking across the first parting direction."""
    v = np.concatenate([obj_vertices, cut_mesh.vertices])
    f = np.concatenate([obj_faces, cut_mesh.faces + len(obj_vertices)])
    col = np.concatenate(
        [
            np.tile([0.7, 0.7, 0.72], (len(obj_faces), 1)),
            np.array([TAG_COLORS.get(int(t), (0.5, 0.5, 0.5)) for t in cut_mesh.tags]).reshape(-1, 3),
        ]
    )
    d = np.asarray(directions[0], dtype=np.float64)
    side = np.cross(d, [0.3, 0.5, 0.8])
    side /= np.linalg.norm(side)
    views = [side + 0.8 * d, -side - 0.8 * d]  # from above the parting and from below it
    mem = cut_mesh.tags == 2
    panels = [(v, f, col, views[0], "C from above the parting"), (v, f, col, views[1], "C from below")]
    if mem.any():  # the membranes alone: the parting surface hides most of them
        keep = np.concatenate([np.ones(len(obj_faces), bool), mem])
        panels.append((v, f[keep], col[keep], d + 0.3 * side, "membranes alone, along the first direction"))
    fig, axs = plt.subplots(1, len(panels), figsize=(5 * len(panels), 5))
    for ax, (pv, pf, pc, view, title) in zip(axs, panels):
        ax.imshow(shade(pv, pf, direction=-view, size=size, colors=pc))
        ax.set_title(title, fontsize=10)
        ax.set_axis_off()
    fig.suptitle("cut mesh C over the object: parting surface orange, membranes red", fontsize=11)
    _image_layout(fig)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def pouring_figure(path: PathLike, plan: dict, tilt_deg: float) -> None:
    """A PNG: the object coloured by the pockets that trap air with the chosen resin direction
    up (pour hole black dot, vents red dots), and the resin score over the sphere of directions."""
    surf = plan["resin_surface"]
    up = np.asarray(plan["resin"]["up"])
    vcol = np.full((len(surf.points), 3), 0.75)
    palette = plt.cm.tab10(np.arange(10))[:, :3]
    for i, p in enumerate(plan["resin_pockets"]):
        vcol[pocket_vertices(surf, up, p)] = palette[i % 10]
    fcol = vcol[surf.faces].mean(axis=1)
    side = np.cross(up, [0.3, 0.5, 0.8])
    side /= np.linalg.norm(side)
    view = side - 0.4 * up  # from the side, a little from above
    fig = plt.figure(figsize=(12, 5))
    ax = fig.add_subplot(1, 2, 1)
    ax.imshow(shade(surf.points, surf.faces, direction=-view, size=420, colors=fcol))
    ax.set_axis_off()
    ax.set_title(
        f"resin poured with up = ({up[0]:+.2f}, {up[1]:+.2f}, {up[2]:+.2f}): "
        f"{len(plan['resin_pockets'])} pocket(s), {plan['resin']['score']:.0f} mm^2",
        fontsize=10,
    )
    d = np.asarray(plan["score_map"]["directions"])
    sc = np.asarray(plan["score_map"]["resin"])
    ax2 = fig.add_subplot(1, 2, 2)
    lon = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
    lat = np.degrees(np.arcsin(np.clip(d[:, 2], -1, 1)))
    s = ax2.scatter(lon, lat, c=sc, cmap="viridis", s=28)
    for key, mark in (("resin", "*"), ("resin_unconstrained", "x")):
        g = np.asarray(plan[key]["up"])
        ax2.scatter([np.degrees(np.arctan2(g[1], g[0]))], [np.degrees(np.arcsin(g[2]))], marker=mark, c="red", s=120)
    ax2.set_xlabel("longitude of the up direction (deg)")
    ax2.set_ylabel("latitude (deg)")
    ax2.set_title(
        f"trapped resin area (mm^2) per direction, tilt {tilt_deg:g} deg; * chosen, x unconstrained", fontsize=10
    )
    fig.colorbar(s, ax=ax2)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def compare_figure(
    path: PathLike,
    obj_vertices: np.ndarray,
    obj_faces: np.ndarray,
    surfaces: list[tuple[np.ndarray, np.ndarray]],
    titles: list[str],
    direction: ArrayLike,
    size: int = 420,
) -> None:
    """A PNG: two surfaces (e.g. the voxel and the tetrahedral parting surface) over the object,
    each from the same two views, in the same frame, one row per surface."""
    d = np.asarray(direction, dtype=np.float64)
    side = np.cross(d, [0.3, 0.5, 0.8])
    side /= np.linalg.norm(side)
    views = [side + 0.8 * d, -side - 0.8 * d]
    allv = np.concatenate([obj_vertices] + [s[0] for s in surfaces if len(s[0])])
    fig, axs = plt.subplots(len(surfaces), 2, figsize=(9, 4.5 * len(surfaces)), squeeze=False)
    for row, ((sv, sf), title) in enumerate(zip(surfaces, titles)):
        v = np.concatenate([obj_vertices, sv]) if len(sv) else np.asarray(obj_vertices)
        f = np.concatenate([obj_faces, np.asarray(sf) + len(obj_vertices)]) if len(sf) else np.asarray(obj_faces)
        col = np.concatenate([np.tile([0.7, 0.7, 0.72], (len(obj_faces), 1)), np.tile(TAG_COLORS[1], (len(sf), 1))])
        for c, view in enumerate(views):
            r, u, fw = view_basis(-view)
            p = np.stack([allv @ r, -(allv @ u)], axis=1)
            ax = axs[row, c]
            ax.imshow(shade(v, f, direction=-view, size=size, colors=col, bounds=(p.min(axis=0), p.max(axis=0))))
            ax.set_title(f"{title}, {'above' if c == 0 else 'below'}", fontsize=9)
            ax.set_axis_off()
    fig.suptitle("parting surfaces (orange) over the object", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


# --- pictures of the design report (report.figures) ---------------------------------------------

OBJECT_RGB = (0.72, 0.72, 0.75)
LINE_RGB = (0.8, 0.05, 0.1)
PIECE_RGB = {1: (0.95, 0.6, 0.3), 2: (0.4, 0.6, 0.92)}


def tubes(a: ArrayLike, b: ArrayLike, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Thin triangular prisms along segments a[i] -> b[i] ((n, 3) mm each): a line drawing that
    the z-buffer hides correctly behind surfaces. Returns (vertices (6n, 3), faces (6n, 3))."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 3)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 3)
    d = b - a
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
    helper = np.where(np.abs(d[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(d, helper)
    e1 /= np.maximum(np.linalg.norm(e1, axis=1, keepdims=True), 1e-12)
    e2 = np.cross(d, e1)
    ring = [radius * (np.cos(t) * e1 + np.sin(t) * e2) for t in (0.0, 2.0944, 4.1888)]
    v = np.concatenate([np.stack([a + o for o in ring], axis=1), np.stack([b + o for o in ring], axis=1)], axis=1)
    quads = [(0, 1, 4), (0, 4, 3), (1, 2, 5), (1, 5, 4), (2, 0, 3), (2, 3, 5)]
    base = 6 * np.arange(len(a))[:, None, None]
    f = (np.asarray(quads)[None] + base).reshape(-1, 3)
    return v.reshape(-1, 3), f


def balls(centres: ArrayLike, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Small spheres (markers for pour holes and vents). Returns (vertices, faces)."""
    s = trimesh.creation.icosphere(2, radius=radius)
    c = np.asarray(centres, dtype=np.float64).reshape(-1, 3)
    v = (np.asarray(s.vertices)[None] + c[:, None]).reshape(-1, 3)
    f = (np.asarray(s.faces)[None] + len(s.vertices) * np.arange(len(c))[:, None, None]).reshape(-1, 3)
    return v, f


def combine(*parts: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One mesh from (vertices, faces, rgb) parts: (vertices, faces, per-face colours). A part
    without faces is left out."""
    vs, fs, cs, n = [], [], [], 0
    for v, f, rgb in parts:
        if len(f) == 0:
            continue
        vs.append(np.asarray(v, dtype=np.float64))
        fs.append(np.asarray(f, dtype=np.int64) + n)
        cs.append(np.tile(np.asarray(rgb, dtype=np.float64), (len(f), 1)))
        n += len(v)
    if not fs:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros((0, 3))
    return np.concatenate(vs), np.concatenate(fs), np.concatenate(cs)


def side_view(up: ArrayLike, tilt: float = 0.35, turn_deg: float = 0.0) -> np.ndarray:
    """A view direction that looks across `up` (a little from above), so that `up` is drawn
    upwards; `turn_deg` walks the viewer round `up`."""
    up = np.asarray(up, dtype=np.float64)
    up = up / np.linalg.norm(up)
    s = np.cross(up, [0.3, 0.5, 0.8])
    s /= np.linalg.norm(s)
    t = np.radians(turn_deg)
    s = np.cos(t) * s + np.sin(t) * np.cross(up, s)
    return -(s + tilt * up)


def frame_bounds(
    points: ArrayLike, direction: ArrayLike, up: ArrayLike, margin: float
) -> tuple[np.ndarray, np.ndarray]:
    """The square frame (lo (2,), hi (2,)) of `shade` that holds `points` seen along `direction`
    with `margin` mm around them (a close-up)."""
    r, u, _ = view_basis(direction, up)
    p = np.stack([np.asarray(points) @ r, -(np.asarray(points) @ u)], axis=1)
    c = (p.min(axis=0) + p.max(axis=0)) / 2
    half = float(np.ptp(p, axis=0).max()) / 2 + margin
    return c - half, c + half


def principal_normal(vertices: ArrayLike, faces: ArrayLike) -> np.ndarray:
    """The unit normal most of the faces of a (thin, unoriented) surface share: the main axis of
    their area-weighted normals."""
    tri = np.asarray(vertices)[np.asarray(faces)]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    w, vec = np.linalg.eigh(n.T @ n)
    return vec[:, -1]


def panels_figure(path: PathLike, panels: list[dict], suptitle: str = "", size: int = 420) -> None:
    """A PNG of several renders side by side.

    panels : list of dicts with `mesh` (vertices, faces, face colours), `direction` (view),
    optional `up` (drawn upwards, and marked with an arrow when `arrow` is a label), `bounds`
    (the frame, from `frame_bounds`) and `title`.
    """
    fig, axs = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 4.9), squeeze=False)
    for ax, p in zip(axs[0], panels):
        v, f, c = p["mesh"]
        up = p.get("up", (0.0, 0.0, 1.0))
        ax.imshow(shade(v, f, direction=p["direction"], size=size, colors=c, up=up, bounds=p.get("bounds")))
        if p.get("arrow"):
            ax.annotate(
                "",
                xy=(0.06 * size, 0.08 * size),
                xytext=(0.06 * size, 0.3 * size),
                arrowprops=dict(arrowstyle="-|>", color="k", lw=2.5),
            )
            ax.text(0.1 * size, 0.12 * size, p["arrow"], fontsize=9, va="top")
        ax.set_title(p.get("title", ""), fontsize=9)
        ax.set_axis_off()
    if suptitle:
        fig.suptitle(suptitle, fontsize=11)
    _image_layout(fig, bool(suptitle))
    fig.savefig(path, dpi=80)
    plt.close(fig)


def direction_maps_figure(path: PathLike, directions: ArrayLike, maps: list[tuple], tilt_deg: float) -> None:
    """A PNG: the trapped area (mm^2) for every up direction on the sphere (longitude, latitude),
    one panel per pour; the chosen direction starred.

    directions : (k, 3) unit vectors; maps : list of (title, (k,) scores, chosen up (3,)).
    """
    d = np.asarray(directions, dtype=np.float64)
    lon = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
    lat = np.degrees(np.arcsin(np.clip(d[:, 2], -1, 1)))
    fig, axs = plt.subplots(1, len(maps), figsize=(5.2 * len(maps), 4.0), squeeze=False)
    for ax, (title, score, up) in zip(axs[0], maps):
        s = ax.scatter(lon, lat, c=np.asarray(score, dtype=np.float64), cmap="viridis", s=22)
        g = np.asarray(up, dtype=np.float64)
        ax.scatter(
            [np.degrees(np.arctan2(g[1], g[0]))],
            [np.degrees(np.arcsin(np.clip(g[2], -1, 1)))],
            marker="*",
            c="red",
            s=160,
            edgecolors="k",
        )
        ax.set_xlabel("longitude of the up direction (deg)")
        ax.set_ylabel("latitude (deg)")
        ax.set_title(title, fontsize=10)
        fig.colorbar(s, ax=ax, label="trapped area (mm^2)")
    fig.suptitle(f"air trapped for every pouring direction (tilt {tilt_deg:g} deg); * the chosen one", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def parts_figure(path: PathLike, meshes: dict, colours: dict, directions: dict, size: int = 460) -> None:
    """A PNG of the parts: the mold exploded (the object, the silicone pieces moved off it along
    their parting directions, the shell halves further along their pull directions); each silicone
    piece alone, seen on its parting face; each casting container (shell k + metamold k) opened.

    meshes : name -> (vertices, faces) mm; colours : name -> RGB(A); directions : {"silicone_k": d,
    "shell_k": d} unit vectors."""
    panels = _parts_panels(meshes, colours, directions)
    cols = 3
    rows = (len(panels) + cols - 1) // cols
    fig, axs = plt.subplots(rows, cols, figsize=(5.2 * cols, 5.0 * rows), squeeze=False)
    for ax in axs.ravel():
        ax.set_axis_off()
    for ax, ((v, f, c), d, title) in zip(axs.ravel(), panels):
        ax.imshow(shade(v, f, direction=d, size=size, colors=c))
        ax.set_title(title, fontsize=9)
    fig.suptitle(
        "the parts (silicone orange and blue, shells grey, metamolds green and purple, object light grey)", fontsize=11
    )
    _image_layout(fig)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _parts_panels(meshes: dict, colours: dict, directions: dict) -> list[tuple]:
    """The panels of parts_figure, each ((vertices, faces, face colours), view direction, title)."""
    allv = np.concatenate([np.asarray(v) for v, _ in meshes.values()])
    span = float(np.linalg.norm(np.ptp(allv, axis=0)))
    E = 0.22 * span
    d1 = np.asarray(directions["silicone_1"], dtype=np.float64)
    sep = np.asarray(directions["silicone_2"], dtype=np.float64) - d1
    sep = sep / max(np.linalg.norm(sep), 1e-12)
    side = np.cross(sep, [0.3, 0.5, 0.8])
    side /= np.linalg.norm(side)
    view = -(side + 0.35 * np.cross(sep, side))  # from the side of the separation axis

    def moved(name: str, t: ArrayLike) -> tuple:
        v, f = meshes[name]
        rgb = colours.get(name, colours.get(name.replace("_plate", ""), (0.6, 0.6, 0.6)))
        return np.asarray(v) + t, f, rgb[:3]

    panels = []
    items = [moved("object", 0)] if "object" in meshes else []
    for k in (1, 2):
        if f"silicone_{k}" in meshes:
            items.append(moved(f"silicone_{k}", E * np.asarray(directions[f"silicone_{k}"])))
        if f"shell_{k}" in meshes:
            items.append(moved(f"shell_{k}", 1.9 * E * np.asarray(directions[f"shell_{k}"])))
    if items:
        panels.append((combine(*items), view, "the mold, exploded: object, silicone pieces, shell halves"))
    for k in (1, 2):
        n = f"silicone_{k}"
        if n in meshes:
            d = np.asarray(directions[n], dtype=np.float64)
            panels.append(
                (
                    combine(moved(n, 0)),
                    d + 0.25 * side,
                    f"silicone piece {k} alone, on its parting face (slits and channels)",
                )
            )
    for k in (1, 2):
        sh, mm = f"shell_{k}", f"metamold_{k}"
        if sh in meshes and mm in meshes:
            D = np.asarray(directions[sh], dtype=np.float64)
            panels.append(
                (
                    combine(moved(mm, 0), moved(sh, 1.2 * E * D)),
                    view,
                    f"casting silicone {k}: metamold {k}, shell half {k} lifted off",
                )
            )
    plates = [n for n in ("metamold_1_plate", "metamold_2_plate") if n in meshes]
    if plates:
        panels.append(
            (
                combine(*[moved(n, (i * 2 - 1) * 0.6 * E * sep) for i, n in enumerate(plates)]),
                view,
                "the material-saving metamolds (plates)",
            )
        )
    return panels
