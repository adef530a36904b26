"""What a person reads: the design folder's files (folder), its pictures (pictures), the report
page (page, with its figures, numbers and sections), the casting instructions and the 3D viewer."""
