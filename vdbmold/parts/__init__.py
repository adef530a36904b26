"""Stage 9: every part a maker prints and casts (the paper's section 5, figures 9-10).

build.py     the stage, step by step: it reads the analysis and makes every part
part.py      a part (Part), the parts' colours, the object as the parts see it
fields.py    the side field G that cuts everything (parting surface + registration noise,
             extended through the object and out to the prism), the fabrication grid
prism.py     the outer boundary H as an exact convex mesh; the prism P along the resin direction
silicone.py  the two silicone pieces, with the membranes as slits
channels.py  resin pour hole and vents (and the pins that form them), silicone pour holes and vents
shell.py     the two shell halves: flange, bolts, alignment pins, pull directions
metamold.py  the two metamolds (a block, and a material-saving plate)
checks.py    the checks on the parts' meshes (also run by `vdbmold check`)
verify.py    every check of the parts as built, and the measures reported with them
describe.py  design.json's `parts` and `fabrication`
export.py    STL, 3MF, GLB
meshes.py    manifold3d glue, marching cubes, the counts a slicer checks
"""
