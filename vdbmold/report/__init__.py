"""What a person reads: the design folder's pictures, the report page, the casting instructions
and the 3D viewer."""
