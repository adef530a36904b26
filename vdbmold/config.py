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
    "max_hole": 0.3,  # largest hole filled, as a fraction of the bbox diagonal
    "flat_hole": 0.02,  # a larger hole is still filled when it is this flat (rms / diameter)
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
#: Density of mixed silicone rubber (g/ml) the report states masses for, unless design.json's
#: fabrication gives one: typical of platinum-cure mold silicones (1.07-1.2 on their datasheets).
SILICONE_DENSITY_G_ML = 1.1
#: Extra silicone and resin the instructions tell a maker to mix, for what stays in the cup.
MIX_ALLOWANCE = 0.1
