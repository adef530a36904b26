"""Input and output formats: meshes in (loading, diagnosis, repair), OpenVDB grids, the design
folder read back, the parameter file. A subpackage's ``__init__`` imports nothing, so that the
import graph is its modules' own."""
