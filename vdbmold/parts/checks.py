"""Checks on the parts' meshes (not only on the voxels): what a slicer and a mold maker need.
`vdbmold design` runs them on the parts it builds (verify.py, with the checks only the build
can make) and `vdbmold check OUT` on a design folder's STL files.

- Every part: closed, manifold, oriented outward, positive volume, one body (meshes.counts).
- Each silicone piece: one body with Euler characteristic 2, i.e. a ball's surface, slits and
  registration noise included, once its channel bores are counted (each channel through the
  piece is one straight bore and adds one handle: the resin in it is a sprue that is cut before
  demoulding).
- No overlaps: the voxel centres of the check grid inside two parts (the pieces with each
  other, with the object, the shells and the metamolds) below OVERLAP_TOLERANCE of the smaller
  part's voxels.
- Containers: shell k + metamold k, voxelised (ray-stab winding numbers) with their pins in
  and their silicone holes plugged, enclose one cavity that matches piece k voxel for voxel
  (up to CONTAINER_TOLERANCE of its volume); with the silicone pour hole open it reaches the
  outside. The final mold (both shells, both pieces) with the resin channels plugged encloses
  the object's cavity, and with them open the cavity reaches the outside.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING

import numpy as np
from scipy import ndimage

from vdbmold import config
from vdbmold.grid import Grid
from vdbmold.kernels.components import seeded_mask
from vdbmold.kernels.ray_winding import RAY_JITTER, winding_along_axis
from vdbmold.parts import bed as bed_mod
from vdbmold.parts.channels import cylinder
from vdbmold.parts.export import PIN_GAP, bed_pose
from vdbmold.parts.meshes import MeshCounts, NotManifold, TriMesh, counts, from_manifold, to_manifold

if TYPE_CHECKING:  # manifold3d is imported late (meshes._manifold3d): for the annotations only
    from manifold3d import Manifold


def part_problems(mesh: TriMesh, silicone: bool = False) -> tuple[MeshCounts, list]:
    """(MeshCounts, list of problems) of one part."""
    c = counts(mesh)
    bad = []
    if not c.closed:
        bad.append("not closed")
    if c.closed and not c.manifold:
        bad.append("not manifold")
    if c.closed and not c.oriented:
        bad.append("not oriented outward")
    if c.volume <= 0:
        bad.append("no positive volume")
    if c.bodies != 1:
        bad.append(f"{c.bodies} bodies")
    return c, bad


def voxelize(mesh: TriMesh, grid: Grid) -> np.ndarray:
    """Voxel centres inside a closed mesh: its winding number along one axis (exact for a closed
    mesh; the parts are checked closed on their own), over the box of the mesh only."""
    out = np.zeros(grid.shape, dtype=bool)
    lo, box = voxelize_box(mesh, grid)
    out[tuple(slice(a, a + n) for a, n in zip(lo, box.shape))] = box
    return out


def voxelize_box(mesh: TriMesh, grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """`voxelize` over the mesh's box of the grid only: (lo (3,) int, bool box)."""
    lo, w = _winding_box(mesh, grid)
    return lo, w != 0


def _winding_box(mesh: TriMesh, grid: Grid):
    """(lo (3,) int, the winding numbers (int16) over the mesh's box of the grid, a voxel of
    margin round it where the grid has one)."""

    empty = (np.zeros(3, np.int64), np.zeros((0, 0, 0), dtype=np.int16))
    if len(mesh.faces) == 0:
        return empty
    idx = grid.world_to_index(np.asarray(mesh.vertices, dtype=np.float64))
    lo = np.clip(np.floor(idx.min(axis=0)).astype(np.int64) - 1, 0, np.asarray(grid.shape))
    hi = np.clip(np.ceil(idx.max(axis=0)).astype(np.int64) + 2, 0, np.asarray(grid.shape))
    if np.any(hi <= lo):
        return empty
    tri = np.ascontiguousarray((idx - lo)[np.asarray(mesh.faces)])
    return lo, winding_along_axis(tri, 2, (hi - lo).astype(np.int64), RAY_JITTER[0], RAY_JITTER[1])


def _packed_nonzero(w: np.ndarray, slab: int = 16):
    """(np.packbits(w != 0, axis=None), np.count_nonzero(w)) without the bool copy of w: `slab`
    layers at a time, each a multiple of 8 voxels but the last, so the bits join up."""
    bits, n = [], 0
    for i in range(0, max(w.shape[0], 1), slab):
        b = w[i : i + slab] != 0
        n += int(np.count_nonzero(b))
        bits.append(np.packbits(b, axis=None))
    return np.concatenate(bits), n


class Voxels:
    """The parts' voxels on one check grid, each voxelised when first used and kept over its own
    box as bits: a bool grid per part and plug is 1.8 GB on the knot at 0.5 mm. Whole grids are made
    only where a check needs one (the containers' walls and cavities)."""

    def __init__(self, grid: Grid, meshes: dict):
        self.grid = grid
        self.meshes = dict(meshes)  # key -> TriMesh, voxelised when first used
        self._store = {}

    def prepare(self, keys: Iterable[str]) -> None:
        """Voxelise the parts `keys` now, on two threads (the winding kernel lets go of the GIL),
        so that the checks after read the store only."""
        in_threads([lambda key=key: self._entry(key) for key in keys if key not in self._store])

    def _entry(self, key):
        if key not in self._store:
            lo, w = _winding_box(self.meshes[key], self.grid)
            self._store[key] = (lo, w.shape, *_packed_nonzero(w))
        return self._store[key]

    def box(self, key: str) -> tuple[tuple, np.ndarray]:
        """(slices of the grid, bool box) of a part."""
        lo, shape, bits, _ = self._entry(key)
        sl = tuple(slice(int(a), int(a) + n) for a, n in zip(lo, shape))
        return sl, np.unpackbits(bits, count=int(np.prod(shape))).view(bool).reshape(shape)

    def count(self, key: str) -> int:
        return self._entry(key)[3]

    def full(self, key: str) -> np.ndarray:
        out = np.zeros(self.grid.shape, dtype=bool)
        self.add_to(out, key)
        return out

    def add_to(self, target: np.ndarray, key: str) -> None:
        """target |= the part's voxels."""
        sl, b = self.box(key)
        target[sl] |= b

    def remove_from(self, target: np.ndarray, key: str) -> None:
        """target &= not the part's voxels (a > b is a & ~b for bools: no negated copy)."""
        sl, b = self.box(key)
        t = target[sl]
        np.greater(t, b, out=t)

    def both(self, a: str, b: str) -> int:
        """Voxels in parts a and b."""
        (sa, ba), (sb, bb) = self.box(a), self.box(b)
        lo = [max(x.start, y.start) for x, y in zip(sa, sb)]
        hi = [min(x.stop, y.stop) for x, y in zip(sa, sb)]
        if any(h <= l for l, h in zip(lo, hi)):
            return 0
        ca = ba[tuple(slice(l - x.start, h - x.start) for l, h, x in zip(lo, hi, sa))]
        cb = bb[tuple(slice(l - x.start, h - x.start) for l, h, x in zip(lo, hi, sb))]
        return count_and(ca, cb)


def in_threads(jobs: Iterable[Callable[[], object]], threads: int = 2) -> list:
    """The results of independent jobs (callables without arguments), in their order, run on
    `threads` threads: the checks' kernels (numba, nogil) and numpy's whole-array operations let
    go of the GIL, so on two cores two checks take about the time of one. The jobs here launch
    no parallel (prange) kernel, so that no threading layer sees two launches at once."""
    jobs = list(jobs)
    if len(jobs) < 2:
        return [job() for job in jobs]
    with ThreadPoolExecutor(threads) as pool:
        return list(pool.map(lambda job: job(), jobs))


def check_voxel(h: float, pour_diameter: float) -> float:
    """The voxel the parts are checked on: the analysis voxel, or finer where the pour hole would
    be less than three voxels wide (its openness is checked)."""
    return float(min(h, pour_diameter / 3.0))


def check_grid(meshes: list[TriMesh], voxel: float) -> Grid:
    """A grid over the meshes' common bounding box, two voxels of margin."""
    lo = np.min([m.vertices.min(axis=0) for m in meshes if len(m.vertices)], axis=0) - 2 * voxel
    hi = np.max([m.vertices.max(axis=0) for m in meshes if len(m.vertices)], axis=0) + 2 * voxel
    shape = np.ceil((hi - lo) / voxel).astype(np.int64) + 1
    return Grid(float(voxel), tuple(float(x) for x in lo), tuple(int(x) for x in shape))


def enclosed(
    solid: np.ndarray, seeds: np.ndarray | None = None, min_size: int = 0, at: tuple = (0, 0, 0)
) -> tuple[np.ndarray, np.ndarray]:
    """Voxels not in `solid` that the outside (the grid's border) cannot reach (6-connected):
    all of them, or (`seeds`, a bool array over the box of the grid whose voxel 0 is the grid's
    voxel `at`, the whole grid by default) those of the regions that hold a seed, of at least
    `min_size` voxels (kernels.components.seeded_mask). Returns (bool array, the voxels of each
    enclosed (seeded) region, whatever its size (n,))."""

    s = np.ascontiguousarray(solid, dtype=bool)
    seeds = ~s if seeds is None else np.ascontiguousarray(seeds, dtype=bool)
    at = np.asarray(at, dtype=np.int64).reshape(3)
    if np.any(at < 0) or np.any(at + np.asarray(seeds.shape) > np.asarray(s.shape)):
        raise ValueError(f"the seeds' box {seeds.shape} at {tuple(at)} does not lie in the grid {s.shape}")
    mask, sizes = seeded_mask(s, seeds, at, int(min_size))
    return mask, sizes[1:]


def count_and(a: np.ndarray, b: np.ndarray, b_not: bool = False, slab: int = 16) -> int:
    """np.count_nonzero(a & b), or of a & ~b (`b_not`), for bool arrays of one shape, `slab`
    layers at a time: no whole-grid temporary (the checks run two at a time on grids of 130 M
    voxels at 0.5 mm)."""
    n = 0
    for i in range(0, a.shape[0], slab):
        x, y = a[i : i + slab], b[i : i + slab]
        n += int(np.count_nonzero(np.greater(x, y) if b_not else np.logical_and(x, y)))
    return n


def container(vox: Voxels, walls: list, plugs: list, open_holes: list, piece: str) -> dict:
    """Do the walls and the plugs (keys of `vox`) enclose exactly the piece's voxels; and does
    the cavity reach the outside once `open_holes` (the pour hole) are opened?
    The cavities are the enclosed regions that hold voxels of the piece (any other enclosed void
    lies in a wall, not in the mold's cavity). Two whole grids alive at a time, the piece over its
    box."""
    grid = vox.grid
    plugged = np.zeros(grid.shape, dtype=bool)
    for key in list(walls) + list(plugs):
        vox.add_to(plugged, key)
    sl, want = vox.box(piece)  # the piece over its own box
    at = [x.start for x in sl]
    n_want = vox.count(piece)
    # clearance gaps round pins and in sockets are tiny enclosed voids: not cavities
    least = int(np.ceil(config.CAVITY_MIN_SHARE * max(n_want, 1)))
    cav, sizes = enclosed(plugged, want, least, at)
    ncav = int((sizes >= least).sum())
    n_cav = int(np.count_nonzero(cav))
    sym = n_cav + n_want - 2 * count_and(cav[sl], want)  # voxels in one of cav, want only
    del cav
    opened = plugged
    for key in open_holes:
        vox.remove_from(opened, key)
    still = enclosed(opened, want, 0, at)[0]
    reach = count_and(want, still[sl], b_not=True) > 0.99 * n_want if n_want else False
    h3 = grid.voxel_size**3
    return {
        "cavity_cm3": round(n_cav * h3 / 1000, 3),
        "piece_cm3": round(n_want * h3 / 1000, 3),
        "mismatch_share": round(sym / max(n_want, 1), 4),
        "cavities": int(ncav),
        "open_through_pour_hole": bool(reach),
        "voxel_mm": grid.voxel_size,
    }


def assembly(vox: Voxels, walls: Iterable[str], plugs: list, obj: str, object_mesh: TriMesh) -> dict:
    """The final mold (walls, plugs and the object `obj`: keys of `vox`): the object's cavity
    (the enclosed regions that hold the object's voxels) is enclosed with the resin channels
    plugged, and reaches the outside with them open. The walls' grid is opened first, then
    plugged in place: two whole grids alive at a time, the object over its box."""
    grid = vox.grid
    solid = np.zeros(grid.shape, dtype=bool)
    for key in walls:
        vox.add_to(solid, key)
    # the object's interior, clear of the walls' voxelisation, over its box (which leaves a voxel
    # round it: the erosion of the whole grid, there)
    sl, obj = vox.box(obj)
    obj = ndimage.binary_erosion(obj)
    at = [x.start for x in sl]
    n_obj = max(int(np.count_nonzero(obj)), 1)
    cav_open = enclosed(solid, obj, 0, at)[0]
    in_open = count_and(obj, cav_open[sl])
    del cav_open
    for key in plugs:  # the walls, now with the resin channels plugged
        vox.add_to(solid, key)
    cav_plugged = enclosed(solid, obj, 0, at)[0]
    in_plugged = count_and(obj, cav_plugged[sl])
    h3 = grid.voxel_size**3
    return {
        "enclosed_when_plugged": bool(in_plugged >= 0.99 * n_obj),
        "open_through_pour_hole": bool(in_open <= 0.01 * n_obj),
        "cavity_cm3": round(int(np.count_nonzero(cav_plugged)) * h3 / 1000, 3),
        "object_cm3": round(object_mesh.volume() / 1000, 3),
        "voxel_mm": grid.voxel_size,
    }


def bores(manifold: Manifold, channel: dict) -> int:
    """How many times a channel passes through a solid: the pieces of the solid within a sleeve
    a little wider than the channel (each pass leaves one ring of the solid in the sleeve)."""

    a = np.asarray(channel["position"], dtype=np.float64)
    d = np.asarray(channel["direction"], dtype=np.float64)
    sleeve = cylinder(
        a - config.SOCKET_DEPTH * d,
        a + float(channel["length_mm"]) * d,
        channel["diameter_mm"] / 2 + config.BORE_SLEEVE,
    )
    rings = (manifold ^ sleeve).decompose()
    return sum(1 for r in rings if r.volume() > 1e-6)


def fabrication_checks(
    meshes: dict,
    channels: list,
    object_mesh: TriMesh | None,
    voxel: float,
    paths: dict | None = None,
    bores_of: dict | None = None,
    bed: tuple | None = None,
    plans: dict | None = None,
) -> tuple[list, dict]:
    """The checks that need only the parts' meshes (and the channels of design.json), so that
    `vdbmold design` and `vdbmold check OUT` run the same ones.

    meshes : name -> TriMesh (silicone_k, shell_k, metamold_k, metamold_k_plate, pin_i)
    voxel : mm, the grid the parts are voxelised on (overlaps, containers, the final mold)
    paths : name -> boolean path ("exact" / "voxel"); a voxel-path piece may overlap the input's
        exact surface by up to half a voxel (its cavity is phi_M's zero level).
    bores_of : name -> the channel bores through each silicone piece, as the design counted them
        (the Euler characteristics with the channels plugged and open); else counted here, by the
        rings of the piece in a sleeve round each channel.
    bed : the printer's bed (width, depth, height mm): every printed part must fit it (None: not checked)
    plans : name -> split.PrintPlan of the printed parts cut into pieces for the bed (each piece
        must fit it and be one sound body); a part without one is checked whole
    Returns (checks: list of {name, ok, detail}, details: dict)."""
    details = {}
    out = _sound(meshes) + _balls(meshes, channels, bores_of, details)
    if bed is not None:
        out.append(bed_check(meshes, bed, plans))
    # everything on one grid, each part voxelised once
    everything = list(meshes.values()) + ([object_mesh] if object_mesh is not None else [])
    vox = Voxels(
        check_grid(everything, voxel), {**meshes, **({"object": object_mesh} if object_mesh is not None else {})}
    )
    out += _overlaps(vox, meshes, object_mesh, paths or {}, details)
    out += _containers_and_final_mold(vox, meshes, channels, object_mesh, details)
    return out, details


def bed_check(meshes: dict, bed: tuple, plans: dict | None = None) -> dict:
    """Every printed part (the shells, the metamolds, the pins' plates) fits the bed as its 3MF
    lies (parts/bed.py), whole or in the pieces of its print plan (parts/split.py), each piece
    one sound body; a part that fits no way is named with its least size lying flat and the
    smallest bed that would hold it, and why it could not be cut."""
    plans = plans or {}
    printed = {n: m for n, m in meshes.items() if not n.startswith(("silicone", "pin_"))}
    pins = [m for n, m in sorted(meshes.items()) if n.startswith("pin_")]
    sizes, bad = [], []
    for name, m in printed.items():
        pl = plans.get(name)
        if pl is not None and pl.pieces:
            s, b = _pieces_on_bed(pl, bed, m)
            sizes += s
            bad += b
            continue
        p = bed_pose(m, bed)
        size = f"{p.footprint[0]:.1f} x {p.footprint[1]:.1f} x {p.height:.1f} mm"
        if p.fits:
            sizes.append(f"{name} {size}" + (f" turned {p.turn_deg:g} deg" if p.turn_deg else ""))
        else:
            why = f" and cannot be cut into pieces that do: {pl.why}" if pl is not None and pl.why else ""
            bad.append(
                f"{name} fits no way: at least {size} lying flat; the smallest bed that holds it is "
                f"{bed_mod.bed_text(tuple(round(x, 1) for x in p.least_bed))} mm{why}"
            )
    plates = bed_mod.pin_plates(pins, PIN_GAP, bed) if pins else []
    for k, plate in enumerate(plates, start=1):
        f = "pins.3mf" if len(plates) == 1 else f"pins_{k}.3mf"
        v = np.concatenate([t.vertices for _, t in plate])
        w, d, h = np.ptp(v, axis=0)
        if w <= bed[0] + bed_mod.FIT_EPS and d <= bed[1] + bed_mod.FIT_EPS and h <= bed[2] + bed_mod.FIT_EPS:
            sizes.append(f"{f} {w:.1f} x {d:.1f} x {h:.1f} mm")
        else:
            bad.append(f"a channel pin on {f} fits no way: that plate is {w:.1f} x {d:.1f} x {h:.1f} mm")
    detail = "; ".join(bad) if bad else (", ".join(sizes) or "no printed part")
    return _check(f"every printed part fits the {bed_mod.bed_text(bed)} mm bed as its 3MF lies", not bad, detail)


def _pieces_on_bed(pl, bed: tuple, whole: TriMesh) -> tuple[list, list]:
    """(sizes, problems) of the pieces of a print plan on the bed: each must fit it and be one
    closed, manifold, outward body, and together they must be the `whole` part less the gaps of
    their joints (within config.JOINT_VOLUME_TOLERANCE of its volume)."""
    sizes, bad = [], []
    v = sum(counts(m).volume for _, m in pl.pieces)
    gaps = [j.gap_mm3 for j in pl.joints]
    want = counts(whole).volume - sum(g or 0.0 for g in gaps)
    if None not in gaps and abs(v - want) > config.JOINT_VOLUME_TOLERANCE * abs(want):
        bad.append(
            f"the pieces of {pl.part} hold {v / 1000:.2f} cm^3, not {want / 1000:.2f} (the part less its joints)"
        )
    for name, m in pl.pieces:
        p = bed_pose(m, bed)
        size = f"{p.footprint[0]:.1f} x {p.footprint[1]:.1f} x {p.height:.1f} mm"
        _, problems = part_problems(m)
        if not p.fits:
            bad.append(f"{name} (a piece of {pl.part}) does not fit: at least {size} lying flat")
        if problems:
            bad.append(f"{name} (a piece of {pl.part}): {'; '.join(problems)}")
        if p.fits and not problems:
            sizes.append(f"{name} {size}" + (f" turned {p.turn_deg:g} deg" if p.turn_deg else ""))
    return sizes, bad


def _check(name: str, ok: bool, detail: str) -> dict:
    return {"name": name, "ok": bool(ok), "detail": detail}


def _sound(meshes: dict) -> list:
    """Every part closed, manifold, oriented outward, one body."""
    out = []
    for name, m in meshes.items():
        c, bad = part_problems(m)
        out.append(
            _check(
                f"{name} is closed, manifold, oriented outward, one body", not bad, "ok" if not bad else "; ".join(bad)
            )
        )
    return out


def _balls(meshes: dict, channels: list, bores_of: dict | None, details: dict) -> list:
    """The release on the meshes: each piece a ball, each channel through it one bore."""
    out = []
    for k in (1, 2):
        n = f"silicone_{k}"
        if n not in meshes:
            continue
        c = counts(meshes[n])
        if bores_of and n in bores_of:
            nb = int(bores_of[n])
        else:
            try:
                man = to_manifold(meshes[n])
                nb = sum(bores(man, ch) for ch in channels if ch["part"] == "resin")
            except NotManifold:
                nb = 0
        ok = c.bodies == 1 and c.euler + 2 * nb == 2
        details[n] = {"euler": c.euler, "bores": nb, "genus_with_channels_plugged": (2 - c.euler - 2 * nb) // 2}
        out.append(
            _check(
                f"{n} is a ball (one body, Euler characteristic 2 with its {nb} channel bore(s) plugged)",
                ok,
                f"one body, Euler characteristic {c.euler}, {nb} bore(s)"
                if ok
                else f"{c.bodies} body(ies), Euler characteristic {c.euler} with {nb} bore(s): "
                f"{(2 - c.euler - 2 * nb) // 2} handle(s) besides the channels",
            )
        )
    return out


#: The pairs of parts that must not overlap (and each piece and the object, where it is known).
OVERLAP_PAIRS = (
    ("silicone_1", "silicone_2"),
    ("silicone_1", "shell_1"),
    ("silicone_1", "shell_2"),
    ("silicone_2", "shell_1"),
    ("silicone_2", "shell_2"),
    ("shell_1", "shell_2"),
    ("silicone_1", "metamold_1"),
    ("silicone_2", "metamold_2"),
    ("shell_1", "metamold_1"),
    ("shell_2", "metamold_2"),
)


def _overlaps(vox: Voxels, meshes: dict, object_mesh: TriMesh | None, paths: dict, details: dict) -> list:
    """No two parts overlap: the voxel centres inside both, within OVERLAP_TOLERANCE of the
    smaller part (a voxel-path piece and the object: within half a voxel of the object's area)."""
    voxel = vox.grid.voxel_size
    h3 = voxel**3
    pairs = list(OVERLAP_PAIRS)
    if object_mesh is not None:
        pairs += [("silicone_1", "object"), ("silicone_2", "object")]
    pairs = [(a, b) for a, b in pairs if a in meshes and (b in meshes or b == "object")]
    vox.prepare(dict.fromkeys(n for pair in pairs for n in pair))
    inside_both = in_threads([lambda a=a, b=b: vox.both(a, b) for a, b in pairs])
    out, ov = [], {}
    for (a, b), n_both in zip(pairs, inside_both):
        v = float(n_both * h3)
        small = min(vox.count(a), vox.count(b)) * h3
        tol = config.OVERLAP_TOLERANCE * small
        if b == "object":
            tol = max(tol, (0.5 * voxel * object_mesh.area()) if paths.get(a) == "voxel" else 0.0)
        ov[f"{a} & {b}"] = round(v, 3)
        out.append(
            _check(
                f"{a} and {b} do not overlap",
                v <= tol,
                f"{v:.1f} mm^3 of voxel centres inside both (tolerance {tol:.3g} mm^3, at {voxel:.2g} mm)",
            )
        )
    details["overlaps_mm3"] = ov
    return out


def _containers_and_final_mold(
    vox: Voxels, meshes: dict, channels: list, object_mesh: TriMesh | None, details: dict
) -> list:
    """Shell k + metamold k (block and plate) hold exactly piece k and let its silicone in; the
    final mold holds the object's cavity and lets the resin in. Each container and the final
    mold checked on its own, two at a time (each makes its own whole grids)."""
    resin_plugs = _plugs(vox, channels, "resin", "plug")
    details["containers"] = {}
    jobs = []  # (k, form, walls, plugs, pour hole, piece)
    for k in (1, 2):
        plugs = _plugs(vox, channels, f"silicone_{k}", f"plug {k}")
        pour = [key for key, ch in plugs.items() if ch["kind"] == "pour hole"]
        for form in ("", "_plate"):
            names = [f"shell_{k}", f"metamold_{k}{form}", f"silicone_{k}"]
            if all(n in meshes for n in names):
                jobs.append((k, form, names[:2], list(resin_plugs) + list(plugs), pour, names[2]))
    names = ("shell_1", "shell_2", "silicone_1", "silicone_2")
    final = object_mesh is not None and all(n in meshes for n in names)
    vox.prepare(
        dict.fromkeys(
            [n for j in jobs for n in (*j[2], *j[3], j[5])]
            + (list(names) + list(resin_plugs) + ["object"] if final else [])
        )
    )
    done = in_threads(
        [lambda j=j: container(vox, *j[2:]) for j in jobs]
        + ([lambda: assembly(vox, names, list(resin_plugs), "object", object_mesh)] if final else [])
    )
    out = []
    for (k, form, *_), r in zip(jobs, done):
        details["containers"][f"shell_{k} + metamold_{k}{form}"] = r
        out += _container_checks(k, form, r, vox.grid.voxel_size)
    if final:
        details["assembly"] = done[-1]
        out += _final_mold_checks(done[-1])
    return out


def _plugs(vox: Voxels, channels: list, part: str, prefix: str) -> dict:
    """The channels of `part` as plugs (closed cylinders) among the voxelised meshes, keyed
    `prefix i` in their order: key -> channel."""
    out = {}
    for i, ch in enumerate(ch for ch in channels if ch["part"] == part):
        vox.meshes[f"{prefix} {i}"] = channel_hole_mesh(ch, ch["diameter_mm"] / 2)
        out[f"{prefix} {i}"] = ch
    return out


def _container_checks(k: int, form: str, r: dict, voxel: float) -> list:
    """The checks of container shell_k + metamold_k{form}, from `container`'s result."""
    return [
        _check(
            f"shell_{k} + metamold_{k}{form} enclose a cavity equal to silicone_{k}",
            r["cavities"] == 1 and r["mismatch_share"] <= config.CONTAINER_TOLERANCE,
            f"{r['cavities']} cavity(ies), {r['cavity_cm3']} cm^3 for a {r['piece_cm3']} cm^3 piece, "
            f"{r['mismatch_share']:.1%} of its voxels differ (at {voxel:.2g} mm)",
        ),
        _check(
            f"silicone {k} poured into shell_{k} + metamold_{k}{form} reaches the cavity through its pour hole",
            r["open_through_pour_hole"],
            "yes" if r["open_through_pour_hole"] else "the cavity stays closed with the pour hole open",
        ),
    ]


def _final_mold_checks(r: dict) -> list:
    """The checks of the final mold, from `assembly`'s result."""
    return [
        _check(
            "the closed mold encloses the object's cavity (resin channels plugged)",
            r["enclosed_when_plugged"],
            f"cavity {r['cavity_cm3']} cm^3 for a {r['object_cm3']} cm^3 object",
        ),
        _check(
            "the object's cavity reaches the outside through the resin pour hole",
            r["open_through_pour_hole"],
            "yes" if r["open_through_pour_hole"] else "no: the resin cannot get in",
        ),
    ]


def channel_hole_mesh(ch: dict, radius: float) -> TriMesh:
    """A channel (design.json form) as a closed cylinder mesh, from its socket to its end."""

    a = np.asarray(ch["position"], dtype=np.float64)
    d = np.asarray(ch["direction"], dtype=np.float64)
    return from_manifold(cylinder(a - config.SOCKET_DEPTH * d, a + float(ch["length_mm"]) * d, radius))
