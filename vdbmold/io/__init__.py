"""Input and output formats: meshes in (loading, diagnosis, repair, their topology), OpenVDB
grids, the parameter file, design.json and the atomic writes of the design folder. A subpackage's ``__init__`` imports nothing, so that the
import graph is its modules' own."""
