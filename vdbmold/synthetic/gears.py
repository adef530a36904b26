"""A generated planetary gear set, printed as one assembly: a sun, planets and a ring gear meshing
with a given clearance, held by a carrier (two plates joined by posts through the planets' bores).

Every body is a closed, separate, outward-oriented mesh, and the bodies are `gap` mm apart where
they come closest: the sun's and the ring's teeth are their nominal trapezoid teeth less the
planets grown by `gap` (a round 2-d offset), the posts are `gap` narrower than the bores, and the
plates lie `gap` above and below the gears. The assembly is interlocked: each planet is threaded
on a post, and the plates hold the sun, the planets and the ring between them.

The 2-d booleans, offsets and extrusions are manifold3d's (Clipper2): generated shapes are for
the tests and the tools only, so it is imported at the top here.
"""

from __future__ import annotations

import numpy as np
from manifold3d import CrossSection, JoinType, Manifold, OpType

from vdbmold.errors import InputError

#: Segments per full circle of the round offsets, bores and posts. Their chords lie inside the
#: circle, so the offsets and the bores' clearance are made 1 / cos(pi / SEGMENTS) wider: the gaps
#: come out as asked or up to 0.03 % wider.
SEGMENTS = 128
_CHORD = 1 / np.cos(np.pi / SEGMENTS)

#: Teeth of the sun, a planet and the ring: (sun + ring) / planets must be whole for evenly spaced planets.
TEETH = (8, 8, 24)

#: The teeth's flank angle, degrees (steep: the clearance takes much of a small tooth).
PRESSURE_DEG = 10.0


def _gear(teeth: int, module: float, addendum: float, dedendum: float, share: float = 0.5) -> np.ndarray:
    """The outline (n, 2) of an external gear with trapezoid teeth about the origin, counter-clockwise:
    a tooth `share` of the pitch thick at the pitch circle, its flanks at the pressure angle."""
    r = teeth * module / 2
    ra, rf = r + addendum, r - dedendum
    half = share * np.pi / teeth  # half a tooth's angular thickness at the pitch circle
    tan = np.tan(np.radians(PRESSURE_DEG))
    half_tip = half - addendum * tan / ra
    half_root = half + dedendum * tan / rf
    pts = []
    for k in range(teeth):
        c = 2 * np.pi * k / teeth
        nxt = c + 2 * np.pi / teeth
        for a in np.linspace(c - half_tip, c + half_tip, 4):
            pts.append((ra * np.cos(a), ra * np.sin(a)))
        for a in np.linspace(c + half_root, nxt - half_root, 4):
            pts.append((rf * np.cos(a), rf * np.sin(a)))
    return np.array(pts)


def _circle(radius: float) -> CrossSection:
    return CrossSection.circle(radius, SEGMENTS)


def _section(outline: np.ndarray, angle: float = 0.0, at: tuple = (0.0, 0.0)) -> CrossSection:
    return CrossSection([outline]).rotate(np.degrees(angle)).translate(at)


def _phase(sun: np.ndarray, planet: np.ndarray, hole: np.ndarray, centre: tuple, angle: float, teeth: int) -> float:
    """The planet's rotation (radians) within one tooth pitch at which its nominal teeth overlap the
    sun's and the ring's least: the angle at which it meshes with both."""
    s, h = _section(sun), _section(hole)
    best, phase = np.inf, 0.0
    for t in np.linspace(0, 2 * np.pi / teeth, 48, endpoint=False):
        p = _section(planet, angle + t, centre)
        overlap = (s ^ p).area() + (p - h).area()
        if overlap < best:
            best, phase = overlap, angle + t
    return phase


def gear_bodies(gap: float = 3.0, size: float = 120.0, planets: int = 4) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The bodies of a planetary gear set `size` mm across (the ring's outer diameter), `gap` mm
    apart where they come closest: {"sun", "planet_1".., "ring", "carrier"}: (vertices (n, 3)
    float64 mm, faces (m, 3) int64), each closed and outward-oriented. The gears are 0.2 `size`
    thick, between z = 0 and that; the carrier's plates are `gap` below and above them."""
    zs, zp, zr = TEETH
    if planets < 2 or (zs + zr) % planets:
        raise InputError(f"the gear set takes 2 or 4 (or 5, 8) planets, evenly spaced; got {planets}")
    module = size / 2 / (zr / 2 + 1.25 + 2.5)  # the ring's rim 2.5 modules beyond its tooth roots
    # the planets' teeth thinner by the clearance; the sun's and the ring's are what the planets
    # grown by the gap leave of theirs, about as thick
    pitch = np.pi * module
    share = 0.5 - gap / np.cos(np.radians(PRESSURE_DEG)) / pitch
    tip = share * pitch - 2 * 0.8 * module * np.tan(np.radians(PRESSURE_DEG))
    if not (gap > 0 and tip > 0.2 * module):
        raise InputError(
            f"the gap must be more than 0 and leave teeth at size {size:g} (about {0.3 * module:.1f} mm "
            f"at most), got {gap}"
        )
    height, plate = 0.2 * size, 0.04 * size
    centre_r = (zs + zp) * module / 2
    sun_o = _gear(zs, module, module, 1.25 * module)
    planet_o = _gear(zp, module, 0.8 * module, 1.25 * module, share)
    hole_o = _gear(zr, module, 1.25 * module, module)  # the ring's tooth spaces, an external gear
    bore = 0.22 * zp * module / 2
    planet_s, posts = [], []
    for i in range(planets):
        a = 2 * np.pi * i / planets
        at = (centre_r * np.cos(a), centre_r * np.sin(a))
        phase = _phase(sun_o, planet_o, hole_o, at, a, zp)
        planet_s.append(_section(planet_o, phase, at) - _circle(bore).translate(at))
        posts.append(at)
    grown = CrossSection.batch_boolean(
        [p.offset(gap * _CHORD, JoinType.Round, 2.0, SEGMENTS) for p in planet_s], OpType.Add
    )
    sun_s = _section(sun_o) - grown
    ring_s = _circle(size / 2) - _section(hole_o) - grown
    for s, what in ((sun_s, "sun"), (ring_s, "ring")):
        if len(s.decompose()) != 1:
            raise InputError(f"a gap of {gap} mm cuts the {what} apart at size {size:g}; use a smaller gap")
    bodies = {"sun": _extrude(sun_s, 0.0, height)}
    for i, p in enumerate(planet_s):
        bodies[f"planet_{i + 1}"] = _extrude(p, 0.0, height)
    bodies["ring"] = _extrude(ring_s, 0.0, height)
    bodies["carrier"] = _carrier(posts, bore - gap * _CHORD, centre_r + (zp / 2 + 1.5) * module, height, plate, gap)
    return {k: _mesh(m) for k, m in bodies.items()}


def _extrude(section: CrossSection, z0: float, z1: float) -> Manifold:
    return Manifold.extrude(section, z1 - z0).translate((0.0, 0.0, z0))


def _carrier(posts: list, post_r: float, plate_r: float, height: float, plate: float, gap: float) -> Manifold:
    """Two round plates, `gap` below and above the gears, joined by a post through each planet."""
    disk = _circle(plate_r)
    parts = [_extrude(disk, -gap - plate, -gap), _extrude(disk, height + gap, height + gap + plate)]
    for at in posts:
        parts.append(_extrude(_circle(post_r).translate(at), -gap - plate / 2, height + gap + plate / 2))
    return Manifold.batch_boolean(parts, OpType.Add)


def _mesh(m: Manifold) -> tuple[np.ndarray, np.ndarray]:
    mesh = m.to_mesh64()
    v = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3].copy()
    f = np.asarray(mesh.tri_verts, dtype=np.int64).reshape(-1, 3).copy()
    return v, f


def gear_set(gap: float = 3.0, size: float = 120.0, planets: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """The planetary gear set of `gear_bodies` as one mesh of separate closed bodies."""
    bodies = list(gear_bodies(gap, size, planets).values())
    offsets = np.cumsum([0] + [len(v) for v, _ in bodies[:-1]])
    return np.concatenate([v for v, _ in bodies]), np.concatenate([f + o for (_, f), o in zip(bodies, offsets)])
