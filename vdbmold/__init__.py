"""vdbmold: two-piece composite molds designed on voxel / level-set grids.

After Alderighi et al., Volume-Aware Design of Composite Molds, ACM TOG 38(4), 2019.
"""

__version__ = "0.1.0"
