"""The analysis on voxel grids, one module per stage of the pipeline (stages 1-8 and 10):
the solid, the parting directions, the outer boundary and its split, escape distances, the loop
test, the release check, the cut mesh, its smoothing, the pouring directions, and --refine."""
