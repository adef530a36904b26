"""The paper's method on a tetrahedral mesh (TetGen), and its comparison with the voxel design."""
