"""One home for defaults, tolerances and numba flags.

Every number a stage uses without the user choosing it lives here, so that it can be found,
documented and reported in `design.json`. Lengths are millimetres.
"""

#: numba options used by every compiled kernel (tests check nobody hard-codes others).
NUMBA = dict(cache=True, nogil=True, fastmath=False)
NUMBA_PARALLEL = dict(NUMBA, parallel=True)

#: --refine: the band where the fine grid solves the escape distances again, in coarse voxels
#: round the coarse parting surface (refine.py) ...
REFINE_BAND = 2
#: ... and the most passes of topology-preserving moves over the band's voxels (kernels/refine.py).
REFINE_FLIP_PASSES = 16
#: ... and rounds of moving the band's fins (voxels whose two neighbours along an axis are both
#: of the other piece) to the other piece, where topology allows: the fine distances leave
#: one-voxel fins where the two fronts meet at a small angle, and a piece's smooth field bridges
#: them (refine.clear_fins).
REFINE_FIN_ROUNDS = 4
#: The largest --refine factor.
REFINE_MAX = 4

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
#: An object whose longest side (after --units) is outside [SIZE_MIN_MM, SIZE_MAX_MM] is refused
#: before any grid, unless --size says how long it is: it is a file in other units (a mold for a
#: grain of sand or a house is not what vdbmold makes).
SIZE_MIN_MM = 1.0
SIZE_MAX_MM = 5000.0
UNIT_SCALE = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4}

# --- memory (memory.py; measured with tools/bench.py --memory, docs/memory.md) ---------------
#: Default --max-memory: this share of the machine's physical memory (or the container's limit).
MAX_MEMORY_SHARE = 0.6
#: The estimate's fixed part (MB): the interpreter, numpy, scipy, OpenVDB, the numba kernels and
#: what does not shrink with the grid (measured: 124 MB after the imports, the analysis stages'
#: fits intercept 180-220 MB above that, docs/memory.md) ...
MEMORY_BASE_MB = 330.0
#: ... and the parts stage's own (manifold3d, the parts' meshes; its fit intercepts 650 MB) ...
MEMORY_PARTS_BASE_MB = 650.0
#: ... and per input triangle (bytes): the mesh, its repairs, its trees, OpenVDB's narrow band
#: (the 1.1 M-triangle bunny: 540 MB at the load stage's peak, 700 MB at the solid's at 2 mm).
MEMORY_BYTES_PER_TRIANGLE = 450.0
#: Each stage's working arrays at its peak, bytes per voxel of the grid, above the whole-grid
#: arrays earlier stages keep (memory.KEPT counts those from their dtypes): the stage's peak RSS
#: above the fixed part, over the voxel count, less what is kept, the largest over the runs of
#: knot_tube.obj at 150 mm at 0.75, 0.5 and 0.35 mm (13, 43 and 125 M voxels), rounded up by a few
#: bytes (`tools/bench.py --models knot_tube.obj --voxel-sizes 0.75 0.5 0.35 --memory`,
#: docs/bench_scale.json, docs/memory.md). It holds the stage's own arrays and what the allocator
#: keeps of freed ones; the estimate is 7-23 % above each analysis stage's measured peak there (the
#: parting stage's, far below the run's peak, 26-62 %). The parts stage's figure is per analysis
#: voxel (the pieces' doubled fields and surfaces, the check grid): its runs took 35.3, 28.4 and
#: 31.4 B there ...
MEMORY_WORKING_BYTES_PER_VOXEL = {
    "solid": 35.0,
    "parting": 14.0,
    "hull": 36.0,
    "escape": 24.0,
    "cuts": 6.0,
    "release": 30.0,
    "membranes": 10.0,
    "smoothing": 10.0,
    "pouring": 16.0,
    "parts": 37.0,
}
#: ... and the parts stage's per voxel of the fabrication grid (the split field, the prism's
#: distance, the flange, the shells' and plates' fields): 47-50 B in runs of the knot at 0.75 and
#: 0.5 mm with a fabrication voxel of the analysis voxel and of 1 mm (docs/memory.md) ...
MEMORY_PARTS_FAB_BYTES_PER_VOXEL = 50.0
#: ... and what a refined design's stages take more, per analysis voxel (docs/refine.md). Its
#: escape stage holds the coarse analysis beside the band's solve, whose arrays span the fine grid:
#: knot at 0.5 mm, --refine 2, 2914 MB against a uniform run's 2215 (14 B per voxel more; rounded
#: up). Its parts, on the 1 mm fabrication grid: 3951 MB against 3872 (2 B per voxel; one
#: measurement each, rounded up).
MEMORY_REFINE_BYTES_PER_VOXEL = {"escape": 16.0, "parts": 10.0}

# --- fabrication (vdbmold/parts) -----------------------------------------------------------
#: The fabrication grid's default voxel: the largest whole multiple of the analysis voxel not
#: above FAB_VOXEL_MAX mm (the analysis voxel itself above half of it): the shells' split beyond
#: H, the flange and the plates' backs are printed, and 1 mm resolves them; finer analysis grids
#: would pay 50 B per fabrication voxel for nothing (docs/fabrication.md: 1.9 GB on the knot at
#: 0.5 mm).
FAB_VOXEL_MAX = 1.0
#: Gaussian (voxels) of the constrained smoothing of the side field (parts/fields.py).
SIDE_FIELD_SMOOTHING = 1.0
#: Gaussian (voxels) of the shell split beyond H (parts/fields.py, split_field).
SHELL_SPLIT_SMOOTHING = 2.0
SHELL_SPLIT_COARSENING = 2
#: ... except within this many voxels outside H, where the side field is the labels' own.
SEAM_KEEP_VOXELS = 1.5
#: Every voxel keeps its label's sign with at least this margin (voxels).
SIDE_FIELD_SIGN_MARGIN = 0.02
#: At the corners of ambiguous cells a side's own voxels get the sign margin, the other side's
#: this many voxels (parts/fields.py, separated).
AMBIGUITY_LARGE = 0.5
#: The registration noise tilts the parting surface by at most this share of its draft margin.
REGISTRATION_DRAFT_SAFETY = 0.8
#: The pieces' fields reach this many voxels beyond H: the metamold is cut with them as they are,
#: the pieces are them within H's surface (parts/silicone.py). Well above MC_SIMPLIFY.
PIECE_OVERLAP = 0.3
#: Exact path: the piece region reaches this many voxels into the object (the object's own mesh
#: is subtracted next).
REGION_OBJECT_LAYER = 0.25
#: Exact path: a piece's region is meshed on the doubled lattice only near what the booleans
#: keep of it - the parting surface and the slits, the zones where its field takes the voxel
#: complex's signs (round the membranes, at the topology places, the unreached voxels) - and as
#: a coarse region on the analysis lattice elsewhere, which reaches through the object and
#: beyond H (both cut away by the booleans; parts/silicone.py, split). Deep in a piece, its field
#: is the object's layer and H's overlap only: 83 % of its doubled surface on the knot at 0.5 mm.
PIECE_SPLIT = True
#: The coarse region is where the piece's side field is below -SPLIT_BAND voxels, SPLIT_HULL
#: voxels beyond H at most, and SPLIT_REACH voxels (times sqrt 3: the zones are cubes) beyond the
#: complex's zones; the doubled region reaches SPLIT_MARGIN voxels into it.
SPLIT_BAND = 2.0
SPLIT_HULL = 1.0
SPLIT_REACH = 2.0
SPLIT_MARGIN = 2.0
#: ... and not at all where the complex's zone round the membranes is wider than this (voxels).
SPLIT_MAX_REACH = 16
#: A membrane slit's width comes from the doubled lattice's values; at most this ratio to the
#: depth of the voxels beside it (a slit about a voxel wide).
SLIT_RATIO_MAX = 20.0
#: Zones (voxels round the membranes) where the pieces' fields take the voxel complex's signs,
#: tried in turn until the piece's doubled voxels are a ball (parts/silicone.find_reach).
COMPLEX_REACH = (2, 4, 8, 16, 1000)
#: Rounds (over the whole ladder of COMPLEX_REACH) of looking for the places away from the
#: membranes where a piece's smooth field changes its topology, and giving them the complex's
#: signs (parts/silicone.find_reach): a place found once can move along a long fin by a few
#: voxels a round.
TOPOLOGY_PLACE_ROUNDS = 8
#: Vents and pour holes tilt at most this far from straight up to miss the object.
VENT_MAX_TILT_DEG = 45.0
VENT_ROUTE_CANDIDATES = 2000
#: Air pockets closer than this (mm) share one vent (the higher one's).
VENT_MERGE_MM = 3.0
#: Channels reach this far (mm) beyond the prism wall; the pins stand this much further out.
CHANNEL_BEYOND_WALL = 3.0
PIN_HANDLE = 6.0
#: The depth of a channel pin's socket in the object (the pin's radial clearance in its holes is
#: the parameter `clearance`, as every rigid-to-rigid fit's).
SOCKET_DEPTH = 2.0
#: Flange: bolts about every BOLT_SPACING mm of rim, at least MIN_BOLTS (the radial clearance of
#: the bolt holes and alignment sockets is the parameter `clearance`).
BOLT_SPACING = 60.0
MIN_BOLTS = 4
#: Alignment pins: diameter (mm), height as a share of the shell wall, largest tilt from normal.
PIN_DIAMETER = 4.0
PIN_LENGTH_SHARE = 0.6
PIN_MAX_TILT_DEG = 35.0
#: Bodies dropped from a part: silicone crumbs below CRUMB_VOXELS fab voxels (a slit cut them
#: off next to the object), crumbs of printed parts below SLIVER_VOXELS (a boolean left them
#: where two surfaces meet exactly, or a hole with the fits' clearance cut them off an edge: on
#: an open sphere at 2.5 mm voxels, an 8.8 mm^3 crumb of shell at its rim with 0.2 mm). Neither
#: the grid nor a printer makes anything smaller than a fab voxel. Both are reported.
CRUMB_VOXELS = 1.0
SLIVER_VOXELS = 1.0
#: OpenVDB volume-to-mesh adaptivity for the fields' surfaces (0: one quad per voxel edge;
#: 0.1 merges flat regions, about ten times fewer faces, surfaces within a few % of a voxel).
MESH_ADAPTIVITY = 0.1
#: Marching-cubes surfaces are simplified within this many voxels (manifold3d's simplify; the
#: pieces' doubled lattice is half the analysis voxel). Knot at 1 mm: 0.02 left 436 k faces per
#: silicone piece and 120 s of parts, 0.15 leaves 105 k and 80 s, the cavity's mean distance
#: from the input 0.036 -> 0.042 mm. Keep it well below PIECE_OVERLAP (in analysis voxels).
MC_SIMPLIFY = 0.15
#: ... and within this many where that changes a surface's Euler characteristic (parts/meshes.py).
MC_SIMPLIFY_SAFE = 0.02
#: The mesher of the pieces' doubled fields: marching cubes ("mc"). OpenVDB's dual mesher ("dual0",
#: adaptivity 0, then simplified) is four times faster but changed a piece's genus on the
#: armadillo at 2 mm although the field has no ambiguous cells; its adaptive mode ("dual") too.
PIECE_MESHER = "mc"
#: A second marching-cubes surface on the same lattice is moved by this many voxels (parts/meshes.nudged).
LATTICE_NUDGE = 1e-3
#: Every part is simplified within this many mm before it is written (parts/part.Part.finish).
PART_TOLERANCE = 1e-3
#: Part checks: overlap (share of the smaller volume), fill of H, container cavity mismatch.
OVERLAP_TOLERANCE = 1e-3
FILL_TOLERANCE = 0.01
CONTAINER_TOLERANCE = 0.03
#: Enclosed voids smaller than this share of a piece are clearance gaps, not cavities.
CAVITY_MIN_SHARE = 0.01
#: Channel bores are counted in a sleeve this much (mm) wider than the channel.
BORE_SLEEVE = 0.3
#: (The printed parts' wall minimum is the parameter `min_wall`, two nozzle widths unless given:
#: params.min_wall; the silicone's is the parameter min_silicone.)
#: Warn when more than this share of a part's surface is thinner than its minimum.
WALL_WARN_SHARE = 0.01
#: The bed (parts/bed.py): the flat-face groups tried as a printed part's base, the least contact
#: (mm^2) of a base other than the largest, and the step of the turns about the vertical (deg).
BED_BASES = 24
BED_BASE_MIN_MM2 = 100.0
BED_TURN_STEP_DEG = 0.5
#: A printed part that fits no way on the bed is cut into pieces (parts/split.py): at most
#: BED_MAX_PIECES of them, joined by a tongue JOINT_TONGUE_MM high (mm) in a groove; overhangs
#: steeper than OVERHANG_DEG from the vertical need supports as a piece lies.
BED_MAX_PIECES = 12
JOINT_TONGUE_MM = 3.0
#: The groove's walls are this much (mm) thicker than --min-wall, so that a wall check's rays
#: (which start just inside the face) read them at --min-wall or more, not a rounding below it.
JOINT_WALL_MARGIN = 0.05
#: The pieces of a part together hold its volume less their joints' gaps within this share.
JOINT_VOLUME_TOLERANCE = 1e-3
OVERHANG_DEG = 45.0
#: Printing (parts/slicing.py): per kind of print file the perimeters and infill (%) the
#: instructions recommend and the slicer slices at; the filament flow (mm^3/s) of the estimate
#: made without a slicer; the seconds the slicer may take per file.
PRINT_SETTINGS = {"shell": (3, 25), "metamold": (2, 15), "pins": (3, 40)}
ESTIMATE_FLOW_MM3_S = 4.0
SLICER_TIMEOUT_S = 600.0
#: Inward rays per part (printed parts and silicone pieces) for the wall thickness, from points
#: uniform over its area: the share of a piece thinner than min_silicone (the lips at the ends of
#: the slits) is a requirement of 0.1 %, which 4000 samples cannot resolve; 20 000 cost about
#: 0.5 s a part on one core. Input surface samples for the fidelity.
THICKNESS_SAMPLES = 20000
#: Walls are probed this deep (mm); thicker ones count as this thick.
WALL_PROBE = 25.0
FIDELITY_SAMPLES = 20000

#: Density of mixed silicone rubber (g/ml) the report states masses for, unless design.json's
#: fabrication gives one: typical of platinum-cure mold silicones (1.07-1.2 on their datasheets).
SILICONE_DENSITY_G_ML = 1.1
#: Extra silicone and resin the instructions tell a maker to mix, for what stays in the cup.
MIX_ALLOWANCE = 0.1

# --- open and overlapping scans (solid.py, winding.py) ---
#: Layers of a soup closer than about this (mm) count as one surface seen twice (overlapping
#: range scans: misalignment and noise are a fraction of a millimetre); the blur width of the
#: layer count (winding.layer_counts).
LAYER_SIGMA_MM = 1.0
#: Largest grid for the layer count (cells); a larger model gets a coarser one.
LAYER_GRID_CELLS = 200**3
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
#: bunny, 20 % for the shared birdbath). Above the parameter max_invented design refuses (a single
#: range scan: 39 % simulated, 42 % for the shared bun000).
INVENTED_WARN = 0.05
#: Faces of the first zero level of an open soup farther than this many voxels from every input
#: triangle are the caps added before the second solve (solid.solidify_open): as the invented
#: tolerance (0.5 was tried: caps overlapping their rim's triangles closed a vessel worse).
CAP_TOLERANCE_VOXELS = 1.5
#: A hole at most this wide (mm) in a part of at least SMALL_HOLE_PART_RATIO x its width^2 of
#: area is a dropout of the scan and gets a fan (io/repair.py; it is no scan's rim): the winding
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

# --- batches (vdbmold/batch/) --------------------------------------------------------------
#: Seconds `vdbmold batch --scheduler ADDR` waits for the Dask scheduler before it gives up.
BATCH_SCHEDULER_TIMEOUT_S = 5.0
#: A batch model past --timeout is asked to stop (SIGTERM: its temporary folder is removed as it
#: unwinds) and killed after this many seconds more.
BATCH_STOP_GRACE_S = 10.0
