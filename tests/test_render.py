import numpy as np
import trimesh

from vdbmold.kernels.raster import zbuffer
from vdbmold.report import pictures


def test_zbuffer_keeps_the_nearest_triangle_and_covers_the_right_area():
    # two squares, the nearer one smaller
    sq = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 0, 0], [10, 10, 0], [0, 10, 0]], float)
    far = sq.reshape(2, 3, 3) + [0, 0, 5.0]
    near = sq.reshape(2, 3, 3) * [0.5, 0.5, 1] + [2, 2, 1.0]
    soup = np.concatenate([far, near])
    depth, ids = zbuffer(np.ascontiguousarray(soup.reshape(-1, 3)), np.arange(12).reshape(4, 3), 12, 12)
    assert (ids >= 0).sum() == 100  # pixel centres inside the 10 x 10 square
    assert set(np.unique(ids[2:7, 2:7])) <= {2, 3} and (ids[2:7, 2:7] >= 2).all()
    assert np.isinf(depth[11, 11])


def test_shade_draws_a_sphere_as_a_disc():
    m = trimesh.creation.icosphere(3, radius=1.0)
    img = pictures.shade(m.vertices, m.faces, direction=(0, 0, -1), size=100)
    covered = (img < 0.999).any(axis=2).sum()
    assert abs(covered / (np.pi * 46**2) - 1) < 0.05  # 92 % of the frame across
