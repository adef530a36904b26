"""One home for defaults, tolerances and numba flags.

Every number a stage uses without the user choosing it lives here, so that it can be found,
documented and reported in `design.json`. Lengths are millimetres.
"""

#: numba options used by every compiled kernel (tests check nobody hard-codes others).
NUMBA = dict(cache=True, nogil=True, fastmath=False)
NUMBA_PARALLEL = dict(NUMBA, parallel=True)

#: Parameters of `vdbmold design`, with their defaults (DESIGN.md; the paper's values).
DEFAULTS = {
    "silicone_thickness": 15.0,  # r, the hull offset (paper: 15 mm for 95-300 mm objects)
    "shell_thickness": 5.0,  # rigid shell wall; the grid keeps room for it
    "resolution": 200,  # voxels across the longest side of the mold's bounding box
    "voxel_size": None,  # mm; overrides resolution when given
    "epsilon": 0.25,  # mm^2, edge weight 1 / (d^2 + epsilon)
    "seam_zone": 0.15,  # fraction of the hull bbox diagonal
    "directions": 256,  # candidate parting directions on the sphere
    "tilt_deg": 10.0,  # alpha, pouring tilt
    "max_invented": 0.3,  # refuse when more of the solid's surface than this was invented (INVENTED_*)
    "debris": 0.01,  # solid parts below this fraction of the largest one are dropped
    "samples": 20000,  # surface samples for the visibility of parting directions
    "hull_split": "region-grow",  # greedy | region-grow | normal+distance (docs/parting_strategies.md)
    "escape_bias": "none",  # none | offset (lambda_w)
    "escape_solver": "fmm",  # fmm | dijkstra (escape.SOLVERS)
    "smoothing_iterations": 10,
    "membranes": True,  # additional membranes (False: --no-membranes, the parting cut alone)  # of the cut mesh C (the paper's two alternating steps each)
}

#: Parameters that take one of a few names.
CHOICES = {
    "hull_split": ("greedy", "region-grow", "normal+distance"),
    "escape_bias": ("none", "offset"),
    "escape_solver": ("fmm", "dijkstra"),
}

#: A surface this many degrees past parallel to a draw direction still releases along it.
DRAFT_TOLERANCE_DEG = 3.0
#: OpenVDB narrow band half width, in voxels.
VDB_HALF_WIDTH = 2.0
#: Seeds of the distance extension: voxels whose |phi| is below this many voxels.
EXTENSION_SEED_BAND = 1.25
#: Passes of closest-point propagation after the feature transform (each: 6 neighbours).
EXTENSION_PASSES = 3
#: Below this many silicone voxels the design is refused (nothing meaningful can be cut).
MIN_SILICONE_VOXELS = 64
#: Unit guesses: a model whose longest side is outside [LOW, HIGH] units gets a warning.
UNIT_WARN_LOW = 1.0
UNIT_WARN_HIGH = 5000.0
UNIT_SCALE = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4}
#: Largest grid accepted without --force-grid (voxels), about 3.2 GB of working arrays.
MAX_GRID_VOXELS = 400 ** 3

# --- open and overlapping scans (solid.py, winding.py) ---
#: Layers of a soup closer than about this (mm) count as one surface seen twice (overlapping
#: range scans: misalignment and noise are a fraction of a millimetre); the blur width of the
#: layer count (winding.layer_counts).
LAYER_SIGMA_MM = 1.0
#: Largest grid for the layer count (cells); a larger model gets a coarser one.
LAYER_GRID_CELLS = 200 ** 3
#: Most layers counted at one place (more are rounded down to this).
LAYER_MAX = 16
#: Voxels next to an input triangle whose smoothed winding number (winding.poisson_winding) is
#: within this of 1/2 get the exact value from the tree: the smoothing is about a voxel wide, so
#: this catches the voxels on the surface itself and inside walls thinner than ~2 voxels.
NEAR_AMBIGUITY = 0.3
#: Threads of the discrete sine transforms (scipy.fft; -1: all cores; each 1-D transform is
#: computed whole by one thread, so the result does not depend on the count).
FFT_WORKERS = -1
#: A point of the solid's surface is "invented" when no input triangle lies within this many
#: voxels of it (the solid's surface follows a seen surface within a fraction of a voxel; 1.5
#: leaves room for the smoothing of open scans) ...
INVENTED_TOLERANCE_VOXELS = 1.5
#: ... and never within less than this (mm): overlapping scans spread over their misalignment.
INVENTED_TOLERANCE_MM = 1.0
#: Up to this share of the solid's surface invented, openings are closed silently (the holes of
#: a good scan: the shared bunny with holes 1 %); above it with a note (an object scanned on a
#: table misses its base: measured 4-5 % for the critter and the vessel, 11 % for ten scans of the
#: bunny, 20 % for the shared birdbath). Above DEFAULTS["max_invented"] design refuses (a single
#: range scan: 39 % simulated, 42 % for the shared bun000).
INVENTED_WARN = 0.05
#: Faces of the first zero level of an open soup farther than this many voxels from every input
#: triangle are the caps added before the second solve (solid.solidify_open): as the invented
#: tolerance (0.5 was tried: caps overlapping their rim's triangles closed a vessel worse).
CAP_TOLERANCE_VOXELS = 1.5
#: A hole at most this wide (mm) in a part of at least SMALL_HOLE_PART_RATIO x its width^2 of
#: area is a dropout of the scan and gets a fan (load.repair; it is no scan's rim): the winding
#: number would close it too, but a rim ragged with hundreds of them lowers the field near it by
#: a few hundredths, which moves the closing of a base nearby up (a vessel's, by about 1 mm).
SMALL_HOLE_MM = 5.0
SMALL_HOLE_PART_RATIO = 25.0
#: Flat caps (solid.flat_caps): an opening at least this many voxels across ...
FLAT_CAP_MIN_VOXELS = 8
#: ... whose rim lies within this fraction of its width of a plane (rms) ...
FLAT_CAP_FLATNESS = 0.03
#: ... gets a flat cap where the winding number on the cap is within this of 1/2 (the field
#: would close it there too; across a scan's rim inside the object it reads about 1).
FLAT_CAP_AGREEMENT = 0.15
#: The solid's surface (the zero level of phi_M that parting and pouring analyse) is extracted
#: with this OpenVDB adaptivity. Measured: 0.1 gives 4-60x fewer triangles on the shared closed
#: models at 200 voxels and parting 1.5-3x faster, but even 0.01 cuts a box's corners by nearly
#: two voxels at 2 mm (3.7 mm from the box; 1.1 mm without), so the surface stays exact.
SURFACE_ADAPTIVITY = 0.0
#: A flat cap's plane is moved out to this percentile of its rim's distances along the normal:
#: near the outermost points (the table under a ragged base), not at a single outlier.
FLAT_CAP_PERCENTILE = 90.0
